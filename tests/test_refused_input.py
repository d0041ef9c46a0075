"""Input that used to load silently, hang or fail with someone else's message is refused at
once, naming the file, the field and the fix."""

import copy
import math
import time
from importlib import resources

import numpy as np
import pytest
import yaml

from cdpr_drake.model.rig import RigError, load_rig
from cdpr_drake.model.yaml_text import MAX_EXPANDED_NODES
from cdpr_drake.scenario.scenario import ScenarioError, load_scenario

SEED = yaml.safe_load((resources.files("cdpr_drake") / "data" / "wind_tunnel_8wire.yaml")
                      .read_text())


def _rig_file(tmp_path, edit):
    data = copy.deepcopy(SEED)
    edit(data)
    path = tmp_path / "rig.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _home_rpy(rpy):
    def edit(d):
        d["home"]["rpy"] = list(rpy)
    return edit


@pytest.mark.parametrize("text", ["", "# only a comment\n", "null\n", "~\n", "---\n"])
def test_an_empty_scenario_file_is_refused_naming_the_file_and_the_fix(tmp_path, text):
    path = tmp_path / "empty.yaml"
    path.write_text(text)
    with pytest.raises(ScenarioError, match=r"empty\.yaml.* is empty.*write at least one field, "
                                            r"or load no file for the paper's defaults"):
        load_scenario(path)


@pytest.mark.parametrize("text", ["", "# a rig\n", "null\n"])
def test_an_empty_rig_file_is_refused_as_empty(tmp_path, text):
    path = tmp_path / "rig.yaml"
    path.write_text(text)
    with pytest.raises(RigError, match=r"rig\.yaml.* is empty.*body and wires") as info:
        load_rig(path)
    assert "NoneType" not in str(info.value)


@pytest.mark.parametrize("rpy, principal", [
    ((0.0, math.pi, 0.0), (math.pi, 0.0, math.pi)),
    ((2 * math.pi, 0.0, 0.0), (0.0, 0.0, 0.0)),
    ((0.0, 2.0, 0.0), (math.pi, math.pi - 2.0, math.pi)),
])
def test_a_home_attitude_written_another_way_is_refused_with_its_principal_form(
        tmp_path, rpy, principal):
    with pytest.raises(RigError, match=r"home\.rpy is .* outside roll, yaw in \[-pi, pi\] and "
                                       r"pitch in \[-pi/2, pi/2\]") as info:
        load_rig(_rig_file(tmp_path, _home_rpy(rpy)))
    shown = str(info.value).split("the same attitude is home.rpy: ")[1].split("]")[0] + "]"
    given = np.array(yaml.safe_load(shown))
    # Independent route: the rotation matrices of both angle triples agree.
    from pydrake.math import RollPitchYaw
    R_given = RollPitchYaw(given).ToRotationMatrix().matrix()
    assert np.allclose(R_given, RollPitchYaw(rpy).ToRotationMatrix().matrix(), atol=1e-5)
    assert np.allclose(np.abs(given), np.abs(principal), atol=1e-5)


def test_principal_home_attitudes_still_load(tmp_path):
    rig = load_rig(_rig_file(tmp_path, _home_rpy((0.0, 0.05, 0.0))))
    assert rig.home_rpy.tolist() == [0.0, 0.05, 0.0]


@pytest.mark.parametrize("yaw", [1.5708, math.pi / 2])
def test_a_singular_home_gets_a_rig_level_message(tmp_path, yaw):
    with pytest.raises(RigError, match=r"rig 'rig\.yaml'|rig\.yaml") as info:
        load_rig(_rig_file(tmp_path, _home_rpy((0.0, 0.0, yaw))))
    message = str(info.value)
    assert "rank < 6 at the home pose" in message and "home.rpy" in message
    assert "remove those poses" not in message


def _alias_bomb(levels=9, width=9):
    lines = ["a0: &a0 [" + ", ".join(["1"] * width) + "]"]
    for k in range(1, levels):
        lines.append(f"a{k}: &a{k} [" + ", ".join([f"*a{k - 1}"] * width) + "]")
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("kind", ["rig", "scenario"])
def test_a_yaml_alias_bomb_is_refused_quickly(tmp_path, kind):
    path = tmp_path / f"{kind}.yaml"
    path.write_text(_alias_bomb())
    # Expanded: level 0 is a list of 9 scalars (10 nodes), level k a list of 9 level k - 1;
    # the root mapping adds itself and one key per level.
    sizes = [10]
    for _ in range(8):
        sizes.append(1 + 9 * sizes[-1])
    expanded = 1 + sum(1 + size for size in sizes)
    start = time.perf_counter()
    with pytest.raises((RigError, ScenarioError),
                       match=rf"{kind}\.yaml.*aliases \(\*name\) expand it to "
                             rf"{expanded:.3g}".replace("+", r"\+")
                             + rf" values, more than {MAX_EXPANDED_NODES}") as info:
        (load_rig if kind == "rig" else load_scenario)(path)
    assert time.perf_counter() - start < 30.0, "the refusal must not expand the aliases"
    assert "nest fewer anchors" in str(info.value)


