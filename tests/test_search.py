"""Step 3: local frames and the hand search, on analytic fixtures with exact answers."""
import numpy as np
import pytest
from scipy.spatial import cKDTree

from fixtures import cylinder_cloud, plate_cloud
from gpd.config import Config, PreprocessConfig, SearchConfig
from gpd.errors import GpdInputError
from gpd.pipeline import find_candidates
from gpd.sampling.collision import FclHandChecker, points_in_hand
from gpd.sampling.frames import local_frames
from gpd.sampling.search import finger_placements, hand_rotations, push_depths, search_hands
from gpd.transforms import invert, random_rigid
from gpd.types import ANTIPODAL_FULL, HandGeometry

HAND = HandGeometry()


def test_rotations_follow_the_original():
    L = hand_rotations((2,), 8)
    angles = np.linspace(-np.pi / 2, np.pi / 2, 9)[:8]
    assert L.shape == (8, 3, 3)
    for R, t in zip(L, angles):
        assert np.allclose(R[:, 0], [-np.cos(t), np.sin(t), 0], atol=1e-15)  # approach = -cos n + sin b
        assert np.allclose(R[:, 2], [0, 0, 1])  # hand axis = curvature axis
        assert np.isclose(np.linalg.det(R), 1.0)
    assert np.allclose(np.diff(finger_placements(HAND, 10)), 0.11 / 9)
    assert np.allclose(push_depths(HAND, 0.005), np.arange(0.01, 0.0601, 0.005))


def test_cylinder_curvature_axis_is_the_cylinder_axis():
    rng = np.random.default_rng(0)
    for _ in range(3):
        axis = rng.normal(size=3)
        cloud, axis = cylinder_cloud(axis=axis)
        idx = rng.choice(len(cloud), 50, replace=False)
        F = local_frames(cKDTree(cloud.points), cloud.normals, cloud.points[idx], nn_radius=0.01)
        assert np.allclose(np.abs(F[:, :, 2] @ axis), 1.0, atol=1e-9)
        assert np.allclose(np.einsum("sij,sik->sjk", F, F), np.eye(3), atol=1e-9)
        assert np.allclose(np.linalg.det(F), 1.0)
        # the frame's normal is the outward surface normal at the sample
        assert np.allclose(np.einsum("si,si->s", F[:, :, 0], cloud.normals[idx]), 1.0, atol=1e-9)


def _search(cloud, n=80, seed=0, **search):
    cfg = Config(preprocess=PreprocessConfig(workspace=None, voxel_size=0.0, remove_outliers=False),
                 search=SearchConfig(num_samples=n, **search))
    return find_candidates(cloud, cfg, np.random.default_rng(seed))


def test_plate_widths_and_closing_direction():
    res = _search(plate_cloud(thickness=0.04))
    g = res.grasps
    assert len(g) > 20
    across = np.abs(g.binormal[:, 0]) > 1 - 1e-9  # closing straight across the plate
    assert across.sum() >= 5
    assert np.allclose(g.width[across], 0.04, atol=1e-12)
    # every hand that is a full antipodal grasp closes across the faces and spans the plate
    full = g.antipodal == ANTIPODAL_FULL
    assert full.sum() >= 5
    assert np.allclose(np.abs(g.binormal[full, 0]), 1.0, atol=1e-6)
    assert np.all(g.width[full] <= 0.04 + 1e-9)
    R = g.T_cloud_hand[:, :3, :3]
    assert np.allclose(np.einsum("mji,mjk->mik", R, R), np.eye(3), atol=1e-9)
    assert np.allclose(np.linalg.det(R), 1.0)


def test_width_limits_filter():
    g = _search(plate_cloud(thickness=0.04), max_aperture=0.03).grasps
    assert len(g) and g.width.max() <= 0.03


