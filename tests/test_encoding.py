"""Step 4: grasp images. Analytic channel meanings, invariance, variants, a golden file."""
import os
from pathlib import Path

import numpy as np
import pytest

from fixtures import cylinder_cloud, plate_cloud
from gpd.config import Config, ImageConfig, PreprocessConfig
from gpd.encoding.images import encode_images, image_volume
from gpd.encoding.layout import (CHANNEL_LAYOUTS, channel_names, layout_key, layout_name, needs_unobserved,
                                num_channels, select_channels)
from gpd.encoding.unobserved import box_grid, unobserved_fraction, unobserved_volume
from gpd.pipeline import find_candidates
from gpd.transforms import random_rigid
from gpd.types import Cloud, Grasps

GOLDEN = Path(__file__).parent / "golden" / "images_cylinder.npz"
C15 = {name: c for c, name in enumerate(CHANNEL_LAYOUTS[15])}


def _hands(T):
    T = np.asarray(T, dtype=np.float64).reshape(-1, 4, 4)
    m = len(T)
    return Grasps(T, np.full(m, 0.03), np.full(m, np.nan), T[:, :3, 3], np.full(m, -1, np.int8))


def _top_face(depth=0.0455):
    """A box's top face (z = 0, 12 x 3 cm, 1 x 0.25 mm grid, normals +z) seen by a camera 0.5 m
    above, and a hand approaching straight down whose base is ``depth`` metres above the face:
    approach -z, closing +x, hand axis -y."""
    x = (np.arange(-60, 60) + 0.5) * 0.001  # symmetric about 0, no point on a border
    y = (np.arange(-60, 60) + 0.5) * 0.00025
    xx, yy = np.meshgrid(x, y, indexing="ij")
    pts = np.stack([xx.ravel(), yy.ravel(), np.zeros(xx.size)], axis=1)
    cloud = Cloud.from_points(pts, camera_position=(0, 0, 0.5), normals=np.tile([0.0, 0, 1], (len(pts), 1)))
    T = np.eye(4)
    T[:3, :3] = np.array([[0, 0, -1], [1, 0, 0], [0, -1, 0]], dtype=float).T  # columns approach, closing, axis
    T[:3, 3] = (0, 0, depth)
    return cloud, _hands(T)


def test_channel_layout_constant():
    assert len(CHANNEL_LAYOUTS[15]) == 15 and CHANNEL_LAYOUTS[15][:5] == (
        "p0_n_u", "p0_n_v", "p0_n_w", "p0_occupied", "p0_unobserved")
    assert CHANNEL_LAYOUTS[12] == tuple(n for n in CHANNEL_LAYOUTS[15] if not n.endswith("unobserved"))
    assert CHANNEL_LAYOUTS[3] == CHANNEL_LAYOUTS[15][:3] and CHANNEL_LAYOUTS[1] == ("p0_occupied",)
    with pytest.raises(ValueError):
        channel_names(7)


def test_layouts_are_keyed_by_name_and_the_old_counts_still_work():
    assert list(CHANNEL_LAYOUTS) == ["15", "12", "3", "1", "approach3"]
    for c in (15, 12, 3, 1):
        assert CHANNEL_LAYOUTS[c] == CHANNEL_LAYOUTS[str(c)] and c in CHANNEL_LAYOUTS
        assert layout_key(str(c)) == c and layout_key(c) == c and layout_name(c) == str(c)
        assert num_channels(c) == c
    assert CHANNEL_LAYOUTS["approach3"] == ("p1_occupied", "p1_unobserved", "p1_union")
    assert layout_key("approach3") == "approach3" and num_channels("approach3") == 3
    assert needs_unobserved("approach3") and needs_unobserved(15) and not needs_unobserved(12)
    assert ImageConfig(channels="15").channels == 15 and ImageConfig(channels="approach3").num_channels == 3
    assert ImageConfig(channels="approach3").layout == "approach3" and ImageConfig().layout == "15"
    for bad in (7, "approach4", True, 3.0, None):
        with pytest.raises(ValueError, match="image.channels"):
            ImageConfig(channels=bad)
    with pytest.raises(ValueError, match="unknown channel layout"):
        layout_name("p1")


