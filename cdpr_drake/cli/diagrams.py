"""``cdpr-drake diagrams``: write the block diagrams as Graphviz .dot and .svg."""


def add_parser(sub):
    p = sub.add_parser("diagrams", help="write the example diagrams as Graphviz .dot and .svg")
    p.add_argument("--output", default="diagrams")
    p.add_argument("--no-svg", action="store_true", help="only .dot (no Graphviz needed)")
    p.set_defaults(func=run)


def run(args):
    from cdpr_drake.graphviz import write_diagrams

    for path in write_diagrams(args.output, svg=not args.no_svg):
        print(path)
    return 0
