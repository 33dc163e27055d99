"""GraspCNN grasp pose localisation (Algorithm 1) and circle seeding, on analytic depth images."""
from pathlib import Path

import numpy as np
import pytest

from gpd.errors import GpdInputError
from gpd.graspcnn.pose import CirclePoses, localize_circles, reference_frames, rot_z, to_hand_poses
from gpd.graspcnn.seeding import load_seed_image, seed_points, seed_region
from gpd.io.clouds import Intrinsics
from gpd.io.png import encode_png
from gpd.roi import RegionOfInterest
from gpd.types import HandGeometry

INTR = Intrinsics(540.0, 540.0, 320.0, 240.0)
H, W = 480, 640
Q0 = np.array([0.0, 0.0, 0.6])
BLUE_MUG = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "clouds" / "6dof_graspnet" / "blue_mug.npz"


def tilted_normal(tilt_deg=25.0, azimuth_deg=40.0):
    """Unit normal tilted ``tilt_deg`` from the optical axis, facing the camera (n_z < 0)."""
    a, b = np.radians(tilt_deg), np.radians(azimuth_deg)
    return np.array([np.sin(a) * np.cos(b), np.sin(a) * np.sin(b), -np.cos(a)])


def ray(u, v):
    return np.stack([(np.asarray(u, float) - INTR.cx) / INTR.fx, (np.asarray(v, float) - INTR.cy) / INTR.fy,
                     np.ones(np.shape(u))], axis=-1)


def plane_hit(n, u, v, q=Q0):
    """Camera-frame points where the rays through pixels (u, v) meet the plane (q, n)."""
    r = ray(u, v)
    return (np.dot(n, q) / (r @ n))[..., None] * r


def plane_depth(n, q=Q0):
    v, u = np.mgrid[0:H, 0:W]
    return plane_hit(n, u, v, q)[..., 2]


def project(p):
    p = np.atleast_2d(p)
    return np.stack([INTR.fx * p[:, 0] / p[:, 2] + INTR.cx, INTR.fy * p[:, 1] / p[:, 2] + INTR.cy], axis=1)


def image_direction(poses):
    P, y = poses.point, poses.T_camera_grasp[:, :3, 1]
    d = project(P + 1e-3 * y) - project(P)
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def grid_circles(d=60.0):
    pix = [(320, 240), (100, 80), (550, 400), (420, 130), (200, 360)]
    thetas = [0.0, 0.4, -0.9, np.pi / 4, -np.pi / 2, 1.3]
    return np.array([[u, v, d, t] for u, v in pix for t in thetas])


N_TILT = tilted_normal()
TILTED = plane_depth(N_TILT)


# --------------------------------------------------------------------------------------------
# localize_circles


@pytest.mark.parametrize("closing", ["paper", "image"])
def test_frame_on_tilted_plane(closing):
    c = grid_circles()
    poses = localize_circles(c, TILTED, INTR, closing=closing)
    assert isinstance(poses, CirclePoses) and len(poses) == len(c) and poses.valid.all()
    T = poses.T_camera_grasp
    assert T.shape == (len(c), 4, 4)
    np.testing.assert_allclose(T[:, 3], np.tile([0, 0, 0, 1.0], (len(c), 1)), atol=0)
    R = T[:, :3, :3]
    np.testing.assert_allclose(R.transpose(0, 2, 1) @ R, np.tile(np.eye(3), (len(c), 1, 1)), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.cross(R[:, :, 1], R[:, :, 2]), R[:, :, 0], atol=1e-12)  # x = y x z
    # z is the plane normal, towards the camera
    np.testing.assert_allclose(R[:, :, 2], np.tile(N_TILT, (len(c), 1)), atol=1e-6)
    np.testing.assert_allclose(poses.normal, R[:, :, 2], atol=0)
    assert np.all(np.einsum("ni,ni->n", poses.normal, -poses.point) > 0)
    # P is the centre pixel's point, on the plane
    np.testing.assert_allclose(poses.point, plane_hit(N_TILT, c[:, 0], c[:, 1]), atol=1e-12)
    np.testing.assert_allclose((poses.point - Q0) @ N_TILT, 0.0, atol=1e-12)
    np.testing.assert_allclose(T[:, :3, 3], poses.point, atol=0)


def test_reference_frame_is_the_plane_y0_line():
    """theta = 0: y = (-f_z, 0, f_x)/sqrt(f_x^2 + f_z^2) (the paper's eq. 5 with the sign fixed)."""
    c = grid_circles()
    c[:, 3] = 0.0
    R = localize_circles(c, TILTED, INTR).T_camera_grasp[:, :3, :3]
    f = N_TILT
    y_ref = np.array([-f[2], 0.0, f[0]]) / np.hypot(f[0], f[2])
    np.testing.assert_allclose(R[:, :, 1], np.tile(y_ref, (len(c), 1)), atol=1e-6)
    np.testing.assert_allclose(R[:, :, 1] @ f, 0.0, atol=1e-6)
    np.testing.assert_allclose(R[:, :, 0], np.tile(np.cross(y_ref, f), (len(c), 1)), atol=1e-6)


