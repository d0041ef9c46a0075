"""``cdpr-drake analyze``: the home-pose analysis of a rig."""


def add_parser(sub):
    p = sub.add_parser("analyze", help="home-pose analysis of a rig")
    p.add_argument("--rig", default=None, help="rig YAML file (default: the seed rig)")
    p.set_defaults(func=run)


def run(args):
    from cdpr_drake.studies.analysis import format_pose_analysis, pose_analysis
    from cdpr_drake.model.rig import load_rig

    rig = load_rig(args.rig)
    print(format_pose_analysis(pose_analysis(rig), rig.wire_names))
    return 0
