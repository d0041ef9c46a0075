"""A user's controller block: a PID servo on the drive angles, with the Eq. 17 feed-forward.

This file is not part of the package. A scenario that lists it under ``plugins:`` (see
custom_controller.yaml) imports it, which registers ``MyPidConfig`` for the controller slot;
the scenario then selects the block with the tag ``controller: !MyPidConfig {...}``.

    tau = A theta_ddot_d + C theta_dot_d + r T_d                      (feed-forward, optional)
          + Kp e + Kd e_dot + Ki integral(e dt),   e = theta_d - theta

Ports (m drives), the controller slot's contract (cdpr_drake.model.registry): inputs
``joint_reference`` (3m) [theta_d, theta_dot_d, theta_ddot_d], ``drive_state`` (2m)
[theta, theta_dot], ``desired_tension`` (m, only with the feed-forward); output ``torque`` (m)
N m. The integral of e (m, rad s) is the block's continuous state; it starts at zero.
"""

from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import LeafSystem

import cdpr_drake as cd
from cdpr_drake.systems.controller import PAPER_KD, PAPER_KP


@dataclass
class MyPidConfig:
    """Gains per drive kp [N m/rad], kd [N m s/rad]; ki [N m/(rad s)] for every drive."""

    kp: list[float] = field(default_factory=lambda: list(PAPER_KP))
    kd: list[float] = field(default_factory=lambda: list(PAPER_KD))
    ki: float = 0.0
    feedforward: bool = True


class MyPidController(LeafSystem):
    """PID servo of the drive angles (see the module docstring).

    .. pydrake_system::

        name: MyPidController
        input_ports:
        - joint_reference
        - drive_state
        - desired_tension
        output_ports:
        - torque
    """

    def __init__(self, rig, config: MyPidConfig):
        super().__init__()
        m = rig.num_wires
        self._m = m
        self._kp = np.asarray(config.kp, float)
        self._kd = np.asarray(config.kd, float)
        self._ki = float(config.ki)
        if self._kp.shape != (m,) or self._kd.shape != (m,):
            raise ValueError(f"MyPidConfig: kp and kd need one gain per drive ({m}); got "
                             f"{len(config.kp)} and {len(config.kd)}")
        self._a, self._c, self._r = (np.asarray(v, float) for v in (rig.a, rig.c, rig.r))
        self._reference = self.DeclareVectorInputPort("joint_reference", 3 * m)
        self._drive = self.DeclareVectorInputPort("drive_state", 2 * m)
        self._tension = (self.DeclareVectorInputPort("desired_tension", m)
                         if config.feedforward else None)
        self._integral = self.DeclareContinuousState(m)
        prerequisites = {self._reference.ticket(), self._drive.ticket(),
                         self.all_state_ticket()}
        if self._tension is not None:
            prerequisites.add(self._tension.ticket())
        self.DeclareVectorOutputPort("torque", m, self._calc_torque,
                                     prerequisites_of_calc=prerequisites)

    def _error(self, context):
        m = self._m
        ref, x = self._reference.Eval(context), self._drive.Eval(context)
        return ref[:m] - x[:m], ref[m:2 * m] - x[m:], ref

    def _calc_torque(self, context, output):
        m = self._m
        e, e_dot, ref = self._error(context)
        integral = context.get_continuous_state_vector().CopyToVector()
        tau = self._kp * e + self._kd * e_dot + self._ki * integral
        if self._tension is not None:
            tau += (self._a * ref[2 * m:] + self._c * ref[m:2 * m]
                    + self._r * self._tension.Eval(context))
        output.SetFromVector(tau)

    def DoCalcTimeDerivatives(self, context, derivatives):
        derivatives.get_mutable_vector().SetFromVector(self._error(context)[0])


@cd.register_block("controller", MyPidConfig)
def build_my_pid(config: MyPidConfig, rig) -> MyPidController:
    return MyPidController(rig, config)
