"""Step 6: pruning, ranking, clustering and the top k, on hand-made grasps with exact answers."""
import dataclasses
import math

import numpy as np
import pytest
import trimesh
import yaml

from gpd.config import Config, SelectionConfig
from gpd.errors import GpdInputError
from gpd.selection import (approach_ok, cluster, collision_free, select_grasps, up_direction, utility,
                           width_ok)
from gpd.transforms import make_T, rotation_about
from gpd.types import Cloud, Grasps, HandGeometry

HAND = HandGeometry()  # outer diameter 0.12, finger width 0.01, depth 0.06, height 0.02, palm 0.02
UP = np.array([0.0, 0.0, 1.0])
# A frame rotated 90 deg about y (and moved, which must not matter for directions): its x axis is
# the cloud's -z, so "approach along +x in that frame" means "approach straight down".
R_Y90 = rotation_about([0, 1, 0], np.pi / 2)
T_CLOUD_FRAME = make_T(R_Y90, [0.3, -0.2, 0.5])


def pose(approach, binormal, position=(0.0, 0.0, 0.0)):
    """A hand pose from its approach and closing direction (the axis is approach x binormal)."""
    a = np.asarray(approach, float) / np.linalg.norm(approach)
    b = np.asarray(binormal, float) / np.linalg.norm(binormal)
    assert abs(a @ b) < 1e-12
    return make_T(np.column_stack([a, b, np.cross(a, b)]), position)


def batch(poses, width=None, score=None, sample=None):
    T = np.stack(poses)
    m = len(T)
    return Grasps(T, np.full(m, 0.04) if width is None else width, np.full(m, 0.5) if score is None else score,
                  T[:, :3, 3] if sample is None else sample, np.full(m, 2, np.int8))


def cloud_above(points=((0.0, 0.0, 0.0),), camera=(0.0, 0.0, 1.0)):
    return Cloud.from_points(np.asarray(points, float), camera_position=camera)


def down_pose(position=(0.0, 0.0, 0.0)):
    return pose([0, 0, -1], [1, 0, 0], position)


def tilted_from_down(deg, position=(0.0, 0.0, 0.0)):
    """Approach ``deg`` degrees from -z, tilted towards +x; closing along y."""
    t = math.radians(deg)
    return pose([math.sin(t), 0, -math.cos(t)], [0, 1, 0], position)


# ---------------------------------------------------------------------------------------- width


def test_width_pruning_explicit_limits_and_default_max_opening():
    g = batch([np.eye(4)] * 5, width=np.array([0.01, 0.03, 0.07, 0.095, 0.11]))
    assert width_ok(g, HAND, 0.02, 0.08).tolist() == [False, True, True, False, False]
    assert width_ok(g, HAND).tolist() == [True, True, True, True, False]  # max = max_opening 0.10
    # both limits are inclusive, and the default maximum is exactly hand.max_opening
    edge = batch([np.eye(4)] * 4, width=np.array([0.02, 0.08, HAND.max_opening, HAND.max_opening + 1e-9]))
    assert width_ok(edge, HAND, 0.02, 0.08).tolist() == [True, True, False, False]
    assert width_ok(edge, HAND).tolist() == [True, True, True, False]
    small = HandGeometry(outer_diameter=0.08)  # max opening 0.06
    assert width_ok(g, small).tolist() == [True, True, False, False, False]


def test_width_pruning_in_select_grasps():
    g = batch([down_pose((0.5 * i, 0, 0)) for i in range(5)], width=np.array([0.01, 0.03, 0.07, 0.095, 0.11]),
              score=np.array([0.1, 0.2, 0.3, 0.4, 0.5]))
    sel = select_grasps(g, cloud_above(), HAND, SelectionConfig(min_width=0.02, max_width=0.08))
    assert sel.grasps.width.tolist() == [0.07, 0.03]
    sel = select_grasps(g, cloud_above(), HAND, SelectionConfig())
    assert sel.grasps.width.tolist() == [0.095, 0.07, 0.03, 0.01]
    assert sel.counts["width"] == 4


# ------------------------------------------------------------------------------------ collision


def two_side_hands():
    """Hand 0 at the origin, approach +x, closing +y: right finger x [0, .06], y [.05, .06], z [-.01, .01].
    Hands 1 and 2 are the same hand half a metre away on either side."""
    return batch([pose([1, 0, 0], [0, 1, 0], (0, y, 0)) for y in (0.0, 0.5, -0.5)])


