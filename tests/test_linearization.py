"""linearize_closed_loop: the continuous closed loop at rest, against the nonlinear diagram and
against the seed rig's facts (docs/model.md §7, §11)."""

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RotationMatrix
from pydrake.systems.framework import LeafSystem
from pydrake.systems.primitives import LinearSystem, Linearize

import cdpr_drake as cd
from cdpr_drake.studies.analysis import linearize, linearize_closed_loop
from cdpr_drake.model.dynamics import mass_matrix
from cdpr_drake.model.kinematics import skew, wire_geometry
from cdpr_drake.model.stiffness import elastic_stiffness, geometric_stiffness
from cdpr_drake.systems.aircraft import rotation_from_quaternion
from cdpr_drake.systems.controller import PAPER_KD, PAPER_KP

WIND_OFF = "wind=!ConstantWind {force: [0, 0, 0], moment: [0, 0, 0]}"
MIN_TENSION = "tension.criterion=!MinTensionCriterion {}"
HOME = (np.array([0.0, 0.0, 0.42]), [0.0, 0.0, 0.0])


def _scenario(*overrides):
    return cd.load_scenario(overrides=[WIND_OFF, *overrides])


@pytest.fixture(scope="module")
def paper_loops():
    """Wind off, paper gains: (criterion, pose) -> LinearizedLoop at beta = pi/30 (the
    scenario's start) and at home."""
    loops = {}
    for name, extra in (("stiffness", []), ("min_tension", [MIN_TENSION])):
        scenario = _scenario(*extra)
        loops[name, "start"] = linearize_closed_loop(scenario)
        loops[name, "home"] = linearize_closed_loop(scenario, HOME)
    return loops


def _quaternion_product(a, b):
    w1, v1, w2, v2 = a[0], np.asarray(a[1:]), b[0], np.asarray(b[1:])
    return np.concatenate([[w1 * w2 - v1 @ v2], w1 * v2 + w2 * v1 + np.cross(v1, v2)])


def test_matches_central_differences_of_the_scenarios_own_diagram():
    """The scenario's diagram (sampled tension block and reference, held constant at rest by a
    constant trajectory), perturbed through the blocks' own setters, differentiated by central
    differences: the minimal-state A of linearize_closed_loop, and B = M(R)^-1 on the body's
    accelerations (the mass matrix of docs/model.md §4, checked against MultibodyPlant)."""
    scenario = _scenario("trajectory.beta_rate=0")
    loop = linearize_closed_loop(scenario)
    built = cd.build_diagram(scenario, log=False)
    ctx = built.diagram.CreateDefaultContext()
    built.set_initial_conditions(ctx)
    aircraft, drives = built.systems["aircraft"], built.systems["drives"]
    rig, m = built.rig, built.rig.num_wires
    x_air = aircraft.GetMyContextFromRoot(ctx).get_continuous_state_vector().CopyToVector()
    x_drv = drives.GetMyContextFromRoot(ctx).get_continuous_state_vector().CopyToVector()
    p0, R0 = x_air[:3], RotationMatrix(rotation_from_quaternion(x_air[3:7]))
    np.testing.assert_allclose(p0, loop.position, atol=1e-12)

    def rates(z):
        R = R0
        angle = np.linalg.norm(z[3:6])
        if angle > 0:
            R = RotationMatrix(AngleAxis(angle, z[3:6] / angle)).multiply(R0)
        aircraft.set_aircraft_state(ctx, p0 + z[:3], R, z[6:9], z[9:12])
        drives.set_drive_state(ctx, x_drv[:m] + z[12:12 + m], x_drv[m:2 * m] + z[12 + m:])
        fa = aircraft.EvalTimeDerivatives(aircraft.GetMyContextFromRoot(ctx)).CopyToVector()
        fd = drives.EvalTimeDerivatives(drives.GetMyContextFromRoot(ctx)).CopyToVector()
        q = aircraft.GetMyContextFromRoot(ctx).get_continuous_state_vector().CopyToVector()[3:7]
        omega = 2.0 * _quaternion_product(fa[3:7], q * [1, -1, -1, -1])[1:] / (q @ q)
        return np.concatenate([fa[:3], omega, fa[7:13], fd[:2 * m]])

    n = 12 + 2 * m
    steps = np.array([1e-7] * 6 + [1e-5] * 6 + [1e-6] * m + [1e-4] * m)
    A_fd = np.column_stack([(rates(h * e) - rates(-h * e)) / (2 * h)
                            for h, e in zip(steps, np.eye(n))])
    scale = np.abs(A_fd).max(axis=1, keepdims=True)
    # Central differences with these steps are good to ~1e-9 of each row's largest entry.
    np.testing.assert_allclose(loop.A / scale, A_fd / scale, atol=1e-7)
    # External wrench: only the body's accelerations, through the mass matrix about O'.
    B = np.zeros((n, 6))
    B[6:12] = np.linalg.inv(mass_matrix(rig, R0.matrix()))
    np.testing.assert_allclose(loop.B, B, rtol=1e-10, atol=1e-12 * np.abs(B).max())
    np.testing.assert_array_equal(loop.C[:, :6], np.eye(6))
    assert not loop.C[:, 6:].any() and not loop.D.any()


