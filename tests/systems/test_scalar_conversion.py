"""Every block converts to AutoDiffXd (and, where its formulas have no branch, Expression),
and the converted block computes the float block's values: the pattern of Drake's
bindings/pydrake/systems/test/custom_test.py (loop over scalar types, build a context by hand,
check outputs). The whole closed loop then converts too, and its AutoDiffXd Jacobian is the
central difference of the float derivatives."""

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.symbolic import Evaluate, Expression, Variable
from pydrake.systems.framework import LeafSystem_

import cdpr_drake as cd
from cdpr_drake.model.scalars import state_values_reader
from cdpr_drake.scenario.scenario import TensionOptimizerConfig
from cdpr_drake.systems.controller import PdController_, PdFeedforwardController_
from cdpr_drake.systems.reference import (
    DesiredTrajectorySource_, JointSpaceReference_, MOTION_SIZE)
from cdpr_drake.systems.tension_optimizer import TensionOptimizer_
from cdpr_drake.model.trajectory import PitchRamp

RIG = cd.load_rig()
M = RIG.num_wires
RNG = np.random.default_rng(11)


def _value(v):
    return float(v.value()) if isinstance(v, AutoDiffXd) else float(v)


def _fix(system, context, values):
    for name, value in values.items():
        system.GetInputPort(name).FixValue(context, value)


@pytest.mark.parametrize("template", [PdFeedforwardController_, PdController_])
@pytest.mark.parametrize("T", [float, AutoDiffXd, Expression])
def test_servos_compute_the_same_torque_in_every_scalar_type(template, T):
    inputs = {"joint_reference": RNG.normal(size=3 * M), "desired_tension": RNG.uniform(10, 900, M),
              "drive_state": RNG.normal(size=2 * M)}
    reference = template[float](RIG)
    expected = reference.GetOutputPort("torque").Eval(
        _fixed(reference, inputs))
    system = template[T](RIG)
    ctx = system.CreateDefaultContext()
    _fix(system, ctx, {k: np.array([T(v) for v in x], dtype=object) if T is not float else x
                       for k, x in inputs.items()})
    torque = system.GetOutputPort("torque").Eval(ctx)
    if T is Expression:
        torque = Evaluate(torque).ravel()
    np.testing.assert_allclose([_value(v) for v in torque], expected, rtol=1e-14)
    # The converted float block (ToScalarType round trip) is the same block.
    converted = reference.ToAutoDiffXd().ToScalarType[float]()
    np.testing.assert_allclose(converted.GetOutputPort("torque").Eval(_fixed(converted, inputs)),
                               expected, rtol=1e-15)


def _fixed(system, inputs):
    ctx = system.CreateDefaultContext()
    _fix(system, ctx, inputs)
    return ctx


def test_symbolic_servo_is_linear_in_its_inputs():
    system = PdFeedforwardController_[Expression](RIG)
    ctx = system.CreateDefaultContext()
    xs = {name: [Variable(f"{name}{i}") for i in range(n)]
          for name, n in (("joint_reference", 3 * M), ("desired_tension", M),
                          ("drive_state", 2 * M))}
    _fix(system, ctx, xs)
    torque = system.GetOutputPort("torque").Eval(ctx)
    assert all(e.is_polynomial() and e.Jacobian(xs["drive_state"]).shape == (2 * M,)
               for e in torque)
    # d tau_i / d theta_i = -Kp_i (the paper's gains).
    kp = [-float(torque[i].Differentiate(xs["drive_state"][i]).Evaluate()) for i in range(M)]
    np.testing.assert_allclose(kp, [10, 10, 5.5, 5.5, 5.5, 5.5, 5.5, 5.5])


