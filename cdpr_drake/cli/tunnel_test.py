"""``cdpr-drake tunnel-test TEST.yaml|NAME --output DIR``: a wind-tunnel test through the wires.

Runs the test (:func:`cdpr_drake.studies.tunnel_test.tunnel_test`), writes polar.csv or
derivatives.json, summary.md and figures/ into DIR and prints the polar or derivative table.
"""

__all__ = ["add_parser"]


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("tunnel-test", help="a pitch-pause polar or a forced oscillation "
                                                  "measured through the wires")
    p.add_argument("test", help="a tunnel-test YAML file or a shipped test's name "
                                "(forced_pitch, pitch_polar)")
    p.add_argument("--output", default=None, help="folder for the files (default "
                                                  "results/tunnel_tests/NAME)")
    p.set_defaults(func=_run)


def _run(args) -> int:
    import os

    from cdpr_drake.studies.tunnel_test import tunnel_test
    from cdpr_drake.studies.tunnel_test.output import (
        derivative_table, polar_table, write_tunnel_test)

    result = tunnel_test(args.test)
    folder = args.output or os.path.join("results", "tunnel_tests", result.test.name)
    paths = write_tunnel_test(result, folder)
    print(polar_table(result) if result.kind == "polar" else derivative_table(result))
    for what, path in paths.items():
        print(f"{what}: {path}")
    return 0
