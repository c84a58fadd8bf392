"""``python -m pathcl ...``: the same command line as ``pathcl ...``."""

import sys

from pathcl.cli import main

sys.exit(main())
