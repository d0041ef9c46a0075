"""``cdpr-drake diagrams``: draw the block diagrams of scenarios as Graphviz .dot and .svg."""


def add_parser(sub):
    p = sub.add_parser(
        "diagrams", help="draw the block diagram of scenarios (.dot, and .svg with Graphviz)",
        description="Draw the closed loop each SCENARIO builds (a scenario YAML file, its "
                    "plugins imported, or a shipped scenario name), each block labelled with "
                    "its config. Without SCENARIO: the three example diagrams of diagrams/.")
    p.add_argument("scenarios", nargs="*", metavar="SCENARIO",
                   help="scenario YAML files or shipped names (default: the examples)")
    p.add_argument("--output", default="diagrams", metavar="DIR")
    p.add_argument("--no-svg", action="store_true", help="only .dot (no Graphviz needed)")
    p.add_argument("--update-readme", metavar="README",
                   help="also write the table of the blocks and their ports, read from the "
                        "blocks, between the block-table markers of README")
    p.set_defaults(func=run)


def run(args):
    from cdpr_drake.view.diagrams import write_diagrams

    for path in write_diagrams(args.output, args.scenarios or None, svg=not args.no_svg,
                               echo=print):
        print(path)
    if args.update_readme:
        from cdpr_drake.view.block_table import update_readme_block_table

        changed = update_readme_block_table(args.update_readme)
        print(f"block table in {args.update_readme}: {'updated' if changed else 'unchanged'}")
    return 0
