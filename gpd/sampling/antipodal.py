"""The antipodal test on a cloud with normals (GPD's training label and "no classification" scorer).

For each hand, take the cloud points inside its closing region and their normals, in the hand frame.
A point is viable for the left finger (at -binormal) when its normal is within the friction cone of
-binormal and it lies within ``extremal_distance`` of the leftmost closing-region point; mirrored
for the right finger. HALF: either side has viable points. FULL: both sides do and, inside the
overlap of the two sides' extents along the approach and the hand axis, each side has at least
``min_viable`` viable points.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from ..config import AntipodalConfig
from ..transforms import invert
from ..types import ANTIPODAL_FULL, ANTIPODAL_HALF, ANTIPODAL_NONE, Cloud, Grasps, HandGeometry


def closing_region_points(grasps: Grasps, points: np.ndarray, hand: HandGeometry,
                          tree: cKDTree | None = None) -> list[np.ndarray]:
    """For each hand, the indices (into ``points`` (N, 3), cloud frame) of the points inside its
    closing region ``x in [0, depth]``, ``|y| < OD/2 - fw``, ``|z| <= height/2`` (hand frame)."""
    if len(grasps) == 0:
        return []
    tree = tree or cKDTree(points)
    inner = hand.outer_diameter / 2 - hand.finger_width
    centre_local = np.array([hand.depth / 2, 0.0, 0.0])
    centres = grasps.position + grasps.T_cloud_hand[:, :3, :3] @ centre_local
    radius = float(np.linalg.norm([hand.depth / 2, inner, hand.height / 2])) + 1e-9
    near = tree.query_ball_point(centres, radius, workers=-1)
    T_hand_cloud = invert(grasps.T_cloud_hand)
    out = []
    for m, idx in enumerate(near):
        idx = np.asarray(idx, dtype=np.int64)
        p = points[idx] @ T_hand_cloud[m, :3, :3].T + T_hand_cloud[m, :3, 3]
        ok = (p[:, 0] >= 0) & (p[:, 0] <= hand.depth) & (np.abs(p[:, 1]) < inner) & (np.abs(p[:, 2]) <= hand.height / 2)
        out.append(np.sort(idx[ok]))
    return out


def antipodal_label(p_hand: np.ndarray, n_hand: np.ndarray, cfg: AntipodalConfig = AntipodalConfig()) -> int:
    """NONE / HALF / FULL for closing-region points (P, 3) and their unit normals (P, 3), hand frame."""
    if len(p_hand) == 0:
        return ANTIPODAL_NONE
    cos_cone = np.cos(cfg.friction_cone_half_angle)
    y = p_hand[:, 1]
    left = (-n_hand[:, 1] > cos_cone) & (y < y.min() + cfg.extremal_distance)
    right = (n_hand[:, 1] > cos_cone) & (y > y.max() - cfg.extremal_distance)
    if not left.any() and not right.any():
        return ANTIPODAL_NONE
    if not (left.any() and right.any()):
        return ANTIPODAL_HALF
    pl, pr = p_hand[left], p_hand[right]
    lo = np.maximum(pl.min(axis=0), pr.min(axis=0))
    hi = np.minimum(pl.max(axis=0), pr.max(axis=0))

    def in_overlap(p):
        return np.count_nonzero((p[:, 0] >= lo[0]) & (p[:, 0] <= hi[0]) & (p[:, 2] >= lo[2]) & (p[:, 2] <= hi[2]))

    if in_overlap(pl) >= cfg.min_viable and in_overlap(pr) >= cfg.min_viable:
        return ANTIPODAL_FULL
    return ANTIPODAL_HALF


def label_antipodal(grasps: Grasps, cloud: Cloud, hand: HandGeometry = HandGeometry(),
                    cfg: AntipodalConfig = AntipodalConfig(), tree: cKDTree | None = None) -> np.ndarray:
    """(M,) int8 antipodal label of each hand on ``cloud`` (which needs normals)."""
    if cloud.normals is None:
        raise ValueError("the antipodal test needs a cloud with normals")
    regions = closing_region_points(grasps, cloud.points, hand, tree)
    T_hand_cloud = invert(grasps.T_cloud_hand) if len(grasps) else np.zeros((0, 4, 4))
    labels = np.empty(len(grasps), dtype=np.int8)
    for m, idx in enumerate(regions):
        R = T_hand_cloud[m, :3, :3]
        p = cloud.points[idx] @ R.T + T_hand_cloud[m, :3, 3]
        labels[m] = antipodal_label(p, cloud.normals[idx] @ R.T, cfg)
    return labels
