"""Step 3 of Algorithm 1: search hand candidates around sample points (paper section III.A).

For each sample point p, in its local frame F(p):
  3a. rotate the hand about the chosen local axes (``num_orientations`` angles each);
  3b. slide it over ``num_finger_placements`` lateral offsets spanning the outer diameter, at the
      initial bite; a placement is free when no point lies in a finger or the palm, and is useful
      when at least one point lies in the closing region; keep the middle useful free one;
  3c. push the hand forward along the approach in ``deepen_step`` steps up to the finger depth,
      stopping before the first step that collides;
  3d. keep it when the closing region holds a point; its width is those points' extent along the
      closing direction; filter by aperture, workspace and approach direction.

With ``SearchConfig.floor_clearance`` and a table plane, the table's points (those less than the
clearance above it) take part only in 3c: they stop the push but neither block a placement nor
count in the width (an addition; the original treats the table as any other point).

All samples, rotations and placements of a chunk are evaluated at once with numpy: the loop is
over chunks of samples, never over points or hands.

Differences from the original (atenpas/gpd 2.0), deliberate:
  * the fingers span ``+/-height/2`` about the sample (the original: ``+/-height``);
  * the palm is a box ``palm_depth`` deep behind the finger roots across the outer diameter (the
    original rejects a rotation when any neighbour point in the slab lies behind the base);
  * the middle placement is chosen among free placements whose closing region holds a point
    (the original takes the middle free one and drops the rotation if it is empty);
  * the neighbourhood is the hand's exact bounding sphere, so no point that could touch the hand
    is missed (the original: ``max(OD - fw, depth, height/2)`` = 0.11 m).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..config import SearchConfig
from ..transforms import rotation_about
from ..types import ANTIPODAL_UNKNOWN, Cloud, Grasps, HandGeometry
from .frames import local_frames

_EPS = 1e-12
_TOUCH = 1e-9  # metres: a point this close to the hand body counts as touching it (rounding-proof)


def hand_rotations(hand_axes=(2,), num_orientations: int = 8) -> np.ndarray:
    """Hand orientations in the local frame, (R, 3, 3), columns [approach, closing, hand axis].

    At angle 0 the hand approaches against the normal (approach = -normal, axis = curvature axis).
    Rotating by theta about local axis k; for k = 2 the approach is ``-cos(t) n + sin(t) b``.
    Angles: ``linspace(-pi/2, pi/2, num_orientations + 1)[:-1]``, as the original.
    """
    base = np.diag([-1.0, -1.0, 1.0])
    angles = np.linspace(-np.pi / 2, np.pi / 2, num_orientations + 1)[:-1]
    rots = [rotation_about(np.eye(3)[k], -theta) @ base for k in hand_axes for theta in angles]
    return np.stack(rots)


def finger_placements(hand: HandGeometry, num: int = 10) -> np.ndarray:
    """Lateral offsets (J,) of the hand centre from the sample along the closing direction, metres:
    ``linspace(-(OD - fw)/2, (OD - fw)/2, num)``, the original's finger spacing."""
    half = (hand.outer_diameter - hand.finger_width) / 2
    return np.linspace(-half, half, num)


def push_depths(hand: HandGeometry, step: float) -> np.ndarray:
    """Fingertip positions (K,) along the approach past the sample: init_bite, +step, ... <= depth."""
    k = int(np.floor((hand.depth - hand.init_bite) / step + 1e-9))
    return hand.init_bite + step * np.arange(k + 1)


def search_radius(hand: HandGeometry, placements: np.ndarray, bites: np.ndarray) -> float:
    """Radius about the sample (metres) that holds the hand body in every placement and depth."""
    x = max(abs(bites.min() - hand.depth - hand.palm_depth), abs(bites.max()))
    y = np.abs(placements).max() + hand.outer_diameter / 2
    return float(np.sqrt(x * x + y * y + (hand.height / 2) ** 2)) + 1e-9


@dataclass(frozen=True)
class SearchStats:
    """Counts from one search: rotations tried, rotations with a free useful placement, hands
    after the push, and after each filter."""

    samples: int = 0
    rotations: int = 0
    free: int = 0
    hands: int = 0
    after_width: int = 0
    after_workspace: int = 0
    after_approach: int = 0


