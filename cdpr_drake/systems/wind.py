"""WindLoad: the aerodynamic wrench on the suspended model, as a Drake LeafSystem.

Three modes, chosen by the type of the configuration dataclass (all YAML-loadable with
:func:`pydrake.common.yaml.yaml_load_typed`; this module must not use
``from __future__ import annotations``):

* :class:`QuasiSteadyWind` (default; defined in :mod:`cdpr_drake.model.aero`, which documents the
  geometry, signs and coefficients): the load from the air velocity relative to the moving model,
  so it depends on the ``aircraft_state`` input (direct feedthrough) and supplies aerodynamic
  damping. Optional seeded turbulence (:class:`Turbulence`).
* :class:`ConstantWind`: a fixed wrench (no feedthrough, no time dependence).
* :class:`ReplayWind`: a measured time series read from a CSV file, interpolated linearly in time
  (depends on time only).

Output ``aero_wrench`` (6) = [force (3) N; moment about O' (3) N m], world frame, like the wires'
wrench J t. The system is a TemplateSystem (``WindLoad_[float]``, ``WindLoad_[AutoDiffXd]``;
``WindLoad`` is the float one) and converts with ``ToAutoDiffXd()`` in every mode.

The three configs are registered for the ``wind`` slot here (:mod:`cdpr_drake.model.registry`),
QuasiSteadyWind first (the default).
"""

import copy
import csv
import io
import math
import os
import sys
from dataclasses import dataclass, field
from typing import List, Union

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.common import RandomDistribution, RandomGenerator
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.primitives import RandomSource
from pydrake.systems.scalar_conversion import TemplateSystem

from cdpr_drake.model import formulas
from cdpr_drake.model.aero import (
    MIN_AIRSPEED,
    QuasiSteadyWind,
    Turbulence,
    WindConfigError,
    compile_aero_model,
    formula_arrays,
)
from cdpr_drake.model.registry import register_block
from cdpr_drake.model.bounds import REPLAY_CSV_BOUNDS
from cdpr_drake.model.scalars import Scratch, formula_for
from cdpr_drake.model.yaml_text import YamlTextError, utf8_text

__all__ = [
    "QuasiSteadyWind",
    "Turbulence",
    "ConstantWind",
    "ReplayWind",
    "WindConfig",
    "WindConfigError",
    "WindLoad",
    "WindLoad_",
    "load_wind_csv",
    "check_replay_times_for_run",
    "MAX_REPLAY_SPAN_RATIO",
    "add_turbulence",
    "seed_turbulence",
    "WIND_CSV_COLUMNS",
]

WIND_CSV_COLUMNS = ("time", "fx", "fy", "fz", "mx", "my", "mz")
_DATA_DIR = os.path.join(os.path.dirname(os.path.dirname(__file__)), "data")


@dataclass
class ConstantWind:
    """A constant aerodynamic wrench: ``force`` [N] and ``moment`` about O' [N m], world frame.

    Default: docs/model.md §10's representative steady load at 30 m/s: drag 1 N downstream (the air
    blows along -x), lift 8 N up, pitching moment 0.1 N m about +y (nose down, the sign the
    quasi-steady model gives near alpha = 0..2 deg).
    """

    force: List[float] = field(default_factory=lambda: [-1.0, 0.0, 8.0])
    moment: List[float] = field(default_factory=lambda: [0.0, 0.1, 0.0])


@dataclass
class ReplayWind:
    """Replay of measured loads from a CSV file.

    The file has a header row naming at least the columns ``time, fx, fy, fz, mx, my, mz`` (any
    order, extra columns ignored, names case-insensitive): time [s] strictly increasing, force [N]
    and moment about O' [N m] in the world frame. Values are interpolated linearly in time; before
    the first and after the last row the end values are held. ``csv_path`` is tried as given
    (absolute, or relative to the working directory) and then relative to the package's ``data``
    directory; the default is the shipped example (the quasi-steady model along the paper's
    trajectory, written by :func:`cdpr_drake.model.aero.generate_replay_example`).
    """

    csv_path: str = "wind_replay_example.csv"


