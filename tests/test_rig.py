"""Tests of cdpr_drake.model.rig: the seed rig against the paper, other rig files, validation.

Expected values are typed from the paper (Table 1 in mm, Section 6), never taken from
the code under test.
"""

import copy
from importlib import resources

import numpy as np
import pytest
import yaml
from pydrake.multibody.tree import RotationalInertia, SpatialInertia

from cdpr_drake.model.rig import Rig, RigError, load_rig

# Table 1 of the paper, mm. Wire i runs from pulley B_i to attachment P_i.
TABLE1_P_MM = {1: (-438, 0, 0), 3: (-438, 0, 0), 7: (-438, 0, 0),
               2: (275, 0, 0), 4: (275, 0, 0), 8: (275, 0, 0),
               5: (0, -255, 0), 6: (0, 255, 0)}
TABLE1_B_MM = {1: (0, 0, 0), 2: (0, 0, 0), 3: (0, -605, 420), 4: (0, -605, 420),
               5: (0, 0, 840), 6: (0, 0, 840), 7: (0, 605, 420), 8: (0, 605, 420)}
TABLE1_C_MM = (-25, 0, 0)
# Section 6: I_o printed, kg m^2, body frame.
PAPER_I_O = np.array([[1.0726e-2, 0, -1.8748e-9],
                      [0, 2.8409e-2, 1.578e-4],
                      [-1.8748e-9, 1.578e-4, 3.8985e-2]])


def seed_yaml_dict():
    ref = resources.files("cdpr_drake") / "data" / "wind_tunnel_8wire.yaml"
    return yaml.safe_load(ref.read_text())


