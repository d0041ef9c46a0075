"""``cdpr-drake plot``: the main job's figures of saved runs, from their logs alone."""

import os

from cdpr_drake.view.plots import FIGURES


def add_parser(sub):
    p = sub.add_parser(
        "plot", help="figures of one saved run or several overlaid, from the logs",
        description="Draw the figures of saved runs (folders with logs.npz, as `simulate` and "
                    "`run` write them) without simulating again: "
                    + "; ".join(f"{name}: {what}" for name, what in FIGURES.items())
                    + ". Signals a run did not log are left out with a note.")
    p.add_argument("runs", nargs="+", metavar="RUN_DIR", help="saved run folder(s)")
    p.add_argument("--output", required=True, metavar="DIR", help="folder for the PNG figures")
    p.add_argument("--label", action="append", default=None, metavar="LABEL",
                   help="legend label of each RUN_DIR, in order (default: the folder names)")
    p.set_defaults(func=run)


def run(args):
    from cdpr_drake.view.plots import load_runs, plot_runs

    runs = load_runs(args.runs, args.label)
    written = plot_runs(runs, args.output)
    for note in written.notes:
        print(f"note: {note}")
    for path in written.files.values():
        print(path)
    print(f"{len(written.files)} figures of {len(runs)} run(s) written to "
          f"{os.path.abspath(args.output)}")
    return 0
