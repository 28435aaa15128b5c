"""Run the command line as ``python -m ballbeam_cpp``."""

import sys

from .cli import main

sys.exit(main())
