"""The grasp image's channel layouts: named constants, read by the encoder, the scorer and the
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

Derived channels (:data:`DERIVED_CHANNELS`) are computed from encoded channels, after the 3x3
dilation, by one function (:func:`select_channels`) that both the encoder and the dataset reader
call; dilation is a per-pixel max over a 3x3 window, so a per-pixel max of dilated channels equals
the dilation of their per-pixel max, and a derived channel read from a stored 15-channel image is
byte for byte what the encoder makes directly:

* ``p1_union``: the per-pixel max of ``p1_occupied`` and ``p1_unobserved``: 0 where neither the
  observed points nor the unobserved volume reach the cell, else the larger of the two averaged
  heightmaps (the one whose surface lies nearer the palm, on average). This is the union channel
  ``I_f = I_u | I_o`` of the approach-axis encoding of Kappler et al. and Herzog et al. as far as
  it can be computed from the 15 stored channels: a heightmap of the union of the two voxel sets
  averaged anew is not (the per-cell counts are not stored).

Layouts are keyed by name (:data:`CHANNEL_LAYOUTS`). The four older layouts are named by their
channel count, and :class:`~gpd.config.ImageConfig` keeps those names as the integers 15, 12, 3
and 1 (what configs, manifests and checkpoints made before names existed hold);
:func:`layout_key` turns any spelling into that canonical form.
"""
from __future__ import annotations

from collections.abc import Mapping

import numpy as np

PROJECTIONS = ("p0", "p1", "p2")
#: For each projection: which hand-frame axis gives image rows (u), columns (v) and the view (w).
PROJECTION_AXES = {"p0": (0, 1, 2), "p1": (2, 1, 0), "p2": (2, 0, 1)}
#: Whether each projection's viewer sits on the positive side of its view axis w (a heightmap
#: value grows towards the viewer): p0 from +axis, p1 from the palm (x = 0), p2 from +closing.
VIEW_FROM_POSITIVE = {"p0": True, "p1": False, "p2": True}
_PER_PROJECTION = ("n_u", "n_v", "n_w", "occupied", "unobserved")

#: The channels the encoder computes itself, in the order of the 15-channel layout.
PRIMITIVE_CHANNELS: tuple[str, ...] = tuple(f"{p}_{c}" for p in PROJECTIONS for c in _PER_PROJECTION)

#: Channels computed from encoded ones: name -> the channels whose per-pixel max it is.
DERIVED_CHANNELS: dict[str, tuple[str, ...]] = {"p1_union": ("p1_occupied", "p1_unobserved")}


class _Layouts(Mapping):
    """Read-only name -> channel names mapping that also accepts the integer names (15 for "15")."""

    def __init__(self, layouts: dict[str, tuple[str, ...]]):
        self._d = dict(layouts)

    def __getitem__(self, key) -> tuple[str, ...]:
        return self._d[_name_or_key(key)]

    def __contains__(self, key) -> bool:
        try:
            return _name_or_key(key) in self._d
        except TypeError:
            return False

    def __iter__(self):
        return iter(self._d)

    def __len__(self) -> int:
        return len(self._d)

    def __repr__(self) -> str:
        return f"CHANNEL_LAYOUTS({self._d!r})"


def _name_or_key(key) -> str:
    if isinstance(key, bool):
        raise TypeError("a layout name is not a bool")
    if isinstance(key, (int, np.integer)):
        return str(int(key))
    if isinstance(key, str):
        return key.strip()
    raise TypeError(f"a layout name is a str or int, not {type(key).__name__}")


#: Channel names, in order, for each layout name. "15" is the paper's representation; "12" drops
#: the unobserved heightmaps; "3" is the normals seen along the hand axis (the curvature axis, the
#: paper's 3-channel baseline); "1" is the occupied heightmap seen along the hand axis;
#: "approach3" is the approach-axis encoding of Kappler et al. and Herzog et al. (occupied,
#: unobserved and their union, seen from the palm along the approach). Indexing also takes the
#: integer names (``CHANNEL_LAYOUTS[15]``).
CHANNEL_LAYOUTS: Mapping[str, tuple[str, ...]] = _Layouts({
    "15": PRIMITIVE_CHANNELS,
    "12": tuple(n for n in PRIMITIVE_CHANNELS if not n.endswith("_unobserved")),
    "3": ("p0_n_u", "p0_n_v", "p0_n_w"),
    "1": ("p0_occupied",),
    "approach3": ("p1_occupied", "p1_unobserved", "p1_union"),
})


