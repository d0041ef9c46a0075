"""A scenario's test motion checked against its rig, wind and servo (docs/model.md §15.1).

For a ``trajectory`` of :class:`~cdpr_drake.systems.tunnel_motions.PitchPause` or
:class:`~cdpr_drake.systems.tunnel_motions.ForcedOscillation`, :func:`check_test_motion` refuses,
naming the field:

* an angle of attack (pitch axis) outside the wind's coefficient tables (QuasiSteadyWind);
* a motion along which no tensions within [t_min + bound_margin, t_max - bound_margin] hold the
  body: the external wrench is the weight plus the wind's load along the commanded motion minus
  the inertial wrench M A + b (J T + F = 0, docs/model.md §8), sampled every reference period;
* a forced oscillation faster than the servo can follow: above the corner frequency
  sqrt(kp / a) / (2 pi) of the slowest drive's PD loop (a the drive inertia, docs/model.md §5)
  divided by :data:`SERVO_MARGIN`;
* a forced oscillation not well below the wire modes: above the lowest natural frequency of the
  body on its locked wires at the mean pose, sqrt(eig(M^-1 K)) / (2 pi) with K the stiffness at
  the feasible tensions there (docs/model.md §7), divided by :data:`WIRE_MODE_MARGIN`.

(Reach, a structure matrix of full rank at every pose, is the scenario's own pose check.)
"""

import math

import numpy as np

from cdpr_drake.model.aero import aero_wrench, coefficient_tables, compile_aero_model
from cdpr_drake.model.batch import feasibility_batch, gravity_wrenches, wire_geometry_batch
from cdpr_drake.model.dynamics import inertial_wrench, mass_matrix
from cdpr_drake.model.stiffness import stiffness_matrix
from cdpr_drake.model.tension import tension_bounds
from cdpr_drake.systems.tunnel_motions import (
    ForcedOscillation, PitchPause, build_test_motion, test_variable_range)
from cdpr_drake.systems.wind import QuasiSteadyWind

__all__ = ["SERVO_MARGIN", "WIRE_MODE_MARGIN", "check_test_motion", "servo_corner_frequency",
           "lowest_wire_mode_frequency", "commanded_external_wrenches"]

#: The test frequency stays at or below the servo's corner frequency divided by this.
SERVO_MARGIN = 1.0
#: ... and at or below the lowest wire mode divided by this.
WIRE_MODE_MARGIN = 4.0


def servo_corner_frequency(controller, rig):
    """sqrt(kp_i / a_i) / (2 pi) [Hz] of the slowest drive, or None for a controller without
    ``kp``."""
    kp = getattr(controller, "kp", None)
    if kp is None:
        return None
    kp = np.broadcast_to(np.asarray(kp, float), (rig.num_wires,))
    return float(np.min(np.sqrt(kp / np.asarray(rig.a, float)))) / (2 * math.pi)


def commanded_external_wrenches(motions, rig, wind):
    """(n, 6) F = weight + wind load - (M A + b) along the desired motions (n, 19), about O',
    world: the wrench the wires must balance (J T + F = 0). ``wind``: a QuasiSteadyWind or
    None (no wind)."""
    from cdpr_drake.model.run_series import rotation_matrices

    R = rotation_matrices(np.ascontiguousarray(motions[:, 3:7]))
    F = gravity_wrenches(rig, R)
    model = compile_aero_model(wind) if isinstance(wind, QuasiSteadyWind) else None
    for k, x in enumerate(motions):
        F[k] -= inertial_wrench(rig, R[k], x[7:13], x[13:19])
        if model is not None:
            F[k] += aero_wrench(model, x[:13])
    return F, R


def lowest_wire_mode_frequency(rig, position, R, tensions):
    """The lowest natural frequency [Hz] of the body on its locked wires: sqrt of the smallest
    eigenvalue of M^-1 K at the pose, over 2 pi."""
    K = stiffness_matrix(rig, position, R, tensions)
    M = mass_matrix(rig, R)
    eig = np.linalg.eigvals(np.linalg.solve(M, 0.5 * (K + K.T)))
    return math.sqrt(max(float(np.min(eig.real)), 0.0)) / (2 * math.pi)


def check_test_motion(s, rig, fail) -> None:
    """Refuse a scenario whose test motion the rig cannot perform (module doc); ``fail(field,
    message)`` raises. Other trajectories pass."""
    config = s.trajectory
    if not isinstance(config, (PitchPause, ForcedOscillation)):
        return
    tag = f"trajectory (!{type(config).__name__})"
    axis, low, high = test_variable_range(config)
    if axis == "pitch" and isinstance(s.wind, QuasiSteadyWind):
        table = coefficient_tables(s.wind)[0]
        if low < table[0] or high > table[-1]:
            field_name = "alphas_deg" if isinstance(config, PitchPause) else (
                "mean_deg and amplitude")
            fail(f"{tag}.{field_name}", f"reach alpha = {math.degrees(low):g} .. "
                 f"{math.degrees(high):g} deg, beyond the wind's coefficient tables "
                 f"({math.degrees(table[0]):g} .. {math.degrees(table[-1]):g} deg); keep "
                 f"the angles inside wind.alpha_table")
    motion = build_test_motion(config, rig)
    period = s.reference_period or s.tension.period
    times = np.arange(0.0, motion.duration + 0.5 * period, period)
    motions = np.array([motion.motion_vector(t) for t in times])
    F, R = commanded_external_wrenches(motions, rig, s.wind)
    eta, phi = tension_bounds(rig)
    margin = s.tension.bound_margin
    geometry = wire_geometry_batch(rig, motions[:, :3], R)
    verdict = feasibility_batch(rig, geometry, F, eta + margin, phi - margin)
    if not verdict.feasible.all():
        k = int(np.argmin(verdict.feasible))
        x = motion.variable(times[k])[0]
        shown = f"{x:.4g} m" if axis == "heave" else f"{math.degrees(x):.3g} deg"
        fail(tag, f"needs at t = {times[k]:.4g} s ({axis} {shown}) a wrench no tensions "
             f"within [t_min + {margin:g}, t_max - {margin:g}] N balance (weight, wind and "
             f"inertia); reduce the amplitude, frequency or airspeed, or move the angles")
    if isinstance(config, ForcedOscillation):
        f = config.frequency_hz
        corner = servo_corner_frequency(s.controller, rig)
        if corner is not None and f > corner / SERVO_MARGIN:
            fail(f"{tag}.frequency_hz", f"is {f:g} Hz, above what the servo can follow: the "
                 f"slowest drive's PD corner sqrt(kp / a) / 2 pi is {corner:.3g} Hz; lower the "
                 f"frequency to <= {corner / SERVO_MARGIN:.3g} Hz or raise controller.kp")
        k0 = int(np.argmin(np.abs(times - motion.lead_in)))
        wire = lowest_wire_mode_frequency(rig, motions[k0, :3], R[k0], verdict.tensions[k0])
        if f > wire / WIRE_MODE_MARGIN:
            fail(f"{tag}.frequency_hz", f"is {f:g} Hz, too close to the lowest wire mode at "
                 f"{wire:.3g} Hz; keep it <= {wire / WIRE_MODE_MARGIN:.3g} Hz (1/"
                 f"{WIRE_MODE_MARGIN:g} of it)")
