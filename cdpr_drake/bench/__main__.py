"""``python -m cdpr_drake.bench [output_folder] [--quick]``."""

import sys

from cdpr_drake.bench import main

args = [a for a in sys.argv[1:] if a != "--quick"]
main(args[0] if args else "results/bench", quick="--quick" in sys.argv)