def test_obstacle_through_one_finger_drops_only_that_hand():
    g = two_side_hands()
    post = trimesh.creation.box(extents=(0.01, 0.01, 0.05))
    post.apply_translation([0.03, 0.055, 0.0])  # a thin post through hand 0's right finger
    assert collision_free(g, HAND, obstacles=[post]).tolist() == [False, True, True]
    # the object between the fingers (closing region) is no collision
    inside = trimesh.creation.box(extents=(0.02, 0.02, 0.05))
    inside.apply_translation([0.03, 0.0, 0.0])
    assert collision_free(g, HAND, obstacles=[inside]).tolist() == [True, True, True]
    sel = select_grasps(g, cloud_above(), HAND, SelectionConfig(), obstacles=[post])
    assert sel.counts["collision"] == 2
    assert np.allclose(sel.grasps.position[:, 1], [0.5, -0.5])


def test_collision_margin_with_a_point_5mm_outside_a_finger():
    g = two_side_hands()
    pts = np.array([[0.03, 0.065, 0.0]])  # 5 mm beyond the right finger's outer face y = 0.06
    assert collision_free(g, HAND, pts, margin=0.01).tolist() == [False, True, True]
    assert collision_free(g, HAND, pts, margin=0.004).tolist() == [True, True, True]
    assert collision_free(g, HAND, pts, margin=0.0).tolist() == [True, True, True]
    cloud = cloud_above(pts)
    assert select_grasps(g, cloud, HAND, SelectionConfig(collision_margin=0.01)).counts["collision"] == 2
    assert select_grasps(g, cloud, HAND, SelectionConfig(collision_margin=0.0)).counts["collision"] == 3
    # documented: margin 0 skips the cloud check altogether (the search keeps hands off the cloud),
    # so even a point inside a finger does not drop the hand then
    in_finger = np.array([[0.03, 0.055, 0.0]])
    assert collision_free(g, HAND, in_finger, margin=0.0).tolist() == [True, True, True]
    assert collision_free(g, HAND, in_finger, margin=1e-4).tolist() == [False, True, True]
    assert collision_free(g, HAND, None, margin=0.01).tolist() == [True, True, True]


# ---------------------------------------------------------------------------------- approach cone


def cone_batch():
    # -z, +z, +x, 29 deg from -z, exactly 30 deg from -z, 31 deg from -z
    return batch([down_pose(), pose([0, 0, 1], [1, 0, 0]), pose([1, 0, 0], [0, 1, 0]),
                  tilted_from_down(29), tilted_from_down(30), tilted_from_down(31)])


def test_approach_cone_exact_set_with_inclusive_boundary():
    g = cone_batch()
    keep = [True, False, False, True, True, False]
    assert approach_ok(g, (0, 0, -1), math.radians(30)).tolist() == keep
    assert approach_ok(g, (0, 0, -7), math.radians(30)).tolist() == keep  # direction need not be unit
    assert approach_ok(g, (0, 0, -1), math.radians(29)).tolist() == [True, False, False, True, False, False]
    assert approach_ok(g, (0, 0, -1), math.radians(90)).tolist() == [True, False, True, True, True, True]
    assert approach_ok(g, (0, 0, -1), math.pi).tolist() == [True] * 6


def test_approach_cone_in_another_frame_gives_the_same_set():
    g = cone_batch()
    assert np.allclose(R_Y90 @ [1, 0, 0], [0, 0, -1])
    keep = [True, False, False, True, True, False]
    assert approach_ok(g, (1, 0, 0), math.radians(30), T_CLOUD_FRAME).tolist() == keep
    # through the config: T_cloud_frame as 16 row-major numbers
    cfg = SelectionConfig(approach_direction=(1, 0, 0), approach_max_angle_deg=30,
                          T_cloud_frame=tuple(T_CLOUD_FRAME.ravel()))
    sel = select_grasps(g.with_scores(np.array([0.9, 0.8, 0.7, 0.6, 0.5, 0.4])), cloud_above(), HAND, cfg)
    assert sel.counts["approach"] == 3
    assert sel.grasps.score.tolist() == [0.9, 0.6, 0.5]
    same = SelectionConfig(approach_direction=(0, 0, -1), approach_max_angle_deg=30)
    assert select_grasps(g, cloud_above(), HAND, same).counts["approach"] == 3


