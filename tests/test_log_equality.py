"""The logs do not depend on when the samples are evaluated: the dense log's samples inside steps,
evaluated after each AdvanceTo piece from the stored step ends (the default), equal those
evaluated inside the step loop, bit for bit, for every shipped scenario and for runs with
faults, the balance, turbulence and a plug-in block."""

import os

import numpy as np
import pytest

from cdpr_drake.scenario.scenario import load_scenario, shipped_scenarios
from cdpr_drake.sim.diagram import build_diagram
from cdpr_drake.sim.simulate import run_diagram

EXAMPLES = os.path.join(os.path.dirname(os.path.dirname(__file__)), "examples")

FAULTS = ["faults=[!WireBreak {wire: w1, time: 0.05}, "
          "!MotorFailure {drive: w3, time: 0.08, mode: locked}, "
          "!EncoderFault {drive: w2, time: 0.0, bias: 0.01, noise_std: 1.0e-4}, "
          "!TensionSensorFault {wire: w2, time: 0.05, mode: stuck}]",
          "tension.fault_aware=true", "tension.fault_detection_delay=0.02",
          "balance.enabled=true"]

CASES = {name: (name, ["duration=0.15"]) for name in shipped_scenarios()}
CASES.update({
    "faults_and_balance": ("paper_section6", ["duration=0.12", *FAULTS]),
    "balance": ("paper_section6", ["duration=0.1", "balance.enabled=true"]),
    "turbulence": ("paper_section6", ["duration=0.1", "wind.turbulence.std=[0.5, 0.2, 0.2]",
                                      "random_seed=3"]),
    "plugin": (os.path.join(EXAMPLES, "custom_controller.yaml"), ["duration=0.1"]),
})


def _logs(scenario, overrides, deferred):
    built = build_diagram(load_scenario(scenario, overrides=overrides))
    built.dense_log.deferred = deferred
    results = run_diagram(built)
    assert results.complete
    return results, built.dense_log


@pytest.mark.parametrize("case", sorted(CASES))
def test_samples_evaluated_after_the_steps_equal_those_evaluated_in_the_step_loop(case,
                                                                                 clean_registry):
    scenario, overrides = CASES[case]
    after, dense = _logs(scenario, overrides, deferred=True)
    inside, _ = _logs(scenario, overrides, deferred=False)
    assert np.array_equal(after.time, inside.time)
    assert after.signals.keys() == inside.signals.keys()
    for name, values in after.signals.items():
        assert np.array_equal(values, inside.signals[name], equal_nan=True), name
    # The deferred path is the one taken, except where abstract state keeps it in the loop.
    has_abstract = dense._scratch.num_abstract_states() > 0
    assert dense._deferred is not has_abstract


def test_a_log_read_before_collect_evaluates_the_waiting_samples():
    built = build_diagram(load_scenario(overrides=["duration=0.05"]))
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

    simulator = Simulator(built.diagram)
    ApplySimulatorConfig(built.scenario.simulator_config, simulator)
    built.set_initial_conditions(simulator.get_mutable_context())
    simulator.set_monitor(built.dense_log.attach(simulator))
    simulator.Initialize()
    simulator.AdvanceTo(0.05)
    assert built.dense_log._jobs  # samples inside steps wait for collect()
    times, signals = built.logged_signals(simulator.get_context())
    assert not built.dense_log._jobs
    np.testing.assert_allclose(times, 0.002 * np.arange(len(times)), atol=1e-12)
    assert np.all(np.isfinite(signals["aircraft_state"]))


def test_the_paper_run_reproduces_its_recorded_logs_bit_for_bit():
    """The blocks' port I/O may change, their results may not: 0.5 s of the paper scenario as
    commit f70057a logged it (tests/data), every signal and sample equal."""
    from cdpr_drake.sim.simulate import simulate

    recorded = np.load(os.path.join(os.path.dirname(__file__), "data",
                                    "paper_section6_0.5s_logs.npz"))
    results = simulate("paper_section6", overrides=["duration=0.5"])
    assert np.array_equal(results.time, recorded["time"])
    assert set(results.signals) == set(recorded.files) - {"time"}
    for name, values in results.signals.items():
        assert np.array_equal(values, recorded[name], equal_nan=True), name
