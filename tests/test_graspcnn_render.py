"""Synthetic Cornell-format images from meshes (gpd.graspcnn.render): the scene, the projected
ground-truth circles, the files and their read-back by the Cornell loader, determinism."""
import math
from pathlib import Path

import numpy as np
import pytest
import trimesh

from gpd.dataset.meshes import load_mesh
from gpd.graspcnn.circles import angle_difference, rectangles_to_circles
from gpd.graspcnn.cornell import load_cornell
from gpd.graspcnn.render import (CircleRenderConfig, hand_circles, place_on_table, render_circle_scene,
                                 stable_rotation, write_cornell_dir)
from gpd.synthetic import look_at
from gpd.types import Grasps, HandGeometry

EXTENTS = (0.05, 0.03, 0.08)
HAND = HandGeometry()


def box():
    return trimesh.creation.box(EXTENTS)


@pytest.fixture(scope="module")
def scene():
    return render_circle_scene(box(), np.random.default_rng(3))


@pytest.fixture(scope="module")
def box_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("mesh") / "box.stl"
    box().export(str(path))
    return str(path)


def pixel_rays(T, sensor, xy):
    """(N, 3) world ray directions with unit camera z through pixels ``xy`` (N, 2)."""
    d = np.column_stack([(xy[:, 0] - sensor.cx) / sensor.fx, (xy[:, 1] - sensor.cy) / sensor.fy, np.ones(len(xy))])
    return d @ T[:3, :3].T


def pinhole(T, sensor, p):
    pc = (p - T[:3, 3]) @ T[:3, :3]
    return np.column_stack([sensor.fx * pc[:, 0] / pc[:, 2] + sensor.cx, sensor.fy * pc[:, 1] / pc[:, 2] + sensor.cy])


# ---------------------------------------------------------------- placement and projection

def test_stable_rotation_rests_the_box_on_a_face():
    for seed in range(5):
        obj = place_on_table(box(), np.random.default_rng(seed))
        assert obj.vertices[:, 2].min() == pytest.approx(0.0, abs=1e-12)
        # on a face: four vertices on the table, one extent vertical
        assert np.sum(np.abs(obj.vertices[:, 2]) < 1e-9) == 4
        assert any(abs(obj.vertices[:, 2].max() - e) < 1e-9 for e in EXTENTS)
        R = stable_rotation(box().vertices, np.random.default_rng(seed))
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)


def test_random_orientation_touches_the_table_with_its_lowest_vertex():
    obj = place_on_table(box(), np.random.default_rng(0), stable=False)
    assert obj.vertices[:, 2].min() == pytest.approx(0.0, abs=1e-12)
    lo, hi = obj.bounds
    np.testing.assert_allclose((lo[:2] + hi[:2]) / 2, 0.0, atol=1e-12)


def test_hand_circles_straight_down_analytic():
    sensor = CircleRenderConfig().sensor
    T = look_at((0.0, 0.0, 0.5), (0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0))  # camera x = world x, image y = -world y
    approach = np.array([0.0, 0.0, -1.0])
    cases = [((1.0, 0.0, 0.0), 0.0), ((0.0, 1.0, 0.0), -math.pi / 2), ((1 / math.sqrt(2), 1 / math.sqrt(2), 0.0), math.pi / 4)]
    Ts = []
    for b, _ in cases:
        b = np.array(b)
        R = np.column_stack([approach, b, np.cross(approach, b)])
        M = np.eye(4)
        M[:3, :3], M[:3, 3] = R, (0.0, 0.0, 0.2)  # base 0.2 m up: closing-region centre at 0.17 m
        Ts.append(M)
    g = Grasps(np.array(Ts), np.full(3, 0.04), np.full(3, np.nan), np.zeros((3, 3)), np.full(3, -1))
    c = hand_circles(g, T, sensor, HAND, 0.02)
    z = 0.5 - (0.2 - HAND.depth / 2)
    np.testing.assert_allclose(c[:, 0], sensor.cx, atol=1e-9)
    np.testing.assert_allclose(c[:, 1], sensor.cy, atol=1e-9)
    np.testing.assert_allclose(c[:, 2], sensor.fx * 0.06 / z, rtol=1e-9)
    np.testing.assert_allclose(angle_difference(c[:, 3], [t for _, t in cases]).diagonal(), 0.0, atol=1e-9)
    # the opening is capped at the hand's maximum
    wide = Grasps(g.T_cloud_hand[:1], [0.095], [np.nan], np.zeros((1, 3)), [-1])
    assert hand_circles(wide, T, sensor, HAND, 0.02)[0, 2] == pytest.approx(sensor.fx * HAND.max_opening / z)


