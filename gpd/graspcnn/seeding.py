"""GraspCNN circles as seed regions for GPD's 3-D candidate search: each circle centre, back-projected
through the registered depth image, becomes a seed point of a :class:`gpd.roi.RegionOfInterest`.

Circles follow :mod:`gpd.graspcnn.circles` ((N, 4) ``[x, y, d, theta]``, pixels / radians); the
camera frame is :func:`gpd.io.clouds.depth_to_points`'s (x right, y down, z forward, metres).
"""
from __future__ import annotations

import os
import zipfile
import zlib

import numpy as np

from ..errors import GpdInputError
from ..io.clouds import Intrinsics
from ..io.png import read_png
from ..roi import RegionOfInterest
from ..transforms import transform_points
from .circles import as_circles
from .pose import centre_depth, depth_in_metres, pixel_rays, window_depths


def seed_points(circles, depth, intrinsics: Intrinsics, *, window_px: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """Back-project each circle centre.

    Args:
        circles: (N, 4) circles (a single (4,) circle is allowed).
        depth: (H, W) registered depth, stored units (``intrinsics.depth_scale``; None = metres),
            0 / NaN = no depth.
        window_px: side of the square window whose valid pixels' median depth replaces an invalid
            centre pixel.

    Returns:
        points: (K, 3) float64, metres, camera frame: the ray through the continuous centre
            ``(x, y)`` at the nearest pixel's depth (or the window median), for the K kept circles
            in order.
        kept: (N,) bool, which circles have a point (some valid depth in the window).
    """
    c = as_circles(circles)
    _, _, zs, centre = window_depths(depth_in_metres(depth, intrinsics), c[:, 0], c[:, 1], window_px)
    z = centre_depth(zs, centre)
    kept = np.isfinite(z) & np.all(np.isfinite(c[:, :2]), axis=1)
    return pixel_rays(c[kept, 0], c[kept, 1], intrinsics) * z[kept, None], kept


def seed_region(circles, depth, intrinsics: Intrinsics, *, radius: float | None = None,
                min_radius: float = 0.01, max_radius: float = 0.05, T_cloud_camera=None,
                window_px: int = 5) -> RegionOfInterest | None:
    """A region of the seed points of :func:`seed_points` (in the cloud frame:
    ``T_cloud_camera`` (4, 4), default identity) with ``radius`` metres, or by default the median
    of the kept circles' metric radii ``d * z / fx / 2`` clipped to ``[min_radius, max_radius]``.
    None when no circle has valid depth."""
    c = as_circles(circles)
    pts, kept = seed_points(c, depth, intrinsics, window_px=window_px)
    if not kept.any():
        return None
    if radius is None:
        metric = np.abs(c[kept, 2]) * pts[:, 2] / intrinsics.fx / 2
        metric = metric[np.isfinite(metric)]
        radius = min_radius if metric.size == 0 else float(np.clip(np.median(metric), min_radius, max_radius))
    if T_cloud_camera is not None:
        pts = transform_points(np.asarray(T_cloud_camera, dtype=np.float64).reshape(4, 4), pts)
    return RegionOfInterest.from_seeds(pts, radius)


def load_seed_image(path) -> np.ndarray:
    """The RGB image (H, W, 3) uint8 to find circles on: an 8-bit PNG, or an ``.npz`` capture's
    ``image`` array. GpdInputError naming ``path`` on a missing or unreadable file, a missing
    ``image`` key or a wrong shape / dtype."""
    path = os.fspath(path)
    if not os.path.exists(path):
        raise GpdInputError(f"{path}: no such file")
    if os.path.isdir(path):
        raise GpdInputError(f"{path}: is a directory, not an image file")
    ext = os.path.splitext(path)[1].lower()
    if ext == ".png":
        return read_png(path)
    if ext != ".npz":
        raise GpdInputError(f"{path}: unknown image file extension '{ext}' (expected .png or .npz)")
    try:
        data = np.load(path, allow_pickle=False)
        if not hasattr(data, "files"):
            raise GpdInputError(f"{path}: not an .npz archive")
        with data:
            if "image" not in data.files:
                raise GpdInputError(f"{path}: NPZ has no 'image' array (has {sorted(data.files)})")
            img = np.asarray(data["image"])
    except GpdInputError:
        raise
    except (ValueError, TypeError, OSError, EOFError, zipfile.BadZipFile, zlib.error) as e:
        first = (str(e).splitlines() or [type(e).__name__])[0]
        raise GpdInputError(f"{path}: not a readable .npz capture ({first})") from None
    if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3 or 0 in img.shape:
        raise GpdInputError(f"{path}: 'image' must be (H, W, 3) uint8, got {img.shape} {img.dtype}")
    return img


def seed_from_image(detector, rgb: np.ndarray, depth: np.ndarray, intrinsics: Intrinsics, *,
                    threshold: float = 0.4, top_k: int = 20, radius: float | None = None):
    """Run the circle ``detector`` (:class:`gpd.graspcnn.network.CircleDetector`) on ``rgb``
    (H, W, 3) uint8, registered pixel for pixel with ``depth`` (H, W), and make the seed region.
    Returns (region or None when no circle has depth, circles (K, 4), probabilities (K,))."""
    if rgb.shape[:2] != depth.shape:
        raise GpdInputError(f"seed image is {rgb.shape[1]}x{rgb.shape[0]} px but the depth image is "
                            f"{depth.shape[1]}x{depth.shape[0]}: they must be registered pixel for pixel")
    circles, prob = detector.detect(rgb, threshold=threshold, top_k=top_k)
    region = seed_region(circles, depth, intrinsics, radius=radius) if len(circles) else None
    return region, circles, prob