@pytest.mark.parametrize("make", [lambda: plate_cloud(), lambda: cylinder_cloud()[0]])
def test_hands_are_free_and_pushed_until_contact(make):
    cloud = make()
    res = _search(cloud, n=60)
    g = res.grasps
    assert len(g) > 10
    tree = cKDTree(cloud.points)
    assert not points_in_hand(g.T_cloud_hand, cloud.points, HAND, tree).any()
    # the fingertips reached t = (position - sample) . approach + depth; one more step collides
    t = np.einsum("mi,mi->m", g.position - g.sample, g.approach) + HAND.depth
    assert np.all(t >= HAND.init_bite - 1e-9) and np.all(t <= HAND.depth + 1e-9)
    deeper = t + 0.005 <= HAND.depth + 1e-9
    T_next = g.T_cloud_hand[deeper].copy()
    T_next[:, :3, 3] += 0.005 * g.approach[deeper]
    assert points_in_hand(T_next, cloud.points, HAND, tree, margin=1e-9).all()
    # every hand holds a point in its closing region
    T_hc = invert(g.T_cloud_hand)
    for m in range(len(g)):
        p = cloud.points @ T_hc[m, :3, :3].T + T_hc[m, :3, 3]
        inside = (p[:, 0] >= 0) & (p[:, 0] <= HAND.depth) & (np.abs(p[:, 1]) < 0.05) & (np.abs(p[:, 2]) <= 0.01)
        assert inside.any()
        assert np.isclose(np.ptp(p[inside, 1]), g.width[m], atol=1e-12)


def test_numpy_and_fcl_collision_agree():
    rng = np.random.default_rng(7)
    points = rng.uniform(-0.15, 0.15, size=(400, 3))
    T = np.stack([random_rigid(rng, 0.05) for _ in range(150)])
    fast = points_in_hand(T, points, HAND)
    fcl = FclHandChecker(HAND, points=points, point_radius=1e-7).in_collision(T)
    assert 20 < fast.sum() < 150  # both outcomes occur
    assert np.array_equal(fast, fcl)


def test_fcl_obstacle_mesh():
    import trimesh

    table = trimesh.creation.box((1.0, 1.0, 0.02))  # top face at z = 0.01
    T = np.eye(4)
    T[:3, :3] = np.array([[0, 0, -1], [1, 0, 0], [0, -1, 0]], dtype=float).T  # approach -z
    checker = FclHandChecker(HAND, meshes=[table])
    T_above, T_touch = T.copy(), T.copy()
    T_above[2, 3] = 0.01 + HAND.depth + 0.001  # fingertips 1 mm above the table
    T_touch[2, 3] = 0.01 + HAND.depth - 0.001  # fingertips 1 mm into it
    assert checker.in_collision(np.stack([T_above, T_touch])).tolist() == [False, True]


def test_rigid_transform_moves_candidates_with_the_cloud():
    rng = np.random.default_rng(11)
    cloud, _ = cylinder_cloud()
    T = random_rigid(rng, 0.5)
    a = _search(cloud, n=40, seed=3).grasps
    b = _search(cloud.transformed(T), n=40, seed=3).grasps
    assert len(a) == len(b) > 10
    assert np.allclose(b.T_cloud_hand, T @ a.T_cloud_hand, atol=1e-9)
    assert np.allclose(a.width, b.width, atol=1e-9)


def test_same_seed_same_bytes_different_seed_differs():
    cloud = plate_cloud()
    a, b, c = (_search(cloud, n=50, seed=s).grasps for s in (5, 5, 6))
    for name in ("T_cloud_hand", "width", "sample", "antipodal"):
        assert getattr(a, name).tobytes() == getattr(b, name).tobytes()
    assert a.sample.tobytes() != c.sample.tobytes()


def test_approach_cone_filter():
    g = _search(plate_cloud(), approach_direction=(-1.0, 0, 0), approach_max_angle_deg=30.0).grasps
    assert len(g) > 0
    assert np.all(g.approach @ [-1.0, 0, 0] >= np.cos(np.radians(30)) - 1e-12)


