"""Step 1 and 2: preprocessing and the region of interest."""
import numpy as np
import pytest

from fixtures import plate_cloud
from gpd.config import PreprocessConfig, TablePlaneConfig
from gpd.preprocess import (crop_workspace, estimate_normals, fit_table_plane, preprocess,
                            remove_statistical_outliers, subsample, voxelize)
from gpd.roi import RegionOfInterest
from gpd.types import Cloud


def test_crop_is_strict():
    c = Cloud.from_points([[0, 0, 0], [1, 0, 0], [0.5, 0.5, 0.5]])
    kept = crop_workspace(c, (0, 1, -1, 1, -1, 1))
    assert kept.points.tolist() == [[0.5, 0.5, 0.5]]


def test_voxel_centroid_and_camera_union():
    a = Cloud.from_points([[0.001, 0.001, 0.001], [0.002, 0.002, 0.002]], camera_position=(0, 0, 1))
    b = Cloud.from_points([[0.0015, 0.0005, 0.0025], [0.0101, 0, 0]], camera_position=(1, 0, 1))
    v = voxelize(Cloud.merge([a, b]), 0.003)
    assert len(v) == 2
    assert np.allclose(v.points[0], [0.0045 / 3, 0.0035 / 3, 0.0055 / 3])  # centroid, not the min corner
    assert v.seen_by.tolist() == [[True, True], [False, True]]


def test_outliers_are_really_removed():
    rng = np.random.default_rng(0)
    pts = np.vstack([rng.normal(scale=0.01, size=(500, 3)), [[1.0, 1.0, 1.0]]])
    out = remove_statistical_outliers(Cloud.from_points(pts), neighbors=10, std_ratio=3.0)
    assert len(out) < len(pts) and not np.any(np.all(out.points == 1.0, axis=1))


def test_normals_face_the_cameras_that_saw_them():
    cloud = plate_cloud().with_normals(None)
    n = estimate_normals(cloud, radius=0.012)
    for k in range(2):
        seen = n.seen_by[:, k]
        to_cam = n.camera_positions[k] - n.points[seen]
        assert np.all(np.einsum("ij,ij->i", n.normals[seen], to_cam) > 0)
    assert np.allclose(np.abs(n.normals[:, 0]), 1.0, atol=1e-6)  # plate faces are x = const


def test_preprocess_does_not_change_its_input():
    cloud = plate_cloud().with_normals(None)
    before = cloud.points.copy()
    out, report = preprocess(cloud, PreprocessConfig(workspace=(-1, 1, -1, 1, -1, 1)))
    assert np.array_equal(cloud.points, before) and cloud.normals is None
    assert out.normals is not None and report.input == len(cloud) >= report.after_outliers == len(out)


def test_table_plane_ransac():
    rng = np.random.default_rng(1)
    table = np.c_[rng.uniform(-0.3, 0.3, (2000, 2)), 0.7 + rng.normal(scale=0.001, size=2000)]
    obj = np.c_[rng.uniform(-0.03, 0.03, (300, 2)), rng.uniform(0.6, 0.68, 300)]  # camera at the origin looks +z
    pts = np.vstack([table, obj])
    plane, inliers = fit_table_plane(pts, rng, TablePlaneConfig(enabled=True), up_hint=np.zeros(3))
    assert abs(abs(plane[2]) - 1) < 1e-3
    assert inliers[:2000].mean() > 0.99 and not inliers[2000:].any()
    height = pts @ plane[:3] + plane[3]
    assert np.all(height[2000:] > 0.01)  # the object (towards the camera) is above the table


def test_subsample_reproducible():
    a = subsample(np.arange(1000), 10, np.random.default_rng(3))
    b = subsample(np.arange(1000), 10, np.random.default_rng(3))
    assert a.tolist() == b.tolist() and len(set(a.tolist())) == 10
    assert subsample(np.arange(5), 10, np.random.default_rng(3)).tolist() == [0, 1, 2, 3, 4]


def test_region_of_interest():
    pts = np.array([[0, 0, 0], [0.1, 0, 0], [0.5, 0.5, 0.5]], dtype=float)
    assert RegionOfInterest.whole().contains(pts).tolist() == [True, True, True]
    assert RegionOfInterest.from_box((-0.05, 0.2, -1, 1, -1, 1)).contains(pts).tolist() == [True, True, False]
    assert RegionOfInterest.from_seeds([[0.5, 0.5, 0.45]], 0.05).contains(pts).tolist() == [False, False, True]
    cloud = Cloud.from_points(pts)
    assert RegionOfInterest.from_indices(cloud, [1]).contains(pts).tolist() == [False, True, False]
    assert RegionOfInterest.from_mask(cloud, [True, False, False]).contains(pts).tolist() == [True, False, False]
    with pytest.raises(ValueError):
        RegionOfInterest.from_indices(cloud, [7])
