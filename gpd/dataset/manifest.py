"""``<dataset>/manifest.json``: what a dataset holds and how it was made.

::

    {"format": "gpd-dataset", "version": 1, "code_version": "0.1.0+<git commit>[.dirty]",
     "code_versions": [every version that worked on it, oldest first: a resumed build adds one], "seed": S,
     "config": {...Config.to_dict()...}, "build": {"views_per_object": 20, ...},
     "channels": 15, "channel_names": [...],
     "objects": [{"object": name, "mesh_path": p, "mesh_sha256": h, "status": "done" | "skipped",
                  "reason": "" , "shard": "shards/<name>.h5", "shard_sha256": h,
                  "counts": {"negative": n0, "positive": n1}, "views": V}],
     "split": {"val_objects": [names], "val_views": [view indices]},
     "counts": {"objects": n, "exemplars": n, "negative": n0, "positive": n1}}

The split is recorded two ways: by object (``val_objects`` are held out whole) and by view
(exemplars seen in ``val_views`` of every object are held out). :func:`split_mask` applies either.
"""
from __future__ import annotations

import json
import os

import numpy as np

from ..errors import GpdInputError

FORMAT = "gpd-dataset"
VERSION = 1


def manifest_path(dataset_dir: str) -> str:
    return os.path.join(dataset_dir, "manifest.json")


def read_manifest(dataset_dir: str) -> dict:
    """The manifest of a dataset directory; GpdInputError naming it when missing or malformed."""
    path = manifest_path(dataset_dir)
    if not os.path.isfile(path):
        raise GpdInputError(f"{dataset_dir}: not a gpd dataset (no manifest.json)")
    try:
        with open(path) as f:
            data = json.load(f)
    except (OSError, ValueError) as e:
        raise GpdInputError(f"{path}: unreadable manifest ({' '.join(str(e).split())[:100]})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise GpdInputError(f"{path}: not a gpd dataset manifest")
    if int(data.get("version", 0)) > VERSION:
        raise GpdInputError(f"{path}: dataset version {data.get('version')} is newer than this gpd reads ({VERSION})")
    return data


def done_objects(manifest: dict) -> list[dict]:
    """The manifest entries of objects whose shard is complete."""
    return [o for o in manifest.get("objects", []) if o.get("status") == "done"]


def split_mask(manifest: dict, obj: str, view: np.ndarray, part: str, by: str = "view") -> np.ndarray:
    """(M,) bool: which exemplars of object ``obj`` (seen in views ``view`` (M,)) belong to
    ``part`` ("train", "val" or "all") under the split ``by`` ("view" or "object")."""
    if part == "all":
        return np.ones(len(view), dtype=bool)
    if part not in ("train", "val"):
        raise ValueError(f"unknown split part {part!r}")
    split = manifest.get("split", {})
    if by == "object":
        held = obj in set(split.get("val_objects", []))
        val = np.full(len(view), held)
    elif by == "view":
        val = np.isin(view, np.asarray(split.get("val_views", []), dtype=np.int64))
    else:
        raise ValueError(f"unknown split kind {by!r}")
    return val if part == "val" else ~val
