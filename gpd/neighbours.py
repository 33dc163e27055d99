"""Which cloud points lie inside a box fixed to each hand: all hands at once, no loop over points."""
from __future__ import annotations

import itertools

import numpy as np
from scipy.spatial import cKDTree


def points_in_hand_box(T_cloud_hand: np.ndarray, points: np.ndarray, lo, hi, tree: cKDTree | None = None,
                       open_y: bool = False):
    """The points inside the hand-frame box ``[lo, hi]`` of every hand.

    Args:
        T_cloud_hand: (M, 4, 4) hand poses, cloud frame.
        points: (N, 3) float64, cloud frame, metres.
        lo, hi: (3,) box corners in the hand frame (x approach, y closing, z axis), metres; the
            box is closed, or open along y when ``open_y``.
        tree: a cKDTree of ``points`` to reuse.

    Returns:
        ``(owner, index, p_hand)``: (P,) int64 hand of each pair, (P,) int64 index into
        ``points``, (P, 3) float64 the point in that hand's frame; grouped by hand.
    """
    T = np.asarray(T_cloud_hand, dtype=np.float64).reshape(-1, 4, 4)
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    if len(T) == 0 or len(points) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 3))
    tree = tree or cKDTree(points)
    R = T[:, :3, :3]
    centres = T[:, :3, 3] + R @ ((lo + hi) / 2)
    radius = float(np.linalg.norm((hi - lo) / 2)) + 1e-9
    # The tree's traversal order is a function of the tree and the query alone: reproducible.
    near = tree.query_ball_point(centres, radius, workers=-1, return_sorted=False)
    counts = np.fromiter(map(len, near), dtype=np.int64, count=len(near))
    index = np.fromiter(itertools.chain.from_iterable(near), dtype=np.int64, count=int(counts.sum()))
    owner = np.repeat(np.arange(len(T)), counts)
    d = points[index] - T[owner, :3, 3]
    z = np.einsum("ij,ij->i", d, R[owner, :, 2])  # the slab along the hand axis is thinnest: crop it first
    ok = (z >= lo[2]) & (z <= hi[2])
    owner, index, d, z = owner[ok], index[ok], d[ok], z[ok]
    x = np.einsum("ij,ij->i", d, R[owner, :, 0])
    y = np.einsum("ij,ij->i", d, R[owner, :, 1])
    ok = (x >= lo[0]) & (x <= hi[0])
    ok &= ((y > lo[1]) & (y < hi[1])) if open_y else ((y >= lo[1]) & (y <= hi[1]))
    return owner[ok], index[ok], np.stack([x[ok], y[ok], z[ok]], axis=1)
