"""The physical range of every numeric field of a rig file and of a scenario, in one table.

A value outside its range is refused when the file is loaded, with the YAML field, the value
and the range in the message (``docs/input-bounds.md`` is this table, written by
:func:`markdown_tables` and kept equal to it by a test). The ranges are wide: they refuse unit
slips, typing slips and absurdities (1e300, 1e-300), not unusual rigs. Values are SI; a rig's
lengths are checked in metres, after ``length_unit`` is applied.

This module imports no other module of the package.
"""

import math
from dataclasses import dataclass

__all__ = ["Bound", "MAX_LOAD", "RIG_BOUNDS", "SCENARIO_BOUNDS", "CONFIG_BOUNDS",
           "REPLAY_CSV_BOUNDS", "MAX_LOG_SAMPLES",
           "MAX_WEIGHT_RATIO", "SLOT_FIELDS", "out_of_bounds", "markdown_tables"]


@dataclass(frozen=True)
class Bound:
    """``lo <= value <= hi`` (``lo < value`` when ``lo_open``); ``unit`` and ``why`` are for
    the messages and the documentation. ``magnitude``: the bound is on |value| (lo = -hi)."""

    lo: float
    hi: float
    unit: str = ""
    why: str = ""
    lo_open: bool = False

    def holds(self, value: float) -> bool:
        return (math.isfinite(value) and (value > self.lo if self.lo_open else value >= self.lo)
                and value <= self.hi)

    def describe(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        if self.lo == -self.hi:
            return f"[-{self.hi:g}, {self.hi:g}]{unit}"
        return f"{'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}]{unit}"


def _mag(hi, unit="", why=""):
    return Bound(-hi, hi, unit, why)


_LENGTH = _mag(1e3, "m", "a rig of up to a kilometre")
_ANGLE = _mag(2 * math.pi, "rad", "one turn either way")

#: Rig file fields (``wire.*`` and ``drive.*`` hold for ``wire_defaults``/``drive_defaults``
#: and for each wire's own ``wires[i].wire``/``wires[i].drive``). Lengths in m after
#: ``length_unit``.
RIG_BOUNDS = {
    "gravity": _mag(100.0, "m/s^2", "Earth's is 9.81"),
    "body.mass": Bound(1e-3, 1e5, "kg", "a gram to a hundred tonnes"),
    "body.com": _LENGTH,
    "body.inertia": Bound(1e-9, 1e7, "kg m^2", "each principal moment"),
    "home.position": _LENGTH,
    "home.rpy": _ANGLE,
    "wires[i].pulley": _LENGTH,
    "wires[i].attachment": _LENGTH,
    "wire.ea": Bound(10.0, 1e10, "N", "E A of a rubber cord to a 100 mm steel rope"),
    "wire.t_min": Bound(0.0, 1e7, "N", "a wire only pulls"),
    "wire.t_max": Bound(0.0, 1e7, "N", "and at most ea: Hooke's law past 100 % strain is "
                                      "meaningless", lo_open=True),
    "wire.damping": Bound(0.0, 1e6, "N s/m"),
    "drive.motor_inertia": Bound(1e-9, 100.0, "kg m^2", "the drive must have inertia"),
    "drive.winch_inertia": Bound(0.0, 1e4, "kg m^2"),
    "drive.motor_viscosity": Bound(0.0, 1e3, "N m s"),
    "drive.winch_viscosity": Bound(0.0, 1e4, "N m s"),
    "drive.winch_radius": Bound(1e-3, 1.0, "m", "a millimetre to a metre"),
    "drive.reducer_ratio": Bound(1e-2, 1e4, "", "motor turns per winch turn"),
    "drive.torque_min": _mag(1e5, "N m", "and below torque_max"),
    "drive.torque_max": Bound(0.0, 1e5, "N m", "a motor that cannot pull cannot hold the "
                                              "body", lo_open=True),
}

#: The largest magnitude of a wrench entry, a tension or a tension bound the API takes [N, N m]:
#: a million tonnes-force. Beyond it the solvers' tolerances (relative to 1 N) mean nothing.
MAX_LOAD = 1e10

#: The largest number of logged samples (duration / log_period) a scenario may ask for: each
#: sample of the seed rig's ~230 columns is 1.8 kB in memory.
MAX_LOG_SAMPLES = 1_000_000

#: The largest ratio of the largest to the smallest positive criterion weight: beyond it the
#: LP's objective is dominated by rounding (a weight of 1e300 gave wrong "feasible" tensions).
MAX_WEIGHT_RATIO = 1e9

#: Scenario fields outside the blocks.
SCENARIO_BOUNDS = {
    "duration": Bound(1e-6, 1e5, "s", "a microsecond to a day"),
    "random_seed": Bound(0, 2**32 - 1, "", "Drake's RandomGenerator seed"),
    "log_period": Bound(1e-5, 100.0, "s", f"and at most {MAX_LOG_SAMPLES} samples"),
    "reference_period": Bound(0.0, 1.0, "s", "0 (continuous) or at least 1e-5 s"),
    "tension.period": Bound(1e-4, 1.0, "s", "the paper's is 0.01 s"),
    "tension.bound_margin": Bound(0.0, 1e5, "N"),
    "tension.fault_detection_delay": Bound(0.0, 10.0, "s", "how long a break is seen first"),
    "tension.fault_min_tension_floor": Bound(0.0, 1e5, "N", "a wire only pulls"),
    "health.brief_duration": Bound(0.0, 1e5, "s", "longer excursions fail"),
    "health.tension_tolerance": Bound(0.0, 1e5, "N"),
    "health.max_position_error": Bound(0.0, 100.0, "m", lo_open=True),
    "health.max_pitch_error": Bound(0.0, 3.1416, "rad", lo_open=True),
    "health.max_attitude_error": Bound(0.0, 3.1416, "rad", lo_open=True),
    "health.max_length_residual": Bound(0.0, 1.0, "m", lo_open=True),
    "simulator_config.accuracy": Bound(0.0, 1.0, "", lo_open=True),
    "simulator_config.max_step_size": Bound(1e-7, 1.0, "s"),
    "simulator_config.start_time": _mag(1e5, "s"),
    "simulator_config.target_realtime_rate": Bound(0.0, 1e6, "", "0 runs as fast as it can"),
}

_WEIGHT = Bound(0.0, 1e6, "", f"and a largest/smallest positive ratio <= {MAX_WEIGHT_RATIO:g}")
_STEP = Bound(0.0, 1e5, "N", "or null", lo_open=True)
_COEFFICIENT = _mag(1e3, "", "an aerodynamic derivative")

#: Block config fields, by slot and tag (list fields: every entry).
CONFIG_BOUNDS = {
    ("controller", "PdFeedforwardConfig"): {
        "kp": Bound(0.0, 1e5, "N m/rad", "per drive"),
        "kd": Bound(0.0, 1e3, "N m s/rad", "per drive; larger makes the drives too stiff to "
                                           "integrate"),
        "servo_period": Bound(0.0, 1e-3, "s", "0 (continuous) or <= 1 ms, docs/model.md §9.4"),
    },
    ("trajectory", "PitchRampTrajectory"): {
        "position": _LENGTH,
        "beta_start": _mag(math.pi, "rad"),
        "beta_rate": _mag(10.0, "rad/s"),
    },
    ("trajectory", "SplineTrajectory"): {
        "times": _mag(1e5, "s"),
        "positions": _LENGTH,
        "rpy": _mag(100.0, "rad"),
    },
    ("trajectory", "PitchPause"): {
        "alphas_deg": _mag(80.0, "deg", "roll-pitch-yaw is singular at 90"),
        "dwell": Bound(0.0, 1e4, "s", lo_open=True),
        "transition": Bound(0.0, 1e4, "s", lo_open=True),
        "position": _LENGTH,
    },
    ("trajectory", "ForcedOscillation"): {
        "mean_deg": _mag(80.0, "deg", "roll-pitch-yaw is singular at 90"),
        "mean_m": _LENGTH,
        "amplitude": Bound(0.0, 80.0, "deg (m for heave)", lo_open=True),
        "frequency_hz": Bound(0.0, 1e3, "Hz", "the servo and wire modes bound it further",
                              lo_open=True),
        "cycles": Bound(1, 1e5, "", "whole cycles at full amplitude"),
        "ramp_cycles": Bound(1, 1e4, "", "cycles of each amplitude ramp"),
        "lead_in": Bound(0.0, 1e4, "s"),
        "position": _LENGTH,
    },
    ("criterion", "StiffnessCriterion"): {"weights": _WEIGHT, "max_tension_step": _STEP},
    ("criterion", "PaperCriterion"): {"weights": _WEIGHT, "max_tension_step": _STEP},
    ("criterion", "PolygonCriterion"): {"weights": _WEIGHT, "max_tension_step": _STEP},
    ("criterion", "MinTensionCriterion"): {
        "weights": Bound(0.0, 1e6, "", f"per wire; largest/smallest <= {MAX_WEIGHT_RATIO:g}",
                         lo_open=True)},
    ("wind", "ConstantWind"): {"force": _mag(1e6, "N"), "moment": _mag(1e6, "N m")},
    ("wind", "ReplayWind"): {},
    ("wind", "QuasiSteadyWind"): {
        "airspeed": Bound(0.0, 340.0, "m/s", "subsonic: the model has no compressibility"),
        "flow_direction": _mag(1e3, "", "a direction (normalised)"),
        "air_density": Bound(1e-3, 2e3, "kg/m^3", "thin air to water"),
        "area": Bound(0.0, 1e3, "m^2", lo_open=True),
        "chord": Bound(0.0, 100.0, "m", lo_open=True),
        "span": Bound(0.0, 100.0, "m", lo_open=True),
        "reference_point": _LENGTH,
        "lift_slope": Bound(0.0, 20.0, "1/rad", "or null for 2 pi AR / (AR + 2)"),
        "zero_lift_alpha": _mag(math.pi / 2, "rad"),
        "stall_alpha": _mag(math.pi / 2, "rad"),
        "stall_sharpness": Bound(0.0, 1e4, "1/rad"),
        "cd0": Bound(0.0, 10.0),
        "oswald_efficiency": Bound(0.0, 1.0, "", lo_open=True),
        "cd90": Bound(0.0, 10.0),
        "cm0": _mag(10.0),
        "stall_cp_offset": _mag(10.0, "", "chords"),
        "alpha_table": _mag(math.pi, "rad"),
        "cl_table": _mag(100.0),
        "cd_table": _mag(100.0),
        "cm_table": _mag(100.0),
        "cy_beta": _COEFFICIENT, "cl_beta": _COEFFICIENT, "cn_beta": _COEFFICIENT,
        "cm_q": _COEFFICIENT, "cl_p": _COEFFICIENT, "cn_r": _COEFFICIENT,
        "turbulence.std": Bound(0.0, 100.0, "m/s"),
        "turbulence.length_scale": Bound(0.0, 1e3, "m"),
        "turbulence.sample_period": Bound(1e-5, 1.0, "s"),
    },
}
CONFIG_BOUNDS[("controller", "PdConfig")] = CONFIG_BOUNDS[("controller", "PdFeedforwardConfig")]

REPLAY_CSV_BOUNDS = {
    "time": _mag(1e5, "s", "a day either way"),
    **{name: _mag(1e6, "N", "a hundred tonnes-force") for name in ("fx", "fy", "fz")},
    **{name: _mag(1e6, "N m") for name in ("mx", "my", "mz")},
}


def _numbers(value):
    """The numbers in ``value`` (a number, or nested lists of numbers), or None when it holds
    anything else."""
    if isinstance(value, bool):
        return None
    if isinstance(value, (int, float)):
        return [float(value)]
    if isinstance(value, (list, tuple)):
        out = []
        for item in value:
            inner = _numbers(item)
            if inner is None:
                return None
            out += inner
        return out
    return None


def out_of_bounds(value, bound: Bound):
    """The first number of ``value`` outside ``bound`` (a number or nested lists), or None.
    ``value`` None (an optional field left empty) is within bounds; a non-number is left to
    the type checks."""
    if value is None:
        return None
    numbers = _numbers(value)
    if numbers is None:
        return None
    for x in numbers:
        if not bound.holds(x):
            return x
    return None


#: Where a slot's config sits in a scenario file.
SLOT_FIELDS = {"controller": "controller", "trajectory": "trajectory", "wind": "wind",
               "criterion": "tension.criterion"}


def markdown_tables() -> str:
    """The bounds as the Markdown tables of ``docs/input-bounds.md``."""
    def table(rows):
        lines = ["| field | range | note |", "|---|---|---|"]
        lines += [f"| `{name}` | {b.describe()} | {b.why} |" for name, b in rows]
        return "\n".join(lines)

    parts = ["### Rig files", "", table(RIG_BOUNDS.items()), "",
             "### Scenarios", "", table(SCENARIO_BOUNDS.items()), ""]
    for (slot, tag), fields in CONFIG_BOUNDS.items():
        if fields:
            parts += [f"### `{SLOT_FIELDS[slot]}: !{tag}`", "",
                      table((f"{SLOT_FIELDS[slot]}.{name}", b) for name, b in fields.items()),
                      ""]
    parts += ["### The columns of a `wind: !ReplayWind` CSV", "",
              table(REPLAY_CSV_BOUNDS.items()), ""]
    return "\n".join(parts)