def _index_range(lo, hi, start: float, step: float, n: int, open_lo: bool = False, open_hi: bool = False):
    """For values ``start + k * step``, k in [0, n): the index range (k_lo, k_hi) of those in
    ``[lo, hi]`` (ends open with ``open_lo`` / ``open_hi``), elementwise; empty where k_lo > k_hi."""
    a = (np.asarray(lo) - start) / step
    b = (np.asarray(hi) - start) / step
    k_lo = np.floor(a) + 1 if open_lo else np.ceil(a)
    k_hi = np.ceil(b) - 1 if open_hi else np.floor(b)
    return np.clip(k_lo, 0, n).astype(np.int64), np.clip(k_hi, -1, n - 1).astype(np.int64)


def _mark_ranges(slot, k_lo, k_hi, num_slots: int, n: int) -> np.ndarray:
    """(num_slots, n) bool: True at [slot, k] for every k in some range [k_lo, k_hi] of that slot
    (a difference array, so the cost is linear in the number of ranges)."""
    ok = k_lo <= k_hi
    slot, k_lo, k_hi = slot[ok], k_lo[ok], k_hi[ok]
    width = n + 1
    diff = np.bincount(slot * width + k_lo, minlength=num_slots * width)
    diff -= np.bincount(slot * width + k_hi + 1, minlength=num_slots * width)
    return np.cumsum(diff.reshape(num_slots, width), axis=1)[:, :n] > 0


def _in_closing(dy, x, t, hand):
    """Whether a point at lateral offset ``dy`` from the hand centre and approach coordinate ``x``
    lies in the closing region when the fingertips are at ``t`` (elementwise)."""
    inner = hand.outer_diameter / 2 - hand.finger_width
    return (np.abs(dy) < inner) & (x >= t - hand.depth) & (x <= t)


def _choose_placements(g, x, y, G, centres, t0, hand):
    """Step 3b for every slot at once: (has (G,) bool, jstar (G,) int), the middle free placement
    whose closing region holds a point. A point at (x, y) blocks the placements whose fingers
    (x within the finger length) or palm (x within the palm) cover it."""
    J = len(centres)
    c0, dc = centres[0], centres[1] - centres[0]
    half, fw, d, pd = hand.outer_diameter / 2, hand.finger_width, hand.depth, hand.palm_depth
    inner = half - fw
    e = _TOUCH
    at_fingers = (x >= t0 - d - e) & (x <= t0 + e)
    at_palm = (x >= t0 - d - pd - e) & (x <= t0 - d + e)
    gf, yf = g[at_fingers], y[at_fingers]
    gp, yp = g[at_palm], y[at_palm]
    # centre c puts the point in the right finger when y - c in [half - fw, half], left when in [-half, -half + fw]
    ranges = [(gf, *_index_range(yf - half - e, yf - inner + e, c0, dc, J)),
              (gf, *_index_range(yf + inner - e, yf + half + e, c0, dc, J)),
              (gp, *_index_range(yp - half - e, yp + half + e, c0, dc, J))]
    blocked = np.zeros((G, J), dtype=bool)
    for slot, lo, hi in ranges:
        blocked |= _mark_ranges(slot, lo, hi, G, J)
    # closing region: |y - c| < inner, open at both ends
    inside = (x >= t0 - d) & (x <= t0)
    gc, yc = g[inside], y[inside]
    lo, hi = _index_range(yc - inner, yc + inner, c0, dc, J, open_lo=True, open_hi=True)
    filled = _mark_ranges(gc, lo, hi, G, J)
    free = filled & ~blocked
    nfree = free.sum(axis=1)
    rank = np.cumsum(free, axis=1)
    target = (nfree - 1) // 2 + 1  # the original's middle: index ceil(n/2) - 1
    jstar = np.argmax(free & (rank == target[:, None]), axis=1)
    return nfree > 0, jstar