def test_search_needs_normals():
    from gpd.types import Cloud

    with pytest.raises(ValueError):
        search_hands(Cloud.from_points(np.zeros((5, 3))), np.arange(5))


def test_free_advance_on_analytic_points():
    from gpd.sampling.collision import free_advance

    box = [(np.array([-0.01, -0.01, -0.01]), np.array([0.0, 0.01, 0.01]))]  # front face at x = 0
    T = np.eye(4)[None]
    wall = np.array([[0.03, y, z] for y in (-0.005, 0.0, 0.005) for z in (-0.005, 0.005)])
    assert free_advance(T, wall, box, 0.05)[0] == pytest.approx(0.03, abs=1e-12)
    assert free_advance(T, wall, box, 0.02)[0] == pytest.approx(0.02, abs=1e-12)  # capped
    beside = np.array([[0.03, 0.02, 0.0]])      # outside the box's y-z footprint: no limit
    behind = np.array([[-0.02, 0.0, 0.0]])      # behind the box: moving forward never meets it
    inside = np.array([[-0.005, 0.0, 0.0]])     # already in the box: no advance
    assert free_advance(T, beside, box, 0.05)[0] == pytest.approx(0.05)
    assert free_advance(T, behind, box, 0.05)[0] == pytest.approx(0.05)
    assert free_advance(T, inside, box, 0.05)[0] == 0.0


def test_free_advance_is_invariant_under_rigid_transforms():
    from gpd.sampling.collision import free_advance

    rng = np.random.default_rng(4)
    box = [(np.array([-0.02, -0.01, -0.01]), np.array([0.0, 0.01, 0.01])),
           (np.array([0.0, 0.03, -0.01]), np.array([0.04, 0.04, 0.01]))]
    points = rng.uniform(-0.06, 0.1, size=(120, 3))
    T = np.stack([random_rigid(rng, 0.02) for _ in range(16)])
    before = free_advance(T, points, box, 0.08)
    for _ in range(3):
        G = random_rigid(rng, 1.0)
        after = free_advance(G[None] @ T, points @ G[:3, :3].T + G[:3, 3], box, 0.08)
        np.testing.assert_allclose(after, before, atol=1e-9)
    # a hand free where it is, moved forward by its advance, is still free; a hair further, one
    # that stopped short of the limit is not
    from gpd.sampling.collision import points_in_boxes

    free = ~points_in_boxes(T, points, box)
    assert free.sum() >= 4
    assert np.all(before[~free] == 0.0)
    T, before = T[free], before[free]
    moved = T.copy()
    moved[:, :3, 3] += (before - 1e-9)[:, None] * T[:, :3, 0]
    assert not points_in_boxes(moved, points, box).any()
    stopped = before < 0.08
    assert stopped.any()
    moved[:, :3, 3] += 2e-9 * T[:, :3, 0]
    assert points_in_boxes(moved[stopped], points, [(lo, hi + [1e-8, 0, 0]) for lo, hi in box]).all()


def _bar_on_table(thickness=0.006):
    """A bar 100 x 30 mm and ``thickness`` thick lying on a table (z = 0): the table's grid
    (4 mm, outside the bar's footprint) and the bar's top face (2 mm grid, z = thickness) and
    long sides, exact normals, seen by a camera 0.6 m above. Returns the cloud and the number
    of table points (they come first)."""
    from gpd.types import Cloud

    u = np.arange(-0.1, 0.1 + 1e-12, 0.004)
    tx, ty = (a.ravel() for a in np.meshgrid(u, u, indexing="ij"))
    out = (np.abs(tx) > 0.05 + 1e-9) | (np.abs(ty) > 0.015 + 1e-9)
    table = np.stack([tx[out], ty[out], np.zeros(out.sum())], axis=1)
    bx, by = (a.ravel() for a in np.meshgrid(np.arange(-0.05, 0.05 + 1e-12, 0.002),
                                             np.arange(-0.015, 0.015 + 1e-12, 0.002), indexing="ij"))
    top = np.stack([bx, by, np.full(bx.size, thickness)], axis=1)
    sx, sz = (a.ravel() for a in np.meshgrid(np.arange(-0.05, 0.05 + 1e-12, 0.002),
                                             np.linspace(0.0, thickness, 4), indexing="ij"))
    sides = [np.stack([sx, np.full(sx.size, s * 0.015), sz], axis=1) for s in (-1, 1)]
    pts = np.concatenate([table, top, *sides])
    normals = np.concatenate([np.tile([0.0, 0, 1], (len(table) + len(top), 1)),
                              np.tile([0.0, -1, 0], (len(sx), 1)), np.tile([0.0, 1, 0], (len(sx), 1))])
    return Cloud.from_points(pts, camera_position=(0.0, 0.0, 0.6), normals=normals), len(table)