# ---------------------------------------------------------------------------------- up direction


def test_explicit_up_wins():
    cloud = cloud_above([[0, 0, 0.1], [0, 0, 0.2]], camera=(0, 0, -1))
    assert np.allclose(up_direction(cloud, np.array([0, 0, 1.0, 0]), up=(0, 2, 0)), [0, 1, 0])
    assert np.allclose(up_direction(cloud, None, up=(3, 0, 4)), [0.6, 0, 0.8])


def test_table_normal_is_signed_towards_the_cameras():
    pts = [[0, 0, 0.0], [0.1, 0, 0.0], [0, 0.1, 0.05]]
    above, below = cloud_above(pts, camera=(0, 0, 1)), cloud_above(pts, camera=(0, 0, -1))
    for plane in (np.array([0, 0, 1.0, 0]), np.array([0, 0, -1.0, 0])):
        assert np.allclose(up_direction(above, plane), [0, 0, 1])
        assert np.allclose(up_direction(below, plane), [0, 0, -1])
    # a tilted table, normal (0, 0.6, 0.8) or its opposite; camera on its + side
    for s in (1, -1):
        plane = s * np.array([0, 0.6, 0.8, 0])
        assert np.allclose(up_direction(above, plane), [0, 0.6, 0.8])


def test_table_normal_sign_with_a_low_side_camera():
    # table z = 0, a tall object up to 0.3 m, the camera beside it 5 cm above the table: the camera
    # is on the +z side of the plane, so up is +z; the cloud's centroid (z 0.15) lies above the camera.
    pts = [[0, 0, z] for z in np.linspace(0, 0.3, 7)]
    cloud = cloud_above(pts, camera=(1.0, 0, 0.05))
    assert np.allclose(up_direction(cloud, np.array([0, 0, 1.0, 0])), [0, 0, 1])


def test_no_plane_up_points_from_centroid_to_mean_camera():
    pts = np.array([[0.0, 0.2, 0.2], [0.2, 0.2, 0.4]])  # centroid (0.1, 0.2, 0.3)
    cams = np.array([[0.9, 0.2, 0.7], [-0.1, 0.2, 0.7]])  # mean (0.4, 0.2, 0.7)
    cloud = Cloud(pts, cams, np.ones((2, 2), bool))
    assert np.allclose(up_direction(cloud), [0.6, 0.0, 0.8])  # (0.3, 0, 0.4) normalised


# ------------------------------------------------------------------------------------ utility


def test_height_term_is_min_max_scaled():
    # equal scores, sample heights 0.25, 0.5, 0 -> height terms 0.5, 1, 0
    g = batch([down_pose((i, 0, 0)) for i in range(3)], sample=np.array([[0, 0, 0.25], [0, 0, 0.5], [0, 0, 0]]))
    u = utility(g, UP, SelectionConfig(score_weight=0.0, height_weight=2.0))
    assert u.tolist() == [1.0, 2.0, 0.0]
    u = utility(g, UP, SelectionConfig(height_weight=2.0))  # plus the equal score 0.5
    assert u.tolist() == [1.5, 2.5, 0.5]
    sel = select_grasps(g, cloud_above(camera=(0, 0, 5)), HAND, SelectionConfig(height_weight=2.0))
    assert sel.grasps.sample[:, 2].tolist() == [0.5, 0.25, 0.0]
    assert sel.utility.tolist() == [2.5, 1.5, 0.5]
    # the height is along up: with up = -z the lowest sample comes first
    sel = select_grasps(g, cloud_above(), HAND, SelectionConfig(height_weight=2.0, up_direction=(0, 0, -1)))
    assert sel.grasps.sample[:, 2].tolist() == [0.0, 0.25, 0.5]


def test_top_term():
    g = batch([down_pose(), pose([1, 0, 0], [0, 1, 0]), pose([0, 0, 1], [1, 0, 0])])
    assert utility(g, UP, SelectionConfig(score_weight=0.0, top_weight=1.0)).tolist() == [1.0, 0.5, 0.0]
    assert utility(g, UP, SelectionConfig(score_weight=0.0, top_weight=0.5)).tolist() == [0.5, 0.25, 0.0]


