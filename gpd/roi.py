"""Step 2 of Algorithm 1: the region of interest, where sample points may be drawn.

A region is a box, seed points with a radius, or both (intersected); the whole cloud when neither is
given. Point indices or a mask over a cloud become seed points (the cloud is voxelized later, so
indices would not survive preprocessing). It need not segment an object: a rough region will do.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .errors import GpdInputError
from .types import Cloud


@dataclass(frozen=True, eq=False)
class RegionOfInterest:
    """box: (6,) ``xmin xmax ymin ymax zmin zmax`` metres or None; seeds: (S, 3) metres or None;
    radius: metres, a point is in the region when within ``radius`` of a seed. Cloud frame."""

    box: tuple[float, ...] | None = None
    seeds: np.ndarray | None = None
    radius: float = 0.0

    def __post_init__(self):
        if self.box is not None and len(self.box) != 6:
            raise GpdInputError("roi box: needs 6 numbers xmin xmax ymin ymax zmin zmax")
        if self.seeds is not None:
            s = np.asarray(self.seeds, dtype=np.float64).reshape(-1, 3)
            if not np.all(np.isfinite(s)):
                raise GpdInputError("roi seeds: must be finite")
            s.setflags(write=False)
            object.__setattr__(self, "seeds", s)
            if not self.radius >= 0:
                raise GpdInputError("roi radius: must be >= 0 metres")

    @classmethod
    def whole(cls) -> "RegionOfInterest":
        return cls()

    @classmethod
    def from_box(cls, box) -> "RegionOfInterest":
        return cls(box=tuple(float(v) for v in box))

    @classmethod
    def from_seeds(cls, seeds, radius: float) -> "RegionOfInterest":
        return cls(seeds=np.asarray(seeds, dtype=np.float64), radius=float(radius))

    @classmethod
    def from_indices(cls, cloud: Cloud, indices, radius: float = 0.003) -> "RegionOfInterest":
        """Points ``indices`` of ``cloud`` (before preprocessing), grown by ``radius`` metres."""
        idx = np.asarray(indices, dtype=np.int64)
        if idx.size and (idx.min() < 0 or idx.max() >= len(cloud)):
            raise GpdInputError(f"roi indices: out of range for a cloud of {len(cloud)} points")
        return cls.from_seeds(cloud.points[idx], radius)

    @classmethod
    def from_mask(cls, cloud: Cloud, mask, radius: float = 0.003) -> "RegionOfInterest":
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != (len(cloud),):
            raise GpdInputError(f"roi mask: shape {mask.shape}, expected ({len(cloud)},)")
        return cls.from_seeds(cloud.points[mask], radius)

    def contains(self, points: np.ndarray) -> np.ndarray:
        """(N,) bool: which of ``points`` (N, 3) lie in the region."""
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        inside = np.ones(len(points), dtype=bool)
        if self.box is not None:
            lo, hi = np.asarray(self.box[0::2]), np.asarray(self.box[1::2])
            inside &= np.all((points >= lo) & (points <= hi), axis=1)
        if self.seeds is not None:
            if len(self.seeds) == 0:
                return np.zeros(len(points), dtype=bool)
            d, _ = cKDTree(self.seeds).query(points, k=1, distance_upper_bound=self.radius * (1 + 1e-9) + 1e-12)
            inside &= np.isfinite(d)
        return inside
