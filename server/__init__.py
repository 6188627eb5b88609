"""pm1r's server side: the CLI now; the REST service, run store and Rerun sink build on it."""