# ---------------------------------------------------------------- one rendered scene

def test_scene_images_and_camera(scene):
    assert scene.rgb.shape == (480, 640, 3) and scene.rgb.dtype == np.uint8
    assert scene.depth.shape == (480, 640) and scene.mask.shape == (480, 640)
    T = scene.T_world_camera
    np.testing.assert_allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-9)
    tilt = math.degrees(math.acos(-T[2, 2]))
    height = T[2, 3] - scene.object_mesh.bounds[1, 2] / 2  # above the look-at point
    assert tilt <= 15.0 + 1e-9 and 0.45 * math.cos(math.radians(15)) - 1e-9 <= height <= 0.65 + 1e-9
    assert 500 < scene.mask.sum() < 20000
    # the table fills the rest of the view: nearly every pixel has a return
    assert np.mean(scene.depth > 0) > 0.95
    obj, table = scene.rgb[scene.mask].astype(float), scene.rgb[~scene.mask].astype(float)
    assert np.abs(obj.mean(axis=0) - table.mean(axis=0)).max() > 20
    assert table.mean() > 140  # a light table
    assert table.std(axis=0).min() > 1  # with texture and noise


def test_scene_has_positive_circles_on_the_object(scene):
    assert len(scene.circles) >= 1 and scene.circles.shape[1] == 4 and scene.negatives.shape[1] == 4
    assert len(scene.positive_hands) == len(scene.circles) and len(scene.negative_hands) == len(scene.negatives)
    xy = scene.circles[:, :2]
    col, row = np.floor(xy[:, 0] + 0.5).astype(int), np.floor(xy[:, 1] + 0.5).astype(int)
    assert np.all(scene.mask[row, col])
    # the depth there is above the table (where the sensor returned a depth)
    T, s = scene.T_world_camera, scene.sensor
    d = pixel_rays(T, s, np.column_stack([col, row]).astype(float))
    table_depth = -T[2, 3] / d[:, 2]  # the ray meets z = 0 at t = depth
    z = scene.depth[row, col]
    assert np.mean(z > 0) > 0.9
    assert np.all(z[z > 0] < table_depth[z > 0] - 0.01)


def test_circles_reproject_the_hands(scene):
    T, s = scene.T_world_camera, scene.sensor
    for hands, circles in ((scene.positive_hands, scene.circles), (scene.negative_hands, scene.negatives)):
        # only near top-down hands: approach within 30 degrees of the optical axis
        assert np.all(hands.approach @ T[:3, 2] >= math.cos(math.radians(30)) - 1e-9)
        c = hands.position + HAND.depth / 2 * hands.approach
        o = np.minimum(hands.width + 0.02, HAND.outer_diameter - 2 * HAND.finger_width)
        a = pinhole(T, s, c + o[:, None] / 2 * hands.binormal)
        b = pinhole(T, s, c - o[:, None] / 2 * hands.binormal)
        np.testing.assert_allclose(circles[:, :2], pinhole(T, s, c), atol=1e-6)
        np.testing.assert_allclose(circles[:, 2], np.linalg.norm(a - b, axis=1), rtol=1e-9)
        u = np.column_stack([np.cos(circles[:, 3]), -np.sin(circles[:, 3])])  # closing direction, pixels
        e = (a - b) / np.linalg.norm(a - b, axis=1, keepdims=True)
        np.testing.assert_allclose(np.abs(np.einsum("ij,ij->i", u, e)), 1.0, atol=1e-9)
        assert np.all((circles[:, 3] >= -math.pi / 2) & (circles[:, 3] < math.pi / 2))
        assert np.all((circles[:, 0] >= 0) & (circles[:, 0] < 640) & (circles[:, 1] >= 0) & (circles[:, 1] < 480))


