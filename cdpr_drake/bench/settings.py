"""What the benchmark runs: integrator settings, the reference, the targets.

An :class:`IntegratorSetting` names fields of Drake's ``SimulatorConfig`` (and the loggers'
period, which ends integrator steps too); :func:`configure` applies one to a copy of a
scenario. Accuracy figures are always against :data:`REFERENCE_SETTING`.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Optional

__all__ = ["IntegratorSetting", "REFERENCE_SETTING", "WORK_PRECISION_CONFIGS", "QUICK_CONFIGS",
           "FAST_SCENARIO", "ACCURACY_LIMITS", "TARGETS", "fast_setting", "configure",
           "with_criterion", "describe_config"]


@dataclass(frozen=True)
class IntegratorSetting:
    """One integrator configuration (fields of Drake's SimulatorConfig, plus the logging
    period of the loggers, which sets step boundaries too). ``None`` keeps the scenario's."""

    name: str
    integration_scheme: str
    accuracy: Optional[float] = None
    max_step_size: Optional[float] = None
    use_error_control: Optional[bool] = None
    log_period: Optional[float] = None

    def describe(self) -> str:
        if self.use_error_control is False:
            text = f"{self.integration_scheme}, fixed step {self.max_step_size * 1e3:g} ms"
        else:
            text = (f"{self.integration_scheme}, error control, accuracy {self.accuracy:g}"
                    + (f", max step {self.max_step_size * 1e3:g} ms"
                       if self.max_step_size else ""))
        if self.log_period is not None:
            text += f", log every {self.log_period * 1e3:g} ms"
        return text


#: The tight-tolerance reference of every accuracy figure.
REFERENCE_SETTING = IntegratorSetting("reference", "runge_kutta5", accuracy=1e-8,
                                      use_error_control=True)

#: Explicit and implicit integrators that suit this system. Drake has no RK4; RK2 has no
#: error estimate (fixed step only). The fastest mode (~1350 rad/s, the body ringing on the
#: wires, damping ratio ~0.001) bounds explicit steps: RK3 is stable up to about 1.28 ms, RK2
#: not at 1 ms. The implicit rows step at the 100 Hz tension and reference samples or an
#: integer fraction of them, and log at their own step ends. Rows without a log period log
#: every 2 ms (the scenario's) densely, without ending steps (cdpr_drake.sim.dense_log).
WORK_PRECISION_CONFIGS = (
    IntegratorSetting("rk2_fixed_0.5ms", "runge_kutta2", max_step_size=5e-4,
                      use_error_control=False),
    IntegratorSetting("rk2_fixed_1ms", "runge_kutta2", max_step_size=1e-3,
                      use_error_control=False),
    IntegratorSetting("rk3_1e-2_max2ms", "runge_kutta3", accuracy=1e-2, max_step_size=2e-3,
                      use_error_control=True),
    IntegratorSetting("rk3_1e-3_max2ms", "runge_kutta3", accuracy=1e-3, max_step_size=2e-3,
                      use_error_control=True),
    IntegratorSetting("rk3_1e-3_max1.25ms", "runge_kutta3", accuracy=1e-3,
                      max_step_size=1.25e-3, use_error_control=True),
    IntegratorSetting("rk3_3e-4_max1.25ms", "runge_kutta3", accuracy=3e-4,
                      max_step_size=1.25e-3, use_error_control=True),
    IntegratorSetting("rk3_2e-4_max1.25ms", "runge_kutta3", accuracy=2e-4,
                      max_step_size=1.25e-3, use_error_control=True),
    IntegratorSetting("rk3_1e-4_max1.25ms", "runge_kutta3", accuracy=1e-4,
                      max_step_size=1.25e-3, use_error_control=True),
    IntegratorSetting("rk3_1e-6", "runge_kutta3", accuracy=1e-6, max_step_size=1.25e-3,
                      use_error_control=True),
    IntegratorSetting("rk3_fixed_1ms", "runge_kutta3", max_step_size=1e-3,
                      use_error_control=False),
    IntegratorSetting("rk3_fixed_1.25ms", "runge_kutta3", max_step_size=1.25e-3,
                      use_error_control=False),
    IntegratorSetting("rk3_fixed_1.25ms_log10ms", "runge_kutta3", max_step_size=1.25e-3,
                      use_error_control=False, log_period=0.01),
    IntegratorSetting("bs3_3e-4_max1.25ms", "bogacki_shampine3", accuracy=3e-4,
                      max_step_size=1.25e-3, use_error_control=True),
    IntegratorSetting("rk5_1e-4_max2ms", "runge_kutta5", accuracy=1e-4, max_step_size=2e-3,
                      use_error_control=True),
    IntegratorSetting("rk5_1e-6_max2ms", "runge_kutta5", accuracy=1e-6, max_step_size=2e-3,
                      use_error_control=True),
    IntegratorSetting("radau3_fixed_10ms_log10ms", "radau3", max_step_size=1e-2,
                      use_error_control=False, log_period=0.01),
    IntegratorSetting("radau3_fixed_5ms_log10ms", "radau3", max_step_size=5e-3,
                      use_error_control=False, log_period=0.01),
    IntegratorSetting("radau3_fixed_2ms", "radau3", max_step_size=2e-3,
                      use_error_control=False),
    IntegratorSetting("radau3_1e-2_max10ms_log10ms", "radau3", accuracy=1e-2,
                      max_step_size=1e-2, use_error_control=True, log_period=0.01),
    IntegratorSetting("implicit_euler_fixed_10ms_log10ms", "implicit_euler",
                      max_step_size=1e-2, use_error_control=False, log_period=0.01),
    IntegratorSetting("velocity_implicit_euler_fixed_10ms_log10ms", "velocity_implicit_euler",
                      max_step_size=1e-2, use_error_control=False, log_period=0.01),
)