def test_union_channel_of_a_hand_built_image():
    """p1_union is the per-pixel max of p1_occupied and p1_unobserved: 0 where both are empty,
    the one value where only one is set, the larger (nearer the palm) where both are."""
    img = np.zeros((1, 15, 4, 4), np.uint8)
    occ, un = img[0, C15["p1_occupied"]], img[0, C15["p1_unobserved"]]
    occ[0, :] = (0, 10, 0, 200)
    un[0, :] = (0, 0, 30, 100)
    occ[1, :] = (50, 51, 52, 255)
    un[1, :] = (60, 51, 1, 0)
    img[0, C15["p0_occupied"]] = 99  # other channels do not leak in
    img[0, C15["p2_unobserved"]] = 250
    out = select_channels(img, CHANNEL_LAYOUTS[15], CHANNEL_LAYOUTS["approach3"])
    assert out.shape == (1, 3, 4, 4) and out.dtype == np.uint8
    assert out[0, 2, 0].tolist() == [0, 10, 30, 200]
    assert out[0, 2, 1].tolist() == [60, 51, 52, 255]
    assert np.all(out[0, 2, 2:] == 0)
    assert np.array_equal(out[0, 0], occ) and np.array_equal(out[0, 1], un)
    # a dataset of approach3 images serves itself; a 12-channel one has no unobserved channel
    assert select_channels(out, CHANNEL_LAYOUTS["approach3"], CHANNEL_LAYOUTS["approach3"]) is out
    with pytest.raises(ValueError, match="p1_unobserved, p1_union"):
        select_channels(img[:, [C15[n] for n in CHANNEL_LAYOUTS[12]]], CHANNEL_LAYOUTS[12],
                        CHANNEL_LAYOUTS["approach3"])


@pytest.mark.parametrize("camera_z, nearer", [(0.5, "occupied"), (-0.5, "unobserved")])
def test_union_channel_of_a_face_seen_from_either_side(camera_z, nearer):
    """The top face, the hand 45.5 mm above it approaching down. Seen from above, the unobserved
    volume lies under the face, farther from the palm: the union is the face's own value
    1 + round(254 * (1 - 0.0455 / 0.06)) = 62. Seen from below, it fills the space between the
    face and the palm: the union is the unobserved heightmap, brighter than the face."""
    face, hands = _top_face()
    cloud = Cloud.from_points(face.points, camera_position=(0, 0, camera_z),
                              normals=face.normals * np.sign(camera_z))
    for dilate in (False, True):
        full = encode_images(hands, cloud, ImageConfig(dilate=dilate))
        a3 = encode_images(hands, cloud, ImageConfig(channels="approach3", dilate=dilate))
        occ, un = full[0, C15["p1_occupied"]], full[0, C15["p1_unobserved"]]
        assert np.all(occ == 62) and np.all(un > 0)
        assert np.array_equal(a3[0, 0], occ) and np.array_equal(a3[0, 1], un)
        assert np.array_equal(a3[0, 2], occ if nearer == "occupied" else un)
        assert np.all(a3[0, 2] > 62) == (nearer == "unobserved")


def test_face_seen_from_above_has_the_analytic_channels():
    cloud, hands = _top_face()
    img = encode_images(hands, cloud, ImageConfig(dilate=False))[0]
    assert img.shape == (15, 60, 60) and img.dtype == np.uint8
    u = 0.0455 / 0.06  # the face's depth along the approach in the unit volume -> row/column 45
    # p1 looks along the approach: every cell sees the face, at one flat depth, normal along the view
    assert np.all(img[C15["p1_occupied"]] == 1 + round(254 * (1 - u)))
    assert np.all(img[C15["p1_n_w"]] == 255)
    assert np.all(img[C15["p1_n_u"]] == 0) and np.all(img[C15["p1_n_v"]] == 0)
    # p0 (along the hand axis) and p2 (along the closing direction) see the face edge-on: one line
    for proj, line in (("p0", np.s_[45, :]), ("p2", np.s_[:, 45])):
        occ = img[C15[f"{proj}_occupied"]]
        assert np.all(occ[line] == 128)  # mean height of a face centred in the volume: 0.5
        mask = np.zeros((60, 60), bool)
        mask[line] = True
        assert np.all(occ[~mask] == 0)
    assert np.all(img[C15["p0_n_u"]][45] == 255)  # p0 rows run along the approach: the normal's axis
    assert np.all(img[C15["p2_n_v"]][:, 45] == 255)  # p2 columns run along the approach
    # the unobserved volume lies behind the face, as seen from the camera: beyond 4.55 cm of approach
    for proj, along_rows in (("p0", True), ("p2", False)):
        sh = img[C15[f"{proj}_unobserved"]]
        before = sh[:45] if along_rows else sh[:, :45]
        behind = sh[52:] if along_rows else sh[:, 52:]
        assert np.all(before == 0) and np.all(behind > 0)
    assert np.all(img[C15["p1_unobserved"]] > 0)
    # nearer the viewer is brighter: p1 looks from the palm, so the face (far) is dimmer than a
    # face nearer the palm
    near = encode_images(_top_face(0.0155)[1], cloud, ImageConfig(dilate=False))[0]
    assert near[C15["p1_occupied"]].min() > img[C15["p1_occupied"]].max()


