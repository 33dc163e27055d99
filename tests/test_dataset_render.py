"""The training-view depth sensor (gpd.dataset.render) and the mesh loader (gpd.dataset.meshes):
analytic scenes with exact answers, statistics of the noise model, real meshes."""
import csv
import hashlib
from pathlib import Path

import numpy as np
import pytest
import trimesh

from gpd.dataset.meshes import NOT_WATERTIGHT, MeshSkipped, load_mesh, mesh_list, outward_fraction
from gpd.dataset.render import DepthSensor, MeshScene, render_view, views_around
from gpd.errors import GpdInputError
from gpd.synthetic import look_at
from fixtures import SHARED_MESHES

MESHES = SHARED_MESHES
EXACT = DepthSensor(noise=False)


def box_at(extents, centre, transform=None):
    mesh = trimesh.creation.box(extents)
    if transform is not None:
        mesh.apply_transform(transform)
    mesh.apply_translation(centre)
    return mesh


def camera_depth(view):
    """(N,) z of each cloud point in the camera frame, float64."""
    T = view.T_world_camera
    return (view.cloud.points - T[:3, 3]) @ T[:3, 2]


def plane_facing(z, size, tilt_deg=0.0):
    """A square (two triangles) of side ``size`` centred on the optical axis at depth ``z`` (camera
    at the origin, identity pose), its normal tilted by ``tilt_deg`` about the camera's y axis."""
    a = np.radians(tilt_deg)
    R = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    h = size / 2
    v = np.array([[-h, -h, 0], [h, -h, 0], [h, h, 0], [-h, h, 0]]) @ R.T + [0.0, 0.0, z]
    return trimesh.Trimesh(v, [[0, 1, 2], [0, 2, 3]], process=False)


# ---------------------------------------------------------------- exact geometry (noise off)

def test_cube_straight_ahead_near_face_depth_extent_and_cameras():
    cube = box_at((0.1, 0.1, 0.1), (0.0, 0.0, 0.5))
    T = np.eye(4)
    view = render_view([cube], T, np.random.default_rng(0), EXACT)
    assert view.depth.shape == (480, 640) and view.depth.dtype == np.float32
    # the central pixels see the near face, 0.45 m away
    np.testing.assert_allclose(view.depth[230:250, 310:330], 0.45, atol=1e-6)
    # only the near face is visible: every return is at 0.45 m
    np.testing.assert_allclose(camera_depth(view), 0.45, atol=1e-6)
    np.testing.assert_allclose(view.cloud.points[:, 2], 0.45, atol=1e-6)
    # it spans |u - 319.5| <= 0.05 / 0.45 * 540 = 60 pixels: columns 260..379, rows 180..299
    assert len(view.cloud) == 120 * 120
    rows, cols = np.nonzero(view.depth)
    assert (rows.min(), rows.max(), cols.min(), cols.max()) == (180, 299, 260, 379)
    pts = view.cloud.points
    pitch = 0.45 / 540
    for k in (0, 1):
        assert pts[:, k].min() >= -0.05 - 1e-7 and pts[:, k].max() <= 0.05 + 1e-7
        assert pts[:, k].max() - pts[:, k].min() > 0.1 - 2 * pitch
    # the cloud is in the world frame and every point was seen by the one camera
    assert view.cloud.frame == "world"
    assert view.cloud.seen_by.shape == (len(pts), 1) and view.cloud.seen_by.all()
    np.testing.assert_array_equal(view.cloud.camera_positions, T[None, :3, 3])
    # depth image and cloud agree pixel for pixel
    np.testing.assert_allclose(view.depth[view.pixels[:, 0], view.pixels[:, 1]], camera_depth(view), atol=1e-6)
    assert np.count_nonzero(view.depth) == len(pts)


def test_cube_seen_from_another_pose_in_the_world_frame():
    cube = box_at((0.1, 0.1, 0.1), (0.2, -0.1, 0.3))
    eye = np.array([0.2, -0.1, 0.3]) + np.array([0.0, -0.5, 0.0])
    T = look_at(eye, (0.2, -0.1, 0.3))
    view = render_view([cube], T, np.random.default_rng(0), EXACT)
    np.testing.assert_allclose(camera_depth(view), 0.45, atol=1e-6)
    np.testing.assert_allclose(view.cloud.points[:, 1], -0.1 - 0.05, atol=1e-6)  # the y = -0.05 face
    assert len(view.cloud) == 120 * 120
    np.testing.assert_allclose(view.cloud.camera_positions[0], eye)


