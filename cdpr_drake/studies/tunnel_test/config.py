"""The tunnel-test file: which scenario, which motion, how to reduce it (docs/model.md §15).

A test file is a :class:`TunnelTest` in YAML (read with Drake's ``yaml_load_typed``, like a
scenario)::

    name: forced_pitch
    scenario: paper_section6          # a shipped scenario's name or a file (plug-ins included)
    overrides: ["wind.airspeed=30"]   # --set style, applied on top
    motion: !ForcedOscillation {axis: pitch, mean_deg: 0, amplitude: 2, frequency_hz: 4.77,
                                cycles: 6, ramp_cycles: 2}
    moment_reference_point: [-0.035, 0, 0]     # body coordinates [m]
    reduction: {discard_cycles: 1, averaging_window: 0.5}
    tare: {}                          # the wind-off run of the same motion; null: none
    sensor_sets: [ideal, realistic]
    estimators: [desired, fk, fk_accelerometer]

:func:`load_tunnel_test` reads a file or a shipped test by name (``cdpr_drake/data/
tunnel_tests``) and refuses, naming the field, what the rig cannot run: the motion goes into
the base scenario's ``trajectory`` and the scenario's checks run on it
(:mod:`cdpr_drake.scenario.motion_check`: reach, feasible tensions, the servo and wire modes
against the frequency, alpha inside the aero tables); a tare whose motion is not the test's.
"""

import copy
import math
import os
from dataclasses import dataclass, field
from typing import Optional, Union

from pydrake.common.yaml import yaml_load, yaml_load_typed

from cdpr_drake.model.rig import load_rig
from cdpr_drake.model.yaml_text import shipped_or_file, shipped_yaml_files
from cdpr_drake.scenario.scenario import (
    QuasiSteadyWind, Scenario, ScenarioError, check_consistency, load_scenario)
from cdpr_drake.studies.balance_replay import (
    BALANCE_ESTIMATORS, BALANCE_SENSOR_SETS, wind_off_scenario)
from cdpr_drake.systems.tunnel_motions import ForcedOscillation, PitchPause, build_test_motion

__all__ = ["Reduction", "Tare", "TunnelTest", "TunnelTestError", "load_tunnel_test",
           "shipped_tunnel_tests", "test_scenario", "tare_scenario"]



class TunnelTestError(ValueError):
    """A tunnel-test file or value is invalid; the message names the field and the fix."""


@dataclass
class Reduction:
    """``discard_cycles``: full-amplitude cycles left out at the start of a forced oscillation;
    ``averaging_window`` [s]: the end of each pitch-pause dwell that is averaged."""

    discard_cycles: int = 1
    averaging_window: float = 0.5


@dataclass
class Tare:
    """The wind-off run subtracted from each balance reading: the same motion without wind
    (``motion`` null, or the test's motion again); its sensors' noise is the draw
    ``random_seed + seed_offset``."""

    motion: Optional[Union[ForcedOscillation, PitchPause]] = None
    seed_offset: int = 1


@dataclass
class TunnelTest:
    """One tunnel test (module doc). ``repeats``: seeded repeats of the whole test (seeds
    ``random_seed``, ``random_seed + 1``, ...; 0 or 1: one run), run on Dask with
    ``workers`` processes (0: in this process)."""

    name: str = "tunnel_test"
    scenario: str = "paper_section6"
    overrides: list[str] = field(default_factory=list)
    motion: Union[ForcedOscillation, PitchPause] = field(default_factory=ForcedOscillation)
    moment_reference_point: list[float] = field(default_factory=lambda: [-0.035, 0.0, 0.0])
    reduction: Reduction = field(default_factory=Reduction)
    tare: Optional[Tare] = field(default_factory=Tare)
    sensor_sets: list[str] = field(default_factory=lambda: ["ideal", "realistic"])
    estimators: list[str] = field(default_factory=lambda: ["desired", "fk", "fk_accelerometer"])
    random_seed: int = 0
    repeats: int = 0
    workers: int = 0
    #: The folder relative scenario paths start from (set by load_tunnel_test: the file's).
    base_dir: str = ""


def shipped_tunnel_tests() -> dict:
    """``{name: path}`` of the tests shipped in ``cdpr_drake/data/tunnel_tests``."""
    return shipped_yaml_files("tunnel_tests")


def _path_of(name_or_path) -> str:
    path = shipped_or_file(name_or_path, "tunnel_tests")
    if path is not None:
        return path
    path, shipped = os.fspath(name_or_path), shipped_tunnel_tests()
    raise TunnelTestError(f"tunnel test {path!r} is neither a file nor a shipped test "
                          f"(shipped: {list(shipped)}); pass a test YAML path or one of those")