@pytest.mark.parametrize("period", [0.0, 0.01])
def test_joint_reference_in_autodiff_equals_float_and_carries_derivatives(period):
    motion = PitchRamp(RIG.home_position)(0.7).motion_vector()
    tension = RNG.uniform(50, 900, M)
    floats = JointSpaceReference_[float](RIG, period=period)
    fctx = _fixed(floats, {"desired_motion": motion, "desired_tension": tension})
    floats.initialize_state(fctx)
    expected = floats.GetOutputPort("joint_reference").Eval(fctx)
    ad = floats.ToAutoDiffXd()
    actx = ad.CreateDefaultContext()
    actx.SetTimeStateAndParametersFrom(fctx)
    tension_ad = InitializeAutoDiff(tension).ravel()
    _fix(ad, actx, {"desired_motion": motion.astype(object), "desired_tension": tension_ad})
    ad.initialize_state(actx)
    out = ad.GetOutputPort("joint_reference").Eval(actx)
    np.testing.assert_allclose(ExtractValue(out).ravel(), expected, rtol=1e-14)
    # d theta_d,i / d T_i = l_i / (r_i (EA + T_i)) (from l0 = l EA / (EA + T)), zero across wires.
    lengths = floats.GetOutputPort("desired_wire_length").Eval(fctx)
    jac = ExtractGradient(out[:M])
    np.testing.assert_allclose(np.diag(jac), lengths * RIG.ea / (RIG.r * (RIG.ea + tension) ** 2),
                               rtol=1e-10)
    np.testing.assert_allclose(jac - np.diag(np.diag(jac)), 0.0, atol=1e-15)


def test_trajectory_source_and_tension_optimizer_convert():
    source = DesiredTrajectorySource_[float](PitchRamp(RIG.home_position))
    ad_source = source.ToAutoDiffXd()
    ctx = ad_source.CreateDefaultContext()
    ctx.SetTime(AutoDiffXd(1.5, [1.0]))
    np.testing.assert_allclose(
        ExtractValue(ad_source.GetOutputPort("desired_motion").Eval(ctx)).ravel(),
        PitchRamp(RIG.home_position).motion_vector(1.5), rtol=1e-15)
    optimizer = TensionOptimizer_[float](RIG, TensionOptimizerConfig(bound_margin=15.0))
    motion = PitchRamp(RIG.home_position)(0.3).motion_vector()
    fctx = _fixed(optimizer, {"desired_motion": motion})
    optimizer.initialize_state(fctx)
    ad_optimizer = optimizer.ToAutoDiffXd()
    actx = ad_optimizer.CreateDefaultContext()
    _fix(ad_optimizer, actx, {"desired_motion": InitializeAutoDiff(motion).ravel()})
    ad_optimizer.initialize_state(actx)
    out = ad_optimizer.GetOutputPort("desired_tension").Eval(actx)
    np.testing.assert_allclose(ExtractValue(out).ravel(),
                               optimizer.GetOutputPort("desired_tension").Eval(fctx), rtol=1e-12)
    assert ad_optimizer.config.bound_margin == 15.0


def test_the_closed_loop_converts_and_its_jacobian_is_the_finite_difference():
    scenario = cd.load_scenario()
    built = cd.build_diagram(scenario, log=False)
    diagram = built.diagram
    ctx = diagram.CreateDefaultContext()
    built.set_initial_conditions(ctx)
    x0 = ctx.get_continuous_state_vector().CopyToVector()
    ad = diagram.ToAutoDiffXd()
    actx = ad.CreateDefaultContext()
    actx.SetTimeStateAndParametersFrom(ctx)
    actx.SetContinuousState(InitializeAutoDiff(x0).ravel())
    derivative = ad.EvalTimeDerivatives(actx).CopyToVector()
    f0 = diagram.EvalTimeDerivatives(ctx).CopyToVector()
    np.testing.assert_allclose(ExtractValue(derivative).ravel(), f0, rtol=1e-13, atol=1e-12)

    def f(x):
        ctx.SetContinuousState(x)
        return diagram.EvalTimeDerivatives(ctx).CopyToVector().copy()

    scale = np.maximum(np.abs(x0), 1e-3)
    fd = np.column_stack([(f(x0 + 1e-7 * s * e) - f(x0 - 1e-7 * s * e)) / (2e-7 * s)
                          for s, e in zip(scale, np.eye(x0.size))])
    jac = ExtractGradient(derivative)
    np.testing.assert_allclose(jac, fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max())