def test_corner_view_sees_exactly_the_three_near_faces():
    c = np.array([0.1, -0.2, 0.3])
    cube = box_at((0.1, 0.1, 0.1), c)
    direction = np.array([1.0, 1.0, 1.0]) / np.sqrt(3)
    T = look_at(c + 0.6 * direction, c, up=(0.0, 0.0, 1.0))
    view = render_view([cube], T, np.random.default_rng(0), EXACT)
    rel = view.cloud.points - c
    on_face = np.abs(np.abs(rel) - 0.05) < 1e-5  # (N, 3) which faces each point lies on
    assert on_face.any(axis=1).all()
    # every point is on a +x, +y or +z face; no point is on a far face
    assert np.all((on_face & (rel > 0)).any(axis=1))
    assert not np.any(on_face & (rel < 0) & ~(np.abs(rel) < 0.05 - 1e-5))
    counts = [(on_face[:, k] & (rel[:, k] > 0)).sum() for k in range(3)]
    assert min(counts) > 0.25 * len(rel)  # by symmetry about a third each
    assert np.all(view.geometry == 0)


def test_subsample_is_every_other_pixel_of_the_full_image():
    cube = box_at((0.1, 0.1, 0.1), (0.01, 0.02, 0.5))
    T = look_at((0.3, -0.1, 0.0), (0.01, 0.02, 0.5))
    full = render_view([cube], T, np.random.default_rng(0), EXACT)
    half = render_view([cube], T, np.random.default_rng(0), DepthSensor(noise=False, subsample=2))
    assert half.depth.shape == (240, 320)
    np.testing.assert_array_equal(half.depth, full.depth[::2, ::2])
    assert DepthSensor(subsample=2).intrinsics() == (320, 240, 270.0, 270.0, 159.75, 119.75)


def test_range_limits_and_empty_views():
    near = box_at((0.1, 0.1, 0.1), (0.0, 0.0, 0.15))  # near face at 0.1 m < min_range
    far = box_at((0.5, 0.5, 0.1), (0.0, 0.0, 1.7))  # beyond max_range
    view = render_view([near], np.eye(4), np.random.default_rng(0), EXACT)
    assert len(view.cloud) == 0 and not view.depth.any()
    view = render_view([far], np.eye(4), np.random.default_rng(0), EXACT)
    assert len(view.cloud) == 0
    view = render_view([far], np.eye(4), np.random.default_rng(0), DepthSensor(noise=False, max_range=2.0))
    np.testing.assert_allclose(camera_depth(view), 1.65, atol=1e-6)


def test_two_meshes_record_which_mesh_each_point_is_on():
    a = box_at((0.1, 0.1, 0.1), (-0.1, 0.0, 0.6))
    b = box_at((0.1, 0.1, 0.1), (0.1, 0.0, 0.8))
    view = render_view(MeshScene([a, b]), np.eye(4), np.random.default_rng(0), EXACT)
    z, x = camera_depth(view), view.cloud.points[:, 0]
    # each box shows its near face and its inner side face (x = -0.05 for a, 0.05 for b)
    for k, near, side in ((0, 0.55, -0.05), (1, 0.75, 0.05)):
        mine = view.geometry == k
        on_near, on_side = np.isclose(z, near, atol=1e-6), np.isclose(x, side, atol=1e-6)
        assert np.all(on_near[mine] | on_side[mine])
        # near faces: a spans columns 173..270 and rows 191..288, b columns 356..427, rows 204..275
        assert np.sum(on_near & mine) == (98 * 98 if k == 0 else 72 * 72)
    assert set(np.unique(view.geometry)) == {0, 1}


# ---------------------------------------------------------------- the corruption model

@pytest.mark.parametrize("z0", [0.5, 1.0])
def test_depth_noise_std_matches_the_model(z0):
    sensor = DepthSensor(disparity_step=0.0, dropout=0.0)
    view = render_view([plane_facing(z0, 0.5 * z0)], np.eye(4), np.random.default_rng(1), sensor)
    err = camera_depth(view) - z0
    n = len(err)
    assert n > 20000
    sigma = float(sensor.sigma(z0))
    assert sigma == pytest.approx(0.0012 + 0.0019 * (z0 - 0.4) ** 2)
    assert abs(err.mean()) < 5 * sigma / np.sqrt(n)
    assert err.std() == pytest.approx(sigma, rel=0.02)  # the std's own sd: 1/sqrt(2n) < 0.5 %


