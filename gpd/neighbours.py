"""Which cloud points lie inside a box fixed to each hand: all hands at once, no loop over points."""
from __future__ import annotations

import itertools

import numpy as np
from scipy.spatial import cKDTree


def _flatten(near) -> tuple[np.ndarray, np.ndarray]:
    """(counts (Q,), indices (sum counts,)) of cKDTree ball-query lists."""
    counts = np.fromiter(map(len, near), dtype=np.int64, count=len(near))
    return counts, np.fromiter(itertools.chain.from_iterable(near), dtype=np.int64, count=int(counts.sum()))


def _ragged_arange(starts: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Concatenation of ``arange(s, s + c)`` for each start s and count c."""
    total = int(counts.sum())
    offsets = np.repeat(np.cumsum(counts) - counts, counts)
    return np.arange(total, dtype=np.int64) - offsets + np.repeat(starts, counts)


def points_in_hand_box(T_cloud_hand: np.ndarray, points: np.ndarray, lo, hi, tree: cKDTree | None = None,
                       open_y: bool = False, anchors: np.ndarray | None = None):
    """The points inside the hand-frame box ``[lo, hi]`` of every hand.

    Args:
        T_cloud_hand: (M, 4, 4) hand poses, cloud frame.
        points: (N, 3) float64, cloud frame, metres.
        lo, hi: (3,) box corners in the hand frame (x approach, y closing, z axis), metres; the
            box is closed, or open along y when ``open_y``.
        tree: a cKDTree of ``points`` to reuse.
        anchors: (M, 3) optional points the hands were built around (their samples). Hands with
            the same anchor and the same hand axis (the candidates of one sample) share one ball
            query and one crop of the slab along that axis, which is much cheaper than a query
            per hand; the result is the same.

    Returns:
        ``(owner, index, p_hand)``: (P,) int64 hand of each pair, (P,) int64 index into
        ``points``, (P, 3) float64 the point in that hand's frame; grouped by hand.
    """
    T = np.asarray(T_cloud_hand, dtype=np.float64).reshape(-1, 4, 4)
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    empty = np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 3))
    if len(T) == 0 or len(points) == 0:
        return empty
    tree = tree or cKDTree(points)
    R, t = T[:, :3, :3], T[:, :3, 3]
    axis = R[:, :, 2]
    # The tree's traversal order is a function of the tree and the query alone: reproducible.
    if anchors is None:
        centres = t + R @ ((lo + hi) / 2)
        counts, index = _flatten(tree.query_ball_point(centres, float(np.linalg.norm((hi - lo) / 2)) + 1e-9,
                                                       workers=-1, return_sorted=False))
        owner = np.repeat(np.arange(len(T)), counts)
    else:
        anchors = np.asarray(anchors, dtype=np.float64).reshape(-1, 3)
        _, first, group = np.unique(np.concatenate([anchors, axis], axis=1), axis=0, return_index=True,
                                    return_inverse=True)
        group = group.reshape(-1)
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        reach = np.linalg.norm(t[:, None, :] + np.einsum("mij,kj->mki", R, corners) - anchors[:, None, :], axis=2).max(axis=1)
        radius = np.zeros(len(first))
        np.maximum.at(radius, group, reach)
        # the slab along the shared axis, relative to the anchor, that any hand of the group needs
        offset = np.einsum("ij,ij->i", t - anchors, axis)
        z_lo, z_hi = np.full(len(first), np.inf), np.full(len(first), -np.inf)
        np.minimum.at(z_lo, group, offset + lo[2])
        np.maximum.at(z_hi, group, offset + hi[2])
        g_counts, g_index = _flatten(tree.query_ball_point(anchors[first], radius + 1e-9, workers=-1,
                                                           return_sorted=False))
        g_owner = np.repeat(np.arange(len(first)), g_counts)
        z = np.einsum("ij,ij->i", points[g_index] - anchors[first][g_owner], axis[first][g_owner])
        keep = (z >= z_lo[g_owner] - 1e-9) & (z <= z_hi[g_owner] + 1e-9)
        g_owner, g_index = g_owner[keep], g_index[keep]
        g_counts = np.bincount(g_owner, minlength=len(first))
        g_start = np.cumsum(g_counts) - g_counts
        counts = g_counts[group]
        owner = np.repeat(np.arange(len(T)), counts)
        index = g_index[_ragged_arange(g_start[group], counts)]
    d = points[index] - t[owner]
    z = np.einsum("ij,ij->i", d, axis[owner])  # the slab along the hand axis is thinnest: crop it first
    ok = (z >= lo[2]) & (z <= hi[2])
    owner, index, d, z = owner[ok], index[ok], d[ok], z[ok]
    x = np.einsum("ij,ij->i", d, R[owner, :, 0])
    y = np.einsum("ij,ij->i", d, R[owner, :, 1])
    ok = (x >= lo[0]) & (x <= hi[0])
    ok &= ((y > lo[1]) & (y < hi[1])) if open_y else ((y >= lo[1]) & (y <= hi[1]))
    return owner[ok], index[ok], np.stack([x[ok], y[ok], z[ok]], axis=1)