WindConfig = Union[QuasiSteadyWind, ConstantWind, ReplayWind]


def _resolve_csv(path: str) -> str:
    if os.path.isfile(path):
        return path
    alt = os.path.join(_DATA_DIR, path)
    if not os.path.isabs(path) and os.path.isfile(alt):
        return alt
    raise WindConfigError(
        f"ReplayWind.csv_path = {path!r}: no such file (looked in {os.getcwd()!r} and "
        f"{_DATA_DIR!r}); give an existing CSV with columns {', '.join(WIND_CSV_COLUMNS)}")


def load_wind_csv(path: str):
    """Read a wind-load CSV; return (times (n,), wrenches (n, 6)) as float arrays.

    Raises :class:`WindConfigError` naming the problem: missing file or columns, non-numeric or
    non-finite cells, a value outside ``bounds.REPLAY_CSV_BOUNDS`` (a force beyond 1e6 N), no
    data rows, time not strictly increasing.
    """
    resolved = _resolve_csv(path)
    try:
        with open(resolved, "rb") as f:
            raw = f.read()
    except OSError as e:
        raise WindConfigError(f"{resolved}: cannot read the wind CSV: {e.strerror}") from None
    try:
        text = utf8_text(raw, resolved, f"a wind CSV is text (save it as UTF-8 CSV with columns "
                                        f"{','.join(WIND_CSV_COLUMNS)})")
    except YamlTextError as e:
        raise WindConfigError(str(e)) from None
    if "\0" in text:
        raise WindConfigError(f"{resolved}: the file holds NUL bytes, so it is not a CSV text "
                              f"file; give a CSV with columns {','.join(WIND_CSV_COLUMNS)}")
    rows = list(csv.reader(io.StringIO(text, newline="")))
    rows = [(k + 1, r) for k, r in enumerate(rows) if any(c.strip() for c in r)]
    if not rows:
        raise WindConfigError(f"{resolved}: the file is empty; it needs a header row "
                              f"{','.join(WIND_CSV_COLUMNS)} and data rows")
    header = [c.strip().lower() for c in rows[0][1]]
    missing = [c for c in WIND_CSV_COLUMNS if c not in header]
    if missing:
        raise WindConfigError(
            f"{resolved}: missing column(s) {missing} in header {rows[0][1]}; the header must "
            f"name {', '.join(WIND_CSV_COLUMNS)}")
    dupes = sorted({c for c in WIND_CSV_COLUMNS if header.count(c) > 1})
    if dupes:
        raise WindConfigError(f"{resolved}: column(s) {dupes} appear more than once in the header")
    idx = [header.index(c) for c in WIND_CSV_COLUMNS]
    data = []
    for line, r in rows[1:]:
        vals = []
        for name, i in zip(WIND_CSV_COLUMNS, idx):
            cell = r[i].strip() if i < len(r) else ""
            try:
                v = float(cell)
            except ValueError:
                raise WindConfigError(f"{resolved}, line {line}: column {name!r} = {cell!r} is "
                                      f"not a number")
            if not math.isfinite(v):
                raise WindConfigError(f"{resolved}, line {line}: column {name!r} = {cell!r} is "
                                      f"not finite")
            bound = REPLAY_CSV_BOUNDS[name]
            if not bound.holds(v):
                raise WindConfigError(
                    f"{resolved}, line {line}: column {name!r} = {v:g} is outside "
                    f"{bound.describe()} (docs/input-bounds.md), far beyond a wind-tunnel "
                    f"load; check the value and its unit (time in s, force in N, moment in N m)")
            vals.append(v)
        data.append((line, vals))
    if not data:
        raise WindConfigError(f"{resolved}: no data rows after the header")
    for (l0, v0), (l1, v1) in zip(data[:-1], data[1:]):
        if not v1[0] > v0[0]:
            raise WindConfigError(
                f"{resolved}: time must be strictly increasing, but line {l1} has time {v1[0]} "
                f"after {v0[0]} on line {l0}; sort the rows and remove duplicate times")
    arr = np.array([v for _, v in data], dtype=float)
    times, wrenches = arr[:, 0].copy(), arr[:, 1:].copy()
    times.flags.writeable = False
    wrenches.flags.writeable = False
    return times, wrenches


