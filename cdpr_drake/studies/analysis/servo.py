"""The loop with the servo sampled: spectral radius against the servo rate, and the stable gains
(docs/model.md §9.4).

A sampled servo evaluates its law at t_k = k T and holds the torque until the next sample (a
zero-order hold). Around the rest point of :func:`~cdpr_drake.studies.analysis.linearize_closed_loop`
the loop opened at the motor torques is ``z_dot = A_o z + B_tau dtau``, and the servo's torque
deviation is ``dtau = K z`` (K the servo's gain on the state, ``LinearizedLoop.servo_gain``). Over
one period, exactly (Drake's ``DiscreteTimeApproximation``, the matrix exponential of
[[A_o, B_tau], [0, 0]] T)::

    z_{k+1} = (Phi + Gamma K) z_k,     Phi = exp(A_o T),  Gamma = int_0^T exp(A_o s) ds B_tau

The loop is stable when the spectral radius of Phi + Gamma K is below 1. As T -> 0 the
eigenvalues tend to exp(lambda T) of the continuous loop's lambda.

The gain map scales the servo's gain on the motor angles by ``kp_scale`` and on the motor rates
by ``kd_scale`` (for the paper's PD servo, kp and kd themselves), the gains of the scenario at
(1, 1); the continuous loop is stable where max Re(lambda) < 0.

Only a static servo law can be held this way: a controller with its own state (an integrator)
is refused.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.analysis import DiscreteTimeApproximation
from pydrake.systems.primitives import LinearSystem

from cdpr_drake.studies.analysis.linearization import LinearizedLoop, linearize_closed_loop
from cdpr_drake.scenario.scenario import Scenario, apply_overrides

__all__ = ["servo_spectral_radius", "sampled_loop_matrix", "zero_order_hold",
           "servo_rate_sweep", "GainMap", "gain_map", "SERVO_RATES", "MAX_SERVO_PERIOD"]

#: The servo rates of the sweep figure [Hz]: 100 Hz to 10 kHz, log-spaced.
SERVO_RATES = np.logspace(2.0, 4.0, 61)


def _loop_of(scenario_or_loop, pose=None, rig=None) -> LinearizedLoop:
    if isinstance(scenario_or_loop, LinearizedLoop):
        if pose is not None or rig is not None:
            raise ValueError("pose and rig are those of the LinearizedLoop given; pass a "
                             "Scenario to linearise at another pose or rig")
        loop = scenario_or_loop
    elif isinstance(scenario_or_loop, Scenario):
        scenario = scenario_or_loop
        period = getattr(scenario.controller, "servo_period", 0.0)
        if period:
            # The held torque is this analysis' subject: linearise the same law continuous.
            scenario = apply_overrides(scenario, ["controller.servo_period=0"])
        loop = linearize_closed_loop(scenario, pose, rig=rig)
    else:
        raise TypeError(f"pass a Scenario or a LinearizedLoop, not a "
                        f"{type(scenario_or_loop).__name__}")
    if loop.controller_states:
        raise ValueError(f"the controller has {loop.controller_states} continuous state(s) "
                         f"of its own (e.g. an integrator): holding a dynamic controller's "
                         f"output over a period is not a zero-order hold of a static law; "
                         f"this analysis handles static servo laws (the PD of Eq. 17)")
    return loop


#: The longest servo period analysed [s] (a 10 Hz servo), ten times the slowest rate of the
#: sweep. On the seed rig the loop held that long is far past the limit (spectral radius ~120
#: at 0.1 s against 2.7 at 100 Hz, docs/model.md §9.4): a longer hold only says "unstable"
#: louder, and the open loop's unstable mode (Re lambda ~ 16 /s) makes exp(A T) overflow
#: past ~40 s (at 100 s the eigenvalue solver met infinities).
MAX_SERVO_PERIOD = 0.1

_PERIOD_RANGE = (f"give a servo period in (0, {MAX_SERVO_PERIOD:g}] s, i.e. a rate of at "
                 f"least {1 / MAX_SERVO_PERIOD:g} Hz (1e-3 for 1 kHz; a period, not a rate)")


def _period(period) -> float:
    try:
        T = float(period)
    except (TypeError, ValueError):
        raise ValueError(f"period is {period!r}; {_PERIOD_RANGE}") from None
    if not (np.isfinite(T) and 0 < T <= MAX_SERVO_PERIOD):
        raise ValueError(f"period is {period!r}; {_PERIOD_RANGE}: a longer hold is far "
                         f"past the stability limit (docs/model.md §9.4), and (on the seed rig) "
                         f"from ~40 s on the held loop's exp(A T) overflows")
    return T


def zero_order_hold(A, B, period) -> tuple[np.ndarray, np.ndarray]:
    """``(Phi, Gamma)``: the exact discretisation of z_dot = A z + B u with u held over each
    period [s] (Drake's ``DiscreteTimeApproximation`` of a LinearSystem)."""
    n, k = np.shape(B)
    system = LinearSystem(A, B, np.zeros((0, n)), np.zeros((0, k)))
    T = _period(period)
    discrete = DiscreteTimeApproximation(system, T)
    Phi, Gamma = discrete.A(), discrete.B()
    if not (np.all(np.isfinite(Phi)) and np.all(np.isfinite(Gamma))):
        raise ValueError(f"period is {period!r}: the loop held over it overflows (exp(A T) is "
                         f"not finite); give a shorter servo period")
    return Phi, Gamma


def _gain(loop, kp_scale, kd_scale) -> np.ndarray:
    K = loop.servo_gain.copy()
    angles, rates = (list(c) for c in loop.servo_columns)
    K[:, angles] *= kp_scale
    K[:, rates] *= kd_scale
    return K


def sampled_loop_matrix(loop: LinearizedLoop, period, kp_scale=1.0, kd_scale=1.0
                        ) -> np.ndarray:
    """Phi + Gamma K (n, n): one servo period of the sampled loop (module docstring)."""
    Phi, Gamma = zero_order_hold(loop.open_loop_A, loop.torque_B, period)
    return Phi + Gamma @ _gain(loop, kp_scale, kd_scale)


def servo_spectral_radius(scenario_or_loop, period, *, pose=None, rig=None) -> float:
    """The spectral radius of the loop with the servo's torque held over each ``period`` [s]
    (stable below 1), at rest at ``pose`` (default: the scenario's initial desired pose).

    ``scenario_or_loop``: a Scenario (its servo is linearised continuous and then sampled at
    ``period``, whatever its own ``servo_period``) or a :class:`LinearizedLoop` already
    computed. Raises ValueError for a controller with its own state (module docstring).
    """
    loop = _loop_of(scenario_or_loop, pose, rig)
    return float(np.max(np.abs(np.linalg.eigvals(sampled_loop_matrix(loop, period)))))


def servo_rate_sweep(scenario_or_loop, rates=SERVO_RATES) -> tuple[np.ndarray, np.ndarray]:
    """``(rates [Hz], spectral radii)`` of the sampled loop at each servo rate."""
    loop = _loop_of(scenario_or_loop)
    rates = np.asarray(rates, float)
    if (rates.ndim != 1 or not np.all(np.isfinite(rates))
            or np.any(rates < 1 / MAX_SERVO_PERIOD)):
        raise ValueError(f"rates are {rates.tolist()}; give servo rates [Hz] >= "
                         f"{1 / MAX_SERVO_PERIOD:g} (periods up to {MAX_SERVO_PERIOD:g} s)")
    radii = np.array([servo_spectral_radius(loop, 1.0 / f) for f in rates])
    return rates, radii


@dataclass(frozen=True)
class GainMap:
    """Stability over a grid of gain scales (module docstring).

    kp_scales (a,), kd_scales (b,); max_real_part (b, a) [1/s] of the continuous loop;
    spectral_radius (b, a) of the loop sampled at ``period`` [s]; kp, kd: the scenario's
    servo gains on the angles and rates (diagonal of -K, N m/rad and N m s/rad), at scale 1.
    Row j, column i is (kd_scales[j], kp_scales[i]).
    """

    kp_scales: np.ndarray
    kd_scales: np.ndarray
    max_real_part: np.ndarray
    spectral_radius: np.ndarray
    period: float
    kp: np.ndarray
    kd: np.ndarray

    @property
    def continuous_stable(self) -> np.ndarray:
        return self.max_real_part < 0.0

    @property
    def sampled_stable(self) -> np.ndarray:
        return self.spectral_radius < 1.0


def gain_map(scenario_or_loop, kp_scales, kd_scales, period=1e-3) -> GainMap:
    """Where the loop is stable in (kp, kd), continuous and sampled at ``period`` [s]."""
    loop = _loop_of(scenario_or_loop)
    kp_scales = np.asarray(kp_scales, float)
    kd_scales = np.asarray(kd_scales, float)
    for name, values in (("kp_scales", kp_scales), ("kd_scales", kd_scales)):
        if values.ndim != 1 or values.size == 0 or not np.all(np.isfinite(values)) or np.any(
                values < 0):
            raise ValueError(f"{name} is {values.tolist()}; give a 1-D list of factors >= 0 on "
                             f"the scenario's gains")
    Phi, Gamma = zero_order_hold(loop.open_loop_A, loop.torque_B, period)
    real = np.empty((kd_scales.size, kp_scales.size))
    radius = np.empty_like(real)
    for j, b in enumerate(kd_scales):
        for i, a in enumerate(kp_scales):
            K = _gain(loop, a, b)
            real[j, i] = np.max(np.linalg.eigvals(loop.open_loop_A + loop.torque_B @ K).real)
            radius[j, i] = np.max(np.abs(np.linalg.eigvals(Phi + Gamma @ K)))
    angles, rates = (list(c) for c in loop.servo_columns)
    m = loop.rig.num_wires
    kp = -np.array([loop.servo_gain[i, angles[i]] for i in range(m)])
    kd = -np.array([loop.servo_gain[i, rates[i]] for i in range(m)])
    return GainMap(kp_scales, kd_scales, real, radius, _period(period), kp, kd)
