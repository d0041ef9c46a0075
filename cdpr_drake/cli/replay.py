"""``cdpr-drake replay``: the 3-D replay.html of a saved run, and a screenshot of it."""

import os


def add_parser(sub):
    p = sub.add_parser("replay", help="write replay.html of a saved run (and a screenshot)",
                       description="Write the Meshcat replay of a saved run (a folder with "
                                   "logs.npz) from its logs: an HTML file that plays in any "
                                   "browser from disk. --screenshot also renders one frame "
                                   "to PNG with headless Chromium through Selenium (needs "
                                   "chromium and chromium-driver).")
    p.add_argument("run_dir", metavar="RUN_DIR", help="saved run folder")
    p.add_argument("--output", default=None, metavar="HTML",
                   help="the HTML file (default: RUN_DIR/replay.html)")
    p.add_argument("--screenshot", default=None, metavar="PNG",
                   help="also save a screenshot of the replay here")
    p.add_argument("--at", type=float, default=0.0, metavar="T",
                   help="the time of the screenshot from the run's start [s] (default 0)")
    p.set_defaults(func=run)


def run(args):
    from cdpr_drake.view.plots import load_runs
    from cdpr_drake.view.replay import write_replay

    (results,) = load_runs([args.run_dir]).values()
    duration = float(results.time[-1] - results.time[0])
    if args.screenshot and not 0.0 <= args.at <= duration:
        raise ValueError(f"--at is {args.at:g} s; give a time in [0, {duration:g}] s, the run's "
                         f"duration")
    output = args.output or os.path.join(args.run_dir, "replay.html")
    path = write_replay(results, os.path.dirname(os.path.abspath(output)),
                        filename=os.path.basename(output))
    print(f"replay written to {os.path.abspath(path)} ({os.path.getsize(path) / 1e6:.1f} MB)")
    if args.screenshot:
        from cdpr_drake.view.browser import screenshot_replay

        screenshot_replay(path, args.screenshot, at_time=args.at)
        print(f"screenshot at t = {args.at:g} s written to {os.path.abspath(args.screenshot)}")
    return 0
