"""The unobserved volume: the space behind what the cameras saw (paper section IV.B).

Every observed point is extended away from each camera that saw it, for ``length`` metres, in
steps of one voxel; the extended points are voxelised at ``voxel`` metres. With several cameras a
voxel is unobserved only when it lies in the shadow of every camera (the sets are intersected).
A camera that saw none of the points that can cast a shadow into the region of interest is left
out of the intersection: it says nothing about that region (the original would empty the volume).

The volume is built once per cloud over the region the hands need, as a dense boolean grid (or,
when that grid would be very large, a sorted array of voxel keys), and queried for any points.
It is deterministic: there is no random jitter (the original jitters, unseeded).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..types import Cloud

_MAX_DENSE_CELLS = 48_000_000  # 48 MB of bools; above that the volume is stored sparsely


@dataclass(frozen=True, eq=False)
class UnobservedVolume:
    """Voxels (edge ``voxel`` metres) of the box ``[origin, origin + shape * voxel)``, cloud frame.

    Attributes:
        origin: (3,) float64 min corner, metres, cloud frame.
        voxel: voxel edge, metres.
        shape: (3,) int64 voxels per axis.
        dense: (X, Y, Z) bool occupancy grid, or None when ``keys`` is used.
        keys: (K,) sorted int64 flat indices of unobserved voxels, or None when ``dense`` is used.
    """

    origin: np.ndarray
    voxel: float
    shape: np.ndarray
    dense: np.ndarray | None
    keys: np.ndarray | None

    @property
    def count(self) -> int:
        """Number of unobserved voxels."""
        return int(self.dense.sum()) if self.dense is not None else int(len(self.keys))

    def contains(self, points: np.ndarray) -> np.ndarray:
        """(...,) bool for points (..., 3), cloud frame, metres: inside an unobserved voxel."""
        return self.contains_voxels(np.floor((np.asarray(points) - self.origin) / self.voxel))

    def contains_voxels(self, ijk: np.ndarray) -> np.ndarray:
        """(...,) bool for voxel coordinates (..., 3) (integers, or floats already floored)."""
        ijk = np.asarray(ijk)
        return self.contains_voxel_components(ijk[..., 0], ijk[..., 1], ijk[..., 2])

    def contains_voxel_components(self, i: np.ndarray, j: np.ndarray, k: np.ndarray) -> np.ndarray:
        """Like :meth:`contains_voxels` with the three voxel coordinates as separate arrays."""
        sx, sy, sz = (int(v) for v in self.shape)
        small = self.dense is not None  # dense grids hold < 2**31 cells: int32 indices suffice
        itype, utype = (np.int32, np.uint32) if small else (np.int64, np.uint64)
        i, j, k = (np.asarray(a).astype(itype) for a in (i, j, k))
        # one unsigned comparison per axis rejects negatives and overflows alike
        inside = (i.view(utype) < sx) & (j.view(utype) < sy) & (k.view(utype) < sz)
        flat = (i * itype(sy) + j) * itype(sz) + k
        flat[~inside] = 0
        if self.dense is not None:
            hit = self.dense.reshape(-1)[flat]
        elif len(self.keys):
            pos = np.minimum(np.searchsorted(self.keys, flat), len(self.keys) - 1)
            hit = self.keys[pos] == flat
        else:
            hit = np.zeros(flat.shape, dtype=bool)
        return hit & inside


def unobserved_volume(cloud: Cloud, box_min, box_max, length: float = 0.10, voxel: float = 0.003,
                      chunk: int = 16384) -> UnobservedVolume:
    """The unobserved voxels of ``cloud`` inside the box ``[box_min, box_max]`` (cloud frame, metres).

    Only points within ``length`` of the box can cast a shadow into it, so only those are extended.
    """
    box_min = np.asarray(box_min, dtype=np.float64)
    box_max = np.asarray(box_max, dtype=np.float64)
    shape = np.maximum(np.ceil((box_max - box_min) / voxel).astype(np.int64), 1)
    cells = int(np.prod(shape))
    steps = np.arange(1, int(round(length / voxel)) + 1, dtype=np.float64) * voxel  # (S,) metres
    near = np.all((cloud.points >= box_min - length) & (cloud.points <= box_max + length), axis=1)
    dense = cells <= _MAX_DENSE_CELLS
    shadows = []  # one per camera: a dense bool grid, or sorted unique keys
    for k in range(cloud.num_cameras):
        sel = np.flatnonzero(near & cloud.seen_by[:, k])
        if len(sel) == 0:
            continue  # this camera saw nothing that could shadow the box
        grid = np.zeros(cells, dtype=bool) if dense else None
        keys = []
        for s in range(0, len(sel), chunk):
            p = cloud.points[sel[s:s + chunk]]
            d = p - cloud.camera_positions[k]
            d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
            q = p[:, None, :] + d[:, None, :] * steps[None, :, None]  # (P, S, 3)
            ijk = np.floor((q.reshape(-1, 3) - box_min) / voxel).astype(np.int64)
            ok = np.all((ijk >= 0) & (ijk < shape), axis=1)
            flat = (ijk[ok, 0] * shape[1] + ijk[ok, 1]) * shape[2] + ijk[ok, 2]
            if dense:
                grid[flat] = True
            else:
                keys.append(np.unique(flat))
        shadows.append(grid if dense else np.unique(np.concatenate(keys)))
    if dense:
        grid = np.zeros(cells, dtype=bool)
        if shadows:
            grid = shadows[0]
            for other in shadows[1:]:
                grid &= other
        return UnobservedVolume(box_min, float(voxel), shape, grid.reshape(tuple(shape)), None)
    keys = shadows[0] if shadows else np.zeros(0, np.int64)
    for other in shadows[1:]:
        keys = np.intersect1d(keys, other, assume_unique=True)
    return UnobservedVolume(box_min, float(voxel), shape, None, keys)


def box_grid(lo, hi, spacing: float) -> np.ndarray:
    """(P, 3) the centres of a regular grid of cells at most ``spacing`` metres on a side that
    tiles the box ``[lo, hi]`` (same frame as the box): each cell stands for an equal share of
    the box's volume."""
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    n = np.maximum(np.ceil((hi - lo) / spacing - 1e-9).astype(np.int64), 1)  # 0.08 / 0.004 is 20, not 21
    axes = [lo[a] + (np.arange(n[a]) + 0.5) * (hi[a] - lo[a]) / n[a] for a in range(3)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


def unobserved_fraction(volume: UnobservedVolume, T_cloud_hand: np.ndarray, boxes, spacing: float | None = None,
                        chunk: int = 2_000_000) -> np.ndarray:
    """(M, B) float64 in [0, 1]: the share of each box of ``boxes`` (B pairs ``(min (3,), max
    (3,))``, hand frame, metres) of each hand ``T_cloud_hand`` (M, 4, 4, cloud frame) that lies
    in ``volume``'s unobserved voxels, from :func:`box_grid` cells of ``spacing`` metres (default
    the volume's voxel). Space outside the volume's box counts as observed. A hand's part that
    must go where nothing was seen may meet something the cameras never saw."""
    T = np.asarray(T_cloud_hand, dtype=np.float64).reshape(-1, 4, 4)
    spacing = volume.voxel if spacing is None else float(spacing)
    out = np.zeros((len(T), len(boxes)))
    for b, (lo, hi) in enumerate(boxes):
        g = box_grid(lo, hi, spacing)  # (P, 3) hand frame
        step = max(1, chunk // len(g))
        for s in range(0, len(T), step):
            t = T[s:s + step]
            p = np.einsum("mij,pj->mpi", t[:, :3, :3], g) + t[:, None, :3, 3]  # (m, P, 3) cloud frame
            out[s:s + step, b] = volume.contains(p).mean(axis=1)
    return out
