"""``python -m cbopt.cli``."""

import sys

from . import main

sys.exit(main())