def test_state_is_minimal_and_named():
    loop = linearize_closed_loop(_scenario())
    m = loop.rig.num_wires
    assert loop.A.shape == (12 + 2 * m, 12 + 2 * m) and loop.B.shape == (12 + 2 * m, 6)
    assert loop.state_names[:6] == ("x", "y", "z", "roll", "pitch", "yaw")
    assert loop.state_names[12] == "drive w1 angle" and loop.state_names[-1] == "drive w8 rate"
    assert loop.output_names == ("x", "y", "z", "roll", "pitch", "yaw")
    # Neither the quaternion norm (-2 lambda_q = -20 1/s) nor the saturated times (0) are left.
    assert np.min(np.abs(loop.eigenvalues)) > 30.0
    assert np.min(np.abs(loop.eigenvalues + 20.0)) > 1.0
    # The loop opened at the torques closes back to A.
    np.testing.assert_allclose(loop.open_loop_A + loop.torque_B @ loop.servo_gain, loop.A,
                               atol=1e-9 * np.abs(loop.A).max())
    # The PD servo's gain on the state: -Kp on the motor angles, -Kd on the rates, nothing else.
    gain = loop.servo_gain
    np.testing.assert_allclose(np.diag(gain[:, 12:12 + m]), -np.array(PAPER_KP))
    np.testing.assert_allclose(np.diag(gain[:, 12 + m:]), -np.array(PAPER_KD))
    assert np.count_nonzero(gain) == 2 * m


def test_seed_rig_modes(paper_loops):
    """docs/model.md §11. Slowest decay -1.37 1/s (stiffness tensions) and -1.33 1/s (minimum
    tension), given to 3 digits: +-0.005. The two least-damped pairs at 1141-1143 and
    1353-1362 rad/s with damping ratio ~0.001 (< 0.0015), four more body pairs at 340-1040
    rad/s with damping ratio 0.003-0.04, and the drive-side modes real or damping >= 0.6."""
    expected = {"stiffness": -1.37, "min_tension": -1.33}
    for (criterion, pose), loop in paper_loops.items():
        if pose == "start":
            assert loop.slowest_decay == pytest.approx(expected[criterion], abs=0.005)
        body = [mode for mode in loop.modes if not mode.dominant.startswith("drive")]
        drive = [mode for mode in loop.modes if mode.dominant.startswith("drive")]
        assert len(body) == 6 and all(mode.is_oscillatory for mode in body)
        least = sorted(body, key=lambda mode: mode.damping_ratio)[:2]
        frequencies = sorted(mode.natural_frequency for mode in least)
        assert 1140.0 < frequencies[0] < 1144.0 and 1352.0 < frequencies[1] < 1363.0
        assert all(mode.damping_ratio < 0.0015 for mode in least)
        others = [mode for mode in body if mode not in least]
        assert all(340.0 < mode.natural_frequency < 1040.0 for mode in others)
        assert all(0.003 < mode.damping_ratio < 0.04 for mode in others)
        # The slowest decay is the least-damped body pair's.
        assert max(mode.eigenvalue.real for mode in least) == pytest.approx(loop.slowest_decay)
        assert all(mode.damping_ratio >= 0.6 for mode in drive)


