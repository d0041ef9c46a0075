"""The ``cdpr-drake`` command.

    cdpr-drake run [--output results] [--quick] [--update-readme README.md]
                   [--scenario SCENARIO] [--set key.path=value ...]
                                                  the paper's Section 6 experiment, both criteria
    cdpr-drake bench [--output results/bench] [--quick]   the performance benchmark
    cdpr-drake analyze [--rig FILE]               home-pose analysis of a rig
    cdpr-drake simulate [SCENARIO] [--set key.path=value ...] [--output DIR]
    cdpr-drake scenario [SCENARIO] [--set key.path=value ...]   print the layered scenario
    cdpr-drake diagrams [--output diagrams]       write the block diagrams (.dot, .svg)

SCENARIO is a scenario YAML file or the name of a shipped one (default: paper_section6); its
``plugins`` are imported before it is read. Each ``--set`` overrides one field on top, with a
YAML value: ``--set wind.airspeed=20 --set 'controller.kp=[1,1,1,1,1,1,1,1]'``.
"""

import argparse
import os
import sys
import time

__all__ = ["main", "ProgressBar"]


class ProgressBar:
    """A one-line text progress bar on stderr (a callable ``(done, total)``)."""

    def __init__(self, label, stream=None, width=30):
        self.label = label
        self.stream = sys.stderr if stream is None else stream
        self.width = width
        self.start = time.perf_counter()

    def __call__(self, done, total):
        frac = 0.0 if total <= 0 else min(1.0, done / total)
        n = int(round(frac * self.width))
        elapsed = time.perf_counter() - self.start
        line = (f"{self.label:<28} [{'#' * n}{'.' * (self.width - n)}] "
                f"{100 * frac:5.1f}%  {elapsed:6.1f} s")
        if getattr(self.stream, "isatty", lambda: False)():
            self.stream.write("\r" + line + ("\n" if frac >= 1.0 else ""))
        else:  # a log file: one line per quarter, not one per update
            quarter = int(frac * 4)
            if quarter == getattr(self, "_last_quarter", -1):
                return
            self._last_quarter = quarter
            self.stream.write(line + "\n")
        self.stream.flush()


def _cmd_analyze(args):
    from cdpr_drake.analysis import format_pose_analysis, pose_analysis
    from cdpr_drake.rig import load_rig

    rig = load_rig(args.rig)
    print(format_pose_analysis(pose_analysis(rig), rig.wire_names))
    return 0


def _scenario(args):
    from cdpr_drake.scenario import load_scenario

    return load_scenario(args.scenario, overrides=args.set)


def _cmd_simulate(args):
    from cdpr_drake.simulate import simulate

    scenario = _scenario(args)
    # simulate() writes scenario.yaml into the folder before the run, the logs after it
    # (and the logs up to a failure before raising).
    simulate(scenario, progress=ProgressBar(scenario.name), output=args.output)
    print(f"logs written to {os.path.abspath(args.output)}")
    return 0


def _cmd_scenario(args):
    from cdpr_drake.scenario import scenario_to_yaml

    sys.stdout.write(scenario_to_yaml(_scenario(args)))
    return 0


def _cmd_diagrams(args):
    from cdpr_drake.graphviz import write_diagrams

    for path in write_diagrams(args.output, svg=not args.no_svg):
        print(path)
    return 0


def _cmd_bench(args):
    from cdpr_drake.bench import main as bench_main

    results = bench_main(args.output, quick=args.quick, progress_factory=ProgressBar)
    if args.update_readme:
        from cdpr_drake.bench import README_END, README_START, render_readme_section
        from cdpr_drake.report import update_readme

        update_readme(args.update_readme, render_readme_section(results), README_START,
                      README_END)
    return 0


def _cmd_run(args):
    from cdpr_drake.experiment import run_paper_experiment

    scenario = _scenario(args) if args.scenario is not None or args.set else None
    run_paper_experiment(args.output, quick=args.quick, progress_factory=ProgressBar,
                         scenario=scenario, duration=args.duration, readme=args.update_readme)
    return 0


def _scenario_arguments(p, positional=True):
    help_text = ("scenario YAML file or shipped scenario name (default: paper_section6)")
    if positional:
        p.add_argument("scenario", nargs="?", default=None, help=help_text)
    else:
        p.add_argument("--scenario", default=None, help="base " + help_text)
    p.add_argument("--set", action="append", default=[], metavar="KEY.PATH=VALUE",
                   help="override one scenario field (a YAML value); repeatable")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="cdpr-drake", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("run", help="the paper's Section 6 experiment, both tension criteria")
    _scenario_arguments(p, positional=False)
    p.add_argument("--output", default="results", help="results folder (default: results)")
    p.add_argument("--quick", action="store_true", help="skip the sensitivity study")
    p.add_argument("--duration", type=float, default=None,
                   help="override the manoeuvre's duration [s] (default: the paper's 4 s)")
    p.add_argument("--update-readme", metavar="README", default=None,
                   help="refresh the results table between the README's markers")
    p.set_defaults(func=_cmd_run)
    p = sub.add_parser("bench", help="the performance benchmark (prints and writes bench.json)")
    p.add_argument("--output", default="results/bench", help="folder for bench.json and plots")
    p.add_argument("--quick", action="store_true", help="a smoke test, not the benchmark")
    p.add_argument("--update-readme", metavar="README", default=None,
                   help="refresh the benchmark table between the README's bench markers")
    p.set_defaults(func=_cmd_bench)
    p = sub.add_parser("analyze", help="home-pose analysis of a rig")
    p.add_argument("--rig", default=None, help="rig YAML file (default: the seed rig)")
    p.set_defaults(func=_cmd_analyze)
    p = sub.add_parser("simulate", help="simulate one scenario and save its logs")
    _scenario_arguments(p)
    p.add_argument("--output", default="results/simulation")
    p.set_defaults(func=_cmd_simulate)
    p = sub.add_parser("scenario", help="print a scenario with its layers applied, as YAML")
    _scenario_arguments(p)
    p.set_defaults(func=_cmd_scenario)
    p = sub.add_parser("diagrams", help="write the example diagrams as Graphviz .dot and .svg")
    p.add_argument("--output", default="diagrams")
    p.add_argument("--no-svg", action="store_true", help="only .dot (no Graphviz needed)")
    p.set_defaults(func=_cmd_diagrams)
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, FileNotFoundError, RuntimeError) as e:
        # SimulationError is a RuntimeError; its logs up to the failure are in e.partial.
        print(f"cdpr-drake {args.command}: {e}", file=sys.stderr)
        if getattr(e, "partial", None) is not None and args.command == "simulate":
            print(f"logs up to the failure written to {os.path.abspath(args.output)}",
                  file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