def layout_name(layout) -> str:
    """The name (str) of a layout given as its name or, for the count-named ones, its integer;
    ValueError for an unknown layout."""
    try:
        name = _name_or_key(layout)
    except TypeError:
        name = None
    if name not in CHANNEL_LAYOUTS:
        raise ValueError(f"unknown channel layout {layout!r}; choose one of {', '.join(CHANNEL_LAYOUTS)}")
    return name


def layout_key(layout) -> int | str:
    """The canonical value of :attr:`gpd.config.ImageConfig.channels` for a layout: the integer
    for the count-named layouts (15, 12, 3, 1), the name for the others ("approach3")."""
    name = layout_name(layout)
    return int(name) if name.isdigit() else name


def channel_names(layout) -> tuple[str, ...]:
    """The ordered channel names of a layout (name or integer); ValueError for an unknown one."""
    return CHANNEL_LAYOUTS[layout_name(layout)]


def num_channels(layout) -> int:
    """How many channels the images of a layout have."""
    return len(channel_names(layout))


def primitive_channels(names) -> tuple[str, ...]:
    """The encoder-computed channels that ``names`` need (each derived channel replaced by its
    sources), in the order of :data:`PRIMITIVE_CHANNELS`; ValueError for an unknown name."""
    need = set()
    for n in names:
        if n in DERIVED_CHANNELS:
            need.update(DERIVED_CHANNELS[n])
        elif n in PRIMITIVE_CHANNELS:
            need.add(n)
        else:
            raise ValueError(f"unknown channel {n!r}")
    return tuple(n for n in PRIMITIVE_CHANNELS if n in need)


def needs_unobserved(layout) -> bool:
    """Whether images of the layout need the unobserved volume."""
    return any(n.endswith("_unobserved") for n in primitive_channels(channel_names(layout)))


def can_serve(have, want) -> list[str]:
    """The channels of ``want`` that images holding the channels ``have`` can neither pick nor
    derive (empty when they can serve all of them)."""
    have = set(have)
    return [n for n in want
            if n not in have and not (n in DERIVED_CHANNELS and set(DERIVED_CHANNELS[n]) <= have)]


def select_channels(images: np.ndarray, have, want) -> np.ndarray:
    """Images with channels ``want`` from images (M, len(have), S, S) uint8 whose channels are
    named ``have``: picked by name, or derived (:data:`DERIVED_CHANNELS`: per-pixel max).

    Returns (M, len(want), S, S) uint8, a new array unless ``want == have`` (then ``images``).
    ValueError when a channel can be neither picked nor derived.
    """
    have, want = tuple(have), tuple(want)
    if images.ndim != 4 or images.shape[1] != len(have):
        raise ValueError(f"images of shape {images.shape} for {len(have)} channel names")
    if want == have:
        return images
    missing = can_serve(have, want)
    if missing:
        raise ValueError(f"images with channels {list(have)} cannot give {', '.join(missing)}")
    pos = {n: i for i, n in enumerate(have)}
    if all(n in pos for n in want):
        return images[:, [pos[n] for n in want]]
    out = np.empty((images.shape[0], len(want)) + images.shape[2:], dtype=images.dtype)
    for c, n in enumerate(want):
        if n in pos:
            out[:, c] = images[:, pos[n]]
        else:
            src = DERIVED_CHANNELS[n]
            np.maximum(images[:, pos[src[0]]], images[:, pos[src[1]]], out=out[:, c])
            for s in src[2:]:
                np.maximum(out[:, c], images[:, pos[s]], out=out[:, c])
    return out