def write(tmp_path, data, name="rig.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_seed_rig_matches_table1_and_section6():
    rig = load_rig()
    assert isinstance(rig, Rig)
    assert rig.num_wires == 8 and rig.num_redundant == 2
    B = np.array([TABLE1_B_MM[i] for i in range(1, 9)], float) / 1000.0
    P = np.array([TABLE1_P_MM[i] for i in range(1, 9)], float) / 1000.0
    np.testing.assert_allclose(rig.pulleys, B, rtol=0, atol=1e-15)
    np.testing.assert_allclose(rig.attachments, P, rtol=0, atol=1e-15)
    np.testing.assert_allclose(rig.com, np.array(TABLE1_C_MM) / 1000.0, atol=1e-15)
    assert rig.mass == pytest.approx(10.5 / 9.81, rel=1e-12)
    for arr, value in ((rig.ea, 94247.0), (rig.t_min, 10.0), (rig.t_max, 1200.0),
                       (rig.r, 0.04 / 4), (rig.a, 7.52e-4), (rig.c, 1.88e-4),
                       (rig.tau_min, -15.8), (rig.tau_max, 15.8)):
        assert arr.shape == (8,)
        np.testing.assert_allclose(arr, value, rtol=1e-12)
    # EA = E * pi d^2 / 4 with E = 120 GPa, d = 1 mm (the paper rounds to 94247 N).
    assert rig.ea[0] == pytest.approx(120e9 * np.pi * 1e-3**2 / 4, rel=1e-5)
    np.testing.assert_array_equal(rig.gravity, [0.0, 0.0, -9.81])
    np.testing.assert_allclose(rig.home_position, [0, 0, 0.420], atol=1e-15)
    np.testing.assert_array_equal(rig.home_rpy, [0, 0, 0])
    np.testing.assert_allclose(rig.home_rotation(), np.eye(3), atol=1e-15)
    np.testing.assert_allclose(rig.inertia_origin, PAPER_I_O, rtol=1e-12, atol=0)
    assert len(rig.wire_names) == 8 and len(set(rig.wire_names)) == 8
    with pytest.raises(ValueError):
        rig.pulleys[0, 0] = 1.0  # read-only arrays


def test_inertia_about_origin_and_com_related_by_parallel_axis(tmp_path):
    rig = load_rig()
    m = 10.5 / 9.81
    c = np.array(TABLE1_C_MM) / 1000.0
    # By hand: C = (-0.025, 0, 0), so |c|^2 I - c c^T = diag(0, c_x^2, c_x^2).
    I_C_hand = PAPER_I_O - m * 0.025**2 * np.diag([0.0, 1.0, 1.0])
    np.testing.assert_allclose(rig.inertia_com, I_C_hand, rtol=1e-12, atol=1e-18)
    # And by Drake: a spatial inertia built about C, shifted to O'.
    M = SpatialInertia.MakeFromCentralInertia(
        mass=m, p_PScm_E=c, I_SScm_E=RotationalInertia(*np.diag(I_C_hand),
                                                        I_C_hand[0, 1], I_C_hand[0, 2],
                                                        I_C_hand[1, 2]))
    np.testing.assert_allclose(M.CalcRotationalInertia().CopyToFullMatrix3(),
                               rig.inertia_origin, rtol=1e-12, atol=1e-15)
    # A file that gives the tensor about C loads to the same inertia about O'.
    data = seed_yaml_dict()
    data["body"]["inertia"] = I_C_hand.tolist()
    data["body"]["inertia_about"] = "com"
    other = load_rig(write(tmp_path, data))
    np.testing.assert_allclose(other.inertia_origin, PAPER_I_O, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(other.inertia_com, I_C_hand, rtol=1e-12, atol=1e-15)


def test_metres_and_millimetres_files_agree(tmp_path):
    data = seed_yaml_dict()
    data["length_unit"] = "m"
    for w in data["wires"]:
        w["pulley"] = [x / 1000.0 for x in w["pulley"]]
        w["attachment"] = [x / 1000.0 for x in w["attachment"]]
    data["body"]["com"] = [x / 1000.0 for x in data["body"]["com"]]
    data["home"]["position"] = [x / 1000.0 for x in data["home"]["position"]]
    data["drive_defaults"]["winch_radius"] = 0.04
    in_m, in_mm = load_rig(write(tmp_path, data)), load_rig()
    for name in ("pulleys", "attachments", "com", "home_position", "r", "ea", "gravity",
                 "inertia_origin"):
        np.testing.assert_allclose(getattr(in_m, name), getattr(in_mm, name), rtol=1e-14,
                                   atol=1e-15, err_msg=name)


def _rig_dict(pulleys, attachments, **overrides):
    data = {
        "name": "test_rig", "length_unit": "m",
        "body": {"mass": 2.0, "com": [0.0, 0.0, 0.0],
                 "inertia": [[0.1, 0, 0], [0, 0.2, 0], [0, 0, 0.25]]},
        "home": {"position": [0.0, 0.0, 0.0], "rpy": [0.0, 0.0, 0.0]},
        "wire_defaults": {"ea": 1.0e5, "t_min": 5.0, "t_max": 800.0},
        "drive_defaults": {"motor_inertia": 1e-3, "motor_viscosity": 1e-4,
                           "winch_radius": 0.05, "reducer_ratio": 5.0,
                           "torque_min": -10.0, "torque_max": 10.0},
        "wires": [{"name": f"c{i}", "pulley": list(map(float, b)),
                   "attachment": list(map(float, a))}
                  for i, (b, a) in enumerate(zip(pulleys, attachments))],
    }
    data.update(overrides)
    return data


def _box_rig(m):
    """m wires from the corners (and face centres) of a 2 m cube to a 0.2 m box."""
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    extra = np.array([[0, 0, 1.5], [0, 0, -1.5], [1.5, 0, 0], [-1.5, 0, 0]], float)
    pulleys = np.vstack([corners, extra])[:m]
    rng = np.random.default_rng(m)
    attachments = 0.1 * np.sign(pulleys) * (1 + 0.3 * rng.random((m, 3)))
    attachments[:, 0] *= np.where(np.arange(m) % 2 == 0, 1, -1)  # twist: rotational stiffness
    return pulleys, attachments


@pytest.mark.parametrize("m", [7, 12])
def test_other_rig_files_load_with_their_wire_count(tmp_path, m):
    pulleys, attachments = _box_rig(m)
    data = _rig_dict(pulleys, attachments)
    if m == 7:  # seven of the cube's corners cannot hold a weight at t_min > 0: no weight here
        data["gravity"] = [0.0, 0.0, 0.0]
        data["wire_defaults"]["t_min"] = 0.0
    rig = load_rig(write(tmp_path, data, f"rig{m}.yaml"))
    assert rig.num_wires == m and rig.num_redundant == m - 6
    np.testing.assert_allclose(rig.pulleys, pulleys, atol=1e-15)
    np.testing.assert_allclose(rig.attachments, attachments, atol=1e-15)
    for name in ("ea", "t_min", "t_max", "r", "a", "c", "tau_min", "tau_max", "damping"):
        assert getattr(rig, name).shape == (m,)
    np.testing.assert_allclose(rig.r, 0.05 / 5.0)
    np.testing.assert_allclose(rig.damping, 0.0)  # optional, defaults to 0
    assert rig.mass == 2.0
    assert rig.wire_names == tuple(f"c{i}" for i in range(m))


def test_exponent_without_dot_is_a_number(tmp_path):
    """YAML 1.1 reads ``1e5`` as a string; the loader still takes it as 1e5 N."""
    text = (resources.files("cdpr_drake") / "data" / "wind_tunnel_8wire.yaml").read_text()
    assert "ea: 94247.0" in text
    path = tmp_path / "exp.yaml"
    path.write_text(text.replace("ea: 94247.0", "ea: 1e5"))
    np.testing.assert_array_equal(load_rig(path).ea, 1e5)


def test_per_wire_override_beats_default(tmp_path):
    data = seed_yaml_dict()
    data["wires"][3]["wire"] = {"ea": 5.0e4}
    data["wires"][5]["drive"] = {"winch_radius": 20}  # mm, like the rest of the file
    rig = load_rig(write(tmp_path, data))
    np.testing.assert_allclose(rig.ea, [94247.0] * 3 + [5.0e4] + [94247.0] * 4)
    np.testing.assert_allclose(rig.r, [0.01] * 5 + [0.005] + [0.01] * 2)


def test_replace_keeps_inertias_consistent():
    rig = load_rig()
    heavier = rig.replace(mass=2.0)
    np.testing.assert_array_equal(heavier.inertia_origin, rig.inertia_origin)
    np.testing.assert_allclose(
        heavier.inertia_com, PAPER_I_O - 2.0 * 0.025**2 * np.diag([0, 1.0, 1.0]), atol=1e-15)
    stiff = rig.replace(ea=np.full(8, 1e5))
    np.testing.assert_array_equal(stiff.ea, 1e5)
    np.testing.assert_array_equal(rig.ea, 94247.0)  # the original is untouched
    with pytest.raises(RigError, match="ea"):
        rig.replace(ea=np.full(8, -1.0))
    with pytest.raises(RigError, match="mass"):
        rig.replace(mass=0.0)


def _mutated(tmp_path, change):
    data = copy.deepcopy(seed_yaml_dict())
    change(data)
    return write(tmp_path, data, "bad.yaml")


def _set(path, value):
    def change(data):
        node = data
        for key in path[:-1]:
            node = node[key]
        node[path[-1]] = value
    return change


def _all_attachments(point):
    def change(data):
        for w in data["wires"]:
            w["attachment"] = list(point)
    return change


BAD_FILES = [
    ("pulley_2_numbers", _set(["wires", 0, "pulley"], [0, 0]), r"wires\[0\]\.pulley"),
    ("attachment_4_numbers", _set(["wires", 2, "attachment"], [1, 2, 3, 4]),
     r"wires\[2\]\.attachment"),
    ("mass_zero", _set(["body", "mass"], 0.0), r"body\.mass"),
    ("mass_negative", _set(["body", "mass"], -1.0),
     r"body\.mass has -1; it must lie in \[0.001, 100000\] kg"),
    ("mass_not_number", _set(["body", "mass"], "heavy"), r"body\.mass.*number"),
    ("ea_zero", _set(["wire_defaults", "ea"], 0.0),
     r"wire_defaults\.ea has 0; it must lie in \[10, "),
    ("ea_negative", _set(["wire_defaults", "ea"], -94247.0),
     r"wire_defaults\.ea has -94247; it must lie in \[10, "),
    ("winch_radius_zero", _set(["drive_defaults", "winch_radius"], 0.0), "winch_radius"),
    ("winch_radius_negative", _set(["drive_defaults", "winch_radius"], -40.0), "winch_radius"),
    ("inertia_not_symmetric", _set(["body", "inertia", 0, 1], 1e-3), "not symmetric"),
    ("inertia_not_pd", _set(["body", "inertia", 0, 0], -1e-2), "not positive definite"),
    ("inertia_wrong_shape", _set(["body", "inertia"], [[1, 0, 0], [0, 1, 0]]),
     r"body\.inertia"),
    ("inertia_about_unknown", _set(["body", "inertia_about"], "C"), "inertia_about"),
    ("t_min_above_t_max", _set(["wire_defaults", "t_min"], 2000.0), "t_min.*t_max"),
    ("t_min_equal_t_max", _set(["wire_defaults", "t_min"], 1200.0), "t_min.*t_max"),
    ("torque_limits_inverted", lambda d: d["drive_defaults"].update(
        torque_min=15.8, torque_max=-15.8), "torque"),
    ("all_attachments_shared", _all_attachments([100, 0, 0]), "rank"),
    ("attachments_at_origin", _all_attachments([0, 0, 0]), "rank"),
    ("wire_of_zero_length", _set(["wires", 0, "pulley"], [-438, 0, 420]), "zero length"),
    ("six_wires", lambda d: d.__setitem__("wires", d["wires"][:6]), "at least 7"),
    ("typo_masss", lambda d: d["body"].__setitem__("masss", 1.07), r"masss.*mass"),
    ("typo_in_wire", lambda d: d["wires"][1].__setitem__("pully", [0, 0, 0]), "pully"),
    ("typo_top_level", lambda d: d.__setitem__("wire_default", {}), "wire_default"),
    ("unknown_length_unit", _set(["length_unit"], "cm"), "length_unit.*'cm'"),
    ("mass_missing", lambda d: d["body"].pop("mass"), r"body\.mass.*not set"),
    ("ea_missing", lambda d: d["wire_defaults"].pop("ea"), r"\bea\b"),
    ("duplicate_names", _set(["wires", 1, "name"], "w1"), "names"),
]


@pytest.mark.parametrize("label, change, pattern", BAD_FILES, ids=[b[0] for b in BAD_FILES])
def test_invalid_rig_files_raise_rig_error_naming_the_field(tmp_path, label, change, pattern):
    path = _mutated(tmp_path, change)
    with pytest.raises(RigError, match=pattern) as info:
        load_rig(path)
    # The error is raised by the loader itself, not from deep inside numpy or Drake.
    assert info.traceback[-1].path.name == "rig.py"
    assert "bad.yaml" in str(info.value)  # and it says which file


def test_missing_file_and_malformed_yaml(tmp_path):
    with pytest.raises(RigError, match="does not exist"):
        load_rig(tmp_path / "no_such_rig.yaml")
    bad = tmp_path / "broken.yaml"
    bad.write_text("name: [unclosed\n")
    with pytest.raises(RigError, match="not valid YAML"):
        load_rig(bad)
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    with pytest.raises(RigError, match="empty"):
        load_rig(empty)
