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
import os
import tempfile

from ..errors import GpdInputError
from ..types import Grasps

CONVENTION = "gpd: rotation columns [approach, binormal (closing), axis]; position = hand base centre"
_ANTIPODAL_NAMES = {-1: "unknown", 0: "none", 1: "half", 2: "full"}


def grasps_to_dict(grasps: Grasps, timing_s: dict | None = None, config: dict | None = None,
                   extra: dict | None = None) -> dict:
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
        })
    out = {"frame": grasps.frame, "convention": CONVENTION, "units": "metres", "grasps": items,
           "timing_s": dict(timing_s or {}), "config": config or {}}
    out.update(extra or {})
    return out


def write_json_atomic(path: str, data: dict) -> None:
    """Write ``data`` to a temporary file beside ``path`` and rename it into place."""
    directory = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(directory):
        raise GpdInputError(f"{path}: directory {directory} does not exist")
    if os.path.isdir(path):
        raise GpdInputError(f"{path}: is a directory")
    try:
        fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=".json", dir=directory)
    except OSError as e:
        raise GpdInputError(f"{path}: cannot write in {directory} ({e.strerror or e})") from None
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(data, f, indent=1)
        os.replace(tmp, path)
    except BaseException as e:
        if os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(e, OSError):
            raise GpdInputError(f"{path}: cannot write ({e.strerror or e})") from None
        raise
