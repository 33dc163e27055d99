"""Step 4 of Algorithm 1: encode each candidate as a multi-view image of its closing region.

The steps follow the paper (section IV.B) and the original's ``image_15_channels_strategy``:

1. take the cloud points inside the imaged volume of each hand, in the hand frame (all hands at
   once: one ball query per hand, then vectorised crops);
2. normalise them to the unit cube of the volume;
3. for each projection (see :mod:`gpd.encoding.layout`), bin them into ``size x size`` cells and
   average, per cell, the absolute normal components and the heightmap value;
4. for the 15-channel image, sample the volume on a lattice with the unobserved voxel's spacing,
   look each lattice point up in the unobserved volume (built once for all hands) and average the
   unobserved points' heightmap the same way;
5. dilate every channel 3x3 (grey dilation) and store it as uint8;
6. make the layout's derived channels (``p1_union`` of "approach3") from the dilated ones with
   :func:`gpd.encoding.layout.select_channels`, the function that derives them from stored
   15-channel dataset images too, so both give the same bytes.

Decisions where the original has quirks (``../shared/docs/gpd-reference.md``):

* the volume along the hand axis is ``[-height/2, height/2]``, the fingers' extent; the original
  crops ``[-height, height]``, twice what the hand can close on;
* values have fixed scales instead of a per-image min-max stretch, so the same surface gives the
  same pixel whatever else is in the image: normals ``round(255 * mean |n|)``; heightmaps
  ``1 + round(254 * mean value)`` with 0 reserved for empty cells (the original's stretch makes an
  empty cell and the farthest point both 0);
* normal components are in each projection's own axes (rows, columns, view), so every projection
  reads alike;
* the unobserved channel is deterministic (the original jitters the shadow points, unseeded).
"""
from __future__ import annotations

import dataclasses

import numpy as np
from scipy.spatial import cKDTree

from ..config import ImageConfig
from ..neighbours import points_in_hand_box
from ..types import Cloud, Grasps
from .layout import PROJECTION_AXES, VIEW_FROM_POSITIVE, channel_names, primitive_channels, select_channels
from .unobserved import UnobservedVolume, unobserved_volume


_TOUCH = 1e-9  # metres
_BORDER_BIAS = 1e-6  # pixels


def image_volume(cfg: ImageConfig = ImageConfig()) -> tuple[np.ndarray, np.ndarray]:
    """The imaged box in the hand frame, ``(lo (3,), hi (3,))`` metres."""
    return (np.array([0.0, -cfg.width / 2, -cfg.height / 2]),
            np.array([cfg.depth, cfg.width / 2, cfg.height / 2]))


def lattice_shape(cfg: ImageConfig = ImageConfig()) -> np.ndarray:
    """(3,) int cells per axis of the lattice that samples the imaged volume at about
    ``unobserved_voxel`` spacing (cell centres are looked up in the unobserved volume)."""
    lo, hi = image_volume(cfg)
    return np.maximum(np.round((hi - lo) / cfg.unobserved_voxel).astype(np.int64), 1)


def _cells(u: np.ndarray, projection: str, size: int) -> tuple[np.ndarray, np.ndarray]:
    """Flat cell index (row * size + col) and heightmap value in [0, 1] of unit-cube points (P, 3)."""
    a_u, a_v, a_w = PROJECTION_AXES[projection]
    # The hand is built at its sample point, so that point sits exactly on a cell border (the
    # centre line, and the push steps' multiples of 5 mm): a bias of a millionth of a pixel sends
    # such points to the same cell whatever the frame's rounding.
    rows = np.minimum((u[:, a_u] * size + _BORDER_BIAS).astype(np.int64), size - 1)
    cols = np.minimum((u[:, a_v] * size + _BORDER_BIAS).astype(np.int64), size - 1)
    value = u[:, a_w] if VIEW_FROM_POSITIVE[projection] else 1.0 - u[:, a_w]
    return rows * size + cols, value


def _heightmap_uint8(total: np.ndarray, count: np.ndarray) -> np.ndarray:
    mean = np.divide(total, count, out=np.zeros_like(total), where=count > 0)
    return np.where(count > 0, 1.0 + np.round(254.0 * mean), 0.0).astype(np.uint8)


def _mean_uint8(total: np.ndarray, count: np.ndarray) -> np.ndarray:
    mean = np.divide(total, count, out=np.zeros_like(total), where=count > 0)
    return np.round(255.0 * mean).astype(np.uint8)