# ---------------------------------------------------------------- files

def assert_same_circles(read, rendered):
    assert read.shape == rendered.shape
    if not len(read):
        return
    np.testing.assert_allclose(read[:, :2], rendered[:, :2], atol=1e-3)
    # d is the mean of two edges whose four corners are each rounded to 1e-3: up to 1.4e-3
    np.testing.assert_allclose(read[:, 2], rendered[:, 2], atol=1.5e-3)
    assert angle_difference(read[:, 3], rendered[:, 3]).diagonal().max() < 1e-4


def test_write_cornell_dir_reads_back(tmp_path, box_path):
    res = write_cornell_dir([box_path], tmp_path, np.random.default_rng(7), images_per_mesh=2, start_index=1000)
    assert res["images"] + res["empty"] == 2 and res["images"] >= 1 and not res["skipped"]
    images = load_cornell(tmp_path)
    assert [im.name for im in images] == [f"pcd{1000 + k}" for k in range(res["images"])]
    # the same scenes again, from the same child generator
    child = np.random.default_rng(7).spawn(1)[0]
    mesh = load_mesh(box_path).mesh
    scenes = [render_circle_scene(mesh, child) for _ in range(2)]
    scenes = [s for s in scenes if len(s.circles)]
    assert len(scenes) == len(images)
    for im, sc in zip(images, scenes):
        np.testing.assert_array_equal(im.rgb, sc.rgb)
        assert_same_circles(rectangles_to_circles(im.positive), sc.circles)
        assert_same_circles(rectangles_to_circles(im.negative) if len(im.negative) else np.zeros((0, 4)), sc.negatives)
        # jaw = d / 2
        r = im.positive
        jaw = 0.5 * (np.linalg.norm(r[:, 2] - r[:, 1], axis=1) + np.linalg.norm(r[:, 3] - r[:, 0], axis=1))
        np.testing.assert_allclose(jaw, sc.circles[:, 2] / 2, atol=2e-3)
    assert res["positives"] == sum(len(s.circles) for s in scenes)
    assert res["negatives"] == sum(len(s.negatives) for s in scenes)


def test_same_seed_same_bytes(tmp_path, box_path):
    a, b = tmp_path / "a", tmp_path / "b"
    ra = write_cornell_dir([box_path], a, np.random.default_rng(11), images_per_mesh=1)
    rb = write_cornell_dir([box_path], b, np.random.default_rng(11), images_per_mesh=1)
    assert ra == rb
    files = sorted(p.name for p in a.iterdir())
    assert files == sorted(p.name for p in b.iterdir())
    assert ra["images"] == 0 or {"pcd1000r.png", "pcd1000cpos.txt", "pcd1000cneg.txt"} <= set(files)
    for f in files:
        assert (a / f).read_bytes() == (b / f).read_bytes(), f


def test_empty_scene_is_not_written(tmp_path, box_path):
    # no hand can be within 0.01 degrees of the view: every scene is empty
    cfg = CircleRenderConfig(max_approach_deg=0.01, samples=20)
    res = write_cornell_dir([box_path], tmp_path, np.random.default_rng(0), images_per_mesh=1, config=cfg)
    assert res["images"] == 0 and res["empty"] == 1
    assert list(Path(tmp_path).iterdir()) == []


def test_flat_mesh_falls_back_to_a_random_rotation():
    flat = trimesh.Trimesh([[0, 0, 0], [0.05, 0, 0], [0, 0.05, 0]], [[0, 1, 2]], process=False)
    obj = place_on_table(flat, np.random.default_rng(0))
    assert obj.vertices[:, 2].min() == pytest.approx(0.0, abs=1e-12)