#: A replay CSV whose time span is more than this many times the run's duration is refused:
#: the run would replay a sliver of it (times in ms for a run in s span 1000 times the run).
MAX_REPLAY_SPAN_RATIO = 500.0


def check_replay_times_for_run(times, start: float, duration: float, where: str) -> None:
    """Refuse a replay whose ``time`` column [s] misses the run [start, start + duration]:
    no row inside it (only negative times for a run from 0: the loads would be one held row),
    or a span more than :data:`MAX_REPLAY_SPAN_RATIO` times the run (a time column in ms)."""
    end = start + duration
    first, last = float(times[0]), float(times[-1])
    shown = f"the time column spans [{first:g}, {last:g}] s"
    if last < start or first > end or not np.any((times >= start) & (times <= end)):
        raise WindConfigError(
            f"{where}: {shown}, but the run lasts [{start:g}, {end:g}] s: no row falls in it, "
            f"so the run would replay one held row; give times [s] from the run's start "
            f"(simulator_config.start_time) on")
    if last - first > MAX_REPLAY_SPAN_RATIO * duration:
        raise WindConfigError(
            f"{where}: {shown}, {(last - first) / duration:.4g} times the run's {duration:g} "
            f"s, so the run replays only its first rows; if the time column is in ms, divide "
            f"it by 1000 (times are in s); to replay part of a long record, cut the CSV to the "
            f"run")