def _dilate3(images: np.ndarray, chunk: int = 64) -> np.ndarray:
    """3x3 grey dilation (max filter, edges replicated) over the last two axes of a uint8 array
    (M, C, S, S); on flat rows of images, in chunks that stay in cache."""
    m, s = images.shape[0], images.shape[-1]
    out = np.empty_like(images)
    src_all, dst_all = images.reshape(m, -1, s * s), out.reshape(m, -1, s * s)
    for c0 in range(0, m, chunk):
        a = src_all[c0:c0 + chunk].reshape(-1, s * s)
        h = a.copy()  # horizontal pass: neighbours one element away, fixed up at row ends
        np.maximum(h[:, 1:], a[:, :-1], out=h[:, 1:])
        np.maximum(h[:, :-1], a[:, 1:], out=h[:, :-1])
        h[:, 0::s] = np.maximum(a[:, 0::s], a[:, 1::s])
        h[:, s - 1::s] = np.maximum(a[:, s - 1::s], a[:, s - 2::s])
        v = dst_all[c0:c0 + chunk].reshape(-1, s * s)  # vertical pass: one row (s elements) away
        v[...] = h
        np.maximum(v[:, s:], h[:, :-s], out=v[:, s:])
        np.maximum(v[:, :-s], h[:, s:], out=v[:, :-s])
    return out


#: The hand frame's reflections a grasp can be scored under (:func:`reflected`): name -> the
#: hand-frame axes negated. A parallel-jaw hand is symmetric about its closing plane (x-z, the
#: closing direction negated: "closing") and about the plane of its fingers' middle (x-y, the
#: hand axis negated: "axis"), so each names the same physical grasp; "closing+axis" is the
#: rotation by pi about the approach, which swaps the fingers. The approach is never reflected.
REFLECTIONS: dict[str, tuple[int, ...]] = {"closing": (1,), "axis": (2,), "closing+axis": (1, 2)}


def reflected(grasps: Grasps, name: str) -> Grasps:
    """``grasps`` with their hand frames reflected as :data:`REFLECTIONS` names: the same
    positions, widths and samples, the named axes of ``T_cloud_hand`` negated (a reflection leaves
    the frame left-handed, det -1; the encoder reads only its axes, and the imaged volume is
    symmetric about both planes, so the image shows the same closing region seen in the mirror).
    A new batch; ``grasps`` is not changed."""
    if name not in REFLECTIONS:
        raise ValueError(f"reflected: unknown reflection {name!r}; choose from {sorted(REFLECTIONS)}")
    T = np.array(grasps.T_cloud_hand)
    for axis in REFLECTIONS[name]:
        T[:, :3, axis] *= -1.0
    return dataclasses.replace(grasps, T_cloud_hand=T)


def unobserved_for(grasps: Grasps, cloud: Cloud, cfg: ImageConfig = ImageConfig()) -> UnobservedVolume:
    """The unobserved volume over the region the imaged volumes of ``grasps`` cover."""
    lo, hi = image_volume(cfg)
    r = float(np.linalg.norm(np.maximum(np.abs(lo), np.abs(hi))))
    pos = grasps.position if len(grasps) else np.zeros((1, 3))
    return unobserved_volume(cloud, pos.min(axis=0) - r, pos.max(axis=0) + r,
                             cfg.unobserved_length, cfg.unobserved_voxel)