def test_distance_term_nearest_first():
    here = (1.0, 1.0, 1.0)
    pos = [(1.1, 1.0, 1.0), (1.0, 1.3, 1.0), (1.0, 1.0, 0.8)]  # distances 0.1, 0.3, 0.2
    g = batch([down_pose(p) for p in pos], sample=np.zeros((3, 3)))
    cfg = SelectionConfig(distance_weight=1.0, current_position=here)
    assert utility(g, UP, cfg) == pytest.approx([0.5 - 1 / 3, 0.5 - 1.0, 0.5 - 2 / 3], abs=1e-12)
    sel = select_grasps(g, cloud_above(), HAND, cfg)
    assert np.allclose(sel.grasps.position, [pos[0], pos[2], pos[1]])
    # a distance weight without a current position is refused
    with pytest.raises(GpdInputError, match="current_position"):  # a weight with nothing to measure from
        SelectionConfig(distance_weight=1.0)


def test_score_weight_alone_is_the_score_order():
    s = np.array([0.2, 0.9, 0.5, 0.7])
    g = batch([down_pose((i, 0, 0)) for i in range(4)], score=s)
    assert utility(g, UP, SelectionConfig()).tolist() == s.tolist()
    assert utility(g, UP, SelectionConfig(score_weight=3.0)).tolist() == (3 * s).tolist()
    assert utility(g, UP, SelectionConfig(), score=np.array([1.0, 0, 0, 0])).tolist() == [1.0, 0, 0, 0]
    sel = select_grasps(g, cloud_above(), HAND, SelectionConfig())
    assert sel.grasps.score.tolist() == [0.9, 0.7, 0.5, 0.2]
    assert sel.utility.tolist() == [0.9, 0.7, 0.5, 0.2]
    assert sel.cluster_size.tolist() == [1, 1, 1, 1]


def test_combined_weights_are_the_hand_computed_sum():
    g = batch([down_pose((0.1, 0, 0)), pose([1, 0, 0], [0, 1, 0], (0, 0.4, 0)), pose([0, 0, 1], [1, 0, 0], (0, 0, 0.2))],
              score=np.array([0.8, 0.6, 0.4]), sample=np.array([[0, 0, 0.0], [0, 0, 0.5], [0, 0, 0.25]]))
    cfg = SelectionConfig(score_weight=2.0, height_weight=1.0, top_weight=0.5, distance_weight=0.25,
                          current_position=(0, 0, 0), up_direction=(0, 0, 1))
    # score 2*(.8, .6, .4) + height (0, 1, .5) + top .5*(1, .5, 0) - distance .25*(.1, .4, .2)/.4
    expected = [1.6 + 0.0 + 0.5 - 0.0625, 1.2 + 1.0 + 0.25 - 0.25, 0.8 + 0.5 + 0.0 - 0.125]
    assert utility(g, UP, cfg) == pytest.approx(expected, abs=1e-12)
    sel = select_grasps(g, cloud_above(), HAND, cfg)
    assert sel.grasps.score.tolist() == [0.6, 0.8, 0.4]
    assert sel.utility == pytest.approx([2.2, 2.0375, 1.175], abs=1e-12)


# ---------------------------------------------------------------------------------- clustering

X, Y = [1.0, 0, 0], [0, 1.0, 0]


def cluster_batch():
    """Eight hands, approach +x; axis +z unless said otherwise.

    0: z +1 cm, 0.80 | 1: axis flipped (-z), z +1.5 cm, 0.75 | 2: axis 20 deg off, origin, 0.85
    3: origin, 0.90 (best) | 4: 1 cm orthogonal (y), 0.50 | 5: z +2 cm, 0.70
    6: 3 mm orthogonal (y), 0.60 | 7: z +6 cm (beyond cluster_distance), 0.30
    """
    twenty = make_T(rotation_about(X, math.radians(20)), [0, 0, 0])
    poses = [pose(X, Y, (0, 0, 0.01)), pose(X, [0, -1, 0], (0, 0, 0.015)), twenty, pose(X, Y),
             pose(X, Y, (0, 0.01, 0)), pose(X, Y, (0, 0, 0.02)), pose(X, Y, (0, 0.003, 0)), pose(X, Y, (0, 0, 0.06))]
    return batch(poses, score=np.array([0.8, 0.75, 0.85, 0.9, 0.5, 0.7, 0.6, 0.3]))


