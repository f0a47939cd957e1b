"""The geometry both vessel scenarios (crossing, canal) use for their metrics, on hand-made poses."""

import numpy as np

from biased_mppi.scenarios import canal, crossing, vessel_base


def test_poses_and_the_non_finite_cut():
    states = np.zeros((4, 12))
    states[:, 0] = [0, 1, 2, 3]
    states[:, 8] = 0.5  # vessel 1's heading
    pose = vessel_base.poses(states)
    assert pose.shape == (4, 2, 3) and pose[2, 0, 0] == 2 and pose[0, 1, 2] == 0.5
    assert vessel_base.finite_prefix(pose) == (True, 4)
    pose[2, 1, 1] = np.nan
    assert vessel_base.finite_prefix(pose) == (False, 2)
    pose[0, 0, 0] = np.inf
    assert vessel_base.finite_prefix(pose) == (False, 1)  # at least one instant is kept


def test_interpolation_hits_and_distances():
    pose = np.array([[[0.0, 0.0, 0.0], [3.0, 0.0, 0.0]], [[1.0, 0.0, 0.0], [2.0, 0.0, 0.0]]])
    fine = vessel_base.interpolate_poses(pose, 4)
    assert fine.shape == (5, 2, 3)
    np.testing.assert_allclose(fine[:, 0, 0], [0, 0.25, 0.5, 0.75, 1.0])
    # centres 1 m apart at the end: 0.90 m hulls bow to stern do not touch; 0.8 m apart they do
    assert not vessel_base.vessel_hits(fine).any()
    assert vessel_base.vessel_hits(np.array([[[0.0, 0, 0], [0.8, 0, 0]]])).all()
    assert abs(vessel_base.min_pair_distance(fine) - 1.0) < 1e-12
    assert abs(vessel_base.path_length(np.array([[0.0, 0], [3, 4], [3, 5]])) - 6.0) < 1e-12
    corners = vessel_base.hull_corners(np.array([0.0, 0.0, np.pi / 2]))
    np.testing.assert_allclose(np.abs(corners[:4]).max(axis=0), [0.225, 0.45], atol=1e-12)


def test_both_scenarios_measure_with_the_shared_geometry():
    # The crossing's and the canal's metrics call the shared functions (one definition of a collision).
    assert crossing.hulls_overlap is vessel_base.hulls_overlap
    assert canal.vessel_hits is vessel_base.vessel_hits and canal.hull_corners is vessel_base.hull_corners
