"""The distance between wire segments: the formula against dense sampling, scalar and batch
alike, and the pose where two wires of the seed rig pass within a millimetre."""

import numpy as np
import pytest

from cdpr_drake.model import batch
from cdpr_drake.model.kinematics import (
    WIRE_CLEARANCE, segment_distances, wire_clearance, wire_geometry, wire_pairs)
from cdpr_drake.model.rig import load_rig
from cdpr_drake.studies.analysis import format_pose_analysis, pose_analysis

RIG = load_rig()
CLOSE_RPY = np.radians([20.0, 30.0, 125.0])  # w5 and w7 pass 0.27 mm apart (home position)


def _sampled_distance(a0, a1, b0, b1, n=2001):
    """Independent route: the closest of n x n sample points of the two segments."""
    s = np.linspace(0.0, 1.0, n)[:, None]
    P, Q = a0 + s * (a1 - a0), b0 + s * (b1 - b0)
    # |P - Q|^2 = |P|^2 + |Q|^2 - 2 P.Q, over all sample pairs.
    d2 = (P * P).sum(1)[:, None] + (Q * Q).sum(1)[None, :] - 2.0 * P @ Q.T
    return float(np.sqrt(max(d2.min(), 0.0)))


def _segment_cases():
    rng = np.random.default_rng(7)
    cases = [rng.normal(size=(4, 3)) for _ in range(40)]
    a0, a1 = np.zeros(3), np.array([1.0, 0.0, 0.0])
    cases += [
        np.array([a0, a1, [0.2, 1.0, 0.0], [0.7, 1.0, 0.0]]),        # parallel, overlapping
        np.array([a0, a1, [2.0, 0.5, 0.0], [3.0, 0.5, 0.0]]),        # parallel, end to end
        np.array([a0, a1, [0.5, -1.0, 0.3], [0.5, 1.0, 0.3]]),       # crossing at 0.3
        np.array([a0, a1, [1.5, -1.0, 0.0], [1.5, 1.0, 0.0]]),       # beyond an end
        np.array([a0, a1, [0.5, 0.0, 0.0], [0.5, 0.0, 1.0]]),        # touching (T shape)
    ]
    return cases


@pytest.mark.parametrize("k", range(45))
def test_segment_distance_is_the_closest_of_dense_samples(k):
    a0, a1, b0, b1 = _segment_cases()[k]
    exact = float(segment_distances(a0, a1, b0, b1))
    sampled = _sampled_distance(a0, a1, b0, b1)
    scale = max(np.linalg.norm(a1 - a0), np.linalg.norm(b1 - b0))
    # Sampling can only overshoot, by at most half a sample step of each segment.
    assert exact <= sampled + 1e-12
    assert sampled - exact <= scale / 2000 + 1e-9


def test_segment_distance_is_symmetric_and_vectorised():
    cases = np.array(_segment_cases())
    d = segment_distances(cases[:, 0], cases[:, 1], cases[:, 2], cases[:, 3])
    swapped = segment_distances(cases[:, 2], cases[:, 3], cases[:, 0], cases[:, 1])
    reversed_ = segment_distances(cases[:, 1], cases[:, 0], cases[:, 3], cases[:, 2])
    one_by_one = [float(segment_distances(*c)) for c in cases]
    assert np.allclose(d, swapped, atol=1e-12) and np.allclose(d, reversed_, atol=1e-12)
    assert np.allclose(d, one_by_one, atol=0)


def test_pairs_that_share_a_pulley_or_an_attachment_are_left_out():
    pairs = {tuple(p) for p in wire_pairs(RIG)}
    # w1, w2 share the pulley (0, 0, 0); w1, w3 share the tail attachment.
    assert (0, 1) not in pairs and (0, 2) not in pairs and (4, 6) in pairs
    assert len(pairs) == 18


def test_the_pose_where_w5_and_w7_nearly_touch_is_flagged_though_feasible():
    geo = wire_geometry(RIG, RIG.home_position, CLOSE_RPY)
    distance, pair = wire_clearance(RIG, geo)
    start = geo.position + geo.attachment_vectors
    end = start + geo.vectors
    assert pair == (4, 6)
    assert distance == pytest.approx(_sampled_distance(start[4], end[4], start[6], end[6]),
                                     abs=2e-4)
    assert distance < 1e-3 < WIRE_CLEARANCE
    a = batch.analyze_poses(RIG, [RIG.home_position] * 2, rpy=[CLOSE_RPY, np.zeros(3)])
    assert a.feasible.tolist() == [True, True]  # the tensions alone do not see it
    assert a.wire_clearance.distance[0] == pytest.approx(distance, rel=1e-12)
    assert a.wire_clearance.pair[0].tolist() == [4, 6]
    assert a.wire_clearance.touching().tolist() == [True, False]
    text = format_pose_analysis(pose_analysis(RIG, rpy=CLOSE_RPY), RIG.wire_names)
    assert "closest wires: w5 and w7, 0.274 mm apart: nearer than 5 mm" in text


def test_batch_clearance_matches_the_scalar_one_at_random_poses():
    rng = np.random.default_rng(3)
    p = RIG.home_position + rng.uniform(-0.05, 0.05, size=(30, 3))
    rpy = rng.uniform(-0.6, 0.6, size=(30, 3))
    got = batch.wire_clearance_batch(RIG, p, rpy=rpy, chunk=7)
    for n in range(30):
        distance, pair = wire_clearance(RIG, wire_geometry(RIG, p[n], rpy[n]))
        assert got.distance[n] == pytest.approx(distance, rel=1e-12)
        assert tuple(got.pair[n]) == pair