Z = 1.645
BOUND_BIG = 0.75 - Z * math.sqrt(0.75 * 0.25 / 5)  # members 3, 0, 1, 5, 6: mean 3.75 / 5 = 0.75
BOUND_TILT = 0.85 - Z * math.sqrt(0.85 * 0.15)
BOUND_ORTHO = 0.5 - Z * 0.5
BOUND_FAR = 0.3 - Z * math.sqrt(0.3 * 0.7)


def test_cluster_memberships_sizes_and_bounds():
    g = cluster_batch()
    assert np.allclose(g.axis[1], [0, 0, -1]) and np.isclose(g.axis[2] @ [0, 0, 1], math.cos(math.radians(20)))
    reps, size, bound = cluster(g, SelectionConfig(cluster=True))
    assert reps.tolist() == [3, 2, 4, 7]
    assert size.tolist() == [5, 1, 1, 1]
    assert bound == pytest.approx([BOUND_BIG, BOUND_TILT, BOUND_ORTHO, BOUND_FAR], abs=1e-12)
    assert BOUND_BIG == pytest.approx(0.431447, abs=1e-6)  # 0.75 - 1.645 * 0.193649
    # a looser orthogonal limit takes the 1 cm hand in too; a 25 deg axis limit the tilted one
    reps, size, _ = cluster(g, SelectionConfig(cluster_orthogonal_distance=0.01))
    assert reps.tolist() == [3, 2, 7] and size.tolist() == [6, 1, 1]
    reps, size, _ = cluster(g, SelectionConfig(cluster_axis_angle_deg=25))
    assert reps.tolist() == [3, 4, 7] and size.tolist() == [6, 1, 1]
    reps, size, _ = cluster(g, SelectionConfig(cluster_distance=0.1))
    assert reps.tolist() == [3, 2, 4] and size.tolist() == [6, 1, 1]


def test_clustered_selection_representatives_and_min_inliers():
    g = cluster_batch()
    sel = select_grasps(g, cloud_above(), HAND, SelectionConfig(cluster=True))
    assert sel.counts == {"scored": 8, "width": 8, "collision": 8, "approach": 8, "score": 8, "clusters": 4}
    assert sel.cluster_size.tolist() == [5, 1, 1, 1]
    assert sel.grasps.score == pytest.approx([BOUND_BIG, BOUND_TILT, BOUND_ORTHO, BOUND_FAR], abs=1e-12)
    assert np.array_equal(sel.grasps.T_cloud_hand, g.T_cloud_hand[[3, 2, 4, 7]])  # the best member stands for it
    assert np.array_equal(sel.utility, sel.grasps.score)
    sel = select_grasps(g, cloud_above(), HAND, SelectionConfig(cluster=True, min_inliers=2))
    assert sel.counts["clusters"] == 1
    assert sel.cluster_size.tolist() == [5]
    assert np.array_equal(sel.grasps.T_cloud_hand, g.T_cloud_hand[[3]])
    assert sel.grasps.score == pytest.approx([BOUND_BIG], abs=1e-12)
    sel = select_grasps(g, cloud_above(), HAND, SelectionConfig(cluster=True, min_inliers=6))
    assert len(sel.grasps) == 0 and sel.counts["clusters"] == 0


# ------------------------------------------------------------------------------- select_grasps


def mixed_batch():
    """Eight hands far apart: 0 too wide, 1 too narrow, 2 in the obstacle, 3 approach up,
    4 score too low, 5-7 pass with scores 0.9, 0.5, 0.7."""
    poses = [down_pose((0.5 * i, 0, 0)) for i in range(8)]
    poses[3] = pose([0, 0, 1], [1, 0, 0], (1.5, 0, 0))
    width = np.array([0.11, 0.01, 0.04, 0.04, 0.04, 0.04, 0.04, 0.04])
    score = np.array([0.95, 0.95, 0.95, 0.95, 0.1, 0.9, 0.5, 0.7])
    obstacle = trimesh.creation.box(extents=(0.01, 0.01, 0.1))
    obstacle.apply_translation([1.0, 0, 0.0])  # a post down the middle of hand 2, through its palm
    return batch(poses, width=width, score=score), [obstacle]


