"""The grasp image's channel layout: one named constant, read by the encoder, the scorer and the
dataset code.

Each of the three projections of the closing region contributes up to five channels:

* ``n_u``, ``n_v``, ``n_w``: mean absolute normal components, in the projection's own axes
  (u = image rows, v = image columns, w = the viewing direction), each in [0, 1];
* ``occupied``: the averaged heightmap of the observed points (0 = empty cell, 1..255 = occupied,
  brighter = nearer the viewer);
* ``unobserved``: the averaged heightmap of the unobserved volume, same scale.

Projections (hand frame: x approach, y closing, z hand axis; see :mod:`gpd.types`):

* ``p0``: viewed along the hand axis (from +z): rows = approach, columns = closing, value = height;
* ``p1``: viewed along the approach (from the palm): rows = hand axis, columns = closing, value = depth;
* ``p2``: viewed along the closing direction (from +y): rows = hand axis, columns = approach,
  value = lateral position.
"""
from __future__ import annotations

PROJECTIONS = ("p0", "p1", "p2")
#: For each projection: which hand-frame axis gives image rows (u), columns (v) and the view (w).
PROJECTION_AXES = {"p0": (0, 1, 2), "p1": (2, 1, 0), "p2": (2, 0, 1)}
#: Whether each projection's viewer sits on the positive side of its view axis w (a heightmap
#: value grows towards the viewer): p0 from +axis, p1 from the palm (x = 0), p2 from +closing.
VIEW_FROM_POSITIVE = {"p0": True, "p1": False, "p2": True}
_PER_PROJECTION = ("n_u", "n_v", "n_w", "occupied", "unobserved")

#: Channel names, in order, for each supported channel count. 15 is the paper's representation;
#: 12 drops the unobserved heightmaps; 3 is the normals seen along the hand axis (the curvature
#: axis, the paper's 3-channel baseline); 1 is the occupied heightmap seen along the hand axis.
CHANNEL_LAYOUTS: dict[int, tuple[str, ...]] = {
    15: tuple(f"{p}_{c}" for p in PROJECTIONS for c in _PER_PROJECTION),
    12: tuple(f"{p}_{c}" for p in PROJECTIONS for c in _PER_PROJECTION if c != "unobserved"),
    3: ("p0_n_u", "p0_n_v", "p0_n_w"),
    1: ("p0_occupied",),
}


def channel_names(num_channels: int) -> tuple[str, ...]:
    """The ordered channel names of a ``num_channels`` image; ValueError for an unknown count."""
    try:
        return CHANNEL_LAYOUTS[num_channels]
    except KeyError:
        raise ValueError(f"unsupported channel count {num_channels}; choose one of {sorted(CHANNEL_LAYOUTS)}") from None
