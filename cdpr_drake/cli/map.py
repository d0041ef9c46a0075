"""``cdpr-drake map``: wrench-feasible workspace and stiffness maps over two pose slices."""

import os
import shlex

import numpy as np

from cdpr_drake.cli.common import ProgressBar


def add_parser(sub):
    p = sub.add_parser("map", help="wrench-feasible workspace and K_XX, K_ZZ, K_bb maps "
                                   "(x-z and z-pitch slices)")
    p.add_argument("source", nargs="?", default=None, metavar="SCENARIO|RIG",
                   help="scenario YAML file or shipped scenario name, or a rig YAML file "
                        "(then with the paper scenario's other settings); default "
                        "paper_section6")
    p.add_argument("--set", action="append", default=[], metavar="KEY.PATH=VALUE",
                   help="override one scenario field (a YAML value); repeatable")
    p.add_argument("--airspeed", type=float, default=None,
                   help="wind speed [m/s] of the scenario's quasi-steady wind (0: gravity only)")
    p.add_argument("--criteria", nargs="+", default=["stiffness", "min_tension"],
                   help="tension criteria to map (stiffness, min_tension, paper, polygon)")
    p.add_argument("--x", type=float, nargs=2, metavar=("MIN", "MAX"), default=None,
                   help="x range [m] of the x-z slice (default: home x +- 0.3)")
    p.add_argument("--z", type=float, nargs=2, metavar=("MIN", "MAX"), default=None,
                   help="z range [m] of both slices (default: home z +- 0.3)")
    p.add_argument("--pitch-deg", type=float, nargs=2, metavar=("MIN", "MAX"),
                   default=(-45.0, 45.0), help="pitch range [deg] of the z-pitch slice")
    p.add_argument("--rpy-deg", type=float, nargs=3, metavar=("ROLL", "PITCH", "YAW"),
                   default=(0.0, 0.0, 0.0), help="attitude [deg] of the x-z slice")
    p.add_argument("--points", type=int, default=41, help="grid points per axis (>= 2)")
    p.add_argument("--output", default="results/map",
                   help="folder for map_xz.png, map_z_pitch.png and maps.npz")
    p.set_defaults(func=run)


def scenario_and_rig_of(source, overrides):
    """(scenario, rig) of a scenario name or file, or of a rig file (its top level has
    ``wires``) with the paper scenario's other settings."""
    from pydrake.common.yaml import yaml_load_file

    from cdpr_drake.scenario.scenario import apply_overrides, load_scenario

    is_rig = False
    if source is not None and os.path.isfile(source):
        try:
            document = yaml_load_file(source)
        except Exception:  # noqa: BLE001 -- let the scenario loader name the YAML error
            document = None
        is_rig = isinstance(document, dict) and "wires" in document
    if is_rig:
        scenario = load_scenario()
        scenario.rig = os.path.abspath(source)
        scenario = apply_overrides(scenario, overrides)
    else:
        scenario = load_scenario(source, overrides=overrides)
    return scenario, scenario.load_rig()


def command_of(args) -> str:
    """The command line that reproduces ``args`` (without ``--output``)."""
    words = ["cdpr-drake", "map"] + ([args.source] if args.source else [])
    for item in args.set:
        words += ["--set", item]
    if args.airspeed is not None:
        words += ["--airspeed", repr(args.airspeed)]
    words += ["--criteria", *args.criteria]
    for name in ("x", "z", "pitch_deg", "rpy_deg"):
        value = getattr(args, name)
        if value is not None:
            words += [f"--{name.replace('_', '-')}", *[repr(float(v)) for v in value]]
    words += ["--points", str(args.points)]
    return shlex.join(words)


def run(args):
    from cdpr_drake.studies.analysis.figures import stiffness_map_figure
    from cdpr_drake.studies.analysis.maps import save_maps_npz, stiffness_map, xz_slice, z_pitch_slice
    from cdpr_drake.scenario.scenario import apply_overrides

    if args.points < 2:
        raise ValueError(f"--points is {args.points}; give at least 2 grid points per axis")
    scenario, rig = scenario_and_rig_of(args.source, args.set)
    if args.airspeed is not None:
        scenario = apply_overrides(scenario, [f"wind.airspeed={args.airspeed!r}"])
    home = rig.home_position
    n = args.points
    x = np.linspace(*(args.x or (home[0] - 0.3, home[0] + 0.3)), n)
    z = np.linspace(*(args.z or (home[2] - 0.3, home[2] + 0.3)), n)
    pitch = np.radians(np.linspace(*args.pitch_deg, n))
    grids = [xz_slice(x, z, y=home[1], rpy=np.radians(args.rpy_deg)),
             z_pitch_slice(z, pitch, x=home[0], y=home[1])]
    os.makedirs(args.output, exist_ok=True)
    command = command_of(args)
    maps, written = [], []
    for grid in grids:
        smap = stiffness_map(scenario, grid, rig=rig, criteria=args.criteria,
                             progress=ProgressBar(f"map {grid.name} ({len(args.criteria)} "
                                                  f"criteria)"))
        maps.append(smap)
        path = os.path.join(args.output, f"map_{grid.name}.png")
        written.append(stiffness_map_figure(smap, path, command))
        print(f"{grid.name}: wrench-feasible on {100 * smap.feasible.mean():.1f} % of "
              f"{smap.feasible.size} poses (bounds [{smap.eta.min():.0f}, {smap.phi.max():.0f}] "
              f"N)")
        for name in smap.stiffness:
            parts = []
            for entry in ("K_XX", "K_ZZ", "K_beta_beta"):
                values = smap.diagonal(name, entry)
                if np.isfinite(values).any():
                    parts.append(f"{entry} {np.nanmin(values):.0f}-{np.nanmax(values):.0f}")
            print(f"  {name}: " + ", ".join(parts))
    written.append(save_maps_npz(os.path.join(args.output, "maps.npz"), maps))
    for p in written:
        print(p)
    return 0
