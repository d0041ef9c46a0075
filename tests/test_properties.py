"""Property tests: hostile rig files, scenarios and API calls are accepted with physically
valid results or refused with the project's error naming a field; nothing else escapes."""

import copy
import math
import os
import traceback
from importlib import resources

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import cdpr_drake
from cdpr_drake.model import batch
from cdpr_drake.model.bounds import MAX_LOAD
from cdpr_drake.sim.diagram import build_diagram
from cdpr_drake.model.kinematics import wire_geometry
from cdpr_drake.model.rig import RigError, load_rig
from cdpr_drake.scenario.scenario import ScenarioError, load_scenario
from cdpr_drake.model.stiffness import stiffness_matrix
from cdpr_drake.model.tension import (
    MinTensionCriterion, PaperCriterion, PolygonCriterion, StiffnessCriterion,
    distribute_tensions, tension_bounds)

# 60 examples each keeps the file near 20 s; CDPR_PROPERTY_EXAMPLES=400 for a deeper search.
SETTINGS = settings(max_examples=int(os.environ.get("CDPR_PROPERTY_EXAMPLES", 60)),
                    deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture,
                                           HealthCheck.too_slow])
PACKAGE = os.path.dirname(os.path.abspath(cdpr_drake.__file__))
SEED = yaml.safe_load((resources.files("cdpr_drake") / "data"
                       / "wind_tunnel_8wire.yaml").read_text())
RIG = load_rig()

#: Values a hostile user types: specials, absurd magnitudes, sign slips, near-misses.
HOSTILE = st.one_of(
    st.sampled_from([0.0, -0.0, -1.0, 1.0, 1e300, -1e300, 1e-300, -1e-300, 1e6, 1e-6,
                     float("nan"), float("inf"), float("-inf"), 40.0, 1000.0]),
    st.floats(allow_nan=True, allow_infinity=True, width=64),
    st.integers(min_value=-10**6, max_value=10**6))


def _scaled(original):
    """The original value times a power of ten, or with its sign flipped (unit slips)."""
    return st.builds(lambda k, sign: sign * original * 10.0 ** k,
                     st.integers(min_value=-4, max_value=4), st.sampled_from([1.0, -1.0]))


