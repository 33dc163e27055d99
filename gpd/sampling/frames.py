"""Local reference (Darboux) frames at sample points (paper section III.A, Fig. 1)."""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


def local_frames(tree: cKDTree, normals: np.ndarray, samples: np.ndarray, nn_radius: float = 0.01,
                 view_points: np.ndarray | None = None) -> np.ndarray:
    """The local frame at each sample, from the cloud normals within ``nn_radius``.

    ``M = sum_i n_i n_i^T`` over the neighbours; its largest eigenvector is the surface normal
    (signed like the mean neighbour normal), its smallest the axis of minimum curvature (on a
    cylinder, the cylinder's axis), and ``binormal = curvature_axis x normal``.

    Args:
        tree: KD-tree over the cloud points (N, 3), metres.
        normals: (N, 3) unit normals of those points.
        samples: (S, 3) sample positions, metres.
        view_points: (S, 3) a camera that saw each sample, metres. The eigenvectors' signs are
            arbitrary; the curvature axis is signed to point towards this camera (or, when it is
            perpendicular to the view, so that the binormal does), which makes the frames, and so
            the candidates, move with the cloud under rigid transforms. The original leaves the
            sign to the eigen-solver.
    Returns:
        (S, 3, 3) float64 rotations with columns [normal, binormal, curvature_axis], det +1.
    """
    samples = np.asarray(samples, dtype=np.float64).reshape(-1, 3)
    s = len(samples)
    if s == 0:
        return np.zeros((0, 3, 3))
    lists = tree.query_ball_point(samples, nn_radius, workers=-1)
    counts = np.fromiter((len(x) for x in lists), dtype=np.int64, count=s)
    idx = np.fromiter((i for x in lists for i in x), dtype=np.int64, count=int(counts.sum()))
    owner = np.repeat(np.arange(s), counts)
    n = normals[idx]
    M = np.zeros((s, 3, 3))
    np.add.at(M, owner, n[:, :, None] * n[:, None, :])
    mean_n = np.zeros((s, 3))
    np.add.at(mean_n, owner, n)
    _, vecs = np.linalg.eigh(M)  # ascending eigenvalues
    normal = vecs[:, :, 2]
    curv = vecs[:, :, 0]
    flip = np.einsum("ij,ij->i", normal, mean_n) < 0
    normal[flip] *= -1
    if view_points is not None:
        v = np.asarray(view_points, dtype=np.float64) - samples
        along = np.einsum("ij,ij->i", curv, v)
        side = np.einsum("ij,ij->i", np.cross(curv, normal), v)
        tiny = np.abs(along) <= 1e-9 * np.linalg.norm(v, axis=1)
        curv[np.where(tiny, side < 0, along < 0)] *= -1
    binormal = np.cross(curv, normal)
    return np.stack([normal, binormal, curv], axis=2)
