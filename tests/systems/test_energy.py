"""AircraftPlant + ElasticWires + DriveUnits conserve mechanical energy.

With no aerodynamic load, no wire damping, no drive viscosity and the reels
held (torque = r t, so theta_dd = 0 while theta_dot = 0) the closed diagram is
conservative: kinetic energy of the body (about its CoG) + gravity potential
of the CoG + elastic energy sum EA / (2 l0) (l - l0)^2 of the taut wires +
drive kinetic energy must stay constant. Everything below is computed here by
hand from the rig data, not by the blocks under test.
"""

import time

import numpy as np
from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, MatrixGain

from cdpr_drake import load_rig
from cdpr_drake.systems.aircraft import AircraftPlant
from cdpr_drake.systems.drives import DriveUnits
from cdpr_drake.systems.wires import ElasticWires

M = 8


def _rot(k):
    k = np.asarray(k, float)
    a = np.linalg.norm(k)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]]) / a
    return np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * K @ K


def _quat_to_R(q):
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _lengths(rig, p, R):
    return np.linalg.norm(rig.pulleys - p - rig.attachments @ R.T, axis=1)


def _equilibrium_unstretched_lengths(rig):
    """l0 that make the home pose a static equilibrium with all wires near 200 N."""
    p, R = rig.home_position, np.eye(3)
    L = rig.pulleys - p - rig.attachments
    u = L / np.linalg.norm(L, axis=1)[:, None]
    J = np.vstack([u.T, np.cross(rig.attachments, u).T])
    W_g = np.r_[rig.mass * rig.gravity, np.cross(rig.com, rig.mass * rig.gravity)]
    t_p = -np.linalg.pinv(J) @ W_g
    N = np.linalg.svd(J)[2][6:].T
    t = t_p + N @ (N.T @ (200.0 - t_p))
    assert np.all(t > 100.0) and np.allclose(J @ t + W_g, 0.0, atol=1e-9)
    return _lengths(rig, p, R) * rig.ea / (rig.ea + t)


def _build(rig, l0_ref):
    builder = DiagramBuilder()
    plant = builder.AddSystem(AircraftPlant(rig))
    wires = builder.AddSystem(ElasticWires(rig, l0_ref))
    drives = builder.AddSystem(DriveUnits(rig))
    aero = builder.AddSystem(ConstantVectorSource(np.zeros(6)))
    hold = builder.AddSystem(MatrixGain(np.diag(rig.r)))   # torque = r t holds the reels
    builder.Connect(plant.GetOutputPort("state"), wires.GetInputPort("aircraft_state"))
    builder.Connect(drives.GetOutputPort("state"), wires.GetInputPort("drive_state"))
    builder.Connect(wires.GetOutputPort("wire_wrench"), plant.GetInputPort("wire_wrench"))
    builder.Connect(aero.get_output_port(), plant.GetInputPort("aero_wrench"))
    builder.Connect(wires.GetOutputPort("wire_tension"), drives.GetInputPort("wire_tension"))
    builder.Connect(wires.GetOutputPort("wire_tension"), hold.get_input_port())
    builder.Connect(hold.get_output_port(), drives.GetInputPort("torque"))
    return builder.Build(), plant, wires, drives


def test_closed_diagram_conserves_energy():
    rig = load_rig().replace(c=np.zeros(M), damping=np.zeros(M))
    l0_ref = _equilibrium_unstretched_lengths(rig)
    diagram, plant, wires, drives = _build(rig, l0_ref)
    c = np.asarray(rig.com)
    I_c = rig.inertia_origin - rig.mass * (c @ c * np.eye(3) - np.outer(c, c))

    sim = Simulator(diagram)
    root = sim.get_mutable_context()
    plant.set_aircraft_state(root, rig.home_position + [2e-5, -1e-5, 3e-5],
                             _rot([4e-4, -5e-4, 3e-4]), [0.01, 0.02, -0.01], [0.1, -0.2, 0.3])
    plant_ctx = plant.GetMyContextFromRoot(root)
    drive_ctx = drives.GetMyContextFromRoot(root)
    wire_ctx = wires.GetMyContextFromRoot(root)

    def energies():
        x = plant_ctx.get_continuous_state_vector().CopyToVector()
        p, R, v, w = x[:3], _quat_to_R(x[3:7]), x[7:10], x[10:13]
        theta, theta_dot = np.split(drives.GetOutputPort("state").Eval(drive_ctx), 2)
        r_c = R @ c
        v_c = v + np.cross(w, r_c)
        kinetic = 0.5 * rig.mass * v_c @ v_c + 0.5 * w @ (R @ I_c @ R.T) @ w
        gravity = -rig.mass * rig.gravity @ (p + r_c)
        l0 = l0_ref - rig.r * theta
        stretch = np.maximum(_lengths(rig, p, R) - l0, 0.0)
        elastic = np.sum(rig.ea / (2.0 * l0) * stretch**2)
        drive = 0.5 * np.sum(rig.a * theta_dot**2)
        return np.array([kinetic, gravity, elastic, drive]), theta

    ResetIntegratorFromFlags(sim, "runge_kutta5", 5e-5)
    integrator = sim.get_mutable_integrator()
    integrator.set_fixed_step_mode(True)
    sim.Initialize()
    e0, _ = energies()
    history = []
    start = time.perf_counter()
    for t in np.linspace(0.0, 0.5, 51)[1:]:
        sim.AdvanceTo(t)
        e, theta = energies()
        history.append(e)
        np.testing.assert_array_equal(theta, 0.0)   # the reels really are held
        np.testing.assert_array_equal(wires.GetOutputPort("slack").Eval(wire_ctx), 0.0)
    wall = time.perf_counter() - start
    history = np.array(history)
    kinetic = history[:, 0]
    # Energy really sloshes between kinetic, elastic and gravity terms ...
    assert kinetic.min() < 0.3 * kinetic.max()
    assert np.ptp(history[:, 2]) > 0.5 * kinetic.max()
    # ... while the total stays put, to 1e-6 of the energy that moves around.
    drift = np.abs(history.sum(axis=1) - e0.sum()).max()
    assert drift < 1e-6 * kinetic.max(), (drift, kinetic.max())
    n = integrator.get_num_derivative_evaluations()
    print(f"\n{n} derivative evaluations in {wall:.2f} s: {1e6 * wall / n:.0f} us each "
          f"(3-block diagram incl. simulator overhead); drift {drift / kinetic.max():.1e}")
