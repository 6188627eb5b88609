"""``python -m server.cli``: the ``pm1r`` command."""

import sys

from server.cli import main

sys.exit(main())
