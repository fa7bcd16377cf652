"""``python -m gctl``: the gctl command line (used to start child processes)."""

import sys

from gctl.cli import main

sys.exit(main())