def test_aliases_of_a_small_document_still_load(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("duration: &d 1.0\nhealth: {brief_duration: *d}\n")
    assert load_scenario(path).health.brief_duration == 1.0


def test_a_zeroed_attachment_is_named(tmp_path):
    def edit(d):
        d["wires"][2]["attachment"] = [0.0, 0.0, 0.0]
    with pytest.raises(RigError, match=r"cannot hold its body at the home pose.*"
                                       r"wires\[2\]\.attachment \(wire w3\) is \[0, 0, 0\]"):
        load_rig(_rig_file(tmp_path, edit))


@pytest.mark.parametrize("wire", range(8))
def test_a_negated_attachment_is_named_among_the_sign_slips(tmp_path, wire):
    def edit(d):
        d["wires"][wire]["attachment"] = [-x for x in d["wires"][wire]["attachment"]]
    with pytest.raises(RigError, match=r"cannot hold its body") as info:
        load_rig(_rig_file(tmp_path, edit))
    message = str(info.value)
    flips = message.split("Flipping ")[1].split(" would let the rig hold its body")[0]
    named = flips.split(" or ")
    assert 1 <= len(named) <= 3
    axis = "xyz"[int(np.flatnonzero(SEED["wires"][wire]["attachment"])[0])]
    assert f"the sign of {axis} of wires[{wire}].attachment" in named
    # Each named slip, undone, does let the rig load (the message does not guess).
    for slip in named:
        what, field = slip.split(" of wires[")
        index, key = int(field.split("]")[0]), field.split(".")[1]

        def undo(d, index=index, key=key, what=what):
            edit(d)
            point = d["wires"][index][key]
            d["wires"][index][key] = [-x if what == "all signs" or what[-1] == "xyz"[k] else x
                                      for k, x in enumerate(point)]
        load_rig(_rig_file(tmp_path, undo))


def test_ragged_inertia_rows_name_the_file_and_field(tmp_path):
    def edit(d):
        d["body"]["inertia"][1] = [1.0, 2.0]
    with pytest.raises(RigError, match=r"rig\.yaml.*body\.inertia is .*give a 3x3 list"):
        load_rig(_rig_file(tmp_path, edit))


def test_the_right_tag_on_a_plain_field_loads_and_a_wrong_one_is_named(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("tension: !TensionOptimizerConfig {period: 0.02}\n")
    assert load_scenario(path).tension.period == 0.02
    path.write_text("simulator_config: !Nonsense {}\n")
    with pytest.raises(ScenarioError, match=r"simulator_config is tagged !Nonsense, but it is "
                                            r"always a SimulatorConfig.*remove the tag") as info:
        load_scenario(path)
    assert "['_tag']" not in str(info.value)
    path.write_text("health: {}\ntension: !PdConfig {}\n")
    with pytest.raises(ScenarioError, match=r"tension is tagged !PdConfig"):
        load_scenario(path)


def _replay_scenario(tmp_path, csv_bytes, duration=4.0):
    (tmp_path / "loads.csv").write_bytes(csv_bytes)
    path = tmp_path / "s.yaml"
    path.write_text(f"duration: {duration}\nwind: !ReplayWind {{csv_path: loads.csv}}\n")
    return path


def _loads_csv(times):
    return ("time,fx,fy,fz,mx,my,mz\n"
            + "".join(f"{t:g},1,0,-2,0,0.1,0\n" for t in times)).encode()


def test_a_wind_csv_in_milliseconds_is_refused_naming_the_column_and_the_fix(tmp_path):
    path = _replay_scenario(tmp_path, _loads_csv(np.arange(0, 4001, 100)))
    with pytest.raises(ScenarioError, match=r"wind\.csv_path .*loads\.csv.*the time column "
                                            r"spans \[0, 4000\] s, 1000 times the run's 4 s.*"
                                            r"in ms, divide it by 1000"):
        load_scenario(path)
    # The same rows in seconds load.
    assert load_scenario(_replay_scenario(tmp_path, _loads_csv(np.arange(0, 4.01, 0.1))))


def test_a_wind_csv_of_only_negative_times_is_refused(tmp_path):
    path = _replay_scenario(tmp_path, _loads_csv(np.arange(-10.0, -1.0)))
    with pytest.raises(ScenarioError, match=r"the time column spans \[-10, -2\] s, but the run "
                                            r"lasts \[0, 4\] s: no row falls in it"):
        load_scenario(path)


@pytest.mark.parametrize("content", [bytes(range(256)) * 4, b"time,fx\x00,fy\n1,2\x00\n"])
def test_a_binary_wind_csv_names_the_file(tmp_path, content):
    path = _replay_scenario(tmp_path, content)
    with pytest.raises(ScenarioError, match=r"loads\.csv.*(not UTF-8 text|NUL bytes)") as info:
        load_scenario(path)
    assert "codec" not in str(info.value)


def _edited_in_python(edit):
    import cdpr_drake as cd
    scenario = cd.load_scenario()
    edit(scenario)
    return scenario


@pytest.mark.parametrize("entry", ["build_diagram", "simulate"])
@pytest.mark.parametrize("edit, match", [
    (lambda s: setattr(s.controller, "kp", [1e6] * 8),
     r"controller\.kp \(!PdFeedforwardConfig\) is .*it must lie in \[0, 100000\]"),
    (lambda s: setattr(s.trajectory, "beta_rate", -1.0),
     r"trajectory \(!PitchRampTrajectory\): at t = 1\.676 s .*roll-pitch-yaw \[0\.0, -90\.0"),
    (lambda s: setattr(s, "duration", -1.0), r"duration is -1\.0; give a positive time"),
])
def test_a_scenario_edited_in_python_gets_the_checks_of_its_yaml(entry, edit, match):
    import cdpr_drake as cd
    scenario = _edited_in_python(edit)
    # The same edit as text is refused with the same message.
    from cdpr_drake.scenario.scenario import scenario_from_yaml, scenario_to_yaml
    with pytest.raises(ScenarioError, match=match):
        scenario_from_yaml(scenario_to_yaml(scenario))
    with pytest.raises(ScenarioError, match=r"scenario 'paper_section6_stiffness': " + match):
        getattr(cd, entry)(scenario)


@pytest.mark.parametrize("override, match", [
    ("tension.criterion.weights=[0, 0, 0]",
     r"tension\.criterion \(!StiffnessCriterion\): weights is \[0\.0, 0\.0, 0\.0\]; give 3 "
     r"numbers >= 0, at least one > 0"),
    ("simulator_config.accuracy=1e-300",
     r"simulator_config\.accuracy is 1e-300; it must lie in \[1e-12, 1\]"),
])
def test_values_the_fuzzer_found_accepted_are_refused_at_load(override, match):
    with pytest.raises(ScenarioError, match=match):
        load_scenario(overrides=[override])


@pytest.mark.parametrize("override, message", [
    ("simulator_config=null", "simulator_config is null; give a mapping of SimulatorConfig's "
                              "fields (integration_scheme, max_step_size, accuracy,"),
    ("controller.kd=null", "controller.kd is null; give a list of numbers"),
    ("controller.kp=[abc, 1]", "controller.kp[0] is abc; give a number"),
    ("tension.criterion.weights=12", "tension.criterion.weights is 12; give a list of numbers"),
    ("tension.criterion={colour: 3}", "tension.criterion.colour is not a field of "
                                      "StiffnessCriterion; its fields are ['weights', "),
    ("faults=[!WireBreak {wire: 3, time: 1}]", "faults[0].wire is 3; give a string"),
    ("random_seed=1.5", "random_seed is 1.5; give an integer"),
])
def test_values_the_typed_loader_refuses_name_the_field_and_what_it_takes(override, message):
    with pytest.raises(ScenarioError) as info:
        load_scenario(overrides=[override])
    assert str(info.value).startswith(f"--set {override}: ") and message in str(info.value)
    assert "unknown to the schema" not in str(info.value)
    assert "could not convert" not in str(info.value)


def test_an_asymmetric_inertia_names_the_two_entries(tmp_path):
    def edit(d):
        d["body"]["inertia"][2][1] = 3.0
    with pytest.raises(RigError, match=r"body\.inertia\[1\]\[2\] = 0\.0001578 but "
                                       r"body\.inertia\[2\]\[1\] = 3 kg m\^2.*give both the same"):
        load_rig(_rig_file(tmp_path, edit))