def test_counts_after_each_step_and_top_k():
    g, obstacles = mixed_batch()
    cfg = SelectionConfig(min_width=0.02, approach_direction=(0, 0, -1), approach_max_angle_deg=30, min_score=0.3)
    sel = select_grasps(g, cloud_above(), HAND, cfg, obstacles=obstacles)
    assert sel.counts == {"scored": 8, "width": 6, "collision": 5, "approach": 4, "score": 3}
    assert list(sel.counts) == ["scored", "width", "collision", "approach", "score"]
    assert sel.grasps.score.tolist() == [0.9, 0.7, 0.5]
    assert np.allclose(sel.grasps.position[:, 0], [2.5, 3.5, 3.0])
    sel = select_grasps(g, cloud_above(), HAND, dataclasses.replace(cfg, top_k=2), obstacles=obstacles)
    assert sel.grasps.score.tolist() == [0.9, 0.7]
    assert sel.counts["score"] == 3  # counts are before the top k
    # no cone, no obstacle: only the width and the score prune
    sel = select_grasps(g, cloud_above(), HAND, SelectionConfig(min_width=0.02, min_score=0.3))
    assert sel.counts == {"scored": 8, "width": 6, "collision": 6, "approach": 6, "score": 5}


def test_sorted_by_utility_stable_for_ties():
    g = batch([down_pose((i, 0, 0)) for i in range(5)], score=np.array([0.5, 0.7, 0.5, 0.7, 0.6]))
    sel = select_grasps(g, cloud_above(), HAND, SelectionConfig())
    assert np.allclose(sel.grasps.position[:, 0], [1, 3, 4, 0, 2])
    assert sel.utility.tolist() == [0.7, 0.7, 0.6, 0.5, 0.5]
    assert np.all(np.diff(sel.utility) <= 0)
    sel = select_grasps(g, cloud_above(), HAND, SelectionConfig(top_k=3))
    assert np.allclose(sel.grasps.position[:, 0], [1, 3, 4])


def test_input_grasps_unchanged():
    g, obstacles = mixed_batch()
    before = {k: getattr(g, k).copy() for k in ("T_cloud_hand", "width", "score", "sample", "antipodal")}
    cfg = SelectionConfig(min_width=0.02, approach_direction=(0, 0, -1), min_score=0.3, height_weight=1.0,
                          top_weight=1.0, distance_weight=1.0, current_position=(0, 0, 1), cluster=True, top_k=2)
    select_grasps(g, cloud_above(), HAND, cfg, obstacles=obstacles)
    for k, v in before.items():
        assert np.array_equal(getattr(g, k), v), k


def test_nan_scores_raise():
    g = batch([down_pose(), down_pose((1, 0, 0))], score=np.array([0.5, np.nan]))
    with pytest.raises(GpdInputError):
        select_grasps(g, cloud_above(), HAND, SelectionConfig())


def test_empty_batch_gives_an_empty_selection():
    sel = select_grasps(Grasps.empty(), cloud_above(), HAND, SelectionConfig(height_weight=1.0, top_weight=1.0))
    assert len(sel.grasps) == 0
    assert sel.utility.shape == (0,) and sel.cluster_size.shape == (0,)
    assert sel.counts == {"scored": 0, "width": 0, "collision": 0, "approach": 0, "score": 0}
    # everything pruned is empty too
    g = batch([down_pose()], width=np.array([0.5]))
    sel = select_grasps(g, cloud_above(), HAND, SelectionConfig())
    assert len(sel.grasps) == 0 and sel.counts["width"] == 0


def test_clusters_count_present_when_everything_was_pruned():
    sel = select_grasps(Grasps.empty(), cloud_above(), HAND, SelectionConfig(cluster=True))
    assert sel.counts["clusters"] == 0


# -------------------------------------------------------------------------------------- config