def test_quantisation_adds_step_squared_over_twelve_at_one_metre():
    sensor = DepthSensor(dropout=0.0)  # default step: 1.5 mm at 1 m
    view = render_view([plane_facing(1.0, 0.5)], np.eye(4), np.random.default_rng(2), sensor)
    err = camera_depth(view) - 1.0
    step = float(sensor.depth_step(1.0))
    assert step == pytest.approx(0.0015)
    expected = np.sqrt(float(sensor.sigma(1.0)) ** 2 + step ** 2 / 12)
    assert err.std() == pytest.approx(expected, rel=0.01)
    assert err.std() > float(sensor.sigma(1.0)) * 1.012  # distinguishable from no quantisation


def test_quantised_depths_take_discrete_disparity_values():
    q = 0.0015
    sensor = DepthSensor(sigma_a=0.0, sigma_b=0.0, dropout=0.0, disparity_step=q)
    plate = plane_facing(0.8, 0.4, tilt_deg=40.0)  # depth varies continuously across the plate
    view = render_view([plate], np.eye(4), np.random.default_rng(0), sensor)
    exact = render_view([plate], np.eye(4), np.random.default_rng(0), EXACT)
    z, z_true = camera_depth(view), camera_depth(exact)
    np.testing.assert_array_equal(view.pixels, exact.pixels)
    k = 1.0 / z / q
    np.testing.assert_allclose(k, np.round(k), atol=1e-6)  # 1/z is a multiple of the step
    levels = np.unique(np.round(k))
    assert len(levels) < len(z) / 50
    # the depth error of rounding the disparity is at most half a step, q z^2 / 2
    assert np.all(np.abs(z - z_true) <= 0.5 * q * z_true ** 2 * (1 + 1e-3))
    assert np.abs(z - z_true).max() > 0.4 * q * z_true.min() ** 2


@pytest.mark.parametrize("tilt_deg", [20.0, 80.0])
def test_grazing_dropout_follows_the_angle(tilt_deg):
    sensor = DepthSensor(sigma_a=0.0, sigma_b=0.0, disparity_step=0.0, dropout=0.0)
    plate = plane_facing(0.6, 0.1, tilt_deg=tilt_deg)
    exact = render_view([plate], np.eye(4), np.random.default_rng(0), EXACT)
    kept = len(render_view([plate], np.eye(4), np.random.default_rng(3), sensor).cloud)
    # expected survivors: sum over pixels of 1 - p(theta), theta from the exact geometry
    n = np.array([np.sin(np.radians(tilt_deg)), 0.0, np.cos(np.radians(tilt_deg))])
    d = exact.cloud.points / np.linalg.norm(exact.cloud.points, axis=1, keepdims=True)
    theta = np.degrees(np.arccos(np.abs(d @ n)))
    p = np.clip((theta - 75.0) / 15.0, 0, 1)
    if tilt_deg == 20.0:
        assert p.max() == 0 and kept == len(exact.cloud)
    else:
        assert 0.2 < p.mean() < 0.5
        sd = np.sqrt(np.sum(p * (1 - p)))
        assert abs(kept - np.sum(1 - p)) < 5 * sd
        assert kept < 0.8 * len(exact.cloud)


def test_random_dropout_fraction():
    sensor = DepthSensor(dropout=0.1, disparity_step=0.0)
    plate = plane_facing(0.6, 0.3)
    total = len(render_view([plate], np.eye(4), np.random.default_rng(0), EXACT).cloud)
    kept = len(render_view([plate], np.eye(4), np.random.default_rng(4), sensor).cloud)
    sd = np.sqrt(total * 0.1 * 0.9)
    assert abs((total - kept) - 0.1 * total) < 5 * sd


def test_same_seed_same_view_and_another_seed_differs():
    cube = box_at((0.08, 0.1, 0.06), (0.0, 0.0, 0.0))
    T = look_at((0.4, 0.3, 0.3), (0.0, 0.0, 0.0))
    a = render_view([cube], T, np.random.default_rng(11))
    b = render_view(MeshScene([cube]), T, np.random.default_rng(11))
    c = render_view([cube], T, np.random.default_rng(12))
    np.testing.assert_array_equal(a.cloud.points, b.cloud.points)
    np.testing.assert_array_equal(a.depth, b.depth)
    assert not np.array_equal(a.depth, c.depth)


