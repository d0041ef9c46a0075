"""``python -m cdpr_drake.bench [--output folder] [--quick]``: the same as ``cdpr-drake bench``."""

import sys

from cdpr_drake.cli import main

sys.exit(main(["bench", *sys.argv[1:]]))