def test_search_floor_lets_fingers_reach_the_table_beside_a_bar_thinner_than_the_bite():
    """A 6 mm bar on a table: at the 10 mm initial bite every hand from above puts its fingertips
    into the table. With ``floor_clearance`` (3 mm) the table's points block no placement and are
    not part of the width, but they still stop the push: the hands from above stay at the initial
    bite, no point of the bar above the clearance is inside a hand, and each width is those
    points' extent in the closing region (30 mm across the bar). A table plane that no point
    comes near changes nothing. (A flat top's curvature axis is degenerate, so rigid motions are
    left to the other tests.)"""
    cloud, n_table = _bar_on_table()
    bar = cloud.points[n_table:]
    on_top = n_table + np.flatnonzero(np.abs(bar[:, 2] - 0.006) < 1e-12)
    idx = on_top[np.abs(cloud.points[on_top, :2]).max(axis=1) < 0.01]  # the middle of the top
    plane = np.array([0.0, 0.0, 1.0, 0.0])
    down = np.cos(np.radians(30))

    def search(floor, table_plane=plane):
        return search_hands(cloud, idx, HAND, SearchConfig(floor_clearance=floor), table_plane=table_plane)[0]

    plain = search(None)
    assert not np.any(plain.approach @ [0, 0, -1.0] >= down)  # nothing from above without the floor
    g = search(0.003)
    above = g.approach @ [0, 0, -1.0] >= down
    assert above.sum() >= 10
    solid = bar[bar[:, 2] >= 0.003]  # what is not the table: the bar above the clearance
    assert not points_in_hand(g.T_cloud_hand, solid, HAND).any()
    assert points_in_hand(g.T_cloud_hand[above], cloud.points[:n_table], HAND).all()  # in the table, at the bite
    t = np.einsum("mi,mi->m", g.position - g.sample, g.approach) + HAND.depth
    np.testing.assert_allclose(t[above], HAND.init_bite, atol=1e-12)
    T_hc = invert(g.T_cloud_hand)
    for m in range(len(g)):
        p = solid @ T_hc[m, :3, :3].T + T_hc[m, :3, 3]
        inside = (p[:, 0] >= 0) & (p[:, 0] <= HAND.depth) & (np.abs(p[:, 1]) < 0.05) & (np.abs(p[:, 2]) <= 0.01)
        assert np.isclose(np.ptp(p[inside, 1]), g.width[m], atol=1e-12)
    across = above & (np.abs(g.binormal[:, 1]) > 1 - 1e-9)
    assert across.any() and np.allclose(g.width[across], 0.03, atol=1e-12)
    far = search(0.003, table_plane=np.array([0.0, 0.0, 1.0, 1.0]))  # the plane 1 m below every point
    assert far.T_cloud_hand.tobytes() == plain.T_cloud_hand.tobytes() and far.width.tobytes() == plain.width.tobytes()


def test_search_floor_needs_positive_metres():
    for bad in (0.0, -0.001, float("nan")):
        with pytest.raises(GpdInputError, match="floor_clearance"):
            SearchConfig(floor_clearance=bad)