def test_dilation_spreads_one_pixel():
    cloud, hands = _top_face()
    img = encode_images(hands, cloud, ImageConfig(channels=1))[0, 0]
    assert np.all(img[44:47] == 128) and np.all(img[:44] == 0) and np.all(img[47:] == 0)


def test_unobserved_volume_is_the_intersection_over_cameras():
    p = np.array([[0.0, 0.0, 1.0]])
    one = Cloud.from_points(p, camera_position=(0, 0, 0))
    vol = unobserved_volume(one, (-0.2, -0.2, 0.8), (0.2, 0.2, 1.2), length=0.1, voxel=0.003)
    assert vol.contains(np.array([[0.0, 0.0, 1.05], [0, 0, 1.098]])).all()  # behind the point
    assert not vol.contains(np.array([[0.0, 0.0, 0.95], [0, 0, 1.11], [0.02, 0, 1.05]])).any()
    # a second camera at the side also saw the point: the two shadows cross only at the point
    two = Cloud(p, np.array([[0.0, 0, 0], [1.0, 0, 1.0]]), np.ones((1, 2), bool))
    vol2 = unobserved_volume(two, (-0.2, -0.2, 0.8), (0.2, 0.2, 1.2), length=0.1, voxel=0.003)
    assert not vol2.contains(np.array([[0.0, 0.0, 1.05]])).any() and vol2.count < 5
    # a camera that saw nothing near the box says nothing about it: left out of the intersection
    far = Cloud(np.array([[0.0, 0, 1.0], [5.0, 5.0, 5.0]]), np.array([[0.0, 0, 0], [1.0, 0, 1.0]]),
                np.array([[True, False], [False, True]]))
    vol3 = unobserved_volume(far, (-0.2, -0.2, 0.8), (0.2, 0.2, 1.2), length=0.1, voxel=0.003)
    assert vol3.contains(np.array([[0.0, 0.0, 1.05]])).all()
    # the sparse store answers like the dense grid
    import gpd.encoding.unobserved as U

    q = np.random.default_rng(0).uniform((-0.01, -0.01, 0.9), (0.01, 0.01, 1.15), size=(5000, 3))
    limit = U._MAX_DENSE_CELLS
    try:
        U._MAX_DENSE_CELLS = 10
        sparse = unobserved_volume(one, (-0.2, -0.2, 0.8), (0.2, 0.2, 1.2), length=0.1, voxel=0.003)
    finally:
        U._MAX_DENSE_CELLS = limit
    assert sparse.dense is None and np.array_equal(sparse.contains(q), vol.contains(q))


def test_unobserved_fraction_of_boxes_behind_before_and_across_a_face():
    """A face at z = 1 m seen from the origin hides z in (1.001, 1.1] (the voxel boundary above
    the face's own voxel). A box behind it is all unobserved, one before it none, and one cut by
    the boundary through its middle half: exact shares of the grid's cells."""
    x, y = np.meshgrid(np.arange(-0.1, 0.10001, 0.001), np.arange(-0.1, 0.10001, 0.001), indexing="ij")
    face = Cloud.from_points(np.stack([x.ravel(), y.ravel(), np.ones(x.size)], 1), camera_position=(0, 0, 0))
    vol = unobserved_volume(face, (-0.2, -0.2, 0.8), (0.2, 0.2, 1.2), length=0.1, voxel=0.003)
    boxes = [(np.array([-0.02, -0.02, 1.02]), np.array([0.02, 0.02, 1.08])),   # behind
             (np.array([-0.02, -0.02, 0.90]), np.array([0.02, 0.02, 0.98])),   # before
             (np.array([-0.02, -0.02, 0.962]), np.array([0.02, 0.02, 1.042]))]  # 10 of 20 layers behind
    frac = unobserved_fraction(vol, np.eye(4)[None], boxes, spacing=0.004)
    assert frac.shape == (1, 3) and np.array_equal(frac[0], [1.0, 0.0, 0.5])
    # a hand turned about the view axis and moved across it sees the same shares of its boxes;
    # moved 4 cm towards the camera, its first box is 10 of 15 layers behind, the others before
    turned, nearer = np.eye(4), np.eye(4)
    turned[:2, :2] = [[0.0, -1.0], [1.0, 0.0]]
    turned[:3, 3] = [0.03, -0.02, 0.0]
    nearer[2, 3] = -0.04
    moved = unobserved_fraction(vol, np.stack([turned, nearer]), boxes, spacing=0.004)
    assert np.array_equal(moved[0], frac[0]) and np.allclose(moved[1], [10 / 15, 0.0, 0.0])
    # the grid's cells tile the box: P cells, centres inside, mean at the box's centre
    g = box_grid((0, 0, 0), (0.01, 0.02, 0.03), 0.004)
    assert g.shape == (3 * 5 * 8, 3) and np.allclose(g.mean(axis=0), [0.005, 0.01, 0.015])


