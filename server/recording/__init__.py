"""Rerun recordings: the blueprint and its text, the live stream to a viewer, the file sink, the bundled viewer."""
