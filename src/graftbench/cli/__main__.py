"""`python -m graftbench.cli`: the command line, as the installed `graftbench` script runs it."""

import sys

from . import main

sys.exit(main())