def load_tunnel_test(name_or_path) -> TunnelTest:
    """The :class:`TunnelTest` of a YAML file or a shipped test's name, checked
    (:func:`check_tunnel_test`)."""
    path = _path_of(name_or_path)
    with open(path) as f:
        text = f.read()
    try:
        test = yaml_load_typed(schema=TunnelTest, data=text)
        named = "name" in (yaml_load(data=text) or {})
    except (RuntimeError, ValueError) as e:
        raise TunnelTestError(f"tunnel test {path!r}: {e}") from None
    if not named:
        # A file that names no test runs under its own name.
        test.name = os.path.splitext(os.path.basename(path))[0]
    test.base_dir = os.path.dirname(os.path.abspath(path))
    check_tunnel_test(test, where=f"tunnel test {path!r}")
    return test


def _base_scenario(test: TunnelTest) -> Scenario:
    name = test.scenario
    if test.base_dir and not os.path.isabs(name):
        candidate = os.path.join(test.base_dir, name)
        if os.path.isfile(candidate):
            name = candidate
    return load_scenario(name, overrides=test.overrides, consistency=False)


def test_scenario(test: TunnelTest, seed_offset: int = 0) -> Scenario:
    """The base scenario with the test's motion as its trajectory, its duration the motion's
    and its seed ``random_seed + seed_offset`` (checked against the rig)."""
    s = copy.deepcopy(_base_scenario(test))
    s.trajectory = copy.deepcopy(test.motion)
    rig = load_rig(s.rig) if s.rig else load_rig()
    s.duration = float(build_test_motion(test.motion, rig).duration)
    s.random_seed = int(test.random_seed + seed_offset)
    s.name = test.name
    return check_consistency(s, where=f"tunnel test {test.name!r} (scenario {test.scenario!r})")


def tare_scenario(scenario: Scenario) -> Scenario:
    """``scenario`` without wind (a zero ConstantWind), the same motion: the tare run."""
    return wind_off_scenario(scenario)


def check_tunnel_test(test: TunnelTest, where: str = "tunnel test") -> None:
    """Refuse a test the rig cannot run or the reduction cannot reduce, naming the field."""
    def fail(field_name, message):
        raise TunnelTestError(f"{where}: {field_name} {message}")

    if len(test.moment_reference_point) != 3 or not all(
            isinstance(x, (int, float)) and math.isfinite(x) for x in test.moment_reference_point):
        fail("moment_reference_point", f"is {test.moment_reference_point}; give 3 body "
             f"coordinates [m]")
    r = test.reduction
    if isinstance(r.discard_cycles, bool) or not isinstance(r.discard_cycles, int) or \
            r.discard_cycles < 0:
        fail("reduction.discard_cycles", f"is {r.discard_cycles!r}; give an integer >= 0")
    if isinstance(test.motion, ForcedOscillation) and r.discard_cycles >= test.motion.cycles:
        fail("reduction.discard_cycles", f"is {r.discard_cycles}, which leaves none of the "
             f"motion's {test.motion.cycles} cycles; discard fewer or add motion.cycles")
    if not (isinstance(r.averaging_window, (int, float)) and r.averaging_window > 0):
        fail("reduction.averaging_window", f"is {r.averaging_window!r}; give a time > 0 [s]")
    if isinstance(test.motion, PitchPause) and r.averaging_window > test.motion.dwell:
        fail("reduction.averaging_window", f"is {r.averaging_window:g} s, longer than "
             f"motion.dwell = {test.motion.dwell:g} s; average within the dwell")
    if test.tare is not None and test.tare.motion is not None and test.tare.motion != test.motion:
        fail("tare.motion", f"is {test.tare.motion}, not the test's motion {test.motion}: a "
             f"tare subtracts the same motion without wind; remove tare.motion or make it "
             f"the test's")
    for name, known, key in (("sensor_sets", BALANCE_SENSOR_SETS, test.sensor_sets),
                             ("estimators", BALANCE_ESTIMATORS, test.estimators)):
        unknown = [k for k in key if k not in known]
        if unknown:
            fail(name, f"has {unknown}; use names of {list(known)}")
    for name in ("repeats", "workers"):
        value = getattr(test, name)
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            fail(name, f"is {value!r}; give an integer >= 0")
    try:
        s = test_scenario(test)
    except ScenarioError as e:
        # The scenario names its field "trajectory"; in a test file it is "motion".
        raise TunnelTestError(f"{where}: {str(e).replace('trajectory (!', 'motion (!')}"
                              ) from None
    except ValueError as e:
        raise TunnelTestError(f"{where}: motion: {e}") from None
    if not isinstance(s.wind, QuasiSteadyWind):
        fail("scenario", f"{test.scenario!r} has a !{type(s.wind).__name__} wind; the "
             f"reduction needs a QuasiSteadyWind (its airspeed, density, area, chord, span)")
