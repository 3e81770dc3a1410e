"""``python -m building_sway.cli``: the console script."""

import sys

from . import main

sys.exit(main())