@pytest.mark.parametrize("kwargs", [
    {"score_weight": -0.1}, {"height_weight": -1.0}, {"top_weight": -1e-9}, {"distance_weight": -2.0},
    {"max_width": 0.03, "min_width": 0.03}, {"max_width": 0.02, "min_width": 0.03}, {"min_width": -0.01},
    {"collision_margin": -0.001}, {"top_k": 0}, {"top_k": 2.5}, {"min_inliers": 0},
    {"T_cloud_frame": tuple(np.eye(4).ravel()[:12]) + (0.0, 0.0, 1.0, 1.0)},
    {"T_cloud_frame": tuple(np.eye(4).ravel()[:15])}, {"T_cloud_frame": (np.nan,) + tuple(np.eye(4).ravel()[1:])},
    {"up_direction": (0, 0, 0)}, {"approach_direction": (0.0, 0.0, 0.0)}, {"up_direction": (0, 1)},
    {"current_position": (0, np.inf, 0)}, {"approach_max_angle_deg": 181}, {"min_score": float("nan")},
])
def test_selection_config_rejects(kwargs):
    with pytest.raises(GpdInputError):
        SelectionConfig(**kwargs)


def test_selection_config_accepts_and_normalises_types():
    cfg = SelectionConfig(max_width=0.08, min_width=0.02, up_direction=[0, 0, 1], T_cloud_frame=list(np.eye(4).ravel()))
    assert cfg.up_direction == (0.0, 0.0, 1.0)
    assert cfg.T_cloud_frame == tuple(float(v) for v in np.eye(4).ravel())
    assert cfg.approach_max_angle == pytest.approx(math.pi / 2)
    assert cfg.cluster_axis_angle == pytest.approx(math.radians(12))


def test_selection_config_yaml_round_trip():
    sel = SelectionConfig(min_width=0.03, max_width=0.07, collision_margin=0.005, approach_direction=(0, 0, -1),
                          approach_max_angle_deg=45.0, T_cloud_frame=tuple(T_CLOUD_FRAME.ravel()), min_score=0.2,
                          score_weight=1.5, height_weight=0.5, top_weight=0.25, distance_weight=0.1,
                          up_direction=(0, 0, 1), current_position=(0.1, 0.2, 0.3), cluster=True,
                          cluster_axis_angle_deg=10.0, cluster_distance=0.04, cluster_orthogonal_distance=0.004,
                          cluster_confidence_z=1.96, min_inliers=2, top_k=5)
    cfg = Config(selection=sel)
    back = Config.from_dict(cfg.to_dict())
    assert back.selection == sel and back == cfg
    text = yaml.safe_dump(cfg.to_dict())
    assert Config.from_dict(yaml.safe_load(text)).selection == sel
    assert Config.from_dict(Config().to_dict()).selection == SelectionConfig()
    with pytest.raises(GpdInputError):
        Config.from_dict({"selection": {"top_k": 0}})
    with pytest.raises(GpdInputError):
        Config.from_dict({"selection": {"no_such_key": 1}})


def test_kept_wherever_is_the_pose_free_part_of_selection():
    """The hands :func:`kept_wherever` keeps are exactly those passing width, approach and
    ``min_score``; moving every hand along its own axes leaves the set unchanged, and selecting
    among only those gives the same grasps as selecting among all."""
    from gpd.selection import kept_wherever

    poses = [down_pose((0.1 * i, 0.0, 0.0)) for i in range(4)] + [tilted_from_down(45, (0.5, 0.0, 0.0))]
    g = batch(poses, width=[0.03, 0.09, 0.03, 0.03, 0.03], score=[0.9, 0.9, 0.4, 0.5, 0.95])
    cfg = SelectionConfig(max_width=0.08, approach_direction=(0.0, 0.0, -1.0), approach_max_angle_deg=30.0,
                          min_score=0.5, cluster=False)
    assert kept_wherever(g, HAND, cfg).tolist() == [True, False, False, True, False]  # too wide, low score, tilted
    rng = np.random.default_rng(3)
    T = np.array(g.T_cloud_hand)
    T[:, :3, 3] += np.einsum("mij,mj->mi", T[:, :3, :3], rng.uniform(-0.05, 0.05, (len(T), 3)))
    moved = dataclasses.replace(g, T_cloud_hand=T)
    assert kept_wherever(moved, HAND, cfg).tolist() == kept_wherever(g, HAND, cfg).tolist()
    cloud = cloud_above([(5.0, 5.0, 5.0)])
    every = select_grasps(g, cloud, HAND, cfg)
    first = select_grasps(g[kept_wherever(g, HAND, cfg)], cloud, HAND, cfg)
    np.testing.assert_array_equal(every.grasps.T_cloud_hand, first.grasps.T_cloud_hand)
    assert len(first.grasps) == 2 and kept_wherever(Grasps.empty(), HAND, cfg).shape == (0,)
