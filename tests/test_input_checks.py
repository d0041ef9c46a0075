"""Bad rig and scenario files are refused at load, naming the YAML field, the value and the fix."""

import copy
import dataclasses
import math
import os
import typing
from importlib import resources

import numpy as np
import pytest
import yaml
from scipy.optimize import linprog

from cdpr_drake.model import bounds
from cdpr_drake.model.registry import registered_configs
from cdpr_drake.model.rig import BodySpec, DriveProperties, PoseSpec, RigError, RigFile, WireProperties
from cdpr_drake.model.rig import WireSpec, load_rig
from cdpr_drake.scenario.scenario import Scenario, ScenarioError, load_scenario

SEED_TEXT = (resources.files("cdpr_drake") / "data" / "wind_tunnel_8wire.yaml").read_text()
SEED = yaml.safe_load(SEED_TEXT)
DOCS = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "docs")


def _rig_file(tmp_path, edit=None, raw=None):
    path = tmp_path / "rig.yaml"
    if raw is not None:
        path.write_bytes(raw)
    else:
        data = copy.deepcopy(SEED)
        edit(data)
        path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _set(keys, value):
    def edit(d):
        for k in keys[:-1]:
            d = d[k]
        d[keys[-1]] = value
    return edit


def _in_metres(d):
    for w in d["wires"]:
        w["pulley"] = [x / 1000 for x in w["pulley"]]
        w["attachment"] = [x / 1000 for x in w["attachment"]]
    d["home"]["position"] = [0, 0, 0.42]
    d["body"]["com"] = [-0.025, 0, 0]
    d["drive_defaults"]["winch_radius"] = 0.04


BAD_RIGS = [
    ("torque_max_zero", _set(["drive_defaults", "torque_max"], 0),
     r"drive_defaults\.torque_max has 0; it must lie in \(0, 100000\] N m"),
    ("one_torque_max_negative", _set(["wires", 3, "drive"], {"torque_max": -1.0}),
     r"wires\[3\]\.drive\.torque_max has -1; it must lie in \(0, "),
    ("ea_1e-3", _set(["wire_defaults", "ea"], 1e-3), r"wire_defaults\.ea has 0\.001; .*\[10, "),
    ("t_max_over_ea", _set(["wire_defaults", "ea"], 500.0),
     r"wire_defaults\.t_max = 1200 N exceeds wire_defaults\.ea = 500 N, a strain over 100 %"),
    ("mass_1e300", _set(["body", "mass"], 1e300), r"body\.mass has 1e\+300; .*kg"),
    ("mass_1e-300", _set(["body", "mass"], 1e-300), r"body\.mass has 1e-300; .*kg"),
    ("pulley_1e300", _set(["wires", 0, "pulley"], [1e300, 0, 0]),
     r"wires\[0\]\.pulley has 1e\+300 mm \(= 1e\+297 m\); it must lie in \[-1000, 1000\] m"),
    ("home_rpy_1e300", _set(["home", "rpy"], [0, 1e300, 0]), r"home\.rpy has 1e\+300; .*rad"),
    ("damping_negative", _set(["wire_defaults", "damping"], -1.0), r"wire_defaults\.damping"),
    ("reducer_1e300", _set(["drive_defaults", "reducer_ratio"], 1e300),
     r"drive_defaults\.reducer_ratio has 1e\+300"),
    ("gravity_1e300", _set(["gravity"], [0, 0, -1e300]), r"gravity has -1e\+300"),
    ("viscosity_negative", _set(["drive_defaults", "motor_viscosity"], -1e-4),
     r"drive_defaults\.motor_viscosity has -0\.0001"),
    ("motor_inertia_zero", _set(["drive_defaults", "motor_inertia"], 0.0),
     r"drive_defaults\.motor_inertia has 0; it must lie in \[1e-09"),
    ("t_min_over_t_max", _set(["wire_defaults", "t_min"], 2000.0),
     r"wire_defaults\.t_min = 2000 N is not below wire_defaults\.t_max = 1200 N"),
    ("torque_inverted", lambda d: d["drive_defaults"].update(torque_min=5.0, torque_max=4.0),
     r"drive_defaults\.torque_min = 5 N m is not below drive_defaults\.torque_max = 4 N m"),
    ("mm_without_length_unit", lambda d: d.pop("length_unit"),
     r"lengths look like they are in mm, not 'm'; set length_unit: mm"),
    ("metres_with_length_unit_mm", _in_metres,
     r"lengths look like they are in m, not 'mm'; set length_unit: m"),
    ("inertia_huge", _set(["body", "inertia"], [[1e300, 0, 0], [0, 1e300, 0], [0, 0, 1e300]]),
     r"body\.inertia has principal moments .* each must lie in \[1e-09, 1e\+07\]"),
]


