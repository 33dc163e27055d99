"""Step 6 of Algorithm 1: choose grasps among the scored candidates (paper section V.D).

Each step is a function of its own, with its limits from :class:`gpd.config.SelectionConfig`:
prune (width, collision, approach cone, score), rank by a weighted utility (score, height, top
grasps, distance from the hand), optionally cluster as the original does, keep the top k.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from .config import SelectionConfig
from .errors import GpdInputError
from .types import Cloud, Grasps, HandGeometry


@dataclass(frozen=True)
class Selection:
    """The chosen grasps, best first.

    grasps: (k) grasps; their score is the classifier's, or with clustering the cluster's
        lower confidence bound.
    utility: (k,) float64, the ranking value (equals the score with the default weights).
    cluster_size: (k,) int64, hands each grasp stands for (1 without clustering).
    counts: hands left after each pruning step, in order.
    """

    grasps: Grasps
    utility: np.ndarray
    cluster_size: np.ndarray
    counts: dict = field(default_factory=dict)


def width_ok(grasps: Grasps, hand: HandGeometry, min_width: float = 0.0, max_width: float | None = None) -> np.ndarray:
    """(M,) bool: the object's width between the fingers lies in ``[min_width, max_width]`` metres
    (``max_width`` None: the hand's maximum opening), limits inclusive to 1 pm."""
    hi = hand.max_opening if max_width is None else max_width
    return (grasps.width >= min_width - 1e-12) & (grasps.width <= hi + 1e-12)  # limits inclusive


def collision_free(grasps: Grasps, hand: HandGeometry, points: np.ndarray | None = None, margin: float = 0.0,
                   obstacles: Sequence = ()) -> np.ndarray:
    """(M,) bool: the hand boxes grown by ``margin`` metres hold no point of ``points`` (N, 3,
    cloud frame; skipped when None or margin is 0) and touch no obstacle mesh (python-fcl)."""
    ok = np.ones(len(grasps), dtype=bool)
    if len(grasps) == 0:
        return ok
    if points is not None and margin > 0 and len(points):
        from .sampling.collision import points_in_hand

        ok &= ~points_in_hand(grasps.T_cloud_hand, points, hand, margin=margin)
    if len(obstacles) and ok.any():
        from .sampling.collision import FclHandChecker

        idx = np.flatnonzero(ok)
        ok[idx[FclHandChecker(hand, meshes=obstacles).in_collision(grasps.T_cloud_hand[idx])]] = False
    return ok


def approach_ok(grasps: Grasps, direction, max_angle: float, T_cloud_frame: np.ndarray | None = None) -> np.ndarray:
    """(M,) bool: the approach lies within ``max_angle`` radians of ``direction`` (3,), which is
    expressed in the frame whose pose in the cloud frame is ``T_cloud_frame`` (4, 4; None: cloud)."""
    d = np.asarray(direction, dtype=np.float64)
    if T_cloud_frame is not None:
        d = np.asarray(T_cloud_frame, dtype=np.float64)[:3, :3] @ d
    d = d / np.linalg.norm(d)
    return grasps.approach @ d >= np.cos(max_angle) - 1e-12


def up_direction(cloud: Cloud, table_plane: np.ndarray | None = None, up=None) -> np.ndarray:
    """(3,) unit "up" in the cloud frame: ``up`` if given, else the table plane's normal (signed
    towards the cameras), else from the cloud's centroid towards the mean camera position."""
    cams = cloud.camera_positions.mean(axis=0)
    centre = cloud.points.mean(axis=0) if len(cloud) else np.zeros(3)
    if up is not None:
        u = np.asarray(up, dtype=np.float64)
    elif table_plane is not None:
        u = np.asarray(table_plane[:3], dtype=np.float64)
        if u @ cams + float(table_plane[3]) < 0:  # the cameras are on the table's upper side
            u = -u
    else:
        u = cams - centre
    n = np.linalg.norm(u)
    return u / n if n > 0 else np.array([0.0, 0.0, 1.0])


def _unit_range(x: np.ndarray) -> np.ndarray:
    span = x.max() - x.min() if len(x) else 0.0
    return (x - x.min()) / span if span > 0 else np.zeros_like(x)


def utility(grasps: Grasps, up: np.ndarray, cfg: SelectionConfig = SelectionConfig(),
            score: np.ndarray | None = None) -> np.ndarray:
    """(M,) the weighted utility of each grasp (see :class:`SelectionConfig`); ``score`` overrides
    ``grasps.score`` (e.g. with cluster confidence bounds)."""
    score = grasps.score if score is None else score
    u = cfg.score_weight * score
    if cfg.height_weight:
        u = u + cfg.height_weight * _unit_range(grasps.sample @ up)
    if cfg.top_weight:
        u = u + cfg.top_weight * (1.0 - grasps.approach @ up) / 2.0
    if cfg.distance_weight and cfg.current_position is not None:
        dist = np.linalg.norm(grasps.position - np.asarray(cfg.current_position), axis=1)
        u = u - cfg.distance_weight * (dist / dist.max() if len(dist) and dist.max() > 0 else dist)
    return np.asarray(u, dtype=np.float64)


def cluster(grasps: Grasps, cfg: SelectionConfig = SelectionConfig()) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Greedy clustering, best score first (the original's inlier test; axes compared up to sign,
    since a hand turned half a turn about its approach is the same grasp).

    Returns ``(representative (C,) indices, size (C,), lower confidence bound (C,))``.
    """
    m = len(grasps)
    order = np.argsort(-grasps.score, kind="stable")
    axis, pos, score = grasps.axis, grasps.position, grasps.score
    cos_max = np.cos(cfg.cluster_axis_angle)
    free = np.ones(m, dtype=bool)
    reps, sizes, bounds = [], [], []
    for i in order:
        if not free[i]:
            continue
        cand = np.flatnonzero(free)
        delta = pos[cand] - pos[i]
        along = delta @ axis[i]
        ortho = np.linalg.norm(delta - along[:, None] * axis[i], axis=1)
        inl = cand[(np.abs(axis[cand] @ axis[i]) >= cos_max) & (np.linalg.norm(delta, axis=1) <= cfg.cluster_distance)
                   & (ortho <= cfg.cluster_orthogonal_distance)]
        free[inl] = False
        free[i] = False
        mean = float(np.mean(score[inl])) if len(inl) else float(score[i])
        n = max(len(inl), 1)
        reps.append(i)
        sizes.append(n)
        bounds.append(mean - cfg.cluster_confidence_z * np.sqrt(max(mean * (1.0 - mean), 0.0) / n))
    return np.array(reps, dtype=np.int64), np.array(sizes, dtype=np.int64), np.array(bounds, dtype=np.float64)


def pose_free_tests(grasps: Grasps, hand: HandGeometry = HandGeometry(),
                    cfg: SelectionConfig = SelectionConfig()) -> dict[str, np.ndarray]:
    """Each of :func:`select_grasps`' tests that moving a hand along its own axes cannot change,
    as an (M,) bool mask over the scored ``grasps``, in selection's order: ``"width"``,
    ``"approach"`` (the approach cone), ``"score"`` (at least ``min_score``)."""
    if len(grasps) == 0:
        empty = np.zeros(0, dtype=bool)
        return {"width": empty, "approach": empty, "score": empty}
    return {"width": width_ok(grasps, hand, cfg.min_width, cfg.max_width), "approach": _in_approach_cone(grasps, cfg),
            "score": grasps.score >= cfg.min_score}


def kept_wherever(grasps: Grasps, hand: HandGeometry = HandGeometry(), cfg: SelectionConfig = SelectionConfig()) -> np.ndarray:
    """(M,) bool: the scored ``grasps`` that pass :func:`select_grasps`' tests which moving a hand
    along its own axes cannot change (width, approach direction, ``min_score``:
    :func:`pose_free_tests`); those it fails are dropped by selection wherever the hand is pushed
    or slid, so they may be dropped first."""
    t = pose_free_tests(grasps, hand, cfg)
    return t["width"] & t["approach"] & t["score"]


def _in_approach_cone(grasps: Grasps, cfg: SelectionConfig) -> np.ndarray:
    """(M,) bool: :func:`approach_ok` with ``cfg``'s cone and frame (all, without a direction)."""
    if cfg.approach_direction is None:
        return np.ones(len(grasps), dtype=bool)
    T = None if cfg.T_cloud_frame is None else np.array(cfg.T_cloud_frame).reshape(4, 4)
    return approach_ok(grasps, cfg.approach_direction, cfg.approach_max_angle, T)


def select_grasps(grasps: Grasps, cloud: Cloud, hand: HandGeometry = HandGeometry(),
                  cfg: SelectionConfig = SelectionConfig(), table_plane: np.ndarray | None = None,
                  obstacles: Sequence = ()) -> Selection:
    """Prune, rank, (cluster), keep the top ``cfg.top_k`` of scored ``grasps`` found in ``cloud``."""
    if len(grasps) and np.isnan(grasps.score).any():
        raise GpdInputError("selection: every grasp needs a score (score them first)")
    counts = {"scored": len(grasps)}
    g = grasps[width_ok(grasps, hand, cfg.min_width, cfg.max_width)]
    counts["width"] = len(g)
    g = g[collision_free(g, hand, cloud.points, cfg.collision_margin, obstacles)]
    counts["collision"] = len(g)
    g = g[_in_approach_cone(g, cfg)]
    counts["approach"] = len(g)
    g = g[g.score >= cfg.min_score]
    counts["score"] = len(g)
    size = np.ones(len(g), dtype=np.int64)
    if cfg.cluster:
        if len(g):
            reps, size, bound = cluster(g, cfg)
            keep = size >= cfg.min_inliers
            g, size = g[reps[keep]].with_scores(bound[keep]), size[keep]
        counts["clusters"] = len(g)
    up = up_direction(cloud, table_plane, cfg.up_direction)
    u = utility(g, up, cfg) if len(g) else np.zeros(0)
    order = np.argsort(-u, kind="stable")[:cfg.top_k]
    return Selection(g[order], u[order], size[order], counts)
