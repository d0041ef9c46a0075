"""``cdpr-drake sweep``: many runs of a scenario on Dask, one table row per run."""

import os

from cdpr_drake.cli.common import ProgressBar


def add_parser(sub):
    p = sub.add_parser("sweep", help="run a parameter sweep on Dask (grid, samples, variants)")
    p.add_argument("sweep_file", metavar="SWEEP.yaml",
                   help="the sweep: base scenario, grid: or samples:, variants:")
    p.add_argument("--output", required=True, metavar="DIR",
                   help="folder for the run folders, sweep.csv and the figures")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=None, metavar="N",
                       help="worker processes of a local Dask cluster (default: the CPU count)")
    where.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="address of a running Dask scheduler, e.g. tcp://127.0.0.1:8786")
    p.add_argument("--no-figures", action="store_true", help="write the table only")
    p.set_defaults(func=run)


def run(args):
    from cdpr_drake.studies.sweep import sweep

    bar = ProgressBar("sweep runs")
    result = sweep(args.sweep_file, args.output, workers=args.workers, scheduler=args.scheduler,
                   progress=bar, figures=not args.no_figures)
    failed = result.failed()
    print(f"{len(result.rows)} runs ({result.skipped} already finished, {len(failed)} failed): "
          f"{os.path.abspath(result.csv_path)}")
    for row in failed:
        print(f"  failed {row.get('run_id')}: {row.get('error')}")
    return 0 if not failed else 1
