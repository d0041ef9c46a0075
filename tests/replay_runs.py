"""Synthetic saved runs for the replay tests: known poses and tensions, no simulation."""

import numpy as np
from pydrake.math import RollPitchYaw

from cdpr_drake.scenario.scenario import load_scenario, scenario_to_yaml
from cdpr_drake.sim.results import Results, signal_columns


def moving_run(rig, duration=4.0, dt=0.002):
    """The body at the home position pitching from +0.1 to -0.17 rad (the desired pose 5 mrad
    ahead in pitch); tensions that sweep each wire's colour with time: w1 ramps t_min ->
    t_max, w2 t_max -> t_min, w3 sits at mid-range, w4 goes above t_max from t = 1 s, w5
    is slack (flag set) until t = 1 s, the others ramp between 200 and 700 N."""
    t = np.arange(int(round(duration / dt)) + 1) * dt
    n, m = len(t), rig.num_wires
    cols = signal_columns(rig)
    sig = {name: np.zeros((n, len(c))) for name, c in cols.items()}
    lo, hi = float(rig.t_min[0]), float(rig.t_max[0])
    s = t / duration
    pitch = 0.1 - 0.27 * s
    for name, offset in (("aircraft_state", 0.0), ("desired_motion", -0.005)):
        sig[name][:, :3] = rig.home_position
        for k in range(n):
            q = RollPitchYaw(0.0, pitch[k] + offset, 0.0).ToQuaternion()
            sig[name][k, 3:7] = q.w(), q.x(), q.y(), q.z()
    sig["aircraft_rpy"][:, 1] = pitch
    sig["desired_rpy"][:, 1] = pitch - 0.005
    T = np.empty((n, m))
    T[:, 0] = lo + (hi - lo) * s
    T[:, 1] = hi - (hi - lo) * s
    T[:, 2] = 0.5 * (lo + hi)
    T[:, 3] = np.where(t < 1.0, 0.6 * hi, 1.1 * hi)
    T[:, 4] = np.where(t < 1.0, 0.0, 400.0)
    for i in range(5, m):
        T[:, i] = 200.0 + 500.0 * s
    sig["wire_tension"][:] = T
    sig["desired_tension"][:] = np.clip(T, lo, hi)
    sig["wire_slack"][:, 4] = (t < 1.0).astype(float)
    return Results(t, sig, cols, scenario_to_yaml(load_scenario()), {})
