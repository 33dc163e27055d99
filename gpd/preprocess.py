"""Step 1 of Algorithm 1: preprocess the viewpoint cloud.

The order is the original's: (NaNs are dropped by the readers) -> workspace crop -> voxel grid ->
statistical outliers -> normals facing the cameras. The table plane and the random subsample act on
the sample points, not on the cloud (see :mod:`gpd.roi` and :func:`subsample`).
Every function returns a new cloud; none changes its input.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .config import PreprocessConfig, TablePlaneConfig
from .types import Cloud

log = logging.getLogger(__name__)


def crop_workspace(cloud: Cloud, workspace) -> Cloud:
    """Points strictly inside the box ``(xmin, xmax, ymin, ymax, zmin, zmax)`` (metres, cloud frame)."""
    if workspace is None:
        return cloud
    lo = np.asarray(workspace[0::2], dtype=np.float64)
    hi = np.asarray(workspace[1::2], dtype=np.float64)
    keep = np.all((cloud.points > lo) & (cloud.points < hi), axis=1)
    return cloud.select(keep)


def voxelize(cloud: Cloud, voxel_size: float) -> Cloud:
    """One point per occupied voxel: the centroid of its points (the original keeps the cell's min
    corner). ``seen_by`` of a voxel is the union of its points'; normals are averaged and
    renormalised. Output order: voxels sorted by their integer key, so results are deterministic."""
    if voxel_size <= 0 or len(cloud) == 0:
        return cloud
    keys = np.floor(cloud.points / voxel_size).astype(np.int64)
    keys -= keys.min(axis=0)
    span = keys.max(axis=0) + 1
    flat = (keys[:, 0] * span[1] + keys[:, 1]) * span[2] + keys[:, 2]
    _, inverse, counts = np.unique(flat, return_inverse=True, return_counts=True)
    m = counts.shape[0]
    pts = np.zeros((m, 3))
    np.add.at(pts, inverse, cloud.points)
    pts /= counts[:, None]
    seen = np.zeros((m, cloud.num_cameras), dtype=bool)
    for k in range(cloud.num_cameras):
        seen[:, k] = np.bincount(inverse, weights=cloud.seen_by[:, k], minlength=m) > 0
    normals = None
    if cloud.normals is not None:
        normals = np.zeros((m, 3))
        np.add.at(normals, inverse, cloud.normals)
        normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    return Cloud(pts, cloud.camera_positions, seen, normals, cloud.frame)


def remove_statistical_outliers(cloud: Cloud, neighbors: int = 20, std_ratio: float = 3.0) -> Cloud:
    """Drop points whose mean distance to their ``neighbors`` nearest neighbours is above the mean
    of that figure over the cloud plus ``std_ratio`` standard deviations (PCL's filter)."""
    if len(cloud) <= neighbors:
        return cloud
    dist, _ = cKDTree(cloud.points).query(cloud.points, k=neighbors + 1, workers=-1)
    mean_d = dist[:, 1:].mean(axis=1)
    keep = mean_d <= mean_d.mean() + std_ratio * mean_d.std()
    return cloud.select(keep)


def orient_normals_to_cameras(cloud: Cloud, normals: np.ndarray) -> np.ndarray:
    """Flip each normal (N, 3) that faces none of the cameras that saw its point; returns (N, 3)."""
    facing = np.zeros(len(cloud), dtype=bool)
    for k in range(cloud.num_cameras):
        to_cam = cloud.camera_positions[k] - cloud.points
        facing |= cloud.seen_by[:, k] & (np.einsum("ij,ij->i", normals, to_cam) >= 0)
    unseen = ~cloud.seen_by.any(axis=1)
    return np.where((facing | unseen)[:, None], normals, -normals)


def estimate_normals(cloud: Cloud, radius: float = 0.03) -> Cloud:
    """Surface normals from the covariance of the neighbours within ``radius`` metres (open3d),
    oriented towards the cameras that saw each point. Points with fewer than 3 neighbours get the
    direction to their first camera."""
    if len(cloud) == 0:
        return cloud.with_normals(np.zeros((0, 3)))
    import open3d as o3d

    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.array(cloud.points)))
    pc.estimate_normals(o3d.geometry.KDTreeSearchParamRadius(radius), fast_normal_computation=False)
    normals = np.asarray(pc.normals).copy()
    bad = ~np.isfinite(normals).all(axis=1) | (np.linalg.norm(normals, axis=1) < 0.5)
    if bad.any():
        first_cam = np.argmax(cloud.seen_by[bad], axis=1)
        d = cloud.camera_positions[first_cam] - cloud.points[bad]
        normals[bad] = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    return cloud.with_normals(orient_normals_to_cameras(cloud, normals))


