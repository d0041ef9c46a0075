"""``cdpr-drake linearize``: the closed loop's modes at rest, its pole map, the servo-rate sweep
and the stable gain region."""

import os
import shlex

import numpy as np

from cdpr_drake.cli.common import add_scenario_arguments, scenario_of

#: The gain scales of the gain map (x the scenario's kp, kd), and the sampled map's period.
GAIN_SCALES = np.logspace(-2.0, 2.0, 33)
GAIN_MAP_PERIOD = 1e-3


def add_parser(sub):
    p = sub.add_parser("linearize", help="modes of the closed loop at rest, pole map, "
                                         "servo-rate and gain-map figures")
    add_scenario_arguments(p)
    p.add_argument("--pose", type=float, nargs=6, metavar=("X", "Y", "Z", "ROLL", "PITCH", "YAW"),
                   help="pose of O' [m] and roll, pitch, yaw [rad] (default: the scenario's "
                        "initial desired pose)")
    p.add_argument("--output", default="results/linearize",
                   help="folder for poles.png, servo_rate.png, gain_map.png, linearization.npz")
    p.set_defaults(func=run)


def command_of(args) -> str:
    """The command line that reproduces ``args`` (without ``--output``)."""
    words = ["cdpr-drake", "linearize"] + ([args.scenario] if args.scenario else [])
    for item in args.set:
        words += ["--set", item]
    if args.pose:
        words += ["--pose"] + [repr(float(v)) for v in args.pose]
    return shlex.join(words)


def run(args):
    from cdpr_drake.studies.analysis import linearize_closed_loop
    from cdpr_drake.studies.analysis.figures import (
        gain_map_figure, pole_map_figure, servo_rate_figure)
    from cdpr_drake.studies.analysis.servo import gain_map, servo_rate_sweep, servo_spectral_radius
    from cdpr_drake.scenario.scenario import apply_overrides

    scenario = scenario_of(args)
    pose = None if args.pose is None else (args.pose[:3], args.pose[3:])
    sampled = getattr(scenario.controller, "servo_period", 0.0)
    if sampled:
        print(f"controller.servo_period = {sampled} s: the modes below are of the same servo "
              f"continuous; the servo-rate figure samples it")
        scenario = apply_overrides(scenario, ["controller.servo_period=0"])
    loop = linearize_closed_loop(scenario, pose)
    print(loop.mode_table())
    K = np.diag(loop.static_stiffness())
    print(f"static closed-loop stiffness (servos in series with the wires): K_XX = {K[0]:.0f} "
          f"N/m, K_ZZ = {K[2]:.0f} N/m, K_bb = {K[4]:.0f} N m/rad")
    os.makedirs(args.output, exist_ok=True)
    command = command_of(args)
    out = os.path.join
    written = [pole_map_figure(loop, out(args.output, "poles.png"), command)]
    arrays = dict(A=loop.A, B=loop.B, C=loop.C, D=loop.D, eigenvalues=loop.eigenvalues,
                  state_names=np.array(loop.state_names), input_names=np.array(loop.input_names),
                  output_names=np.array(loop.output_names))
    if loop.controller_states:
        print(f"the controller has {loop.controller_states} state(s) of its own: no sampled-servo "
              f"analysis (it holds a static servo law), no servo-rate or gain-map figure")
    else:
        for rate in (100.0, 200.0, 500.0, 1000.0):
            print(f"servo sampled at {rate:6.0f} Hz: spectral radius "
                  f"{servo_spectral_radius(loop, 1.0 / rate):.5f}")
        rates, radii = servo_rate_sweep(loop)
        written.append(servo_rate_figure(rates, radii, loop.slowest_decay,
                                         out(args.output, "servo_rate.png"), command))
        gmap = gain_map(loop, GAIN_SCALES, GAIN_SCALES, GAIN_MAP_PERIOD)
        written.append(gain_map_figure(gmap, out(args.output, "gain_map.png"), command))
        arrays.update(servo_rates=rates, spectral_radius=radii, kp_scales=gmap.kp_scales,
                      kd_scales=gmap.kd_scales, max_real_part=gmap.max_real_part,
                      gain_map_spectral_radius=gmap.spectral_radius)
    path = out(args.output, "linearization.npz")
    np.savez_compressed(path, **arrays)
    written.append(path)
    for p in written:
        print(p)
    return 0
