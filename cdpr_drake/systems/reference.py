"""Reference sources: the desired pose trajectory and the joint-space reference.

``desired_motion`` layout (19): [p_WO (3), quaternion w,x,y,z (4), V = [v_WO; w_WB] (6),
A = [a_WO; alpha_WB] (6)], world frame, true angular velocity.

``joint_reference`` layout (3m): [theta_d (m), theta_dot_d (m), theta_ddot_d (m)]
motor angles, rad; theta grows when the wire is reeled in.
"""

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RollPitchYaw, RotationMatrix
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer

from cdpr_drake.kinematics import inverse_kinematics
from cdpr_drake.systems.wires import home_wire_lengths

__all__ = ["DesiredTrajectorySource", "JointSpaceReference", "MOTION_SIZE", "unpack_motion"]

MOTION_SIZE = 19


def unpack_motion(x):
    """(p, R, V, A) from a ``desired_motion`` vector."""
    x = np.asarray(x)
    q = x[3:7]
    R = RotationMatrix(Quaternion(q / np.linalg.norm(q))).matrix()
    return x[:3], R, x[7:13], x[13:19]


class DesiredTrajectorySource(LeafSystem):
    """The desired pose trajectory as a function of time only.

    .. pydrake_system::

        name: DesiredTrajectorySource
        output_ports:
        - desired_motion
        - desired_rpy

    ``trajectory`` is any callable ``t -> PoseSample`` (see :mod:`cdpr_drake.trajectory`).
    ``desired_rpy`` (3) is roll, pitch, yaw [rad] for plotting.
    """

    def __init__(self, trajectory):
        super().__init__()
        self._trajectory = trajectory
        self.DeclareVectorOutputPort("desired_motion", MOTION_SIZE, self._calc_motion,
                                     prerequisites_of_calc={self.time_ticket()})
        self.DeclareVectorOutputPort("desired_rpy", 3, self._calc_rpy,
                                     prerequisites_of_calc={self.time_ticket()})

    @property
    def trajectory(self):
        return self._trajectory

    def _calc_motion(self, context, output):
        output.SetFromVector(self._trajectory(context.get_time()).motion_vector())

    def _calc_rpy(self, context, output):
        output.SetFromVector(self._trajectory(context.get_time()).rpy)


class JointSpaceReference(LeafSystem):
    """Inverse kinematics plus the elastic pre-stretch of Eq. 16: theta_d from l_d and T_d.

    With l0_ref the unstretched lengths at theta = 0 (default: home-pose lengths),
    the unstretched length that gives tension T_d at geometric length l_d is
    l0_d = l_d EA / (EA + T_d), so theta_d = (l0_ref - l0_d) / r. Rates use
    l_dot_d = -J^T V and l_ddot_d = -J^T A - J_dot^T V scaled by EA / (EA + T_d)
    (T_d is held between tension-optimiser samples, so its rate is taken as zero).

    .. pydrake_system::

        name: JointSpaceReference
        input_ports:
        - desired_motion
        - desired_tension
        output_ports:
        - joint_reference
        - desired_wire_length
    """

    def __init__(self, rig, unstretched_length_at_zero=None):
        super().__init__()
        self._rig = rig
        m = rig.num_wires
        l0_ref = home_wire_lengths(rig) if unstretched_length_at_zero is None else \
            np.asarray(unstretched_length_at_zero, float)
        if l0_ref.shape != (m,) or not np.all(np.isfinite(l0_ref)) or np.any(l0_ref <= 0):
            raise ValueError(f"unstretched_length_at_zero is {l0_ref.tolist()}; give {m} "
                             f"finite lengths > 0 [m] (the unstretched wire lengths at theta = 0, "
                             f"the same as the ElasticWires block's) or None for the home-pose "
                             f"lengths")
        self._l0_ref = l0_ref
        self._motion = self.DeclareVectorInputPort("desired_motion", MOTION_SIZE)
        self._tension = self.DeclareVectorInputPort("desired_tension", m)
        self._ik = self.DeclareCacheEntry(
            "wire_kinematics",
            ValueProducer(allocate=lambda: AbstractValue.Make(None), calc=self._calc_ik),
            prerequisites_of_calc={self._motion.ticket()})
        self.DeclareVectorOutputPort(
            "joint_reference", 3 * m, self._calc_joint_reference,
            prerequisites_of_calc={self._motion.ticket(), self._tension.ticket()})
        self.DeclareVectorOutputPort(
            "desired_wire_length", m, self._calc_lengths,
            prerequisites_of_calc={self._motion.ticket()})

    def _calc_ik(self, context, value):
        p, R, V, A = unpack_motion(self._motion.Eval(context))
        value.set_value(inverse_kinematics(self._rig, p, R, V, A))

    def _calc_joint_reference(self, context, output):
        ik = self._ik.Eval(context)
        T = self._tension.Eval(context)
        rig = self._rig
        scale = rig.ea / (rig.ea + T)
        theta = (self._l0_ref - ik.lengths * scale) / rig.r
        theta_dot = -ik.length_rates * scale / rig.r
        theta_ddot = -ik.length_accelerations * scale / rig.r
        output.SetFromVector(np.concatenate([theta, theta_dot, theta_ddot]))

    def _calc_lengths(self, context, output):
        output.SetFromVector(self._ik.Eval(context).lengths)