def test_noise_off_switch_is_exact_even_with_every_corruption_configured():
    cube = box_at((0.1, 0.1, 0.1), (0.0, 0.0, 0.5))
    sensor = DepthSensor(noise=False, dropout=0.5, sigma_a=0.01, disparity_step=0.01, grazing_start_deg=1.0)
    view = render_view([cube], np.eye(4), np.random.default_rng(0), sensor)
    assert len(view.cloud) == 14400
    np.testing.assert_allclose(camera_depth(view), 0.45, atol=1e-6)


# ---------------------------------------------------------------- camera poses

def test_views_around_look_at_the_centre_from_the_requested_distances():
    c = np.array([0.1, -0.2, 0.05])
    poses = views_around(c, np.random.default_rng(5), 500, distance=(0.5, 0.7))
    assert poses.shape == (500, 4, 4)
    eye = poses[:, :3, 3]
    dist = np.linalg.norm(eye - c, axis=1)
    assert dist.min() >= 0.5 and dist.max() <= 0.7 and dist.max() - dist.min() > 0.15
    np.testing.assert_allclose(poses[:, :3, 2], (c - eye) / dist[:, None], atol=1e-9)  # z looks at c
    R = poses[:, :3, :3]
    np.testing.assert_allclose(np.swapaxes(R, 1, 2) @ R, np.broadcast_to(np.eye(3), R.shape), atol=1e-9)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-9)
    np.testing.assert_array_equal(poses[:, 3], np.broadcast_to([0, 0, 0, 1], (500, 4)))
    # uniform on the sphere: mean direction ~0, mean of each squared component ~1/3
    u = (eye - c) / dist[:, None]
    assert np.all(np.abs(u.mean(axis=0)) < 4 / np.sqrt(3 * 500))
    assert np.all(np.abs((u ** 2).mean(axis=0) - 1 / 3) < 0.05)
    # the rendered centre pixel sees the centre
    ball = trimesh.creation.icosphere(subdivisions=2, radius=0.01)
    ball.apply_translation(c)
    for T in poses[:5]:
        view = render_view([ball], T, np.random.default_rng(0), EXACT)
        assert view.depth[240, 320] > 0 and view.depth[239, 319] > 0


def test_views_around_fixed_distance_and_elevation_band():
    poses = views_around(np.zeros(3), np.random.default_rng(6), 300, distance=0.6, elevation_deg=(30, 60))
    eye = poses[:, :3, 3]
    np.testing.assert_allclose(np.linalg.norm(eye, axis=1), 0.6, atol=1e-12)
    elev = np.degrees(np.arcsin(eye[:, 2] / 0.6))
    assert elev.min() >= 30 - 1e-9 and elev.max() <= 60 + 1e-9
    assert elev.min() < 33 and elev.max() > 57
    # image x stays horizontal (no roll) and image y points down
    assert np.all(np.abs(poses[:, 2, 0]) < 1e-9) and np.all(poses[:, 2, 1] < 0)
    top = views_around(np.zeros(3), np.random.default_rng(6), 3, distance=0.5, elevation_deg=(90, 90))
    np.testing.assert_allclose(top[:, :3, 3], [[0, 0, 0.5]] * 3, atol=1e-12)
    np.testing.assert_allclose(top[:, :3, 2], [[0, 0, -1]] * 3, atol=1e-12)
    assert views_around(np.zeros(3), np.random.default_rng(0), 0).shape == (0, 4, 4)
    with pytest.raises(ValueError):
        views_around(np.zeros(3), np.random.default_rng(0), 3, distance=(0.7, 0.5))


# ---------------------------------------------------------------- meshes

def manifest():
    path = MESHES / "MANIFEST.csv"
    assert path.exists(), f"shared data missing: {path} (the tests read ../shared/data)"
    return {row["file"]: row for row in csv.DictReader(path.open())}


