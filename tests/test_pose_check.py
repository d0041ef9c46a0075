"""cdpr_drake.scenario.pose_check on a trajectory block built here that has no desired_rpy output, so
that its attitude is read from the quaternion: the singular pose of a pitch through 90 deg is
found at its analytic time when a sample falls on it, and a pitch that stays below passes."""

import math

import numpy as np
from pydrake.systems.framework import LeafSystem

from cdpr_drake.scenario.pose_check import first_unholdable_pose
from cdpr_drake.model.rig import load_rig

RIG = load_rig()


class QuaternionPitch(LeafSystem):
    """Only ``desired_motion`` (19): the home position, pitch beta = rate t about y, at rest."""

    def __init__(self, rate):
        super().__init__()
        self._rate = rate
        self.DeclareVectorOutputPort("desired_motion", 19, self._calc)

    def _calc(self, context, output):
        beta = self._rate * context.get_time()
        motion = np.zeros(19)
        motion[:3] = RIG.home_position
        motion[3:7] = [math.cos(beta / 2), 0.0, math.sin(beta / 2), 0.0]
        output.SetFromVector(motion)


def test_a_pitch_of_90_deg_on_a_sample_is_found_at_its_time_from_the_quaternion():
    # beta = 0.5 t is pi/2 at t = pi s, the 10th sample of a pi/10 s period.
    found = first_unholdable_pose(QuaternionPitch(0.5), RIG, 0.0, 2 * math.pi, math.pi / 10)
    assert found is not None
    assert abs(found.time - math.pi) < 1e-12, found.time
    np.testing.assert_allclose(found.rpy, [0.0, math.pi / 2, 0.0], atol=1e-7)
    np.testing.assert_allclose(found.position, RIG.home_position)
    assert "rank < 6" in found.reason


def test_a_pitch_that_stays_below_90_deg_passes():
    assert first_unholdable_pose(QuaternionPitch(0.5), RIG, 0.0, 3.0, 0.3) is None