@dataclass(frozen=True)
class PreprocessReport:
    """Point counts after each step, to explain an empty result."""

    input: int
    after_crop: int
    after_voxel: int
    after_outliers: int


def preprocess(cloud: Cloud, cfg: PreprocessConfig = PreprocessConfig()) -> tuple[Cloud, PreprocessReport]:
    """Crop, voxelize, remove outliers and estimate oriented normals (when the cloud has none)."""
    n0 = len(cloud)
    c = crop_workspace(cloud, cfg.workspace)
    n1 = len(c)
    c = voxelize(c, cfg.voxel_size)
    n2 = len(c)
    if cfg.remove_outliers:
        c = remove_statistical_outliers(c, cfg.outlier_neighbors, cfg.outlier_std_ratio)
    n3 = len(c)
    if c.normals is None:
        c = estimate_normals(c, cfg.normals_radius)
    else:
        c = c.with_normals(orient_normals_to_cameras(c, c.normals))
    log.debug("preprocess: %d -> crop %d -> voxel %d -> outliers %d", n0, n1, n2, n3)
    return c, PreprocessReport(n0, n1, n2, n3)


def fit_table_plane(points: np.ndarray, rng: np.random.Generator,
                    cfg: TablePlaneConfig = TablePlaneConfig(), up_hint: np.ndarray | None = None):
    """RANSAC plane through ``points`` (N, 3).

    Returns ``(plane, inliers)``: plane (4,) float64 ``[a, b, c, d]`` with unit normal (a, b, c)
    and ``a x + b y + c z + d = 0``, oriented so that ``up_hint`` (e.g. a camera position) is on the
    positive side; inliers (N,) bool within ``cfg.distance_threshold``. None, None when N < 3.
    """
    n = len(points)
    if n < 3:
        return None, None
    tri = rng.integers(0, n, size=(cfg.iterations, 3))
    p0, p1, p2 = points[tri[:, 0]], points[tri[:, 1]], points[tri[:, 2]]
    normal = np.cross(p1 - p0, p2 - p0)
    norm = np.linalg.norm(normal, axis=1)
    ok = norm > 1e-12
    if not ok.any():
        return None, None
    normal = normal[ok] / norm[ok, None]
    d = -np.einsum("ij,ij->i", normal, p0[ok])
    best, best_count = 0, -1
    for h in range(len(d)):  # hypotheses x points would not fit in memory for large clouds
        count = int(np.count_nonzero(np.abs(points @ normal[h] + d[h]) < cfg.distance_threshold))
        if count > best_count:
            best, best_count = h, count
    inliers = np.abs(points @ normal[best] + d[best]) < cfg.distance_threshold
    # Refine by least squares on the inliers.
    q = points[inliers]
    centroid = q.mean(axis=0)
    _, _, vt = np.linalg.svd(q - centroid, full_matrices=False)
    nrm = vt[2]
    plane = np.append(nrm, -nrm @ centroid)
    if up_hint is not None and plane[:3] @ np.asarray(up_hint) + plane[3] < 0:
        plane = -plane
    inliers = np.abs(points @ plane[:3] + plane[3]) < cfg.distance_threshold
    return plane, inliers


def subsample(indices: np.ndarray, num: int, rng: np.random.Generator) -> np.ndarray:
    """``num`` of ``indices`` uniformly at random without replacement (all of them, in order, when
    there are no more than ``num``); the result is sorted so that search order is reproducible."""
    indices = np.asarray(indices, dtype=np.int64)
    if len(indices) <= num:
        return indices
    return np.sort(rng.choice(indices, size=num, replace=False))
