"""`python -m graftbench.standins HF_HOME`: the stand-in writer's command line (and its child's)."""

import sys

from .write import main

sys.exit(main())
