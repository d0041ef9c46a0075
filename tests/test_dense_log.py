"""cdpr_drake.sim.dense_log: samples on the log grid that do not end integrator steps, against
Drake's periodic VectorLogSink (whose every sample is a step end) on the same diagram."""

import numpy as np
import pytest

from cdpr_drake.sim.dense_log import _interpolate, _interpolate_nodes
from cdpr_drake.scenario.scenario import load_scenario
from cdpr_drake.sim.simulate import simulate


def _run(*overrides, duration=0.1):
    return simulate(load_scenario(overrides=[f"duration={duration}", *overrides]))


def _fixed(step):
    return ["simulator_config.use_error_control=false",
            f"simulator_config.max_step_size={step}"]


def test_interpolation_is_exact_for_cubics_and_uses_the_nodes_around_t():
    times = [0.0, 0.3, 0.7, 1.2, 1.6, 2.0]
    f = lambda t: np.array([1 + 2 * t - 3 * t ** 2 + 0.5 * t ** 3, t ** 3 - t])  # noqa: E731
    nodes = [(t, f(t)) for t in times]
    for t in (0.05, 0.5, 1.0, 1.4, 1.9):
        np.testing.assert_allclose(_interpolate(times, nodes, t), f(t), atol=1e-14)
    # Two nodes: the line through them.
    np.testing.assert_allclose(_interpolate(times[:2], nodes[:2], 0.15), 0.5 * (f(0) + f(0.3)))


def _weighted_differences(chosen, t):
    """The interpolant as numpy writes it: the first node plus each weighted difference."""
    base = chosen[0][1]
    x = base.copy()
    for j in range(1, len(chosen)):
        w = 1.0
        for i in range(len(chosen)):
            if i != j:
                w *= (t - chosen[i][0]) / (chosen[j][0] - chosen[i][0])
        x += w * (chosen[j][1] - base)
    return x


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_compiled_interpolation_equals_numpy_bit_for_bit(n):
    # The logs must not depend on how the interpolant is evaluated: the compiled sum is taken
    # in numpy's order, and a component equal at every node (a locked reel) stays exact.
    rng = np.random.default_rng(n)
    for _ in range(50):
        times = np.sort(rng.uniform(0.0, 4.0, n)) + np.arange(n) * 1e-3
        chosen = [(float(t), rng.normal(scale=10.0, size=37)) for t in times]
        for _, x in chosen:
            x[5] = 0.123456789
        t = float(rng.uniform(times[0], times[-1] + 1e-3))
        got = _interpolate_nodes(chosen, t)
        assert np.array_equal(got, _weighted_differences(chosen, t))
        assert got[5] == 0.123456789


def test_samples_at_step_ends_equal_the_periodic_logger():
    # 0.5-ms fixed steps: every 2-ms grid time is a step end in both modes, so the step
    # sequences are the same (to the rounding of the step times, which the periodic events
    # reset) and every dense sample is taken on the simulator's context.
    dense = _run(*_fixed(0.0005))
    periodic = _run(*_fixed(0.0005), "log_mode=periodic")
    assert dense.stats["steps"] == periodic.stats["steps"]
    np.testing.assert_array_equal(dense.time, periodic.time)
    for name in periodic.signals:
        scale = max(1.0, float(np.max(np.abs(periodic[name]))))
        np.testing.assert_allclose(dense[name], periodic[name], rtol=0, atol=1e-9 * scale,
                                   err_msg=name)


def test_samples_inside_steps_are_as_accurate_as_step_ends_there():
    # 0.3-ms fixed steps: most 2-ms grid times fall inside a step. Periodic logging ends a
    # step at each of them; dense logging interpolates the state there. Against a run with
    # 0.05-ms steps, the dense samples must be as accurate as the periodic ones (the
    # interpolation adds little to the integration error).
    reference = _run(*_fixed(0.00005), "log_mode=periodic")
    dense = _run(*_fixed(0.0003))
    periodic = _run(*_fixed(0.0003), "log_mode=periodic")
    assert dense.stats["steps"] < periodic.stats["steps"]
    np.testing.assert_array_equal(dense.time, periodic.time)
    np.testing.assert_allclose(dense.time, 0.002 * np.arange(51), rtol=0, atol=1e-15)
    # The tension block's samples are events: the same values, held the same way.
    np.testing.assert_array_equal(dense["desired_tension"], periodic["desired_tension"])
    for name in ("wire_tension", "aircraft_state", "drive_state", "torque_command"):
        dense_error = np.max(np.abs(dense[name] - reference[name]))
        periodic_error = np.max(np.abs(periodic[name] - reference[name]))
        assert dense_error <= 1.25 * periodic_error, name
    # And not trivially: the tensions ring by far more than that between samples.
    assert np.ptp(dense["wire_tension"][:, 0]) > 100 * np.max(
        np.abs(dense["wire_tension"] - reference["wire_tension"]))


def test_an_error_controlled_run_takes_fewer_steps_with_dense_logging():
    dense = _run(duration=0.2)
    periodic = _run("log_mode=periodic", duration=0.2)
    assert dense.stats["steps"] < periodic.stats["steps"]
    assert dense.stats["derivative_evaluations"] < periodic.stats["derivative_evaluations"]
    assert len(dense.time) == len(periodic.time) == 101


def test_bad_log_mode_is_refused_naming_the_field():
    from cdpr_drake.scenario.scenario import ScenarioError

    with pytest.raises(ScenarioError, match="log_mode"):
        load_scenario(overrides=["log_mode=sometimes"])


def test_a_run_stopped_part_way_keeps_the_dense_samples_up_to_the_stop():
    # RK2 at 2 ms diverges on the wire mode: the body leaves the workspace and the run stops.
    s = load_scenario(overrides=["duration=0.5", "simulator_config.integration_scheme=runge_kutta2",
                                 "simulator_config.max_step_size=0.002",
                                 "simulator_config.use_error_control=false"])
    partial = simulate(s)
    assert not partial.complete and "workspace" in partial.stats["stopped"]["reason"]
    assert 1 < len(partial.time) < 251
    np.testing.assert_allclose(partial.time, 0.002 * np.arange(len(partial.time)), atol=1e-12)
    assert partial.time[-1] == pytest.approx(partial.stats["stopped"]["time"])


def test_a_diagram_without_a_simulator_says_how_to_log():
    from cdpr_drake.sim.diagram import build_diagram

    built = build_diagram(load_scenario())
    with pytest.raises(ValueError, match="set_monitor"):
        built.logged_signals(built.diagram.CreateDefaultContext())
