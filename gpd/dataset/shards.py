"""One HDF5 shard per object: the exemplars of all its views, written complete or not at all.

Layout of ``<dataset>/shards/<object>.h5`` (h5py)::

    images        (M, C, S, S) uint8, chunks of 64 exemplars, gzip level 4
    labels        (M,) int8        1 = good grasp (FULL antipodal on the mesh, no collision)
    T_cloud_hand  (M, 4, 4) float64  hand poses in the object's frame (the mesh frame), metres
    width         (M,) float32     metres
    view          (M,) int16       index of the view the exemplar was seen in
    views/T_world_camera  (V, 4, 4) float64  camera pose of each view, object frame
    views/points  (V,) int32       points in each rendered view
    attrs: object, mesh_path, mesh_sha256, channels, image (JSON), complete = 1

A shard is written to ``.<object>.h5.tmp`` and renamed when complete; readers see either the
whole shard or none. :func:`shard_checksum` is the sha256 of the file's bytes, recorded in the
manifest so ``gpd dataset verify`` can tell a truncated or altered shard.
"""
from __future__ import annotations

import hashlib
import json
import os
import re
from dataclasses import dataclass

import numpy as np

from ..errors import GpdInputError


@dataclass(frozen=True)
class Shard:
    """The arrays of one shard (see the module doc for shapes); ``views_T`` (V, 4, 4),
    ``views_points`` (V,)."""

    object: str
    images: np.ndarray
    labels: np.ndarray
    T_cloud_hand: np.ndarray
    width: np.ndarray
    view: np.ndarray
    views_T: np.ndarray
    views_points: np.ndarray
    attrs: dict

    def __len__(self) -> int:
        return int(len(self.labels))


def safe_name(name: str) -> str:
    """A file-name-safe version of an object name."""
    return re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("._") or "object"


def shard_path(dataset_dir: str, obj: str) -> str:
    return os.path.join(dataset_dir, "shards", f"{safe_name(obj)}.h5")


def write_shard(path: str, shard: Shard) -> None:
    """Write ``shard`` to ``path`` through a temporary file and a rename."""
    import h5py

    os.makedirs(os.path.dirname(path), exist_ok=True)
    tmp = os.path.join(os.path.dirname(path), "." + os.path.basename(path) + ".tmp")
    try:
        with h5py.File(tmp, "w", track_order=False) as f:
            m = len(shard)
            c, s = (shard.images.shape[1], shard.images.shape[2]) if shard.images.ndim == 4 else (0, 0)
            # no timestamps: the same exemplars give the same bytes (checksums compare builds)
            f.create_dataset("images", data=shard.images, dtype=np.uint8, track_times=False,
                             chunks=(max(1, min(64, m)), c, s, s) if m else None,
                             compression="gzip" if m else None, compression_opts=4 if m else None)
            plain = {"labels": shard.labels.astype(np.int8), "T_cloud_hand": shard.T_cloud_hand.astype(np.float64),
                     "width": shard.width.astype(np.float32), "view": shard.view.astype(np.int16),
                     "views/T_world_camera": shard.views_T.astype(np.float64),
                     "views/points": shard.views_points.astype(np.int32)}
            for name, data in plain.items():
                f.create_dataset(name, data=data, track_times=False)
            for k, v in shard.attrs.items():
                f.attrs[k] = json.dumps(v) if isinstance(v, (dict, list)) else v
            f.attrs["object"] = shard.object
            f.attrs["complete"] = 1
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def read_shard(path: str, images: bool = True) -> Shard:
    """Read a shard (``images=False`` skips the image array); GpdInputError naming the file when
    it is missing, not HDF5, incomplete or lacks a field."""
    import h5py

    if not os.path.isfile(path):
        raise GpdInputError(f"{path}: no such shard")
    try:
        with h5py.File(path, "r") as f:
            if int(f.attrs.get("complete", 0)) != 1:
                raise GpdInputError(f"{path}: shard is incomplete")
            attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
            return Shard(str(attrs["object"]),
                         f["images"][()] if images else np.zeros((0,), np.uint8),
                         f["labels"][()], f["T_cloud_hand"][()], f["width"][()], f["view"][()],
                         f["views/T_world_camera"][()], f["views/points"][()], attrs)
    except GpdInputError:
        raise
    except (OSError, KeyError, ValueError) as e:
        raise GpdInputError(f"{path}: not a readable gpd shard ({' '.join(str(e).split())[:120]})") from None


def finished_shard(path: str) -> Shard | None:
    """The shard at ``path`` without its images when it exists and is complete and readable,
    else None (a build that resumes relabels it)."""
    if not os.path.isfile(path):
        return None
    try:
        return read_shard(path, images=False)
    except GpdInputError:
        return None


def shard_checksum(path: str) -> str:
    """sha256 (hex) of a file's bytes (a shard's, a mesh's)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