@TemplateSystem.define("WindLoad_", T_list=[float, AutoDiffXd], scope=sys.modules[__name__])
def WindLoad_(T):
    class Impl(LeafSystem_[T]):
        """The aerodynamic wrench on the model about O', world frame (force N, then moment N m).

        Construct with a :class:`QuasiSteadyWind` (default), :class:`ConstantWind` or
        :class:`ReplayWind`; the mode is fixed at construction.

        * ``aircraft_state`` (13): [p_WO, quaternion (w, x, y, z), v_WO, w_WB] (world). Used by
          the quasi-steady mode only (it may stay unconnected in the other modes).
        * ``turbulence_noise`` (3, random, Gaussian, unit variance): declared only in the
          quasi-steady mode with turbulence enabled; connect a RandomSource with
          :func:`add_turbulence`. It drives the discrete gust state (Dryden-like first-order
          filter, see :class:`Turbulence`), updated every ``turbulence.sample_period``.
        * ``aero_wrench`` (6): the wrench. Quasi-steady: depends on ``aircraft_state`` (direct
          feedthrough) and the gust state; replay: on time only; constant: on nothing.
        * ``gust_velocity`` (3): the current gust velocity (world, m/s); zero without turbulence.

        .. pydrake_system::

            name: WindLoad
            input_ports:
            - aircraft_state
            - turbulence_noise
            output_ports:
            - aero_wrench
            - gust_velocity
        """

        def _construct(self, rig_or_config=None, config=None, converter=None,
                       _replay_data=None):
            # WindLoad(rig, config) like the other blocks, or WindLoad(config): the
            # aerodynamic model lives in the wind config, the rig is not needed.
            if rig_or_config is None or hasattr(rig_or_config, "num_wires"):
                self._rig = rig_or_config
            elif config is not None:
                raise WindConfigError("WindLoad: pass WindLoad(rig, config) or WindLoad(config)")
            else:
                self._rig, config = None, rig_or_config
            LeafSystem_[T].__init__(self, converter)
            if config is None:
                config = QuasiSteadyWind()
            if not isinstance(config, (QuasiSteadyWind, ConstantWind, ReplayWind)):
                raise WindConfigError(
                    f"WindLoad config is a {type(config).__name__}; pass a QuasiSteadyWind, "
                    f"ConstantWind or ReplayWind")
            self._config = copy.deepcopy(config)
            self._model = None
            self._replay = None
            self._constant = None
            self._gust_index = None
            self._noise_port = None
            self._state_port = self.DeclareVectorInputPort("aircraft_state", 13)
            state_ticket = self.input_port_ticket(self._state_port.get_index())

            if isinstance(config, QuasiSteadyWind):
                self._model = compile_aero_model(config)
                self._aero_arrays = formula_arrays(self._model)
                self._aero_wrench = formula_for(T, formulas.aero_wrench)
                self._scratch = Scratch(T, 6)
                self._no_gust = np.zeros(3)
                turb = config.turbulence
                prereqs = {state_ticket}
                if turb.enabled():
                    std = np.array([float(s) for s in turb.std])
                    if std.shape != (3,) or not np.all(np.isfinite(std)) or np.any(std < 0):
                        raise WindConfigError(
                            f"turbulence.std = {turb.std!r} must be 3 finite values >= 0 [m/s]")
                    period = float(turb.sample_period)
                    if not (math.isfinite(period) and period > 0.0):
                        raise WindConfigError(
                            f"turbulence.sample_period = {turb.sample_period!r} must be > 0 [s]")
                    length = float(turb.length_scale)
                    if not (math.isfinite(length) and length >= 0.0):
                        raise WindConfigError(
                            f"turbulence.length_scale = {turb.length_scale!r} must be >= 0 [m] "
                            f"(0 = white noise)")
                    a = 0.0 if length == 0.0 else math.exp(-self._model.airspeed * period / length)
                    self._gust_a = a
                    self._gust_b = std * math.sqrt(1.0 - a * a)
                    self._noise_port = self.DeclareVectorInputPort(
                        "turbulence_noise", 3, RandomDistribution.kGaussian)
                    self._gust_index = self.DeclareDiscreteState(3)
                    self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update_gust)
                    prereqs.add(self.discrete_state_ticket(self._gust_index))
                calc = self._calc_quasi_steady
            elif isinstance(config, ConstantWind):
                f = np.array(config.force, dtype=float).reshape(-1)
                m = np.array(config.moment, dtype=float).reshape(-1)
                for name, v, raw in (("force", f, config.force), ("moment", m, config.moment)):
                    if v.shape != (3,) or not np.all(np.isfinite(v)):
                        raise WindConfigError(
                            f"ConstantWind.{name} = {raw!r} must be 3 finite numbers (world frame)")
                self._constant = np.concatenate([f, m])
                prereqs = {self.nothing_ticket()}
                calc = self._calc_constant
            else:
                self._replay = _replay_data if _replay_data is not None else load_wind_csv(
                    config.csv_path)
                self._replay_times = np.ascontiguousarray(self._replay[0])
                self._replay_table = np.ascontiguousarray(self._replay[1].T)   # (6, n)
                self._interpolate = formula_for(T, formulas.interpolate_rows)
                self._scratch = Scratch(T, 6)
                prereqs = {self.time_ticket()}
                calc = self._calc_replay

            self.DeclareVectorOutputPort("aero_wrench", 6, calc, prerequisites_of_calc=prereqs)
            gust_prereqs = ({self.discrete_state_ticket(self._gust_index)}
                            if self._gust_index is not None else {self.nothing_ticket()})
            self.DeclareVectorOutputPort("gust_velocity", 3, self._calc_gust,
                                         prerequisites_of_calc=gust_prereqs)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._rig, other._config, converter=converter,
                            _replay_data=other._replay)

        # ---- accessors ---------------------------------------------------------------
        def config(self):
            """A copy of the configuration dataclass this system was built from."""
            return copy.deepcopy(self._config)

        def aero_model(self):
            """The compiled :class:`cdpr_drake.model.aero.AeroModel` (quasi-steady mode), else None."""
            return self._model

        def turbulence_enabled(self) -> bool:
            return self._gust_index is not None

        def get_aircraft_state_input_port(self):
            return self._state_port

        def get_turbulence_noise_input_port(self):
            """The random input port; raises if turbulence is disabled."""
            if self._noise_port is None:
                raise RuntimeError("WindLoad has no turbulence_noise port: turbulence is disabled "
                                   "(QuasiSteadyWind.turbulence.std is all zero)")
            return self._noise_port

        def get_aero_wrench_output_port(self):
            return self.GetOutputPort("aero_wrench")

        def get_gust_velocity_output_port(self):
            return self.GetOutputPort("gust_velocity")

        # ---- calcs ---------------------------------------------------------------------
        def _gust(self, context):
            return context.get_discrete_state(self._gust_index).CopyToVector()

        def _calc_quasi_steady(self, context, output):
            gust = self._no_gust if self._gust_index is None else self._gust(context)
            out, = self._scratch.arrays
            self._aero_wrench(self._state_port.Eval(context), gust, *self._aero_arrays,
                              MIN_AIRSPEED, out)
            output.SetFromVector(out)

        def _calc_constant(self, context, output):
            output.SetFromVector(self._constant)

        def _calc_replay(self, context, output):
            out, = self._scratch.arrays
            self._interpolate(context.get_time(), self._replay_times, self._replay_table, out)
            output.SetFromVector(out)

        def _calc_gust(self, context, output):
            if self._gust_index is None:
                output.SetFromVector(np.zeros(3))
            else:
                output.SetFromVector(self._gust(context))

        def _update_gust(self, context, discrete_state):
            n = self._noise_port.Eval(context)
            g = self._gust(context)
            discrete_state.get_mutable_vector(self._gust_index).SetFromVector(
                self._gust_a * g + self._gust_b * n)

    return Impl