@pytest.mark.parametrize("edit, match", [b[1:] for b in BAD_RIGS], ids=[b[0] for b in BAD_RIGS])
def test_a_bad_rig_value_is_refused_naming_its_yaml_field(tmp_path, edit, match):
    with pytest.raises(RigError, match=match) as info:
        load_rig(_rig_file(tmp_path, edit))
    for internal in ("tau_max", "tau_min", "inertia_origin", "rig.r"):
        assert internal not in str(info.value)


def _best_margin(rig):
    """The least uniform violation s of eta - s <= T <= phi + s with J T = -W at home, by
    scipy's linprog (independent of the library's Clp LP)."""
    from cdpr_drake.model.batch import gravity_wrenches
    from cdpr_drake.model.kinematics import wire_geometry
    from cdpr_drake.model.tension import tension_bounds

    R = rig.home_rotation()
    J = wire_geometry(rig, rig.home_position, R).J
    W = gravity_wrenches(rig, R[None])[0]
    eta, phi = tension_bounds(rig)
    m = rig.num_wires
    c = np.zeros(m + 1)
    c[-1] = 1.0
    A_ub = np.block([[np.eye(m), -np.ones((m, 1))], [-np.eye(m), -np.ones((m, 1))]])
    b_ub = np.concatenate([phi, -eta])
    A_eq = np.hstack([J, np.zeros((6, 1))])
    out = linprog(c, A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=-W, bounds=[(None, None)] * (m + 1))
    assert out.status == 0
    return out.x[-1], out.x[:m]


def _without_home_check(tmp_path, edit):
    from cdpr_drake.model.rig import rig_from_file_data
    from pydrake.common.yaml import yaml_load_typed

    path = _rig_file(tmp_path, edit)
    return rig_from_file_data(yaml_load_typed(schema=RigFile, filename=str(path)),
                              check_home_statics=False)


RIGS_THAT_CANNOT_HOLD = [
    ("home_z_0", _set(["home", "position"], [0, 0, 0])),
    ("seven_wires", lambda d: d["wires"].pop(2)),
    ("pulley_w5_moved_down", _set(["wires", 4, "pulley"], [0, 0, 300])),
    ("torque_max_too_weak", _set(["drive_defaults", "torque_max"], 0.05)),
]


@pytest.mark.parametrize("edit", [r[1] for r in RIGS_THAT_CANNOT_HOLD],
                         ids=[r[0] for r in RIGS_THAT_CANNOT_HOLD])
def test_a_rig_that_cannot_hold_its_body_at_home_is_refused_with_wires_and_margin(tmp_path, edit):
    margin, tensions = _best_margin(_without_home_check(tmp_path, edit))
    assert margin > 1.0
    with pytest.raises(RigError, match="cannot hold its body at the home pose") as info:
        load_rig(_rig_file(tmp_path, edit))
    message = str(info.value)
    stated = float(message.split("misses them by ")[1].split(" N")[0])
    assert stated == pytest.approx(margin, rel=1e-3)
    assert "wire_defaults.t_min" in message or "drive_defaults.torque_max" in message
    if "torque_max_too_weak" in os.environ.get("PYTEST_CURRENT_TEST", ""):
        assert "drive_defaults.torque_max" in message  # phi = 0.05 N m / 0.01 m = 5 N < t_min


def test_the_seed_rig_and_the_shipped_files_pass_every_check():
    rig = load_rig()
    margin, _ = _best_margin(rig)
    assert margin < 0  # strictly inside its bounds at home
    for name in ("paper_section6",):
        load_scenario(name)


