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
from ..neighbours import points_in_hand_box
from ..types import ANTIPODAL_FULL, ANTIPODAL_HALF, ANTIPODAL_NONE, Cloud, Grasps, HandGeometry


def closing_region_pairs(grasps: Grasps, points: np.ndarray, hand: HandGeometry, tree: cKDTree | None = None):
    """The cloud points inside each hand's closing region ``x in [0, depth]``, ``|y| < OD/2 - fw``,
    ``|z| <= height/2`` (hand frame), for all hands at once.

    Returns ``(owner, index, p_hand)``: (P,) hand of each pair, (P,) index into ``points``, and
    (P, 3) the point in that hand's frame, metres; pairs grouped by hand.
    """
    lo, hi = hand.closing_region()
    return points_in_hand_box(grasps.T_cloud_hand, points, lo, hi, tree, open_y=True, anchors=grasps.sample)


def _labels(owner: np.ndarray, p: np.ndarray, n: np.ndarray, m: int, cfg: AntipodalConfig) -> np.ndarray:
    """(m,) labels from closing-region pairs: hand ``owner`` (P,), points ``p`` and unit normals
    ``n`` (P, 3) in that hand's frame."""
    cos_cone = np.cos(cfg.friction_cone_half_angle)
    y = p[:, 1]
    ymin, ymax = np.full(m, np.inf), np.full(m, -np.inf)
    np.minimum.at(ymin, owner, y)
    np.maximum.at(ymax, owner, y)
    left = (-n[:, 1] > cos_cone) & (y < ymin[owner] + cfg.extremal_distance)
    right = (n[:, 1] > cos_cone) & (y > ymax[owner] - cfg.extremal_distance)
    n_left = np.bincount(owner[left], minlength=m)
    n_right = np.bincount(owner[right], minlength=m)
    labels = np.where((n_left > 0) | (n_right > 0), ANTIPODAL_HALF, ANTIPODAL_NONE).astype(np.int8)
    # overlap of the two sides' extents along the approach (x) and the hand axis (z)
    lo, hi = np.full((m, 2), -np.inf), np.full((m, 2), np.inf)
    for side in (left, right):
        smin, smax = np.full((m, 2), np.inf), np.full((m, 2), -np.inf)
        np.minimum.at(smin, owner[side], p[side][:, [0, 2]])
        np.maximum.at(smax, owner[side], p[side][:, [0, 2]])
        lo, hi = np.maximum(lo, smin), np.minimum(hi, smax)
    in_overlap = np.all((p[:, [0, 2]] >= lo[owner]) & (p[:, [0, 2]] <= hi[owner]), axis=1)
    ok_left = np.bincount(owner[left & in_overlap], minlength=m) >= cfg.min_viable
    ok_right = np.bincount(owner[right & in_overlap], minlength=m) >= cfg.min_viable
    labels[(n_left > 0) & (n_right > 0) & ok_left & ok_right] = ANTIPODAL_FULL
    return labels


def antipodal_label(p_hand: np.ndarray, n_hand: np.ndarray, cfg: AntipodalConfig = AntipodalConfig()) -> int:
    """NONE / HALF / FULL for one hand's closing-region points (P, 3) and unit normals (P, 3),
    hand frame."""
    p_hand = np.asarray(p_hand, dtype=np.float64).reshape(-1, 3)
    return int(_labels(np.zeros(len(p_hand), np.int64), p_hand, np.asarray(n_hand).reshape(-1, 3), 1, cfg)[0])


def label_antipodal(grasps: Grasps, cloud: Cloud, hand: HandGeometry = HandGeometry(),
                    cfg: AntipodalConfig = AntipodalConfig(), tree: cKDTree | None = None) -> np.ndarray:
    """(M,) int8 antipodal label of each hand on ``cloud`` (which needs normals), all hands at once."""
    if cloud.normals is None:
        raise ValueError("the antipodal test needs a cloud with normals")
    owner, index, p = closing_region_pairs(grasps, cloud.points, hand, tree)
    R_hand_cloud = np.swapaxes(grasps.T_cloud_hand[:, :3, :3], 1, 2)
    n = np.einsum("pij,pj->pi", R_hand_cloud[owner], cloud.normals[index])
    return _labels(owner, p, n, len(grasps), cfg)