def _cylinder_candidates(n=40):
    cloud, _ = cylinder_cloud(n_around=240, n_along=120)
    cfg = Config(preprocess=PreprocessConfig(workspace=None, voxel_size=0.0, remove_outliers=False))
    cfg = cfg.replace(search=cfg.search.__class__(num_samples=n))
    res = find_candidates(cloud, cfg, np.random.default_rng(3), label=False)
    assert len(res.grasps) > 20
    return res.cloud, res.grasps


def test_variants_are_subsets_of_the_15_channels():
    cloud, grasps = _cylinder_candidates()
    full = encode_images(grasps, cloud, ImageConfig())
    for c in (12, 3, 1):
        part = encode_images(grasps, cloud, ImageConfig(channels=c))
        assert np.array_equal(part, full[:, [C15[n] for n in CHANNEL_LAYOUTS[c]]])
    assert full[:, C15["p1_occupied"]].any(axis=(1, 2)).all()  # every hand sees the surface


def test_approach3_from_the_15_stored_channels_equals_the_encoders_output():
    """Training sets store 15-channel images and derive approach3 from them; the detector encodes
    approach3 directly: the same bytes, dilated or not, on hands where the union differs from
    both of its sources."""
    cloud, grasps = _cylinder_candidates()
    for dilate in (True, False):
        full = encode_images(grasps, cloud, ImageConfig(dilate=dilate))
        direct = encode_images(grasps, cloud, ImageConfig(channels="approach3", dilate=dilate))
        derived = select_channels(full, CHANNEL_LAYOUTS[15], CHANNEL_LAYOUTS["approach3"])
        assert direct.shape == (len(grasps), 3, 60, 60) and np.array_equal(direct, derived)
        union, occ, un = direct[:, 2].astype(int), direct[:, 0].astype(int), direct[:, 1].astype(int)
        assert np.any(union > occ) and np.any(union > un)  # neither source alone
    assert encode_images(grasps[:0], cloud, ImageConfig(channels="approach3")).shape == (0, 3, 60, 60)


def test_images_are_unchanged_by_a_rigid_motion_of_everything():
    """Cloud, cameras and hands moved together. Observed channels: the same cells are occupied and
    values differ by at most one grey level (a mean rounding the other way) on at most 0.1% of
    pixels (measured: 0.012%). Unobserved channels, made on a voxel grid fixed to the cloud
    frame: at least 95% of pixels agree on occupancy (measured: 98.3%) and, where both are
    occupied, values differ by at most 8 grey levels on average (measured: 2.6)."""
    cloud, grasps = _cylinder_candidates()
    rng = np.random.default_rng(11)
    base = encode_images(grasps, cloud)
    obs = [c for n, c in C15.items() if not n.endswith("unobserved")]
    sh = [c for n, c in C15.items() if n.endswith("unobserved")]
    for _ in range(3):
        T = random_rigid(rng)
        moved = encode_images(grasps.transformed(T), cloud.transformed(T))
        assert np.array_equal(moved[:, obs] > 0, base[:, obs] > 0)
        assert np.abs(moved[:, obs].astype(int) - base[:, obs]).max() <= 1
        assert np.mean(moved[:, obs] != base[:, obs]) <= 1e-3
        a, b = base[:, sh] > 0, moved[:, sh] > 0
        assert np.mean(a == b) >= 0.95
        both = a & b
        assert np.mean(np.abs(base[:, sh].astype(int) - moved[:, sh])[both]) <= 8


def test_same_input_same_bytes_and_inputs_untouched():
    cloud, grasps = _cylinder_candidates()
    before = grasps.T_cloud_hand.copy()
    a = encode_images(grasps, cloud)
    assert np.array_equal(a, encode_images(grasps, cloud, chunk=7))  # chunking changes nothing
    assert np.array_equal(before, grasps.T_cloud_hand)
    assert encode_images(grasps[[]], cloud).shape == (0, 15, 60, 60)
    with pytest.raises(ValueError):
        encode_images(grasps, cloud.with_normals(None))