def _push(g, x, dy, G, bites, hand):
    """Step 3c for every slot at once: index (G,) of the deepest fingertip position reached before
    the first step that would put a point in a finger or the palm. A point at (x, dy) is hit by a
    finger for fingertip positions t in [x, x + d] (by the palm up to x + d + palm_depth); a point
    between the fingers only by the palm, for t in [x + d, x + d + palm_depth]."""
    half, fw, d, pd = hand.outer_diameter / 2, hand.finger_width, hand.depth, hand.palm_depth
    K, t0, step = len(bites), bites[0], (bites[1] - bites[0]) if len(bites) > 1 else 1.0
    e = _TOUCH
    ady = np.abs(dy)
    finger_lat = (ady >= half - fw - e) & (ady <= half + e)
    between = ady < half - fw - e
    lo_f, hi_f = _index_range(x - e, x + d + pd + e, t0, step, K)
    lo_p, hi_p = _index_range(x + d - e, x + d + pd + e, t0, step, K)
    lo = np.where(finger_lat, lo_f, np.where(between, lo_p, K))
    hi = np.where(finger_lat, hi_f, np.where(between, hi_p, -1))
    first = np.maximum(lo, 1)  # the initial bite is free by construction
    hits = first <= hi
    first_block = np.full(G, K, dtype=np.int64)
    np.minimum.at(first_block, g[hits], first[hits])
    return first_block - 1


