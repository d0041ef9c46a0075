"""The tension problem formed in place (cdpr_drake.model.tension.problem and its compiled
kernel, numerics.tension_problem_rows): bit for bit the problem the step-by-step route forms
(inverse kinematics, tracked or SVD null space, Eq. 19 feed-forward and wind, Eq. 20 bounds
and margin, Eq. 19 particular solution, Eq. 21 lambda rows), its refusals, the buffers
reused; each library criterion's solve of the formed problem equals its solve of the
arrays; a plug-in criterion in the block is given new arrays at each sample."""

from dataclasses import dataclass

import numpy as np
import pytest

import cdpr_drake as cd
from cdpr_drake import load_rig
from cdpr_drake.model.dynamics import feedforward_wrench_of, inertia_constants
from cdpr_drake.model.kinematics import null_space_basis, trusted_inverse_kinematics
from cdpr_drake.model.tension import (
    MinTensionCriterion, PaperCriterion, PolygonCriterion, StiffnessCriterion, StiffnessLp,
    make_tension_solver, minimum_norm_tensions, tension_bounds)
from cdpr_drake.model.tension.problem import TensionProblemBuffers, tension_problem
from cdpr_drake.model.trajectory import PiecewisePolynomialPose
from cdpr_drake.scenario.scenario import TensionOptimizerConfig
from cdpr_drake.systems.reference import unpack_motion
from cdpr_drake.systems.tension_optimizer import TensionOptimizer

RIG = load_rig()
M, K = RIG.num_wires, RIG.num_redundant
MARGIN = 15.0
SWAY = PiecewisePolynomialPose(
    [0.0, 0.3, 0.6, 1.0],
    RIG.home_position + np.array([[0, 0, 0], [0.02, 0, 0.01], [-0.01, 0.005, -0.01],
                                  [0, 0, 0]]),
    [[0, np.pi / 30, 0], [0.03, 0.2, -0.02], [-0.02, -0.05, 0.03], [0, 0, 0]])
TIMES = np.linspace(0.0, 1.0, 21)


def _motions():
    return [np.asarray(SWAY(float(t)).motion_vector(), float) for t in TIMES]


def _step_by_step(motion, previous, wind):
    """The problem by the separate library calls, one quantity at a time."""
    p, R, V, A = unpack_motion(motion)
    ik = trusted_inverse_kinematics(RIG, p, R, V, A)
    N = null_space_basis(ik.geometry.J, previous)
    F = feedforward_wrench_of(inertia_constants(RIG), R, V, A, wind)
    eta, phi = tension_bounds(RIG, -ik.length_rates / RIG.r, -ik.length_accelerations / RIG.r)
    eta, phi = eta + MARGIN, phi - MARGIN
    T_bar = minimum_norm_tensions(ik.geometry, F)
    return ik.geometry, F, eta, phi, N, T_bar


@pytest.mark.parametrize("wind", [None, np.array([3.0, -1.0, 20.0, 0.5, -2.0, 0.3])])
def test_formed_problem_is_bit_for_bit_the_step_by_step_one(wind):
    buffers = TensionProblemBuffers(RIG, MARGIN)
    previous = None
    tracked = 0
    for motion in _motions():
        geometry, F, eta, phi, N, T_bar = _step_by_step(motion, previous, wind)
        problem = buffers.of_motion(motion, previous, wind)
        p, R, V, A = unpack_motion(motion)
        offline = tension_problem(RIG, p, R, V, A, bound_margin=MARGIN, wind=wind,
                                  previous_basis=previous)
        for formed in (problem, offline):
            for name in ("position", "rotation", "attachment_vectors", "vectors", "lengths",
                         "unit_vectors", "J"):
                assert np.array_equal(getattr(formed.geometry, name), getattr(geometry, name)), name
            for name, want in (("F", F), ("eta", eta), ("phi", phi), ("N", N),
                               ("T_bar", T_bar), ("lo", eta - T_bar), ("hi", phi - T_bar)):
                assert np.array_equal(getattr(formed, name), want), name
            assert formed.scale == max(1.0, np.abs(eta).max(), np.abs(phi).max(),
                                       np.abs(T_bar).max())
        assert np.array_equal(buffers.length_rates, trusted_inverse_kinematics(
            RIG, p, R, V, A).length_rates)
        tracked += previous is not None
        previous = N.copy()
    assert tracked == TIMES.size - 1
    # The margin moves both bounds inside, so that the shrunk bounds differ from Eq. 20's.
    assert np.all(problem.phi - problem.eta < RIG.t_max - RIG.t_min)


def test_buffers_are_reused_and_tension_problem_gives_new_arrays():
    buffers = TensionProblemBuffers(RIG, MARGIN)
    first, second = _motions()[3:5]
    a = buffers.of_motion(first)
    kept = a.N.copy()
    b = buffers.of_motion(second, kept)
    assert a is b and a.N is buffers.N and not np.array_equal(b.N, kept)
    p, R, V, A = unpack_motion(first)
    one = tension_problem(RIG, p, R, V, A)
    two = tension_problem(RIG, p, R, V, A)
    assert one.N is not two.N and one.geometry.J is not two.geometry.J
    assert np.array_equal(one.N, two.N)