def _in_two_threads(work):
    """``work(0)`` and ``work(1)`` in two threads at once, switching as often as CPython can."""
    import sys
    import threading

    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)
    try:
        threads = [threading.Thread(target=work, args=(k,)) for k in range(2)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        sys.setswitchinterval(interval)


def test_one_block_evaluated_from_two_threads_gives_each_context_its_own_values():
    """A System may be evaluated from several threads with different contexts: the blocks'
    formula buffers are per thread, so no evaluation sees another's numbers."""
    from cdpr_drake.systems.aircraft import aircraft_state_vector
    from cdpr_drake.systems.wires import ElasticWires

    wires = ElasticWires(RIG)
    contexts, expected = [], []
    for k in range(2):
        ctx = wires.CreateDefaultContext()
        x = aircraft_state_vector(RIG.home_position + 0.002 * k, [0.0, 0.05 * k, 0.0])
        wires.GetInputPort("aircraft_state").FixValue(ctx, x)
        wires.GetInputPort("drive_state").FixValue(ctx, np.r_[np.full(M, 1e-3 * (k + 1)),
                                                              np.zeros(M)])
        contexts.append(ctx)
        expected.append(wires.GetOutputPort("wire_tension").Eval(ctx).copy())
    assert np.abs(expected[0] - expected[1]).max() > 1.0
    port = wires.GetOutputPort("wire_tension")
    drive_inputs = [np.r_[np.full(M, 1e-3 * (k + 1)), np.zeros(M)] for k in range(2)]
    wrong = [0, 0]

    def work(k):
        for _ in range(20000):
            # A fresh input value invalidates the cache: every Eval runs the formula.
            wires.GetInputPort("drive_state").FixValue(contexts[k], drive_inputs[k])
            if not np.array_equal(port.Eval(contexts[k]), expected[k]):
                wrong[k] += 1

    _in_two_threads(work)
    assert wrong == [0, 0]


@pytest.mark.parametrize("criterion", ["stiffness", "polygon"])
def test_the_tension_block_sampled_from_two_threads_gives_each_context_its_own_values(
        criterion, monkeypatch):
    """The tension block solves each thread's samples with its own solver and problem buffers:
    a thread switch between forming a problem and solving it (forced here) changes nothing."""
    import time

    from cdpr_drake.model.tension.criteria import PolygonCriterion, StiffnessCriterion
    from cdpr_drake.model.tension.problem import TensionProblemBuffers
    from cdpr_drake.model.trajectory import PitchRamp
    from cdpr_drake.scenario.scenario import TensionOptimizerConfig
    from cdpr_drake.systems.tension_optimizer import TensionOptimizer

    chosen = StiffnessCriterion() if criterion == "stiffness" else PolygonCriterion()
    block = TensionOptimizer(RIG, TensionOptimizerConfig(criterion=chosen))
    ramp = PitchRamp(RIG.home_position)
    contexts, expected = [], []
    for k in range(2):
        ctx = block.CreateDefaultContext()
        ctx.SetTime(0.5 + 1.5 * k)
        block.GetInputPort("desired_motion").FixValue(ctx, ramp.motion_vector(ctx.get_time()))
        contexts.append(ctx)
        state = ctx.get_discrete_state().Clone()
        block._update(ctx, state)
        expected.append([state.get_vector(i).CopyToVector() for i in range(state.num_groups())])
    assert np.abs(expected[0][0] - expected[1][0]).max() > 1.0
    form = TensionProblemBuffers.of_motion

    def form_then_switch(self, *args, **kwargs):
        problem = form(self, *args, **kwargs)
        time.sleep(0)   # let the other thread run between forming and solving
        return problem

    monkeypatch.setattr(TensionProblemBuffers, "of_motion", form_then_switch)
    wrong = [0, 0]

    def work(k):
        for _ in range(400):
            state = contexts[k].get_discrete_state().Clone()
            block._update(contexts[k], state)
            if not all(np.array_equal(state.get_vector(i).CopyToVector(), e)
                       for i, e in enumerate(expected[k])):
                wrong[k] += 1

    _in_two_threads(work)
    assert wrong == [0, 0]


@pytest.mark.parametrize("T", [float, AutoDiffXd])
def test_state_values_reader_views_float_state_and_reads_autodiff_values(T):
    system = LeafSystem_[T]()
    group = system.DeclareDiscreteState(np.array([1.0, 2.0, 3.0]))
    context = system.CreateDefaultContext()
    read = state_values_reader(T)
    values = read(context.get_discrete_state(), group)
    assert values.dtype == np.float64 and values.tolist() == [1.0, 2.0, 3.0]
    context.get_mutable_discrete_state().set_value(group, np.array([4.0, 5.0, 6.0]))
    # float: a read-only view of the context's values; AutoDiffXd: the values, copied.
    assert values.tolist() == ([4.0, 5.0, 6.0] if T is float else [1.0, 2.0, 3.0])
    assert not values.flags.writeable or T is not float
