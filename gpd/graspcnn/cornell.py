"""The Cornell grasping dataset: ``pcdXXXXr.png`` images with ``pcdXXXXcpos.txt`` /
``pcdXXXXcneg.txt`` rectangles, the random image split, and the paper's augmentation (random
translation and rotation, then a centre crop of 416 x 416).

Pixel and angle conventions are those of :mod:`gpd.graspcnn.circles`.
"""
from __future__ import annotations

import logging
import math
import os
import re
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from ..errors import GpdInputError
from ..io.png import read_png
from .circles import rectangles_to_circles, wrap_angle

log = logging.getLogger(__name__)

CROP = 416
_IMAGE = re.compile(r"^pcd(\d{4})r\.png$")


def read_rectangles(path) -> tuple[np.ndarray, int]:
    """Rectangles (N, 4, 2) float64 pixels from a Cornell ``cpos``/``cneg`` file (four ``x y``
    lines per rectangle) and the number of rectangles skipped because a corner is NaN (a few of
    Cornell's files have them). GpdInputError naming the file for anything unreadable."""
    path = os.fspath(path)
    try:
        with open(path) as f:
            lines = [ln.split() for ln in f if ln.strip()]
    except FileNotFoundError:
        raise GpdInputError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise GpdInputError(f"{path}: cannot read ({getattr(e, 'strerror', None) or e})") from None
    if len(lines) % 4:
        raise GpdInputError(f"{path}: {len(lines)} corner lines, not a multiple of 4")
    pts = np.empty((len(lines), 2))
    for i, ln in enumerate(lines):
        if len(ln) != 2:
            raise GpdInputError(f"{path}: line {i + 1}: expected 'x y', got {' '.join(ln)[:40]!r}")
        try:
            pts[i] = float(ln[0]), float(ln[1])
        except ValueError:
            raise GpdInputError(f"{path}: line {i + 1}: not numbers: {' '.join(ln)[:40]!r}") from None
    rects = pts.reshape(-1, 4, 2)
    ok = np.all(np.isfinite(rects), axis=(1, 2))
    return rects[ok], int((~ok).sum())


@dataclass(frozen=True, eq=False)
class CornellImage:
    """One Cornell image: ``rgb`` (H, W, 3) uint8; ``positive`` / ``negative`` rectangles
    (N, 4, 2) float64 pixels; ``name`` like ``pcd0100``."""

    name: str
    rgb: np.ndarray
    positive: np.ndarray
    negative: np.ndarray

    @property
    def circles(self) -> np.ndarray:
        """(N, 4) ground-truth circles from the positive rectangles."""
        return rectangles_to_circles(self.positive) if len(self.positive) else np.zeros((0, 4))


def load_cornell(directory, names=None) -> list[CornellImage]:
    """Every ``pcdXXXXr.png`` in ``directory`` (sorted by name) with its rectangles; ``names``
    (like ``["pcd0100"]``) restricts the set. An image without a ``cpos`` file is an error; a
    missing ``cneg`` file means no negatives."""
    directory = os.fspath(directory)
    if not os.path.isdir(directory):
        raise GpdInputError(f"{directory}: not a directory of Cornell images")
    found = sorted(f for f in os.listdir(directory) if _IMAGE.match(f))
    if names is not None:
        wanted = set(names)
        missing = wanted - {f[:-5] for f in found}
        if missing:
            raise GpdInputError(f"{directory}: no image for {sorted(missing)[:5]}")
        found = [f for f in found if f[:-5] in wanted]
    if not found:
        raise GpdInputError(f"{directory}: no pcdXXXXr.png images")
    out, skipped = [], 0
    for f in found:
        name = f[:-5]
        pos, n_bad = read_rectangles(os.path.join(directory, name + "cpos.txt"))
        neg_path = os.path.join(directory, name + "cneg.txt")
        neg = read_rectangles(neg_path)[0] if os.path.exists(neg_path) else np.zeros((0, 4, 2))
        skipped += n_bad
        out.append(CornellImage(name, read_png(os.path.join(directory, f)), pos, neg))
    if skipped:
        log.info("%s: skipped %d positive rectangles with NaN corners", directory, skipped)
    return out


