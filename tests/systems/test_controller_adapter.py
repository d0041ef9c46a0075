"""The controller slot's adapter: Drake's PidController as a drive controller, unit-tested as a
Drake user tests a block (a context, fixed inputs, outputs and derivatives, AutoDiff), and
checked against the paper's servo of cdpr_drake.systems.controller by that independent route."""

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, InitializeAutoDiff
from pydrake.systems.controllers import PidController
from pydrake.systems.primitives import Gain

import cdpr_drake as cd
from cdpr_drake.model.registry import build_block
from cdpr_drake.systems.controller import (
    PAPER_KD, PAPER_KP, PdController, PdFeedforwardController)
from cdpr_drake.systems.controller_adapter import adapt_state_feedback

RIG = cd.load_rig()
M = RIG.num_wires
KP, KD = np.array(PAPER_KP), np.array(PAPER_KD)


def _inputs(seed=3):
    rng = np.random.default_rng(seed)
    return {"joint_reference": rng.normal(size=3 * M), "drive_state": rng.normal(size=2 * M),
            "desired_tension": rng.uniform(10.0, 1000.0, size=M)}


def _torque(system, inputs):
    context = system.CreateDefaultContext()
    for name, value in inputs.items():
        if system.HasInputPort(name):
            system.GetInputPort(name).FixValue(context, value)
    return system.GetOutputPort("torque").Eval(context), context


@pytest.mark.parametrize("feedforward, reference", [(True, PdFeedforwardController),
                                                    (False, PdController)])
def test_a_pid_without_integral_is_the_papers_servo(feedforward, reference):
    adapted = adapt_state_feedback(RIG, PidController(KP, np.zeros(M), KD),
                                   feedforward=feedforward)
    names = {adapted.get_input_port(i).get_name() for i in range(adapted.num_input_ports())}
    assert names == {"joint_reference", "drive_state"} | ({"desired_tension"} if feedforward
                                                          else set())
    for seed in range(3):
        inputs = _inputs(seed)
        tau, _ = _torque(adapted, inputs)
        expected, _ = _torque(reference(RIG, KP, KD), inputs)
        np.testing.assert_allclose(tau, expected, rtol=1e-12, atol=1e-9)


def test_the_integral_is_the_state_and_its_derivative_the_angle_error():
    ki = np.full(M, 40.0)
    adapted = adapt_state_feedback(RIG, PidController(KP, ki, KD))
    inputs = _inputs()
    tau0, context = _torque(adapted, inputs)
    assert context.num_continuous_states() == M
    m = M
    error = inputs["joint_reference"][:m] - inputs["drive_state"][:m]
    np.testing.assert_allclose(adapted.EvalTimeDerivatives(context).CopyToVector(), error,
                               rtol=1e-12)
    integral = np.linspace(-0.1, 0.1, M)
    context.SetContinuousState(integral)
    tau1 = adapted.GetOutputPort("torque").Eval(context)
    np.testing.assert_allclose(tau1 - tau0, ki * integral, rtol=1e-12, atol=1e-12)


def test_the_adapter_converts_to_autodiff_with_the_gains_as_its_gradient():
    adapted = adapt_state_feedback(RIG, PidController(KP, np.zeros(M), KD)).ToAutoDiffXd()
    context = adapted.CreateDefaultContext()
    inputs = _inputs()
    for name in ("joint_reference", "desired_tension"):  # constants: no derivatives
        adapted.GetInputPort(name).FixValue(context, [AutoDiffXd(v) for v in inputs[name]])
    adapted.GetInputPort("drive_state").FixValue(
        context, InitializeAutoDiff(inputs["drive_state"]).ravel())
    gradient = ExtractGradient(adapted.GetOutputPort("torque").Eval(context))
    np.testing.assert_allclose(gradient, np.hstack([-np.diag(KP), -np.diag(KD)]), atol=1e-12)


def test_a_controller_of_the_wrong_ports_is_refused_naming_the_port():
    with pytest.raises(ValueError, match=r"no input port 'estimated_state'.*estimated_state="):
        adapt_state_feedback(RIG, Gain(1.0, M))
    with pytest.raises(ValueError, match=r"input port 'estimated_state' .* has size 6; .*8 "
                                         r"drives, so it must have size 16"):
        adapt_state_feedback(RIG, PidController(np.ones(3), np.zeros(3), np.ones(3)))


def test_the_drake_pid_example_block_runs_in_the_closed_loop(clean_registry):
    import importlib.util
    import os

    path = os.path.join(os.path.dirname(__file__), "..", "..", "examples", "drake_pid.py")
    spec = importlib.util.spec_from_file_location("drake_pid_under_test", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    block = build_block("controller", module.DrakePidConfig(), RIG)
    assert block.GetOutputPort("torque").size() == M
    paper = cd.load_scenario(overrides=["duration=0.05"])
    pid = cd.load_scenario(overrides=["duration=0.05"])
    pid.controller = module.DrakePidConfig()
    a, b = cd.simulate(paper), cd.simulate(pid)
    np.testing.assert_allclose(b["aircraft_state"], a["aircraft_state"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(b["torque_command"], a["torque_command"], rtol=1e-7, atol=1e-7)
