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
           "TARGETS", "configure", "with_criterion", "describe_config"]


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
#: error estimate (fixed step only). The fastest mode (~1300 rad/s, the body rotating on
#: the wires, undamped: rig.damping = 0) bounds explicit steps: RK3 is stable up to about
#: 1.3 ms, RK2 not at 1 ms.
WORK_PRECISION_CONFIGS = (
    IntegratorSetting("rk2_fixed_0.5ms", "runge_kutta2", max_step_size=5e-4,
                      use_error_control=False),
    IntegratorSetting("rk2_fixed_1ms", "runge_kutta2", max_step_size=1e-3,
                      use_error_control=False),
    IntegratorSetting("rk3_1e-2", "runge_kutta3", accuracy=1e-2, use_error_control=True),
    IntegratorSetting("rk3_1e-3", "runge_kutta3", accuracy=1e-3, use_error_control=True),
    IntegratorSetting("rk3_1e-4", "runge_kutta3", accuracy=1e-4, use_error_control=True),
    IntegratorSetting("rk3_1e-6", "runge_kutta3", accuracy=1e-6, use_error_control=True),
    IntegratorSetting("rk3_fixed_1ms", "runge_kutta3", max_step_size=1e-3,
                      use_error_control=False),
    IntegratorSetting("rk3_fixed_1.25ms", "runge_kutta3", max_step_size=1.25e-3,
                      use_error_control=False),
    IntegratorSetting("rk3_fixed_1.25ms_log10ms", "runge_kutta3", max_step_size=1.25e-3,
                      use_error_control=False, log_period=0.01),
    IntegratorSetting("bs3_1e-3", "bogacki_shampine3", accuracy=1e-3, use_error_control=True),
    IntegratorSetting("rk5_fixed_2ms", "runge_kutta5", max_step_size=2e-3,
                      use_error_control=False),
    IntegratorSetting("rk5_1e-4", "runge_kutta5", accuracy=1e-4, use_error_control=True),
    IntegratorSetting("rk5_1e-6", "runge_kutta5", accuracy=1e-6, use_error_control=True),
    IntegratorSetting("radau3_1e-2_max10ms_log10ms", "radau3", accuracy=1e-2,
                      max_step_size=1e-2, use_error_control=True, log_period=0.01),
    IntegratorSetting("radau3_1e-3_max10ms_log10ms", "radau3", accuracy=1e-3,
                      max_step_size=1e-2, use_error_control=True, log_period=0.01),
    IntegratorSetting("implicit_euler_1e-2_max10ms_log10ms", "implicit_euler", accuracy=1e-2,
                      max_step_size=1e-2, use_error_control=True, log_period=0.01),
)

#: Few settings for ``quick`` runs.
QUICK_CONFIGS = tuple(c for c in WORK_PRECISION_CONFIGS
                      if c.name in ("rk3_1e-3", "rk3_fixed_1.25ms", "radau3_1e-2_max10ms_log10ms"))

#: The issue's targets: key in the results -> (comparison, value, what is measured).
TARGETS = {
    "realtime_factor": (">=", 5.0, "x real time (aim 20x), full diagram, < 1 % RMS difference"),
    "tension_lp_us": ("<=", 100.0, "us per stiffness-LP solve (program reused)"),
    "polygon_us": ("<=", 30.0, "us per polygon solve"),
    "batch_poses_per_s": (">=", 1e6, "poses/s, batch geometry + J + null space + "
                                     "feasibility + K_beta_beta"),
    "long_run_peak_rss_mb": ("<=", 1024.0, "MB peak RSS of a 60-s simulation"),
}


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
    from cdpr_drake.scenario import MinTensionCriterion, StiffnessCriterion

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