#: Few settings for ``quick`` runs.
QUICK_CONFIGS = tuple(c for c in WORK_PRECISION_CONFIGS
                      if c.name in ("rk3_2e-4_max1.25ms", "rk3_fixed_1.25ms",
                                    "radau3_fixed_10ms_log10ms"))

#: The shipped scenario of the fast path (its integrator and log period are the "fast"
#: manoeuvre runs').
FAST_SCENARIO = "paper_section6_fast"

#: The accuracy each manoeuvre setting is held to (against :data:`REFERENCE_SETTING`):
#: the default keeps the wire mode, so its pitch error must follow the reference pointwise
#: over the whole run; the fast path filters the wire mode's settling, so it is held to the
#: RMS and to the pointwise error after 0.5 s.
ACCURACY_LIMITS = {
    "default": {"pitch_pointwise_percent": 2.0},
    "fast": {"pitch_err_rms_diff_percent": 1.0, "pitch_pointwise_after_0_5s_percent": 2.0},
}

#: The performance targets: key in the results -> (comparison, value, what is measured).
TARGETS = {
    "default_realtime_factor": (">=", 7.0, "x real time, default scenario (explicit RK3, "
                                            "error-controlled), pitch error within 2 % "
                                            "pointwise of the reference"),
    "fast_realtime_factor": (">=", 14.0, "x real time, paper_section6_fast (radau3, 10 ms), "
                                         "pitch RMS within 1 %, pointwise within 2 % after "
                                         "0.5 s"),
    "tension_lp_us": ("<=", 100.0, "us per stiffness-LP solve (program reused)"),
    "polygon_us": ("<=", 30.0, "us per polygon solve"),
    "batch_poses_per_s": (">=", 1e6, "poses/s, batch geometry + J + null space + "
                                     "feasibility + K_beta_beta"),
    "long_run_peak_rss_mb": ("<=", 1024.0, "MB peak RSS of a 60-s simulation"),
}


def fast_setting() -> IntegratorSetting:
    """The integrator and log period of the shipped :data:`FAST_SCENARIO`, as a setting."""
    from cdpr_drake.scenario.scenario import load_scenario

    s = load_scenario(FAST_SCENARIO)
    c = s.simulator_config
    return IntegratorSetting("fast", c.integration_scheme, accuracy=c.accuracy,
                             max_step_size=c.max_step_size,
                             use_error_control=c.use_error_control, log_period=s.log_period)


def configure(scenario, setting: IntegratorSetting):
    """A deep copy of ``scenario`` with the integrator (and log period) of ``setting``."""
    s = copy.deepcopy(scenario)
    cfg = s.simulator_config
    cfg.integration_scheme = setting.integration_scheme
    for name in ("accuracy", "max_step_size", "use_error_control"):
        value = getattr(setting, name)
        if value is not None:
            setattr(cfg, name, value)
    if setting.log_period is not None:
        s.log_period = setting.log_period
    return s


def with_criterion(scenario, criterion: str):
    """A deep copy of ``scenario`` whose tension block uses ``criterion`` ("stiffness" or
    "min_tension") with that criterion's default config."""
    from cdpr_drake.scenario.scenario import MinTensionCriterion, StiffnessCriterion

    factories = {"stiffness": StiffnessCriterion, "min_tension": MinTensionCriterion}
    if criterion not in factories:
        raise ValueError(f"criterion is {criterion!r}; the benchmark runs one of "
                         f"{tuple(factories)}")
    s = copy.deepcopy(scenario)
    s.tension.criterion = factories[criterion]()
    return s


def describe_config(scenario) -> str:
    """The integrator and log period a scenario runs with, in words."""
    c = scenario.simulator_config
    if c.use_error_control:
        text = (f"{c.integration_scheme}, error control, accuracy {c.accuracy:g}, max step "
                f"{c.max_step_size * 1e3:g} ms")
    else:
        text = f"{c.integration_scheme}, fixed step {c.max_step_size * 1e3:g} ms"
    return text + f", log every {scenario.log_period * 1e3:g} ms"