def _leaves(node, path=()):
    """(path, value) of every number in a YAML document."""
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _leaves(v, path + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _leaves(v, path + (i,))
    elif isinstance(node, (int, float)) and not isinstance(node, bool):
        yield path, node


RIG_LEAVES = list(_leaves(SEED))
RIG_KEYS = ({str(k) for path, _ in RIG_LEAVES for k in path if isinstance(k, str)}
            | {"body", "wires", "length_unit", "inertia", "home", "pulley", "attachment"})


def _field_named(message, keys) -> bool:
    return any(k in message for k in keys)


def _refused_by_the_project(error) -> bool:
    """The error was raised by the package's own code, not deep inside numpy or pydrake."""
    frames = traceback.extract_tb(error.__traceback__)
    return bool(frames) and frames[-1].filename.startswith(PACKAGE)


@st.composite
def rig_mutations(draw):
    data = copy.deepcopy(SEED)
    kind = draw(st.sampled_from(["value", "value", "value", "scaled", "drop_key", "drop_wire",
                                 "text", "unit"]))
    if kind in ("value", "scaled"):
        path, original = draw(st.sampled_from(RIG_LEAVES))
        value = draw(HOSTILE if kind == "value" else _scaled(original))
        node = data
        for k in path[:-1]:
            node = node[k]
        node[path[-1]] = value
    elif kind == "drop_key":
        section = draw(st.sampled_from(["body", "wire_defaults", "drive_defaults", "home"]))
        key = draw(st.sampled_from(sorted(data[section])))
        del data[section][key]
    elif kind == "drop_wire":
        del data["wires"][draw(st.integers(min_value=0, max_value=7))]
    elif kind == "text":
        path, _ = draw(st.sampled_from(RIG_LEAVES))
        node = data
        for k in path[:-1]:
            node = node[k]
        node[path[-1]] = draw(st.sampled_from(["heavy", "", "1e5", "0x10", "[1, 2]"]))
    else:
        if draw(st.booleans()):
            data.pop("length_unit")
        else:
            data["length_unit"] = draw(st.sampled_from(["m", "cm", "MM", ""]))
    return data


def _physically_valid(rig):
    assert rig.num_wires >= 7 and rig.mass > 0
    for name in ("pulleys", "attachments", "ea", "t_min", "t_max", "a", "c", "r", "tau_min",
                 "tau_max", "inertia_com", "inertia_origin", "gravity", "home_position"):
        assert np.all(np.isfinite(getattr(rig, name))), name
    assert np.all(rig.ea > 0) and np.all(rig.t_min >= 0) and np.all(rig.t_min < rig.t_max)
    assert np.all(rig.tau_max > 0) and np.all(rig.r > 0) and np.all(rig.a > 0)
    assert np.linalg.eigvalsh(rig.inertia_com).min() > 0
    geo = batch.wire_geometry_batch(rig, rig.home_position[None], rig.home_rotation()[None])
    assert np.linalg.matrix_rank(geo.J[0]) == 6
    assert batch.feasibility_batch(rig, geo).feasible[0]  # it holds its body at home


@SETTINGS
@given(data=rig_mutations())
def test_a_mutated_rig_file_loads_valid_or_is_refused_naming_a_field(tmp_path, data):
    path = tmp_path / "rig.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    try:
        rig = load_rig(path)
    except RigError as e:
        assert _field_named(str(e), RIG_KEYS), str(e)
        return
    _physically_valid(rig)


def _scenario_leaves():
    from pydrake.common.yaml import yaml_load

    with open(cdpr_drake.scenario.scenario.shipped_scenarios()["paper_section6"]) as f:
        document = yaml_load(data=f.read())
    out = [(".".join(map(str, p)), v) for p, v in _leaves(document)
           if not any(isinstance(k, int) for k in p)]
    out += [("controller.kd", [0.25] * 8), ("controller.kp", [10.0] * 8),
            ("tension.criterion.weights", [0.3, 0.3, 0.4]), ("trajectory.position", None),
            ("wind.flow_direction", [-1.0, 0.0, 0.0]), ("wind.turbulence.std", [0.0] * 3)]
    return out


SCENARIO_LEAVES = _scenario_leaves()


def _yaml_value(value):
    if isinstance(value, float) and math.isnan(value):
        return ".nan"
    if isinstance(value, float) and math.isinf(value):
        return ".inf" if value > 0 else "-.inf"
    return yaml.safe_dump(value, default_flow_style=True).strip().removesuffix("...").strip()


@st.composite
def scenario_overrides(draw):
    path, original = draw(st.sampled_from(SCENARIO_LEAVES))
    if isinstance(original, list):
        entries = list(original)
        entries[draw(st.integers(min_value=0, max_value=len(entries) - 1))] = draw(HOSTILE)
        value = entries
    elif original is None:
        value = [draw(HOSTILE), 0.0, 0.42]
    elif isinstance(original, (int, float)) and draw(st.booleans()):
        value = draw(_scaled(original))
    else:
        value = draw(HOSTILE)
    return path, value


@SETTINGS
@given(change=scenario_overrides())
def test_a_mutated_scenario_loads_valid_or_is_refused_naming_the_field(change):
    path, value = change
    try:
        scenario = load_scenario(overrides=[f"{path}={_yaml_value(value)}"])
    except ScenarioError as e:
        last = path.split(".")[-1]
        assert last in str(e), str(e)
        return
    # Accepted: the field holds a finite value of a physical size, and the diagram builds.
    node = scenario
    for key in path.split("."):
        node = getattr(node, key)
    numbers = np.atleast_1d(np.asarray(node, dtype=float))
    assert np.all(np.isfinite(numbers)) and np.all(np.abs(numbers) <= 1e6), (path, node)
    assert 0 < scenario.duration <= 1e5 and scenario.duration / scenario.log_period <= 1e6
    try:
        build_diagram(scenario)
    except ValueError as e:  # a size the rig decides (one gain per drive): a ValueError of ours
        assert _refused_by_the_project(e) and last_key_named(path, e), traceback.format_exc()


def last_key_named(path, error) -> bool:
    return path.split(".")[-1] in str(error)


coordinates = st.floats(allow_nan=True, allow_infinity=True, width=64)
reasonable = st.floats(min_value=-0.3, max_value=0.3)


@SETTINGS
@given(dp=st.lists(st.one_of(reasonable, coordinates), min_size=3, max_size=3),
       rpy=st.lists(st.one_of(reasonable, coordinates), min_size=3, max_size=3))
def test_the_pose_api_is_finite_or_refused_and_scalar_equals_batch(dp, rpy):
    p = RIG.home_position + np.array(dp)
    try:
        geo = wire_geometry(RIG, p, np.array(rpy))
    except ValueError as e:
        assert _refused_by_the_project(e), traceback.format_exc()
        with pytest.raises(ValueError):
            batch.wire_geometry_batch(RIG, p[None], rpy=np.array(rpy)[None])
        return
    assert np.all(np.isfinite(geo.J)) and np.all(geo.lengths > 0)
    np.testing.assert_allclose(np.linalg.norm(geo.unit_vectors, axis=1), 1.0, rtol=1e-12)
    many = batch.wire_geometry_batch(RIG, p[None], rpy=np.array(rpy)[None])
    np.testing.assert_allclose(many.J[0], geo.J, rtol=1e-9, atol=1e-12)


@SETTINGS
@given(t=st.lists(st.one_of(st.floats(min_value=0, max_value=2000), HOSTILE),
                  min_size=8, max_size=8))
def test_the_stiffness_is_finite_or_refused(t):
    t = np.array(t, dtype=float)
    try:
        K = stiffness_matrix(RIG, RIG.home_position, np.eye(3), t)
    except ValueError as e:
        assert _refused_by_the_project(e), traceback.format_exc()
        assert not (np.all(np.isfinite(t)) and np.all(t >= 0) and np.all(t <= MAX_LOAD))
        return
    assert np.all(np.isfinite(K)) and np.all(t >= -1e-9 * max(1.0, np.abs(t).max()))
    # Tension only adds translational stiffness (docs/model.md §7.2: t P / l is PSD), so the
    # translational diagonal is at least the zero-tension elastic one, which is > 0.
    K0 = stiffness_matrix(RIG, RIG.home_position, np.eye(3), np.zeros(8))
    assert np.all(np.diag(K)[:3] >= np.diag(K0)[:3] * (1 - 1e-12)) and np.all(np.diag(K0) > 0)


@SETTINGS
@given(F=st.lists(st.one_of(st.floats(min_value=-50, max_value=50), HOSTILE),
                  min_size=6, max_size=6),
       weights=st.lists(st.one_of(st.floats(min_value=0, max_value=1), HOSTILE),
                        min_size=3, max_size=3),
       criterion=st.sampled_from(["stiffness", "min_tension", "paper", "polygon"]))
def test_tension_distribution_balances_within_bounds_or_says_so(F, weights, criterion):
    F = np.array(F, dtype=float) + [0, 0, -RIG.mass * 9.81, 0, 0, 0]
    configs = {"stiffness": StiffnessCriterion, "paper": PaperCriterion,
               "polygon": PolygonCriterion}
    try:
        config = (MinTensionCriterion() if criterion == "min_tension"
                  else configs[criterion](weights=weights))
        res = distribute_tensions(RIG, RIG.home_position, np.eye(3), F, criterion=config)
    except ValueError as e:
        assert _refused_by_the_project(e), traceback.format_exc()
        return
    J = wire_geometry(RIG, RIG.home_position, np.eye(3)).J
    assert np.all(np.isfinite(res.tensions))
    np.testing.assert_allclose(J @ res.tensions, -F, atol=1e-6 * max(1.0, np.abs(F).max()))
    eta, phi = tension_bounds(RIG)
    slack = 1e-6 * max(1.0, np.abs(res.tensions).max())
    if res.feasible:
        assert np.all(res.tensions >= eta - slack) and np.all(res.tensions <= phi + slack)
    else:
        assert res.violation > 0


@SETTINGS
@given(n=st.integers(min_value=0, max_value=4),
       spread=st.one_of(st.floats(min_value=0, max_value=0.1), HOSTILE))
def test_the_batch_analysis_is_finite_or_refused(n, spread):
    rng = np.random.default_rng(n)
    p = RIG.home_position + spread * rng.uniform(-1, 1, (n, 3))
    rpy = rng.uniform(-0.2, 0.2, (n, 3))
    try:
        a = batch.analyze_poses(RIG, p, rpy=rpy)
    except ValueError as e:
        assert _refused_by_the_project(e), traceback.format_exc()
        return
    assert len(a) == n and a.k_beta_beta.shape == (n,)
    assert np.all(np.isfinite(a.lengths)) and np.all(np.isfinite(a.min_norm_tensions))
    ok = a.feasible
    assert np.all(np.isfinite(a.feasible_tensions[ok]))
