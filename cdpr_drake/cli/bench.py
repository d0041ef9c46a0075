"""``cdpr-drake bench``: the performance benchmark (what ``make bench`` calls)."""

from cdpr_drake.cli.common import ProgressBar


def add_parser(sub):
    p = sub.add_parser("bench", help="the performance benchmark (prints and writes bench.json)")
    p.add_argument("--output", default="results/bench", help="folder for bench.json and plots")
    p.add_argument("--quick", action="store_true", help="a smoke test, not the benchmark")
    p.add_argument("--update-readme", metavar="README", default=None,
                   help="refresh the benchmark table between the README's bench markers")
    p.set_defaults(func=run)


def run(args):
    from cdpr_drake.bench import main as bench_main

    results = bench_main(args.output, quick=args.quick, progress_factory=ProgressBar)
    if args.update_readme:
        from cdpr_drake.bench import README_END, README_START, render_readme_section
        from cdpr_drake.studies.report import update_readme

        update_readme(args.update_readme, render_readme_section(results), README_START,
                      README_END)
    return 0
