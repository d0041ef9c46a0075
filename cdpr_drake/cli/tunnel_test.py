"""``cdpr-drake tunnel-test TEST.yaml|NAME --output DIR``: a wind-tunnel test through the wires.

Runs the test (:func:`cdpr_drake.studies.tunnel_test.tunnel_test`), writes polar.csv or
derivatives.json, summary.md and figures/ into DIR and prints the polar or derivative table.
``--study`` runs the forced oscillation at several k and airspeeds under both tension criteria
instead (:func:`cdpr_drake.studies.tunnel_test.study.criterion_study`): study.csv and
figures/derivatives_vs_k.png. ``--update-readme README.md`` pastes the table (and a polar's
figure) into the README's section for it.
"""

__all__ = ["add_parser"]


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("tunnel-test", help="a pitch-pause polar or a forced oscillation "
                                                  "measured through the wires")
    p.add_argument("test", help="a tunnel-test YAML file or a shipped test's name "
                                "(forced_pitch, pitch_polar)")
    p.add_argument("--output", default=None, help="folder for the files (default "
                                                  "results/tunnel_tests/NAME)")
    p.add_argument("--study", action="store_true", help="the criterion study: k 0.01-0.1, "
                                                       "20-40 m/s, both criteria")
    p.add_argument("--update-readme", default=None, metavar="README",
                   help="paste the table into this README's tunnel-test section")
    p.set_defaults(func=_run)


def _run(args) -> int:
    import os

    from cdpr_drake.studies.tunnel_test import tunnel_test
    from cdpr_drake.studies.tunnel_test.output import (
        derivative_table, polar_table, readme_sources, update_readme_tunnel, write_tunnel_test)

    if args.study:
        from cdpr_drake.studies.tunnel_test.study import (
            STUDY_AIRSPEEDS, STUDY_KS, criterion_study, study_text, write_study)

        rows = criterion_study(args.test, ks=STUDY_KS, airspeeds=STUDY_AIRSPEEDS)
        folder = args.output or os.path.join("results", "tunnel_tests", "criterion_study")
        paths = write_study(rows, folder)
        text = study_text(rows)
        print(text)
        if args.update_readme:
            update_readme_tunnel(args.update_readme, "study", text)
    else:
        result = tunnel_test(args.test)
        folder = args.output or os.path.join("results", "tunnel_tests", result.test.name)
        paths = write_tunnel_test(result, folder)
        text = polar_table(result) if result.kind == "polar" else derivative_table(result)
        print(text)
        if args.update_readme:
            sources = readme_sources(result)
            shown = (polar_table(result, sources=sources) if result.kind == "polar"
                     else derivative_table(result, sources))
            update_readme_tunnel(args.update_readme, result.kind,
                                 f"`cdpr-drake tunnel-test {args.test}`:\n\n{shown}",
                                 paths.get("polar_figure"))
    for what, path in paths.items():
        print(f"{what}: {path}")
    return 0