def test_static_stiffness_is_the_servos_in_series_with_the_wires(paper_loops):
    """docs/model.md §7: the static gain of the linearisation is the series-spring model,
    derived independently: at rest rho t_i = rho T_d,i + Kp_i (theta_d,i - theta_i), so a
    tension change turns drive i by -rho_i dt_i / Kp_i; with dt_i = k_i dl_i + k'_i rho_i
    dtheta_i (k = EA / l0, k' = EA l / l0^2) each wire is a spring k_i / (1 + k'_i rho_i^2 /
    Kp_i), and K = sum k_s,i J_i J_i^T + K_g(t) - d W_g / dX (gravity's moment at C)."""
    for loop in paper_loops.values():
        rig = loop.rig
        geo = wire_geometry(rig, loop.position, loop.rotation)
        t = loop.wire_tension
        l0 = geo.lengths * rig.ea / (rig.ea + t)
        k, k_prime = rig.ea / l0, rig.ea * geo.lengths / l0 ** 2
        kp = np.array(PAPER_KP)
        series = k / (1.0 + k_prime * rig.r ** 2 / kp)
        gravity = np.zeros((6, 6))
        gravity[3:, 3:] = -skew(rig.mass * rig.gravity) @ skew(loop.rotation @ rig.com)
        K = elastic_stiffness(geo, series) + geometric_stiffness(geo, t) + gravity
        np.testing.assert_allclose(loop.static_stiffness(), K, rtol=1e-9,
                                   atol=1e-9 * np.abs(K).max())
    # The figures of docs/model.md §7 and §12 at beta = pi/30: 8.5 (stiffness) and 8.7
    # (minimum tension) kN m/rad against 23.6 reels locked; 1/(K^-1)_bb = 4387 N m/rad.
    start = paper_loops["stiffness", "start"]
    assert start.static_stiffness()[4, 4] == pytest.approx(8454, abs=1)
    assert paper_loops["min_tension", "start"].static_stiffness()[4, 4] == pytest.approx(8744,
                                                                                        abs=1)
    assert 1.0 / start.static_compliance()[4, 4] == pytest.approx(4387, abs=1)
    locked = cd.stiffness_matrix(start.rig, start.position, start.rotation, start.wire_tension)
    assert locked[4, 4] / start.static_stiffness()[4, 4] == pytest.approx(2.79, abs=0.01)
    # At the end of the ramp (beta = -pi/18): 9.35 and 9.61 kN m/rad.
    end = ([0.0, 0.0, 0.42], [0.0, -np.pi / 18, 0.0])
    for extra, expected, decay in (([], 9347, -1.33), ([MIN_TENSION], 9608, -1.30)):
        loop = linearize_closed_loop(_scenario(*extra), end)
        assert loop.static_stiffness()[4, 4] == pytest.approx(expected, abs=1)
        assert loop.slowest_decay == pytest.approx(decay, abs=0.005)     # docs/model.md §11


def test_the_wind_deflects_the_rest_point_and_newton_finds_it():
    """With the 30 m/s wind (not in the feed-forward, docs/model.md §9.3) the rest point is off
    the desired pose; there the scenario's own diagram is at rest (every rate vanishes but the
    drives' saturated times, which are not in the loop)."""
    scenario = cd.load_scenario(overrides=["trajectory.beta_rate=0"])
    loop = linearize_closed_loop(scenario)
    offset = loop.position - loop.desired_position
    assert 1e-6 < np.abs(offset).max() < 1e-3
    assert loop.slowest_decay == pytest.approx(-1.58, abs=0.005)   # aerodynamic damping, §11
    built = cd.build_diagram(scenario, log=False)
    ctx = built.diagram.CreateDefaultContext()
    built.set_initial_conditions(ctx)
    aircraft, drives = built.systems["aircraft"], built.systems["drives"]
    m = loop.rig.num_wires

    def largest_rate():
        fa = aircraft.EvalTimeDerivatives(aircraft.GetMyContextFromRoot(ctx)).CopyToVector()
        fd = drives.EvalTimeDerivatives(drives.GetMyContextFromRoot(ctx)).CopyToVector()
        return np.abs(np.concatenate([fa, fd[:2 * m]])).max()

    at_desired_pose = largest_rate()
    aircraft.set_aircraft_state(ctx, loop.position, loop.rotation)
    drives.set_drive_state(ctx, loop.drive_angles, np.zeros(m))
    assert at_desired_pose > 1.0 and largest_rate() < 1e-8 * at_desired_pose


def test_misuse_is_refused_with_the_fix():
    with pytest.raises(ValueError, match=r"servo_period = 0.001 s.*servo_spectral_radius"):
        linearize_closed_loop(_scenario("controller.servo_period=0.001"))
    with pytest.raises(ValueError, match=r"turbulence.std"):
        linearize_closed_loop(cd.load_scenario(overrides=["wind.turbulence.std=[1, 0, 1]"]))
    with pytest.raises(ValueError, match="no feasible tensions"):
        linearize_closed_loop(_scenario(), ([-0.29, 0.0, 0.6], [0.0, 0.0, 0.0]))
    with pytest.raises(ValueError, match="pose position"):
        linearize_closed_loop(_scenario(), ([0.0, 0.42], [0.0, 0.0, 0.0]))
    with pytest.raises(ValueError, match="not a rotation"):
        linearize_closed_loop(_scenario(), ([0.0, 0.0, 0.42], 2 * np.eye(3)))
    with pytest.raises(TypeError, match="Scenario"):
        linearize_closed_loop("paper_section6")