def test_rotation_about_z_is_rz_theta():
    c = grid_circles()
    c0 = c.copy()
    c0[:, 3] = 0.0
    R = localize_circles(c, TILTED, INTR).T_camera_grasp[:, :3, :3]
    R0 = localize_circles(c0, TILTED, INTR).T_camera_grasp[:, :3, :3]
    rel = R0.transpose(0, 2, 1) @ R
    ct, st = np.cos(c[:, 3]), np.sin(c[:, 3])
    expected = np.zeros((len(c), 3, 3))
    expected[:, 0, 0], expected[:, 0, 1], expected[:, 1, 0], expected[:, 1, 1] = ct, -st, st, ct
    expected[:, 2, 2] = 1.0
    np.testing.assert_allclose(rel, expected, atol=1e-12)
    np.testing.assert_allclose(rot_z(c[:, 3]), expected, atol=0)


@pytest.mark.parametrize("closing", ["paper", "image"])
def test_fronto_parallel_closing_projects_to_theta(closing):
    depth = np.full((H, W), 0.5)
    c = grid_circles()
    poses = localize_circles(c, depth, INTR, closing=closing)
    np.testing.assert_allclose(poses.normal, np.tile([0, 0, -1.0], (len(c), 1)), atol=1e-9)
    expected = np.stack([np.cos(c[:, 3]), -np.sin(c[:, 3])], axis=1)
    np.testing.assert_allclose(image_direction(poses), expected, atol=1e-9)
    # theta = 0 is image right: y = camera x, x = camera y (down)
    R0 = poses.T_camera_grasp[c[:, 3] == 0, :3, :3]
    np.testing.assert_allclose(R0, np.tile(np.array([[0, 1, 0], [1, 0, 0], [0, 0, -1.0]]), (len(R0), 1, 1)), atol=1e-9)


def test_image_closing_projects_to_theta_on_tilted_plane():
    c = grid_circles()
    poses = localize_circles(c, TILTED, INTR, closing="image")
    expected = np.stack([np.cos(c[:, 3]), -np.sin(c[:, 3])], axis=1)
    np.testing.assert_allclose(image_direction(poses), expected, atol=1e-9)
    # the closing axis is the direction between the two diameter endpoints' plane hits
    half = 0.5 * c[:, 2:3] * expected
    a, b = plane_hit(N_TILT, *(c[:, :2] + half).T), plane_hit(N_TILT, *(c[:, :2] - half).T)
    chord = (a - b) / np.linalg.norm(a - b, axis=1, keepdims=True)
    np.testing.assert_allclose(poses.T_camera_grasp[:, :3, 1], chord, atol=1e-9)


def test_paper_closing_is_foreshortened_on_a_tilted_plane():
    """The paper turns theta in the tangent plane: a plane tilted by a about the camera x axis,
    seen at the principal point, maps theta to the image direction (cos t, -cos(a) sin t)."""
    a = np.radians(30.0)
    n = np.array([0.0, np.sin(a), -np.cos(a)])
    thetas = np.array([0.0, 0.3, np.pi / 4, -1.2, -np.pi / 2])
    c = np.column_stack([np.full(5, 320.0), np.full(5, 240.0), np.full(5, 50.0), thetas])
    poses = localize_circles(c, plane_depth(n), INTR)
    e = np.stack([np.cos(thetas), -np.cos(a) * np.sin(thetas)], axis=1)
    np.testing.assert_allclose(image_direction(poses), e / np.linalg.norm(e, axis=1, keepdims=True), atol=1e-9)


@pytest.mark.parametrize("closing", ["paper", "image"])
def test_width_is_the_distance_between_endpoint_plane_hits(closing):
    c = grid_circles(d=80.0)
    poses = localize_circles(c, TILTED, INTR, closing=closing)
    half = 0.5 * c[:, 2:3] * np.stack([np.cos(c[:, 3]), -np.sin(c[:, 3])], axis=1)
    a, b = plane_hit(N_TILT, *(c[:, :2] + half).T), plane_hit(N_TILT, *(c[:, :2] - half).T)
    np.testing.assert_allclose(poses.width, np.linalg.norm(a - b, axis=1), rtol=1e-9)