def split_images(n: int, rng: np.random.Generator, test_fraction: float = 0.15) -> tuple[np.ndarray, np.ndarray]:
    """The paper's random image-wise split: (train indices, test indices), each sorted, with
    ``round(n * test_fraction)`` (at least 1 when n > 1) images held out."""
    if not 0 < test_fraction < 1:
        raise ValueError(f"test_fraction must be in (0, 1), got {test_fraction}")
    n_test = max(1, int(round(n * test_fraction))) if n > 1 else 0
    order = rng.permutation(n)
    return np.sort(order[n_test:]), np.sort(order[:n_test])


def crop_affine(shape, crop: int = CROP, shift=(0.0, 0.0), rotation: float = 0.0) -> np.ndarray:
    """(2, 3) affine ``A`` mapping source pixel coordinates ``[x, y, 1]`` to crop coordinates:
    the crop is centred at the image centre plus ``shift`` (pixels, x y) and turned by
    ``rotation`` radians counter-clockwise as displayed (the crop's content turns by +rotation)."""
    h, w = shape[:2]
    c, s = math.cos(rotation), math.sin(rotation)
    R = np.array([[c, s], [-s, c]])
    centre = np.array([(w - 1) / 2 + shift[0], (h - 1) / 2 + shift[1]])
    t = np.array([(crop - 1) / 2, (crop - 1) / 2]) - R @ centre
    return np.column_stack([R, t])


def warp_image(rgb: np.ndarray, A: np.ndarray, crop: int = CROP) -> np.ndarray:
    """The (crop, crop, 3) uint8 image seen through affine ``A`` (source -> crop, as from
    :func:`crop_affine`), bilinear, black outside the source."""
    R, t = A[:, :2], A[:, 2]
    if np.allclose(R, np.eye(2)) and np.allclose(t, np.round(t)):  # a whole-pixel shift: a plain copy
        x0, y0 = int(round(-t[0])), int(round(-t[1]))
        h, w = rgb.shape[:2]
        out = np.zeros((crop, crop, 3), np.uint8)
        ys, xs = slice(max(y0, 0), min(y0 + crop, h)), slice(max(x0, 0), min(x0 + crop, w))
        out[ys.start - y0:ys.stop - y0, xs.start - x0:xs.stop - x0] = rgb[ys, xs]
        return out
    q = np.stack(np.meshgrid(np.arange(crop, dtype=np.float64), np.arange(crop, dtype=np.float64)), -1)  # (y, x, [x, y])
    src = (q - t) @ np.linalg.inv(R).T  # (crop, crop, 2) source x, y
    coords = np.stack([src[..., 1], src[..., 0]])
    out = np.empty((crop, crop, 3), np.uint8)
    for ch in range(3):
        out[..., ch] = np.clip(np.round(ndimage.map_coordinates(rgb[..., ch].astype(np.float32), coords, order=1,
                                                                mode="constant", cval=0.0)), 0, 255)
    return out


def warp_circles(circles: np.ndarray, A: np.ndarray, rotation: float, crop: int = CROP) -> np.ndarray:
    """Circles (N, 4) in source pixels -> (K, 4) in crop pixels, keeping those whose centre lies
    inside the crop; the diameter is unchanged (a rigid warp) and theta turns by ``rotation``."""
    c = np.asarray(circles, dtype=np.float64).reshape(-1, 4)
    xy = c[:, :2] @ A[:, :2].T + A[:, 2]
    out = np.column_stack([xy, c[:, 2], wrap_angle(c[:, 3] + rotation)])
    inside = np.all((xy >= -0.5) & (xy < crop - 0.5), axis=1)
    return out[inside]


def centre_crop(image: CornellImage, crop: int = CROP) -> tuple[np.ndarray, np.ndarray]:
    """The evaluation input: the centre (crop, crop) of the image and its circles in crop
    pixels."""
    A = crop_affine(image.rgb.shape, crop)
    return warp_image(image.rgb, A, crop), warp_circles(image.circles, A, 0.0, crop)


def augment(image: CornellImage, rng: np.random.Generator, *, max_shift: float = 50.0,
            max_rotation: float = math.pi, crop: int = CROP) -> tuple[np.ndarray, np.ndarray]:
    """One training sample: a random translation of up to ``max_shift`` pixels in x and y and a
    random rotation in ``[-max_rotation, max_rotation]`` radians, then the centre (crop, crop).
    Returns the uint8 image and its circles in crop pixels."""
    shift = rng.uniform(-max_shift, max_shift, size=2)
    rot = float(rng.uniform(-max_rotation, max_rotation))
    A = crop_affine(image.rgb.shape, crop, shift, rot)
    return warp_image(image.rgb, A, crop), warp_circles(image.circles, A, rot, crop)