def encode_images(grasps: Grasps, cloud: Cloud, cfg: ImageConfig = ImageConfig(), tree: cKDTree | None = None,
                  unobserved: UnobservedVolume | None = None, chunk: int = 512) -> np.ndarray:
    """The grasp images of all hands.

    Args:
        grasps: M hands, poses in the frame of ``cloud``.
        cloud: the preprocessed cloud, with normals, cameras and ``seen_by``.
        cfg: channels, size and imaged volume.
        tree: a cKDTree of ``cloud.points`` to reuse.
        unobserved: a prebuilt unobserved volume (used by layouts with unobserved channels:
            "15", "approach3"); built when None.
        chunk: hands per batch of the unobserved lookup (bounds memory).

    Returns:
        (M, C, size, size) uint8 images, channels in the order of
        ``CHANNEL_LAYOUTS[cfg.channels]`` (C = ``cfg.num_channels``).
    """
    if cloud.normals is None:
        raise ValueError("grasp images need a cloud with normals")
    layout_names = channel_names(cfg.channels)
    names = primitive_channels(layout_names)  # what steps 1-5 compute; step 6 derives the rest
    m, s = len(grasps), cfg.size
    out = np.zeros((m, len(names), s, s), dtype=np.uint8)
    if m == 0:
        return np.zeros((m, len(layout_names), s, s), dtype=np.uint8)
    lo, hi = image_volume(cfg)
    extent = hi - lo
    wanted = {p for p in ("p0", "p1", "p2") if any(n.startswith(p) for n in names)}
    column = {name: c for c, name in enumerate(names)}
    # Steps 1-2: points of each hand's volume, normalised to the unit cube.
    # Points the search left touching a finger lie exactly on the volume's border: include what
    # lies within 1 nm of it, so that rounding in another frame cannot drop them.
    owner, index, p_hand = points_in_hand_box(grasps.T_cloud_hand, cloud.points, lo - _TOUCH, hi + _TOUCH, tree,
                                              anchors=grasps.sample)
    u = np.clip((p_hand - lo) / extent, 0.0, np.nextafter(1.0, 0.0))
    R_hand_cloud = np.swapaxes(grasps.T_cloud_hand[:, :3, :3], 1, 2)
    n_abs = np.abs(np.einsum("pij,pj->pi", R_hand_cloud[owner], cloud.normals[index]))
    # Step 3: per projection, per cell averages (over occupied cells only).
    c_total, cells_per_image = len(names), s * s
    flat_out = out.reshape(-1)
    for proj in sorted(wanted):
        cell, value = _cells(u, proj, s)
        flat = owner * cells_per_image + cell
        occupied, compact, count = np.unique(flat, return_inverse=True, return_counts=True)
        base = (occupied // cells_per_image) * (c_total * cells_per_image) + occupied % cells_per_image

        def cell_mean(weights):
            return np.bincount(compact, weights=weights, minlength=len(occupied)) / count

        if f"{proj}_occupied" in column:
            flat_out[base + column[f"{proj}_occupied"] * cells_per_image] = (
                1.0 + np.round(254.0 * cell_mean(value))).astype(np.uint8)
        for k, comp in enumerate(("n_u", "n_v", "n_w")):
            if f"{proj}_{comp}" in column:
                flat_out[base + column[f"{proj}_{comp}"] * cells_per_image] = np.round(
                    255.0 * cell_mean(n_abs[:, PROJECTION_AXES[proj][k]])).astype(np.uint8)
    # Step 4: the unobserved heightmaps: a lattice over the volume looked up in the unobserved
    # volume; each projection sums the lattice along its view axis and each pixel takes the value
    # of the lattice cell under its centre.
    shadow = [p for p in ("p0", "p1", "p2") if f"{p}_unobserved" in column]
    if shadow:
        unobserved = unobserved if unobserved is not None else unobserved_for(grasps, cloud, cfg)
        n = lattice_shape(cfg)
        centres = [(np.arange(k) + 0.5) / k for k in n]  # unit-cube coordinates per axis
        step = extent / n
        for c0 in range(0, m, chunk):
            T = grasps.T_cloud_hand[c0:c0 + chunk]
            R, t = T[:, :3, :3], T[:, :3, 3]
            # voxel coordinates of lattice cell (i, j, k): base + i a_x + j a_y + k a_z, per component
            base = ((t + R @ (lo + 0.5 * step) - unobserved.origin) / unobserved.voxel).astype(np.float32)
            a = (R * (step / unobserved.voxel)[None, None, :]).astype(np.float32)  # (m', 3 comp, 3 axes)
            ii, jj, kk = (np.arange(k, dtype=np.float32) for k in n)
            comps = []
            for c in range(3):
                g = (base[:, c, None, None, None] + ii[None, :, None, None] * a[:, c, 0, None, None, None]
                     + jj[None, None, :, None] * a[:, c, 1, None, None, None]
                     + kk[None, None, None, :] * a[:, c, 2, None, None, None])
                comps.append(np.floor(g, out=g))
            flags = unobserved.contains_voxel_components(*comps).astype(np.float32)  # (m', nx, ny, nz)
            for proj in shadow:
                a_u, a_v, a_w = PROJECTION_AXES[proj]
                w = centres[a_w] if VIEW_FROM_POSITIVE[proj] else 1.0 - centres[a_w]
                total = np.moveaxis(np.tensordot(flags, w.astype(np.float32), axes=([1 + a_w], [0])), 0, 0)
                count = flags.sum(axis=1 + a_w)
                # remaining axes are in increasing order; put rows (a_u) before columns (a_v)
                if a_u > a_v:
                    total, count = np.swapaxes(total, 1, 2), np.swapaxes(count, 1, 2)
                small = _heightmap_uint8(total.astype(np.float64), count.astype(np.float64))
                rows = np.minimum(((np.arange(s) + 0.5) / s * n[a_u]).astype(np.int64), n[a_u] - 1)
                cols = np.minimum(((np.arange(s) + 0.5) / s * n[a_v]).astype(np.int64), n[a_v] - 1)
                out[c0:c0 + chunk, column[f"{proj}_unobserved"]] = small[:, rows][:, :, cols]
    # Step 5: dilation.
    out = _dilate3(out) if cfg.dilate else out
    # Step 6: derived channels (a per-pixel max commutes with the dilation's 3x3 max).
    return select_channels(out, names, layout_names)
