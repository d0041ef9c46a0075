"""``python -m cdpr_drake.cli ARGS``: the same as ``cdpr-drake ARGS``."""

import sys

from cdpr_drake.cli import main

sys.exit(main())