def test_width_fronto_parallel_and_depth_scale():
    c = grid_circles(d=70.0)
    poses = localize_circles(c, np.full((H, W), 0.5), INTR)
    np.testing.assert_allclose(poses.width, 70.0 * 0.5 / INTR.fx, rtol=1e-12)
    mm = localize_circles(c, np.full((H, W), 500, dtype=np.uint16), INTR.with_depth_scale(0.001))
    np.testing.assert_allclose(mm.width, poses.width, rtol=1e-12)
    np.testing.assert_allclose(mm.point, poses.point, rtol=1e-12)


def test_subpixel_centre_is_back_projected_at_the_nearest_pixel_depth():
    c = np.array([[100.4, 200.6, 40.0, 0.2]])
    p = localize_circles(c, TILTED, INTR).point[0]
    z = TILTED[201, 100]
    np.testing.assert_allclose(p, ray(100.4, 200.6) * z, atol=1e-15)
    np.testing.assert_allclose(project(p)[0], [100.4, 200.6], atol=1e-9)


def test_invalid_centre_uses_the_window_median():
    depth = TILTED.copy()
    u, v = 300, 220
    depth[v, u] = 0.0
    depth[v - 1, u + 2] = np.nan
    poses = localize_circles([u, v, 40.0, 0.5], depth, INTR, normal_window_px=7)
    win = depth[v - 3:v + 4, u - 3:u + 4]
    z = np.median(win[np.isfinite(win) & (win > 0)])
    assert poses.valid[0]
    np.testing.assert_allclose(poses.point[0], ray(u, v) * z, atol=1e-15)
    np.testing.assert_allclose(poses.normal[0], N_TILT, atol=1e-6)


def test_invalid_rows_are_nan():
    depth = TILTED.copy()
    depth[100:107, 200:207] = 0.0  # the whole 7x7 window around (203, 103)
    depth[300:307, 400:407] = np.nan
    depth[303, 403] = 0.6  # centre valid, but one point cannot give a normal
    c = np.array([[203, 103, 40, 0.1], [403, 303, 40, 0.1], [320, 240, 40, 0.1], [-50, 10, 40, 0.0],
                  [np.nan, 10, 40, 0.0]])
    poses = localize_circles(c, depth, INTR)
    np.testing.assert_array_equal(poses.valid, [False, False, True, False, False])
    bad = ~poses.valid
    for a in (poses.T_camera_grasp, poses.point, poses.normal, poses.width):
        assert np.all(np.isnan(a[bad]))
        assert np.all(np.isfinite(a[~bad]))
    with pytest.raises(ValueError):
        poses.point[0, 0] = 1.0  # read-only


def test_min_points_counts_valid_window_pixels():
    depth = np.full((H, W), np.nan)
    depth[240, 318:323] = 0.5  # five collinear points: never a normal
    depth[239, 320] = 0.5
    c = np.array([[320, 240, 30, 0.0]])
    assert localize_circles(c, depth, INTR, min_points=6).valid[0]
    assert not localize_circles(c, depth, INTR, min_points=7).valid[0]
    depth[239, 320] = np.nan
    assert not localize_circles(c, depth, INTR, min_points=3).valid[0]


def test_normal_along_camera_y_falls_back_to_camera_x():
    """f_x = f_z = 0: the plane y = 0 line is undefined; y_ref = camera x projected on the plane."""
    R = reference_frames(np.array([[0.0, -1.0, 0.0]]))[0]
    np.testing.assert_allclose(R, np.column_stack([[0, 0, -1.0], [1.0, 0, 0], [0, -1.0, 0]]), atol=0)
    f = np.array([1e-13, -1.0, 1e-13]) / np.linalg.norm([1e-13, -1.0, 1e-13])
    Rf = reference_frames(f[None])[0]
    np.testing.assert_allclose(Rf.T @ Rf, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(Rf), 1.0, atol=1e-12)
    np.testing.assert_allclose(Rf[:, 1], [1.0, 0, 0], atol=1e-9)
    np.testing.assert_allclose(Rf[:, 2], f, atol=0)