WindLoad = WindLoad_[None]


def add_turbulence(builder, wind, name: str = "turbulence_noise_source") -> RandomSource:
    """Add the RandomSource that drives ``wind``'s turbulence and connect it; return the source.

    The source emits unit-variance Gaussian samples (3) held for ``turbulence.sample_period``.
    Seed it after creating the root context with :func:`seed_turbulence` (or seed every random
    element at once with ``diagram.SetRandomContext(context, RandomGenerator(seed))``); an unseeded
    RandomSource uses a per-instance default seed, so always seed for reproducible runs.
    """
    if not wind.turbulence_enabled():
        raise WindConfigError(
            "add_turbulence: this WindLoad has turbulence disabled; set "
            "QuasiSteadyWind.turbulence.std to a non-zero [m/s] vector")
    period = float(wind.config().turbulence.sample_period)
    source = builder.AddSystem(RandomSource(RandomDistribution.kGaussian, 3, period))
    source.set_name(name)
    builder.Connect(source.get_output_port(0), wind.get_turbulence_noise_input_port())
    return source


def seed_turbulence(source: RandomSource, root_context, seed: int) -> None:
    """Seed ``source`` (from :func:`add_turbulence`) inside ``root_context``: same seed, same gusts.

    Call after ``diagram.CreateDefaultContext()`` / on ``simulator.get_mutable_context()``, before
    ``simulator.Initialize()``.
    """
    ctx = source.GetMyMutableContextFromRoot(root_context)
    source.SetRandomContext(ctx, RandomGenerator(int(seed)))


# ---- the wind slot -----------------------------------------------------------------------------

def _validate_wind(config) -> None:
    """Building the block is the check (the CSV of a ReplayWind is read)."""
    WindLoad(config)


def build_wind_load(config, rig) -> WindLoad:
    return WindLoad(rig, config)


for _config_type in (QuasiSteadyWind, ConstantWind, ReplayWind):
    register_block("wind", _config_type, validate=_validate_wind)(build_wind_load)
