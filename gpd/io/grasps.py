"""The grasp JSON schema, shared by ``gpd candidates`` and ``gpd detect``.

::

    {"frame": "cloud", "convention": "gpd: columns approach, binormal, axis; position = hand base centre",
     "units": "metres",
     "grasps": [{"position": [3], "approach": [3], "binormal": [3], "axis": [3], "pose": 4x4,
                 "width": m, "score": null or number, "antipodal": "none|half|full|unknown",
                 "sample": [3]}],
     "timing_s": {...}, "config": {...}}
"""
from __future__ import annotations

import json
import math

import numpy as np

from .atomic import write_atomic
from ..types import Grasps

CONVENTION = "gpd: rotation columns [approach, binormal (closing), axis]; position = hand base centre"
_ANTIPODAL_NAMES = {-1: "unknown", 0: "none", 1: "half", 2: "full"}


def grasps_to_dict(grasps: Grasps, timing_s: dict | None = None, config: dict | None = None,
                   extra: dict | None = None, per_grasp: dict | None = None) -> dict:
    """The JSON-ready dict of ``grasps`` (in their order); ``per_grasp`` maps extra field names to
    (M,) arrays written into each grasp's entry (e.g. ``rank``, ``utility``)."""
    per_grasp = {k: np.asarray(v) for k, v in (per_grasp or {}).items()}
    items = []
    for m in range(len(grasps)):
        T = grasps.T_cloud_hand[m]
        score = float(grasps.score[m])
        items.append({
            "position": T[:3, 3].tolist(),
            "approach": T[:3, 0].tolist(),
            "binormal": T[:3, 1].tolist(),
            "axis": T[:3, 2].tolist(),
            "pose": T.tolist(),
            "width": float(grasps.width[m]),
            "score": None if math.isnan(score) else score,
            "antipodal": _ANTIPODAL_NAMES[int(grasps.antipodal[m])],
            "sample": grasps.sample[m].tolist(),
            **{k: v[m].item() for k, v in per_grasp.items()},
        })
    out = {"frame": grasps.frame, "convention": CONVENTION, "units": "metres", "grasps": items,
           "timing_s": dict(timing_s or {}), "config": config or {}}
    out.update(extra or {})
    return out


def read_json(path: str, what: str = "JSON file"):
    """The content of the JSON file ``path``; GpdInputError naming it when it is missing, a
    directory, unreadable or not valid JSON (``what`` says what it should have been)."""
    from ..errors import GpdInputError
    from .files import read_bytes

    raw = read_bytes(path, what)
    try:
        return json.loads(raw)
    except (json.JSONDecodeError, UnicodeDecodeError):
        raise GpdInputError(f"{path}: not valid JSON (expected a {what})") from None


def write_json_atomic(path: str, data: dict) -> None:
    """Write ``data`` as JSON to ``path``, complete or not at all (:func:`gpd.io.atomic.write_atomic`)."""
    write_atomic(path, lambda f: json.dump(data, f, indent=1), binary=False)
