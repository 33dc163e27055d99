"""The data types: frames, the batch container, the convention converter."""
import numpy as np
import pytest

from gpd.transforms import invert, make_T, random_rigid, rotation_about, transform_points
from gpd.types import Cloud, Grasps, HandGeometry, gpd_to_z_approach, z_approach_to_gpd


def _random_grasps(rng, m=7):
    T = np.stack([random_rigid(rng, 0.5) for _ in range(m)])
    return Grasps(T, rng.uniform(0, 0.08, m), rng.uniform(0, 1, m), rng.normal(size=(m, 3)),
                  rng.integers(-1, 3, m))


def test_random_rigid_is_a_rotation():
    rng = np.random.default_rng(1)
    for _ in range(20):
        R = random_rigid(rng)[:3, :3]
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.isclose(np.linalg.det(R), 1.0)


def test_invert_and_rotation_about():
    rng = np.random.default_rng(2)
    T = random_rigid(rng)
    assert np.allclose(invert(T) @ T, np.eye(4), atol=1e-12)
    R = rotation_about([0, 0, 1], np.pi / 2)
    assert np.allclose(R @ [1, 0, 0], [0, 1, 0], atol=1e-15)


def test_hand_boxes_match_geometry():
    hand = HandGeometry()
    boxes = hand.boxes()
    lo, hi = boxes["left_finger"]
    assert np.allclose(hi - lo, [hand.depth, hand.finger_width, hand.height])
    lo, hi = boxes["palm"]
    assert np.allclose(hi - lo, [hand.palm_depth, hand.outer_diameter, hand.height])
    assert np.isclose(hand.max_opening, 0.10)
    with pytest.raises(ValueError):
        HandGeometry(finger_width=-0.01)


def test_grasps_index_sort_transform_never_in_place():
    rng = np.random.default_rng(3)
    g = _random_grasps(rng)
    with pytest.raises(ValueError):
        g.width[0] = 1.0  # read-only
    sub = g[np.array([True, False, True, False, False, False, True])]
    assert len(sub) == 3 and np.array_equal(sub.width, g.width[[0, 2, 6]])
    assert np.array_equal(g[[4, 1]].T_cloud_hand, g.T_cloud_hand[[4, 1]])
    s = g.with_scores(np.array([0.2, np.nan, 0.9, 0.2, 0.5, np.nan, 0.1])).sorted_by_score()
    assert np.array_equal(s.score[:5], [0.9, 0.5, 0.2, 0.2, 0.1]) and np.all(np.isnan(s.score[5:]))
    assert np.isnan(g.with_scores(np.full(7, np.nan)).score).all() and not np.isnan(g.score).any()
    T = random_rigid(rng)
    moved = g.transformed(T, frame="world")
    assert moved.frame == "world" and g.frame == "cloud"
    assert np.allclose(moved.T_cloud_hand, T @ g.T_cloud_hand)
    assert np.allclose(moved.sample, transform_points(T, g.sample))
    assert np.allclose(moved.transformed(invert(T)).T_cloud_hand, g.T_cloud_hand)
    both = Grasps.concatenate([g, sub])
    assert len(both) == 10 and np.array_equal(both.antipodal[7:], sub.antipodal)
    assert len(Grasps.empty()) == 0


def test_pose_columns_are_named():
    R = rotation_about([1, 1, 0], 0.3)
    g = Grasps(make_T(R, [1, 2, 3])[None], [0.05], [np.nan], [[0, 0, 0]], [-1])
    assert np.allclose(g.approach[0], R[:, 0]) and np.allclose(g.binormal[0], R[:, 1])
    assert np.allclose(g.axis[0], R[:, 2]) and np.allclose(g.position[0], [1, 2, 3])


def test_z_approach_converter_round_trip():
    rng = np.random.default_rng(4)
    T = np.stack([random_rigid(rng) for _ in range(10)])
    Z = gpd_to_z_approach(T, approach_offset=0.06)
    assert np.allclose(Z[:, :3, 2], T[:, :3, 0])  # z = approach
    assert np.allclose(Z[:, :3, 1], T[:, :3, 1])  # y = closing direction
    assert np.allclose(np.linalg.det(Z[:, :3, :3]), 1.0)
    assert np.allclose(Z[:, :3, 3], T[:, :3, 3] + 0.06 * T[:, :3, 0])  # fingertip line
    assert np.allclose(z_approach_to_gpd(Z, approach_offset=0.06), T, atol=1e-12)
    # An analytic case: GPD hand approaching along -z (top-down), closing along x.
    T0 = np.eye(4)
    T0[:3, :3] = np.array([[0, 0, -1], [1, 0, 0], [0, -1, 0]], dtype=float).T  # a=-z, b=x, axis=-y
    Z0 = gpd_to_z_approach(T0)[0]
    assert Z0[:3, :3].tolist() == [[0, 1, 0], [1, 0, 0], [0, 0, -1]]  # x=+y, y=+x, z=-z


def test_cloud_merge_and_transform():
    a = Cloud.from_points(np.zeros((3, 3)), camera_position=(0, 0, 1))
    b = Cloud.from_points(np.ones((2, 3)), camera_position=(1, 0, 1))
    m = Cloud.merge([a, b])
    assert m.seen_by.tolist() == [[True, False]] * 3 + [[False, True]] * 2
    assert np.allclose(m.camera_positions, [[0, 0, 1], [1, 0, 1]])
    T = random_rigid(np.random.default_rng(5))
    mt = m.transformed(T)
    assert np.allclose(mt.camera_positions, transform_points(T, m.camera_positions))
    with pytest.raises(ValueError):
        Cloud(np.zeros((2, 3)), [[np.nan, 0, 0]], np.ones((2, 1), bool))