def test_a_block_without_autodiff_is_named(clean_registry):
    from dataclasses import dataclass

    @dataclass
    class FloatOnlyPdConfig:
        gain: float = 1.0

    class FloatOnlyPd(LeafSystem):
        def __init__(self, rig):
            super().__init__()
            m = rig.num_wires
            self._port = self.DeclareVectorInputPort("drive_state", 2 * m)
            self.DeclareVectorOutputPort("torque", m, self._calc)

        def _calc(self, context, output):
            x = self._port.Eval(context)
            output.SetFromVector(-x[:len(x) // 2])

    cd.register_block("controller", FloatOnlyPdConfig)(lambda config, rig: FloatOnlyPd(rig))
    scenario = cd.load_scenario(overrides=[WIND_OFF, "controller=!FloatOnlyPdConfig {}"])
    with pytest.raises(ValueError, match="does not convert to AutoDiffXd.*TemplateSystem"):
        linearize_closed_loop(scenario)


def test_linearize_guard_passes_what_drake_accepts():
    system = LinearSystem(-np.eye(2), np.ones((2, 1)), np.eye(2), np.zeros((2, 1)))
    ctx = system.CreateDefaultContext()
    system.get_input_port().FixValue(ctx, [0.0])
    ours, drakes = linearize(system, ctx), Linearize(system, ctx)
    np.testing.assert_array_equal(ours.A(), drakes.A())
    np.testing.assert_array_equal(ours.B(), drakes.B())


def test_misuse_raises_instead_of_aborting_the_process():
    """In a child process: our guard and linearize_closed_loop refuse the closed loop with
    discrete state (a Python error the child catches), while Drake's own Linearize on the
    same diagram kills the child with its C++ failure (the abort the guard prevents)."""
    script = textwrap.dedent("""
        import cdpr_drake as cd
        from cdpr_drake.studies.analysis import linearize, linearize_closed_loop
        from pydrake.systems.primitives import Linearize
        scenario = cd.load_scenario()
        built = cd.build_diagram(scenario, log=False)
        ctx = built.diagram.CreateDefaultContext()
        built.set_initial_conditions(ctx)
        for call in (lambda: linearize(built.diagram, ctx),
                     lambda: linearize_closed_loop(cd.load_scenario(
                         overrides=["controller.servo_period=0.001"]))):
            try:
                call()
            except ValueError as e:
                print("refused:", str(e)[:90], flush=True)
        Linearize(built.diagram, ctx)
        print("Drake's Linearize returned", flush=True)
    """)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=300, env={**os.environ, "PYTHONFAULTHANDLER": ""})
    assert done.stdout.count("refused:") == 2, done.stdout + done.stderr
    assert "discrete state" in done.stdout and "servo_period" in done.stdout
    assert "returned" not in done.stdout and done.returncode != 0
    assert "has_only_continuous_state" in done.stderr and "Traceback" not in done.stderr


def test_a_scenario_with_faults_is_refused_naming_faults_not_the_turbulence(capsys, tmp_path):
    from cdpr_drake.cli import main

    scenario = cd.load_scenario(overrides=["faults=[!WireBreak {wire: w1, time: 0}]"])
    with pytest.raises(ValueError) as info:
        linearize_closed_loop(scenario)
    message = str(info.value)
    assert ("faults [WireBreak w1 at 0 s] cannot be linearised" in message
            and "remove faults (--set faults=[])" in message and "turbulence" not in message)
    assert main(["linearize", "--set", "faults=[!WireBreak {wire: w1, time: 0}]",
                 "--output", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "cannot be linearised" in err and "turbulence" not in err


def test_the_command_accepts_a_sampled_servo_with_a_note(tmp_path, capsys):
    """What the README says: `cdpr-drake linearize` takes a sampled servo, says in one line
    that the modes are of the same servo continuous, and linearises that loop."""
    from cdpr_drake.cli import main

    assert main(["linearize", "--set", WIND_OFF, "--set", "controller.servo_period=0.001",
                 "--output", str(tmp_path)]) == 0
    printed = capsys.readouterr().out
    note = [line for line in printed.splitlines() if "servo_period = 0.001 s" in line]
    assert len(note) == 1 and "continuous" in note[0], printed
    assert "servo sampled at   1000 Hz: spectral radius" in printed
    with np.load(tmp_path / "linearization.npz") as arrays:
        A = arrays["A"]
    np.testing.assert_allclose(A, linearize_closed_loop(_scenario()).A, rtol=1e-12, atol=1e-9)