def search_hands(cloud: Cloud, sample_indices: np.ndarray, hand: HandGeometry = HandGeometry(),
                 cfg: SearchConfig = SearchConfig(), tree: cKDTree | None = None,
                 chunk: int = 64, table_plane: np.ndarray | None = None) -> tuple[Grasps, SearchStats]:
    """Hand candidates for the samples ``cloud.points[sample_indices]``.

    Args:
        cloud: preprocessed cloud with normals.
        sample_indices: (S,) int indices of the sample points.
        chunk: samples evaluated together (bounds memory: about chunk x cloud size booleans).
        table_plane: (4,) ``[a, b, c, d]``, unit normal up, in the cloud frame, or None; used only
            with ``cfg.floor_clearance`` (then its points less than that above the plane are the
            table: see the module doc).
    Returns:
        The candidates (score NaN, antipodal unknown), ordered by sample then rotation, and counts.
    """
    if cloud.normals is None:
        raise ValueError("search_hands needs a cloud with normals")
    sample_indices = np.asarray(sample_indices, dtype=np.int64)
    points = cloud.points
    tree = tree or cKDTree(points)
    L = hand_rotations(cfg.hand_axes, cfg.num_orientations)
    R = len(L)
    centres = finger_placements(hand, cfg.num_finger_placements)
    J = len(centres)
    bites = push_depths(hand, cfg.deepen_step)
    t0 = bites[0]
    radius = search_radius(hand, centres, bites)
    slab_shared = bool(np.allclose(L[:, :, 2], L[0, :, 2]))
    samples_all = points[sample_indices]
    seen_by = cloud.camera_positions[np.argmax(cloud.seen_by[sample_indices], axis=1)]
    frames_all = local_frames(tree, cloud.normals, samples_all, cfg.nn_radius, view_points=seen_by)
    sq_norms = np.einsum("ij,ij->i", points, points)
    floor = np.zeros(len(points), dtype=bool)
    if cfg.floor_clearance is not None and table_plane is not None:
        plane = np.asarray(table_plane, dtype=np.float64)
        floor = points @ plane[:3] + plane[3] < cfg.floor_clearance
    out_T, out_w, out_s = [], [], []
    n_rot = n_free = 0
    for c0 in range(0, len(sample_indices), chunk):
        samples = samples_all[c0:c0 + chunk]
        frames = frames_all[c0:c0 + chunk]
        S = len(samples)
        # Neighbours of every sample in the chunk at once, as dense (N, S) BLAS products: within
        # the search radius and, when all rotations share the hand axis, inside the finger slab.
        box = np.flatnonzero(np.all((points >= samples.min(axis=0) - radius)
                                    & (points <= samples.max(axis=0) + radius), axis=1))
        pts = points[box]
        near = (sq_norms[box, None] - 2.0 * (pts @ samples.T) + np.einsum("ij,ij->i", samples, samples)) <= radius ** 2
        if slab_shared:
            axis = frames @ L[0, :, 2]  # (S, 3) the hand axis in the cloud frame
            z = pts @ axis.T - np.einsum("ij,ij->i", samples, axis)
            near &= np.abs(z) <= hand.height / 2 + _TOUCH
        owner, pid = np.nonzero(near.T)
        pid = box[pid]
        q = np.einsum("pi,pij->pj", points[pid] - samples[owner], frames[owner])  # local coords
        # 3a. every (sample, rotation) pair is a "slot" g = s * R + r
        g_list, x_list, y_list, f_list = [], [], [], []
        on_floor = floor[pid]
        for r in range(R):
            h = q @ L[r]
            ok = (h[:, 0] >= t0 - hand.depth - hand.palm_depth - _TOUCH) & (h[:, 0] <= bites[-1] + _TOUCH)
            if not slab_shared:
                ok &= np.abs(h[:, 2]) <= hand.height / 2 + _TOUCH
            g_list.append(owner[ok] * R + r)
            x_list.append(h[ok, 0])
            y_list.append(h[ok, 1])
            f_list.append(on_floor[ok])
        g = np.concatenate(g_list)
        x = np.concatenate(x_list)
        y = np.concatenate(y_list)
        fl = np.concatenate(f_list)  # the table's points (floor_clearance): they only stop the push
        G = S * R
        n_rot += G
        # 3b. finger placements at the initial bite
        has, jstar = _choose_placements(g[~fl], x[~fl], y[~fl], G, centres, t0, hand)
        n_free += int(has.sum())
        # 3c. push forward until contact
        sel = has[g]
        gs, xs = g[sel], x[sel]
        dys = y[sel] - centres[jstar[gs]]
        tstar = bites[np.clip(_push(gs, xs, dys, G, bites, hand), 0, None)]
        # 3d. closing region at the final depth: width
        inside = _in_closing(dys, xs, tstar[gs], hand) & ~fl[sel]
        ymin = np.full(G, np.inf)
        ymax = np.full(G, -np.inf)
        np.minimum.at(ymin, gs[inside], dys[inside])
        np.maximum.at(ymax, gs[inside], dys[inside])
        valid = has & np.isfinite(ymin)
        gv = np.flatnonzero(valid)
        s_idx, r_idx = gv // R, gv % R
        rot = frames[s_idx] @ L[r_idx]  # columns approach, binormal, axis in the cloud frame
        base_local = np.stack([tstar[gv] - hand.depth, centres[jstar[gv]], np.zeros(len(gv))], axis=1)
        T = np.zeros((len(gv), 4, 4))
        T[:, :3, :3] = rot
        T[:, :3, 3] = samples[s_idx] + np.einsum("mij,mj->mi", rot, base_local)
        T[:, 3, 3] = 1.0
        out_T.append(T)
        out_w.append(ymax[gv] - ymin[gv])
        out_s.append(samples[s_idx])
    if out_T:
        m = sum(len(t) for t in out_T)
        grasps = Grasps(np.concatenate(out_T), np.concatenate(out_w), np.full(m, np.nan),
                        np.concatenate(out_s), np.full(m, ANTIPODAL_UNKNOWN, np.int8), cloud.frame)
    else:
        grasps = Grasps.empty(cloud.frame)
    n_pushed = len(grasps)
    keep = (grasps.width >= cfg.min_aperture) & (grasps.width <= cfg.max_aperture)
    grasps = grasps[keep]
    n_width = len(grasps)
    if cfg.hand_workspace is not None:
        lo, hi = np.asarray(cfg.hand_workspace[0::2]), np.asarray(cfg.hand_workspace[1::2])
        grasps = grasps[np.all((grasps.position >= lo) & (grasps.position <= hi), axis=1)]
    n_ws = len(grasps)
    if cfg.approach_direction is not None:
        cosang = grasps.approach @ np.asarray(cfg.approach_direction)
        grasps = grasps[cosang >= np.cos(cfg.approach_max_angle) - _EPS]
    return grasps, SearchStats(len(sample_indices), n_rot, n_free, n_pushed, n_width, n_ws, len(grasps))