def test_refused_poses_name_the_problem():
    buffers = TensionProblemBuffers(RIG)
    motion = _motions()[0]
    on_pulley = motion.copy()
    on_pulley[:3] = RIG.pulleys[2] - RIG.attachments[2]   # home R is the identity
    on_pulley[3:7] = [1.0, 0.0, 0.0, 0.0]
    with pytest.raises(ValueError, match=f"wire {RIG.wire_names[2]} has no direction"):
        buffers.of_motion(on_pulley)
    racing = motion.copy()
    racing[7:13] = 1e307
    with pytest.raises(ValueError, match="theta_dot_d has a non-finite entry"):
        buffers.of_motion(racing)
    with pytest.raises(ValueError, match=r"previous basis has shape \(8, 3\); expected \(8, 2\)"):
        tension_problem(RIG, *unpack_motion(motion), previous_basis=np.zeros((8, 3)))
    # A refusal leaves the buffers usable.
    assert np.all(np.isfinite(buffers.of_motion(motion).T_bar))


CRITERIA = {"stiffness": StiffnessCriterion(), "continuity": StiffnessCriterion(
    max_tension_step=5.0), "min_tension": MinTensionCriterion(), "paper": PaperCriterion(),
    "polygon": PolygonCriterion()}


def _same_result(a, b):
    for name in ("tensions", "lam"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    for name in ("feasible", "objective", "active_constraints", "solver", "violation",
                 "violated_wires", "continuity_epsilon", "continuity_relaxed", "message"):
        assert getattr(a, name) == getattr(b, name), name


@pytest.mark.parametrize("name", sorted(CRITERIA))
@pytest.mark.parametrize("margin", [MARGIN, 590.0])   # 590 N: no tensions meet the bounds
def test_solve_of_the_formed_problem_equals_the_solve_of_its_arrays(name, margin):
    solver = make_tension_solver(RIG, CRITERIA[name])
    buffers = TensionProblemBuffers(RIG, margin)
    previous_N = previous_T = None
    feasible = []
    for motion in _motions()[::4]:
        problem = buffers.of_motion(motion, previous_N)
        formed = solver._solve_formed(problem, previous_T)
        _same_result(formed, solver._solve_trusted(*problem.args(), previous_T))
        _same_result(formed, solver.solve(*problem.args(), previous_T))
        feasible.append(formed.feasible)
        previous_N, previous_T = problem.N.copy(), formed.tensions
    assert feasible == [margin == MARGIN] * len(feasible)


def test_a_solver_that_prepares_its_own_problem_is_given_the_arrays():
    class OwnPreparation(StiffnessLp):
        calls = 0

        def _prepare_valid(self, geometry, J, F, eta, phi, N, previous):
            OwnPreparation.calls += 1
            return super()._prepare_valid(geometry, J, F, eta, phi, N, previous)

    problem = TensionProblemBuffers(RIG, MARGIN).of_motion(_motions()[5])
    result = OwnPreparation(RIG)._solve_formed(problem)
    assert OwnPreparation.calls == 1
    _same_result(result, StiffnessLp(RIG)._solve_formed(problem))


def test_formed_problem_without_a_particular_solution_is_refused():
    problem = TensionProblemBuffers(RIG).of_motion(_motions()[5])
    problem.T_bar = None   # what forming gives when J J^T cannot be factored
    with pytest.raises(ValueError, match=r"J J\^T is singular"):
        StiffnessLp(RIG)._solve_formed(problem)


@dataclass
class KeepingCriterion:
    """A plug-in criterion that keeps every problem it is given."""


class _KeepingSolver:
    def __init__(self, rig):
        self.m = rig.num_wires
        self.inner = StiffnessLp(rig)
        self.kept = []

    def solve(self, geometry, F, eta, phi, N=None, previous_tensions=None):
        self.kept.append((geometry.J, F, eta, phi, N, np.array(N)))
        return self.inner.solve(geometry, F, eta, phi, N, previous_tensions)


def _three_samples_with(criterion, build_solver):
    """A tension block with the plug-in ``criterion`` (its solver from ``build_solver(rig)``),
    sampled at three times of the manoeuvre: the solver it sampled with."""
    cd.register_block("criterion", type(criterion))(lambda config, rig: build_solver(rig))
    opt = TensionOptimizer(RIG, TensionOptimizerConfig(criterion=criterion))
    ctx = opt.CreateDefaultContext()
    for t, motion in zip(TIMES[:3], _motions()[:3]):
        ctx.SetTime(t)
        opt.GetInputPort("desired_motion").FixValue(ctx, motion)
        opt.initialize_state(ctx)
    return opt._solvers.solver


def test_a_plugin_criterion_is_given_new_arrays_at_each_sample(clean_registry):
    kept = _three_samples_with(KeepingCriterion(), _KeepingSolver)._solver.kept
    assert len(kept) == 3
    for arrays in zip(*kept):
        assert len({id(a) for a in arrays}) == 3
    for *_, N, N_then in kept:
        assert np.array_equal(N, N_then)   # not overwritten by a later sample


@dataclass
class KeepingLpCriterion:
    """A plug-in criterion whose solver subclasses the library's LP and keeps its problems."""


class _KeepingLp(StiffnessLp):
    def __init__(self, rig):
        super().__init__(rig)
        self.kept = []

    def _optimize(self, prob, lo, hi):
        self.kept.append((prob.eta, prob.N, np.array(prob.N)))
        return super()._optimize(prob, lo, hi)


def test_a_plugin_subclass_of_a_library_solver_is_given_new_arrays_too(clean_registry):
    kept = _three_samples_with(KeepingLpCriterion(), _KeepingLp).kept
    assert len(kept) == 3
    assert len({id(eta) for eta, _, _ in kept}) == 3
    for _, N, N_then in kept:
        assert np.array_equal(N, N_then)