@pytest.mark.parametrize("name", ["kit/Amicelli.obj", "ycb/005_tomato_soup_can.ply"])
def test_load_real_meshes_watertight_centred_with_manifest_sha(name):
    rows = manifest()
    path = MESHES / name
    loaded = load_mesh(path)
    row = rows[f"meshes/{name}"]
    assert loaded.sha256 == row["sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
    assert loaded.name == Path(name).stem and loaded.path == str(path)
    assert loaded.watertight and loaded.mesh.is_watertight and row["watertight_process_false"] == "True"
    assert loaded.warnings == ()
    b = loaded.mesh.bounds
    np.testing.assert_allclose((b[0] + b[1]) / 2, 0.0, atol=1e-9)
    np.testing.assert_allclose(loaded.mesh.extents, [float(row[f"aabb_{k}_m"]) for k in "xyz"], atol=6e-4)
    assert len(loaded.mesh.faces) == int(row["faces"])
    assert loaded.mesh.volume > 0


def test_inside_out_kit_mesh_is_flipped_outward():
    rows = manifest()
    row = rows["meshes/kit/BakingSoda.obj"]
    assert float(row["volume_m3"]) < 0  # wound inside out in the file
    loaded = load_mesh(MESHES / "kit/BakingSoda.obj")
    assert any("inside out" in w for w in loaded.warnings)
    assert loaded.mesh.volume == pytest.approx(-float(row["volume_m3"]), rel=0.01)
    assert outward_fraction(loaded.mesh) > 0.99
    raw = trimesh.load(MESHES / "kit/BakingSoda.obj", process=False, force="mesh")
    assert outward_fraction(raw) < 0.01


def test_render_a_kit_mesh_sees_only_its_surface():
    assert (MESHES / "kit/Amicelli.obj").exists(), "shared data missing: ../shared/data/meshes/kit/Amicelli.obj"
    loaded = load_mesh(MESHES / "kit/Amicelli.obj")
    T = look_at((0.0, -0.6, 0.1), (0.0, 0.0, 0.0))
    view = render_view([loaded.mesh], T, np.random.default_rng(0), EXACT)
    assert len(view.cloud) > 2000
    scene = MeshScene([loaded.mesh]).scene
    import open3d as o3d
    d = scene.compute_distance(o3d.core.Tensor(view.cloud.points.astype(np.float32))).numpy()
    assert d.max() < 1e-5
    noisy = render_view([loaded.mesh], T, np.random.default_rng(0))
    assert 0.5 * len(view.cloud) < len(noisy.cloud) < len(view.cloud)


def _write_obj(path, vertices, faces):
    lines = [f"v {float(x)!r} {float(y)!r} {float(z)!r}" for x, y, z in vertices] + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_unusable_meshes_raise_mesh_skipped_with_the_reason(tmp_path):
    box = trimesh.creation.box((0.05, 0.05, 0.05))
    with pytest.raises(MeshSkipped, match="zero surface area"):
        load_mesh(_write_obj(tmp_path / "flat.obj", [(0, 0, 0), (0.05, 0, 0), (0.1, 0, 0), (0, 0.05, 0)], [(0, 1, 2)]))
    (tmp_path / "empty.obj").write_text("# nothing\n")
    with pytest.raises(MeshSkipped, match="no faces"):
        load_mesh(tmp_path / "empty.obj")
    v = np.asarray(box.vertices).copy()
    v[3] = np.nan
    with pytest.raises(MeshSkipped, match="not finite"):
        load_mesh(_write_obj(tmp_path / "nan.obj", v, box.faces))
    big = _write_obj(tmp_path / "big.obj", np.asarray(box.vertices) * 200, box.faces)  # 10 m
    with pytest.raises(MeshSkipped, match=r"10 m .*wrong units.*--scale 0\.001"):
        load_mesh(big)
    assert load_mesh(big, scale=0.001).mesh.extents == pytest.approx([0.01] * 3)
    with pytest.raises(MeshSkipped, match="smaller than 5 mm"):
        load_mesh(_write_obj(tmp_path / "tiny.obj", np.asarray(box.vertices) * 0.02, box.faces))
    with pytest.raises(MeshSkipped, match="cannot read"):
        load_mesh(tmp_path / "missing.obj")
    (tmp_path / "junk.ply").write_bytes(b"ply\nformat nonsense\n\x00\x01")
    with pytest.raises(MeshSkipped):
        load_mesh(tmp_path / "junk.ply")


def test_open_mesh_loads_with_a_warning_and_offset_is_recorded(tmp_path):
    box = trimesh.creation.box((0.04, 0.06, 0.08))
    box.apply_translation((1.0, 2.0, 3.0))  # off-centre in the file
    keep = np.ones(len(box.faces), bool)
    keep[0] = False  # one missing triangle: open
    path = _write_obj(tmp_path / "open.obj", box.vertices, box.faces[keep])
    loaded = load_mesh(path, scale=0.5)
    assert not loaded.watertight and NOT_WATERTIGHT in loaded.warnings
    assert "buried-finger check is skipped" in NOT_WATERTIGHT
    np.testing.assert_allclose(loaded.mesh.bounds.mean(axis=0), 0.0, atol=1e-12)
    np.testing.assert_allclose(loaded.translation, [-0.5, -1.0, -1.5], atol=1e-12)
    np.testing.assert_allclose(loaded.mesh.extents, [0.02, 0.03, 0.04], atol=1e-12)
    # rays through the hole see the inside of the box: mostly, not all, hits face their ray
    outward = outward_fraction(loaded.mesh)
    assert 0.75 < outward < 0.95 and not any("inside out" in w for w in loaded.warnings)
    # the same open box wound inside out is turned outward
    inv = _write_obj(tmp_path / "open_inv.obj", box.vertices, box.faces[keep][:, ::-1])
    raw = trimesh.load(inv, process=False, force="mesh")
    assert outward_fraction(raw) == pytest.approx(1 - outward, abs=1e-3)
    loaded = load_mesh(inv, scale=0.5)
    assert any("inside out" in w for w in loaded.warnings)
    assert outward_fraction(loaded.mesh) == pytest.approx(outward, abs=1e-3)


def test_mesh_list_folder_and_list_file(tmp_path):
    box = trimesh.creation.box((0.05, 0.05, 0.05))
    (tmp_path / "a" / "deep").mkdir(parents=True)
    for rel in ("b.STL", "a/deep/c.ply", "a/x.obj", "d.off"):
        box.export(tmp_path / rel, file_type=Path(rel).suffix[1:].lower())
    (tmp_path / "notes.txt").write_text("not a mesh\n")
    found = mesh_list(tmp_path)
    assert found == sorted(str(tmp_path / r) for r in ("b.STL", "a/deep/c.ply", "a/x.obj", "d.off"))
    lists = tmp_path / "lists"
    lists.mkdir()
    listing = lists / "meshes.txt"
    listing.write_text(f"# training objects\n\n../a/x.obj\n  {tmp_path / 'd.off'}  # absolute\n")
    assert mesh_list(listing) == [str(tmp_path / "a/x.obj"), str(tmp_path / "d.off")]
    with pytest.raises(GpdInputError, match="does not exist") as err:
        mesh_list(tmp_path / "nowhere")
    assert "\n" not in str(err.value)
    (lists / "empty.txt").write_text("# nothing yet\n\n")
    with pytest.raises(GpdInputError, match="names no mesh"):
        mesh_list(lists / "empty.txt")
    (lists / "bad.txt").write_text("x.obj\n")
    with pytest.raises(GpdInputError, match="line 1"):
        mesh_list(lists / "bad.txt")
    (tmp_path / "void").mkdir()
    with pytest.raises(GpdInputError, match="no obj"):
        mesh_list(tmp_path / "void")


def test_casting_only_the_window_around_the_scene_changes_nothing():
    # a speck behind the camera makes the window the whole image: the reference
    speck = trimesh.Trimesh([[0, 0, -1.0], [0.001, 0, -1.0], [0, 0.001, -1.0]], [[0, 1, 2]], process=False)
    cube = box_at((0.1, 0.1, 0.1), (0.0, 0.0, 0.0))
    bar = box_at((1.0, 0.1, 0.1), (0.0, 0.0, 0.0))  # reaches behind the camera at (0.3, 0, 0.2)
    for mesh, eye in ((cube, (0.3, 0.4, 0.5)), (cube, (0.05, -0.6, 0.0)), (cube, (0.0, 0.0, 0.3)), (bar, (0.3, 0.0, 0.2))):
        T = look_at(eye, (0.0, 0.0, 0.0))
        behind = speck.copy().apply_transform(T)  # 1 m behind the camera, never hit
        for sensor in (EXACT, DepthSensor(), DepthSensor(subsample=3)):
            win = render_view([mesh], T, np.random.default_rng(9), sensor)
            ref = render_view([mesh, behind], T, np.random.default_rng(9), sensor)
            assert len(win.cloud) > 100
            np.testing.assert_array_equal(win.depth, ref.depth)
            np.testing.assert_array_equal(win.cloud.points, ref.cloud.points)
    # a cube half out of the image's left edge
    T = look_at((0.0, -0.5, 0.0), (0.33, 0.0, 0.0))
    win = render_view([cube], T, np.random.default_rng(0), EXACT)
    ref = render_view([cube, speck.copy().apply_transform(T)], T, np.random.default_rng(0), EXACT)
    assert 0 < len(win.cloud) and win.depth[:, 0].any()
    np.testing.assert_array_equal(win.depth, ref.depth)