TEXT_ERRORS = [
    ("duplicate_key", SEED_TEXT.replace("  t_min: 10.0 ", "  t_min: 10.0\n  t_min: 12.0 "),
     r"rig file '.*rig\.yaml', line 22: the key 'wire_defaults\.t_min' is given twice \(first "
     r"on line 21\)"),
    ("latin1", SEED_TEXT.replace("# The 6-DOF", "# The \xe9 6-DOF").encode("latin-1"),
     r"rig\.yaml', line 1: byte 0xe9 is not UTF-8 text"),
    ("syntax", SEED_TEXT.replace("[0, 0, 420]", "[0, 0, 420"),
     r"rig\.yaml', line 18, column 6: not valid YAML"),
]


@pytest.mark.parametrize("text, match", [t[1:] for t in TEXT_ERRORS],
                         ids=[t[0] for t in TEXT_ERRORS])
def test_rig_text_errors_name_the_file_and_line(tmp_path, text, match):
    raw = text if isinstance(text, bytes) else text.encode()
    with pytest.raises(RigError, match=match):
        load_rig(_rig_file(tmp_path, raw=raw))


BAD_SCENARIOS = [
    ("controller.kd=[1e300, 1, 1, 1, 1, 1, 1, 1]", r"controller\.kd \(!PdFeedforwardConfig\) "
     r"is \[1e\+300, .*\(entry 1e\+300\); it must lie in \[0, 1000\] N m s/rad"),
    ("controller=!PdConfig {kp: [10, 10, 5.5, 5.5, 5.5, 5.5, 5.5, 1e300]}",
     r"controller\.kp \(!PdConfig\)"),
    ("tension.criterion.weights=[1e300, 0.3, 0.4]", r"tension\.criterion\.weights"),
    ("tension.criterion.weights=[1e-12, 0.3, 0.4]",
     r"tension\.criterion\.weights .* more than 1e\+09 times the smallest"),
    ("duration=1e300", r"duration is 1e\+300; it must lie in \[1e-06, 100000\] s"),
    ("duration=1e-300", r"duration"),
    ("log_period=1e-300", r"log_period is 1e-300"),
    ("duration=10000", r"log_period is 0\.002 s: 5e\+06 samples .* raise log_period"),
    ("reference_period=1e-9", r"reference_period is 1e-09; give 0 \(continuous\) or"),
    ("tension.period=1e300", r"tension\.period is 1e\+300"),
    ("tension.bound_margin=1e300", r"tension\.bound_margin"),
    ("wind.airspeed=1000", r"wind\.airspeed \(!QuasiSteadyWind\) is 1000\.0; .*340\] m/s"),
    ("wind.air_density=1e-300", r"wind\.air_density"),
    ("wind=!ConstantWind {force: [0, 0, 1e300]}", r"wind\.force \(!ConstantWind\)"),
    ("trajectory.beta_rate=1e300", r"trajectory\.beta_rate \(!PitchRampTrajectory\)"),
    ("trajectory.position=[0, 0, 1e300]", r"trajectory\.position"),
    ("simulator_config.max_step_size=1e300", r"simulator_config\.max_step_size is 1e\+300"),
    ("simulator_config.accuracy=2", r"simulator_config\.accuracy is 2\.0"),
    ("random_seed=-1", r"random_seed is -1"),
    ("controller.servo_period=1e300",
     r"controller\.servo_period \(!PdFeedforwardConfig\) is 1e\+300"),
]


@pytest.mark.parametrize("override, match", BAD_SCENARIOS, ids=[b[0] for b in BAD_SCENARIOS])
def test_a_bad_scenario_value_is_refused_naming_its_field(override, match):
    with pytest.raises(ScenarioError, match=match):
        load_scenario(overrides=[override])