def test_to_hand_poses():
    hand = HandGeometry()
    depth = TILTED.copy()
    depth[100:107, 200:207] = 0.0
    c = np.vstack([grid_circles(), [[203, 103, 40, 0.1]]])
    poses = localize_circles(c, depth, INTR)
    T = to_hand_poses(poses, hand)
    ok = poses.valid
    assert T.shape == (ok.sum(), 4, 4) and not ok[-1]
    R = T[:, :3, :3]
    np.testing.assert_allclose(R.transpose(0, 2, 1) @ R, np.tile(np.eye(3), (len(T), 1, 1)), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    approach, binormal, axis = R[:, :, 0], R[:, :, 1], R[:, :, 2]
    np.testing.assert_allclose(approach, -poses.normal[ok], atol=1e-15)
    np.testing.assert_allclose(binormal, poses.T_camera_grasp[ok, :3, 1], atol=1e-15)
    np.testing.assert_allclose(axis, np.cross(approach, binormal), atol=1e-15)
    tips = T[:, :3, 3] + hand.depth * approach
    np.testing.assert_allclose(tips, poses.point[ok] + hand.depth / 2 * approach, atol=1e-15)
    np.testing.assert_allclose(T[:, 3], np.tile([0, 0, 0, 1.0], (len(T), 1)), atol=0)


# --------------------------------------------------------------------------------------------
# seeding


def test_seed_points_back_project_exactly():
    depth = np.full((H, W), 0.5)
    depth[50, 60] = 0.0
    depth[400:405, 500:505] = np.nan  # 5x5 window all invalid around (502, 402)
    c = np.array([[320.0, 240.0, 40, 0], [10.3, 20.7, 40, 0.5], [60, 50, 40, 0], [502, 402, 40, 0]])
    pts, kept = seed_points(c, depth, INTR)
    np.testing.assert_array_equal(kept, [True, True, True, False])
    assert pts.shape == (3, 3) and pts.dtype == np.float64
    np.testing.assert_allclose(pts, ray(c[:3, 0], c[:3, 1]) * 0.5, atol=1e-15)


def test_seed_region_radius_rule_and_transform():
    depth = np.full((H, W), 0.5)
    c = np.array([[100, 100, 40.0, 0], [200, 200, 60.0, 0], [300, 300, 200.0, 0]])
    roi = seed_region(c, depth, INTR)
    assert isinstance(roi, RegionOfInterest)
    assert roi.radius == pytest.approx(60.0 * 0.5 / 540.0 / 2, rel=1e-12)
    np.testing.assert_allclose(roi.seeds, ray(c[:, 0], c[:, 1]) * 0.5, atol=1e-15)
    assert seed_region(c, depth, INTR, radius=0.02).radius == 0.02
    small, big = c.copy(), c.copy()
    small[:, 2], big[:, 2] = 1.0, 1000.0
    assert seed_region(small, depth, INTR).radius == 0.01
    assert seed_region(big, depth, INTR).radius == 0.05
    assert seed_region(small, depth, INTR, min_radius=0.002).radius == 0.002
    T = np.eye(4)
    T[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    T[:3, 3] = [0.1, -0.2, 0.3]
    moved = seed_region(c, depth, INTR, T_cloud_camera=T)
    np.testing.assert_allclose(moved.seeds, roi.seeds @ T[:3, :3].T + T[:3, 3], atol=1e-15)
    assert moved.radius == roi.radius


def test_seed_region_none_without_depth():
    c = np.array([[100, 100, 40.0, 0], [200, 200, 60.0, 0]])
    assert seed_region(c, np.zeros((H, W)), INTR) is None
    assert seed_region(c, np.full((H, W), np.nan), INTR) is None
    assert seed_region(np.zeros((0, 4)), np.ones((H, W)), INTR) is None


def test_load_seed_image_errors(tmp_path):
    missing = tmp_path / "nope.png"
    with pytest.raises(GpdInputError, match="nope.png"):
        load_seed_image(missing)
    no_image = tmp_path / "capture.npz"
    np.savez(no_image, depth=np.zeros((4, 4)))
    with pytest.raises(GpdInputError, match="capture.npz.*'image'"):
        load_seed_image(no_image)
    bad = tmp_path / "floaty.npz"
    np.savez(bad, image=np.zeros((4, 4, 3), np.float32))
    with pytest.raises(GpdInputError, match="floaty.npz"):
        load_seed_image(bad)
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip")
    with pytest.raises(GpdInputError, match="junk.npz"):
        load_seed_image(junk)
    (tmp_path / "x.jpg").write_bytes(b"x")
    with pytest.raises(GpdInputError, match="x.jpg.*expected .png or .npz"):
        load_seed_image(tmp_path / "x.jpg")
    with open(tmp_path / "plain.npz", "wb") as fh:  # an .npy under an .npz name
        np.save(fh, np.zeros((4, 4, 3), np.uint8))
    with pytest.raises(GpdInputError, match="plain.npz: not an .npz archive"):
        load_seed_image(tmp_path / "plain.npz")


def test_load_seed_image_png_and_npz(tmp_path):
    img = np.random.default_rng(0).integers(0, 256, (6, 5, 3), dtype=np.uint8)
    (tmp_path / "a.png").write_bytes(encode_png(img))
    np.testing.assert_array_equal(load_seed_image(tmp_path / "a.png"), img)
    np.savez(tmp_path / "a.npz", image=img)
    np.testing.assert_array_equal(load_seed_image(str(tmp_path / "a.npz")), img)


def test_load_seed_image_blue_mug():
    assert BLUE_MUG.exists(), f"shared data missing: {BLUE_MUG} (the tests read ../shared/data)"
    img = load_seed_image(BLUE_MUG)
    assert img.shape == (480, 640, 3) and img.dtype == np.uint8