def test_golden_images():
    """Guards the encoder against unintended change. After an intended change, rewrite the file
    with ``GPD_WRITE_GOLDEN=1 pytest tests/test_encoding.py`` and say why in the commit."""
    cloud, grasps = _cylinder_candidates()
    images = encode_images(grasps[:12], cloud)
    if os.environ.get("GPD_WRITE_GOLDEN"):
        np.savez_compressed(GOLDEN, images=images, T_cloud_hand=grasps.T_cloud_hand[:12])
    gold = np.load(GOLDEN)
    assert np.allclose(gold["T_cloud_hand"], grasps.T_cloud_hand[:12], atol=1e-12)
    # exact on the machine that wrote it; elsewhere a mean may round the other way (1 grey level)
    diff = np.abs(gold["images"].astype(int) - images)
    assert diff.max() <= 1 and np.mean(diff > 0) <= 1e-3


def _scattered_hands(rng, m=12):
    """Random points with random unit normals, seen by a camera, and ``m`` hands in random frames
    centred near them: no point lies on a cell border (almost surely)."""
    pts = rng.uniform(-0.04, 0.04, (4000, 3))
    n = rng.normal(size=(4000, 3))
    cloud = Cloud.from_points(pts, camera_position=(0.0, 0.0, 0.5), normals=n / np.linalg.norm(n, axis=1, keepdims=True))
    T = np.tile(np.eye(4), (m, 1, 1))
    T[:, :3, :3] = [random_rigid(rng)[:3, :3] for _ in range(m)]
    T[:, :3, 3] = rng.uniform(-0.01, 0.01, (m, 3)) - 0.03 * T[:, :3, 0]  # the base 3 cm behind, along the approach
    return cloud, _hands(T)


def test_reflected_frames_image_the_same_region_in_the_mirror():
    """Under the closing reflection (y -> -y) the projections that do not look along the closing
    direction (p0 along the hand axis, p1 along the approach) are the originals with their columns
    mirrored, normals included; p2, which looks along the closing direction from +y, sees the same
    cells from the other side: the same occupied cells, heights turned over (256 - v, within the
    rounding of one step). Under the axis reflection (z -> -z) p1 and p2 have their rows mirrored
    and p0 its heights turned over. The input is untouched, and reflecting twice is the identity."""
    from gpd.encoding.images import REFLECTIONS, reflected

    cloud, hands = _scattered_hands(np.random.default_rng(5))
    before = hands.T_cloud_hand.copy()
    cfg = ImageConfig(dilate=False)
    img = encode_images(hands, cloud, cfg).astype(int)
    assert (img[:, C15["p1_occupied"]] > 0).any(axis=(1, 2)).all()  # every hand images some points
    for name, flipped_view, mirrored_views, mirror in (("closing", "p2", ("p0", "p1"), np.s_[..., ::-1]),
                                                        ("axis", "p0", ("p1", "p2"), np.s_[..., ::-1, :])):
        m = reflected(hands, name)
        assert np.array_equal(hands.T_cloud_hand, before)  # a new batch; the input is unchanged
        assert np.allclose(np.linalg.det(m.T_cloud_hand[:, :3, :3]), -1.0)
        assert np.array_equal(m.T_cloud_hand[:, :3, 0], before[:, :3, 0])  # the approach is kept
        assert np.array_equal(reflected(m, name).T_cloud_hand, before)
        out = encode_images(m, cloud, cfg).astype(int)
        for view in mirrored_views:
            for c in ("n_u", "n_v", "n_w", "occupied"):
                assert np.array_equal(out[:, C15[f"{view}_{c}"]], img[:, C15[f"{view}_{c}"]][mirror]), (name, view, c)
        occ, occ_m = img[:, C15[f"{flipped_view}_occupied"]], out[:, C15[f"{flipped_view}_occupied"]]
        assert np.array_equal(occ_m > 0, occ > 0)
        assert np.abs(np.where(occ > 0, 256 - occ, 0) - occ_m).max() <= 1
        for c in ("n_u", "n_v", "n_w"):
            assert np.array_equal(out[:, C15[f"{flipped_view}_{c}"]], img[:, C15[f"{flipped_view}_{c}"]])
    both = reflected(reflected(hands, "closing"), "axis").T_cloud_hand
    assert np.array_equal(reflected(hands, "closing+axis").T_cloud_hand, both)
    assert np.allclose(np.linalg.det(both[:, :3, :3]), 1.0)  # a rotation by pi about the approach
    assert set(REFLECTIONS) == {"closing", "axis", "closing+axis"}
    with pytest.raises(ValueError, match="unknown reflection 'approach'"):
        reflected(hands, "approach")