def test_scenario_text_errors_name_the_file_and_line(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("name: twice\nduration: 1.0\ncontroller: !PdConfig\n  kp: [1]\n  kp: [2]\n")
    with pytest.raises(ScenarioError, match=r"s\.yaml', line 5: the key 'controller\.kp' is "
                                            r"given twice \(first on line 4\)"):
        load_scenario(path)
    path.write_bytes(b"name: caf\xe9\n")
    with pytest.raises(ScenarioError, match=r"s\.yaml', line 1: byte 0xe9 is not UTF-8"):
        load_scenario(path)
    path.write_text("name: x\nwind: {airspeed: [1\n")
    with pytest.raises(ScenarioError, match=r"s\.yaml', line 3, column 1: not valid YAML"):
        load_scenario(path)
    with pytest.raises(ScenarioError, match=r"the key 'kp' is given twice"):
        load_scenario(overrides=["controller={kp: [1], kp: [2]}"])


# ---- every numeric field has a bound, and the document is the table --------------------------

def _numeric_fields(cls, prefix=""):
    """Dotted names of the fields of dataclass ``cls`` that hold numbers (or lists of them)."""
    out = []
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        hint = hints[f.name]
        while typing.get_origin(hint) in (typing.Union, list):
            args = [a for a in typing.get_args(hint) if a is not type(None)]
            if len(args) != 1:
                break
            hint = args[0]
        if hint in (int, float):
            out.append(prefix + f.name)
        elif dataclasses.is_dataclass(hint):
            out += _numeric_fields(hint, prefix + f.name + ".")
    return out


def test_every_numeric_field_of_the_rig_file_has_a_bound():
    expect = (["gravity"] + [f"body.{n}" for n in _numeric_fields(BodySpec)]
              + [f"home.{n}" for n in _numeric_fields(PoseSpec)]
              + [f"wires[i].{n}" for n in _numeric_fields(WireSpec) if "." not in n]
              + [f"wire.{n}" for n in _numeric_fields(WireProperties)]
              + [f"drive.{n}" for n in _numeric_fields(DriveProperties)])
    assert sorted(expect) == sorted(bounds.RIG_BOUNDS)


def test_every_numeric_field_of_the_scenario_and_its_built_in_blocks_has_a_bound():
    top = [n for n in _numeric_fields(Scenario) if n != "plugins"]
    from pydrake.systems.analysis import SimulatorConfig

    simulator = [f"simulator_config.{f.name}" for f in SimulatorConfig.__fields__
                 if f.type in (int, float)]
    assert sorted(top + simulator) == sorted(bounds.SCENARIO_BOUNDS)
    for slot in ("controller", "trajectory", "wind", "criterion"):
        for tag, config in registered_configs(slot).items():
            if config.__module__.startswith("cdpr_drake."):
                fields = sorted(_numeric_fields(config))
                assert fields == sorted(bounds.CONFIG_BOUNDS[slot, tag]), tag


def test_docs_input_bounds_is_the_table_of_the_code():
    with open(os.path.join(DOCS, "input-bounds.md")) as f:
        text = f.read()
    start = text.index("<!-- bounds:start -->\n") + len("<!-- bounds:start -->\n")
    assert text[start:text.index("<!-- bounds:end -->")] == bounds.markdown_tables()


# ---- faults: must be a list of tagged fault configs ----------------------------------------

#: (YAML text of the faults value, what the message shows as given)
NOT_A_FAULT_LIST = [
    ("{w2: 3.0}", "faults is {w2: 3.0}"),
    ("[w3]", "faults[0] is w3"),
    ("!MotorFailure {drive: w1, time: 0.5}", "faults is !MotorFailure {drive: w1, time: 0.5}"),
    ("[{wire: w1, time: 0.5}]", "faults[0] is {wire: w1, time: 0.5}"),
    ("w1", "faults is w1"),
]
FAULT_FORM = "faults: [!WireBreak {wire: w3, time: 0.5}]"


def _refused_fault_value(message, given):
    assert given in message and FAULT_FORM in message and "\n" not in message


@pytest.mark.parametrize("value, given", NOT_A_FAULT_LIST, ids=[v for v, _ in NOT_A_FAULT_LIST])
def test_a_faults_value_that_is_not_a_list_of_tagged_faults_is_refused(tmp_path, value, given):
    path = tmp_path / "s.yaml"
    path.write_text(f"duration: 1.0\nfaults: {value}\n")
    with pytest.raises(ScenarioError) as from_file:
        load_scenario(path)
    _refused_fault_value(str(from_file.value), given)
    assert "s.yaml" in str(from_file.value)
    with pytest.raises(ScenarioError) as from_set:
        load_scenario(overrides=[f"faults={value}"])
    _refused_fault_value(str(from_set.value), given)
    assert "--set faults=" in str(from_set.value)


def test_a_faults_value_that_is_not_a_list_is_refused_in_a_sweep_file(tmp_path):
    from cdpr_drake.studies.sweep import SweepError, load_sweep, sweep_runs

    path = tmp_path / "sweep.yaml"
    path.write_text("base: paper_section6\ngrid:\n  faults: [{w1: 1}]\n")
    with pytest.raises(SweepError) as info:
        sweep_runs(load_sweep(str(path)))
    _refused_fault_value(str(info.value), "faults is {w1: 1}")


def test_the_cli_refuses_a_faults_mapping_before_simulating(tmp_path, capsys):
    from cdpr_drake.cli import main

    code = main(["simulate", "--set", "faults={w2: 3.0}", "--set", "duration=0.2",
                 "--output", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2
    _refused_fault_value(err.strip().splitlines()[-1], "faults is {w2: 3.0}")
    assert not (tmp_path / "out").exists()


def test_a_list_of_tagged_faults_and_an_empty_list_still_load():
    from cdpr_drake.systems.faults import MotorFailure, WireBreak

    s = load_scenario(overrides=["faults=[!WireBreak {wire: w3, time: 0.5}, "
                                 "!MotorFailure {drive: w1, time: 1.0}]"])
    assert s.faults == [WireBreak("w3", 0.5), MotorFailure("w1", 1.0)]
    assert load_scenario(overrides=["faults=[]"]).faults == []


# ---- values that only make sense against the rest of the scenario --------------------------

def test_a_fault_after_the_end_of_the_run_is_refused_naming_it_and_the_duration():
    with pytest.raises(ScenarioError) as info:
        load_scenario(overrides=["duration=2.0",
                                 "faults=[!WireBreak {wire: w1, time: 0.5}, "
                                 "!MotorFailure {drive: w3, time: 2.5}]"])
    message = str(info.value)
    assert ("faults[1] (!MotorFailure): time is 2.5 s, after the run's end at "
            "2 s" in message and "duration" in message and "\n" not in message)
    # Within the run (the end included) it loads; a later start time moves the end.
    assert load_scenario(overrides=["duration=2.0",
                                    "faults=[!MotorFailure {drive: w3, time: 2.0}]"]).faults
    assert load_scenario(overrides=["duration=2.0", "simulator_config.start_time=1.0",
                                    "faults=[!MotorFailure {drive: w3, time: 2.5}]"]).faults


def test_a_tension_margin_that_empties_a_wires_band_is_refused_with_the_largest_allowed():
    # The seed rig's wires: t_min 10 N, t_max 1200 N; a margin of 700 N leaves [710, 500] N.
    with pytest.raises(ScenarioError) as info:
        load_scenario(overrides=["tension.bound_margin=700"])
    message = str(info.value)
    assert ("tension.bound_margin is 700 N: wire w1's band [t_min + margin, t_max - margin] "
            "is [710, 500] N, empty" in message and "at most 595 N" in message
            and "\n" not in message)
    assert load_scenario(overrides=["tension.bound_margin=595"]).tension.bound_margin == 595


def test_the_tension_margin_is_checked_against_the_scenarios_own_rig(tmp_path):
    rig = copy.deepcopy(SEED)
    rig["wires"][2]["wire"] = {"t_min": 100.0, "t_max": 300.0}
    (tmp_path / "narrow.yaml").write_text(yaml.safe_dump(rig, sort_keys=False))
    (tmp_path / "s.yaml").write_text("rig: narrow.yaml\ntension: {bound_margin: 120}\n")
    with pytest.raises(ScenarioError, match=r"s\.yaml'.*wire w3's band .* is \[220, 180\] N, "
                                            r"empty.*at most 100 N"):
        load_scenario(tmp_path / "s.yaml")


def test_a_pitch_ramp_stretched_past_minus_90_deg_is_refused_at_the_singular_pose():
    # beta(t) = pi/30 - pi/45 t reaches -pi/2 at t = 24 s; J is singular there on the seed rig.
    with pytest.raises(ScenarioError) as info:
        load_scenario(overrides=["duration=60"])
    message = str(info.value)
    assert ("trajectory (!PitchRampTrajectory): at t = 24 s the desired pose (position "
            "[0, 0, 0.42] m, roll-pitch-yaw [0.0, -90.0, 0.0] deg) has a structure matrix J of "
            "rank < 6" in message and "trajectory.beta_rate" in message
            and "duration below 24 s" in message and "\n" not in message)
    assert load_scenario(overrides=["duration=23.9"]).duration == 23.9


def test_a_singular_pose_between_two_reference_samples_is_found_at_its_time():
    from pydrake.math import RollPitchYaw

    from cdpr_drake.model.rig import load_rig

    # beta(t) = 0.5 t crosses +pi/2 at t = pi s, between samples 0.3 s apart.
    rig = load_rig()
    R = RollPitchYaw([0.0, math.pi / 2, 0.0]).ToRotationMatrix().matrix()
    r = rig.attachments @ R.T + rig.home_position - rig.pulleys   # (m, 3) pulley to attachment
    u = r / np.linalg.norm(r, axis=1, keepdims=True)
    J = np.vstack([u.T, np.cross(rig.attachments @ R.T, u).T])
    s = np.linalg.svd(J, compute_uv=False)
    assert s[-1] / s[0] < 1e-9                     # singular by the SVD, independently
    with pytest.raises(ScenarioError, match=r"at t = 3\.142 s .*\[0\.0, 90\.0, 0\.0\] deg\) "
                                            r"has a structure matrix J of rank < 6"):
        load_scenario(overrides=["trajectory=!PitchRampTrajectory {beta_start: 0.0, "
                                 "beta_rate: 0.5}", "reference_period=0.3", "duration=5"])


# ---- advice that is true -------------------------------------------------------------------

def _twelve_wire_rig(tmp_path):
    import importlib.util

    examples = os.path.join(os.path.dirname(DOCS), "examples", "another_rig.py")
    spec = importlib.util.spec_from_file_location("another_rig", examples)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    path = tmp_path / "twelve.yaml"
    path.write_text(module.RIG_12_WIRES)
    return path


def test_gains_for_another_number_of_drives_are_refused_at_load_with_advice_that_works(
        tmp_path):
    rig = _twelve_wire_rig(tmp_path)
    with pytest.raises(ScenarioError) as info:
        load_scenario(overrides=[f"rig={rig}"])
    message = str(info.value)
    assert ("controller.kp and controller.kd (!PdFeedforwardConfig) have 8 and 8 gains, but "
            "the rig 'twelve_wire_cube' has 12 drives; give a list of 12 gains, one per drive"
            in message and "scalar" not in message)
    # The advice, followed, loads, in one override or in two.
    s = load_scenario(overrides=[f"rig={rig}",
                                 f"controller={{kp: {[20.0] * 12}, kd: {[0.5] * 12}}}"])
    assert s.controller.kp == [20.0] * 12 and s.controller.kd == [0.5] * 12
    assert load_scenario(overrides=[f"rig={rig}", f"controller.kp={[20.0] * 12}",
                                    f"controller.kd={[0.5] * 12}"]).controller == s.controller
    # Only kp moved: kd is named, with its size.
    with pytest.raises(ScenarioError, match=r"controller\.kd \(!PdFeedforwardConfig\) has 8 "
                                            r"gains, but the rig 'twelve_wire_cube' has 12"):
        load_scenario(overrides=[f"rig={rig}", f"controller.kp={[20.0] * 12}"])


def test_a_scalar_gain_in_a_scenario_is_refused_naming_the_list_form():
    from cdpr_drake.scenario.scenario import validate_scenario
    from cdpr_drake.systems.controller import PdFeedforwardConfig

    with pytest.raises(ScenarioError) as info:
        load_scenario(overrides=["controller.kp=5"])
    message = str(info.value)
    assert ("controller.kp is 5; a scenario gives one gain per drive, as a list (8 on the "
            "seed rig), e.g. controller.kp=[5, 5, 5, 5, 5, 5, 5, 5]" in message
            and "iterable" not in message)
    with pytest.raises(ScenarioError, match=r"kp is 5\.0; give a list of gains, one per "
                                            r"drive") as info:
        validate_scenario(Scenario(controller=PdFeedforwardConfig(kp=5.0)))
    assert "iterable" not in str(info.value)


def test_the_controller_constructor_takes_the_scalar_its_message_offers(tmp_path):
    from cdpr_drake.model.rig import load_rig
    from cdpr_drake.systems.controller import PdFeedforwardController

    rig = load_rig(_twelve_wire_rig(tmp_path))
    with pytest.raises(ValueError, match=r"kp has 8 entries; give one gain per drive \(12\) "
                                         r"or a scalar"):
        PdFeedforwardController(rig, [1.0] * 8, 0.5)
    controller = PdFeedforwardController(rig, 20.0, 0.5)       # the scalar, as offered
    assert controller.num_output_ports() == 1
