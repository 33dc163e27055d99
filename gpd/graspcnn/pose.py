"""GraspCNN's grasp pose localisation (the paper's Algorithm 1, equations 3-10): an oriented
diameter circle on an RGB image plus the registered depth image -> a 6-DOF grasp in the camera
frame.

Frames and units
----------------
* Circles follow :mod:`gpd.graspcnn.circles`: (N, 4) float64 ``[x, y, d, theta]`` in pixels and
  radians, closing direction ``(cos theta, -sin theta)`` in pixel coordinates.
* The camera frame is :func:`gpd.io.clouds.depth_to_points`'s: x right, y down, z forward,
  metres; pixel ``(u, v)`` (integer = pixel centre) at depth ``z`` is
  ``((u - cx) z / fx, (v - cy) z / fy, z)``.
* The **grasp frame** (the paper's "Grasp Frame", ``T_camera_grasp``): origin the grasp point P;
  z the unit surface normal at P oriented towards the camera (``dot(z, -P) > 0``); y the closing
  direction; x = y x z (right-handed).
* The **grasp reference frame** (the paper's "Grasp Reference Frame", ``theta = 0``): z the
  normal f; y_ref the direction of the line where the tangent plane meets the camera's plane
  ``y = 0``, ``(-f_z, 0, f_x) / sqrt(f_x^2 + f_z^2)``; x_ref = y_ref x z. For a surface facing the
  camera (``f ~ (0, 0, -1)``) y_ref is ``(1, 0, 0)``, image right, which is where ``theta = 0``
  points. The paper prints ``(f_z, 0, f_x) / sqrt(...)`` (equations 5, 7, 9), which is not
  perpendicular to f (its dot product with f is ``2 f_x f_z``); it is a sign typo, and
  ``(-f_z, 0, f_x)`` is the sign that makes ``theta = 0`` image right for normals that face the
  camera. When the normal lies along the camera's y axis (``f_x = f_z = 0``) the line is
  undefined and y_ref is the camera x axis projected onto the tangent plane.
* The grasp frame is the reference frame turned about z by theta (equations 8-9):
  ``R = R_ref @ Rz(theta)``.

Foreshortening
--------------
Turning by theta *in the tangent plane* (the paper) keeps the closing axis on the image direction
``(cos theta, -sin theta)`` only when the surface faces the camera squarely; on a tilted surface
the projected angle differs (at the principal point, a surface tilted by ``a`` about the camera x
axis maps theta to the image direction ``(cos theta, -cos(a) sin theta)``). ``closing="image"``
instead takes for y the tangent direction that projects exactly onto the circle's image diameter
(the tangent plane cut by the viewing plane through that diameter); x and z are as above.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from ..io.clouds import Intrinsics
from ..types import HandGeometry
from .circles import as_circles

CLOSING_MODES = ("paper", "image")
# A diameter endpoint's ray this close to parallel with the tangent plane (|cos| of the angle
# between the ray and the normal) gives no width; the fronto-parallel estimate d z / fx is used.
_GRAZING_COS = 1e-2
_DEGENERATE = 1e-9


def _readonly(a) -> np.ndarray:
    a = np.array(a, copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class CirclePoses:
    """The grasps localised from N circles; row i belongs to circle i. Read-only arrays.

    Attributes:
        T_camera_grasp: (N, 4, 4) float64, the grasp frame in the camera frame
            (``p_camera = T_camera_grasp @ p_grasp``), metres; see the module docstring.
        point: (N, 3) float64, the grasp point P, camera frame, metres.
        normal: (N, 3) float64 unit surface normal at P, camera frame, towards the camera.
        width: (N,) float64, metres: the circle's diameter on the tangent plane at P.
        valid: (N,) bool; False when there is no valid depth near the centre or too few points to
            fit a normal. Invalid rows hold NaN in every float array.
    """

    T_camera_grasp: np.ndarray
    point: np.ndarray
    normal: np.ndarray
    width: np.ndarray
    valid: np.ndarray

    def __post_init__(self):
        for name in ("T_camera_grasp", "point", "normal", "width", "valid"):
            object.__setattr__(self, name, _readonly(getattr(self, name)))

    def __len__(self) -> int:
        return int(self.valid.shape[0])


def depth_in_metres(depth, intrinsics: Intrinsics) -> np.ndarray:
    """(H, W) float64 metres from stored depth units (``depth_scale`` None = metres); zero,
    negative and non-finite pixels become NaN."""
    z = np.asarray(depth, dtype=np.float64)
    if z.ndim != 2:
        raise ValueError(f"depth must be an (H, W) image, got shape {z.shape}")
    z = z * (1.0 if intrinsics.depth_scale is None else intrinsics.depth_scale)
    return np.where(np.isfinite(z) & (z > 0), z, np.nan)


def pixel_rays(u, v, intrinsics: Intrinsics) -> np.ndarray:
    """Camera rays (..., 3) ``((u - cx) / fx, (v - cy) / fy, 1)`` through pixels ``u`` (column)
    and ``v`` (row) of any broadcastable shape; a ray times a depth is the camera-frame point."""
    u, v = np.broadcast_arrays(np.asarray(u, dtype=np.float64), np.asarray(v, dtype=np.float64))
    return np.stack([(u - intrinsics.cx) / intrinsics.fx, (v - intrinsics.cy) / intrinsics.fy,
                     np.ones_like(u)], axis=-1)


def window_depths(z: np.ndarray, x, y, size: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The ``size`` x ``size`` pixel window around the nearest pixel to each centre ``(x, y)``.

    Args:
        z: (H, W) metres with NaN for invalid pixels (:func:`depth_in_metres`).
        x, y: (N,) centre column and row, pixels; non-finite centres get an all-NaN window.

    Returns:
        u, v: (N, size*size) int64 window pixel columns and rows; zs: (N, size*size) metres,
        NaN where invalid or outside the image; centre: (N,) metres at the nearest pixel (NaN when
        invalid or outside).
    """
    if size < 1:
        raise ValueError(f"window size must be >= 1 pixel, got {size}")
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    ok = np.isfinite(x) & np.isfinite(y) & (np.abs(x) < 1e9) & (np.abs(y) < 1e9)
    u0 = np.where(ok, np.rint(np.where(ok, x, -1)), -10 * size).astype(np.int64)
    v0 = np.where(ok, np.rint(np.where(ok, y, -1)), -10 * size).astype(np.int64)
    off = np.arange(size) - size // 2
    dv, du = np.meshgrid(off, off, indexing="ij")
    u, v = u0[:, None] + du.ravel(), v0[:, None] + dv.ravel()
    h, w = z.shape
    inside = (u >= 0) & (u < w) & (v >= 0) & (v < h)
    zs = np.where(inside, z[np.clip(v, 0, h - 1), np.clip(u, 0, w - 1)], np.nan)
    c_inside = (u0 >= 0) & (u0 < w) & (v0 >= 0) & (v0 < h)
    centre = np.where(c_inside, z[np.clip(v0, 0, h - 1), np.clip(u0, 0, w - 1)], np.nan)
    return u, v, zs, centre


def centre_depth(zs: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """(N,) metres: the centre pixel's depth, or where that is invalid the median of the valid
    window depths ``zs`` (N, M); NaN when the whole window is invalid."""
    out = np.array(centre, dtype=np.float64, copy=True)
    fill = ~np.isfinite(out) & np.isfinite(zs).any(axis=1)
    if fill.any():
        out[fill] = np.nanmedian(zs[fill], axis=1)
    return out


def _fit_normals(pts: np.ndarray, min_points: int) -> tuple[np.ndarray, np.ndarray]:
    """Smallest principal axis of each row's finite points ``pts`` (N, M, 3) -> ((N, 3) unit
    normals, (N,) bool ok: at least ``min_points`` points, not all on one line)."""
    good = np.all(np.isfinite(pts), axis=2)
    count = good.sum(axis=1)
    ok = count >= max(min_points, 3)
    p = np.where(good[..., None], pts, 0.0)
    mean = p.sum(axis=1) / np.maximum(count, 1)[:, None]
    c = np.where(good[..., None], p - mean[:, None], 0.0)
    cov = np.einsum("nmi,nmj->nij", c, c) / np.maximum(count, 1)[:, None, None]
    evals, evecs = np.linalg.eigh(cov)
    ok &= evals[:, 1] > _DEGENERATE * np.maximum(evals[:, 2], 1e-300)
    return evecs[:, :, 0], ok


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def reference_frames(normals: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotations of the grasp reference frame in the camera frame, columns
    ``[x_ref, y_ref, f]`` for unit normals ``f`` (N, 3) (equations 3-7, sign typo fixed: see the
    module docstring)."""
    f = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    n = np.hypot(f[:, 0], f[:, 2])
    line = np.stack([-f[:, 2], np.zeros(len(f)), f[:, 0]], axis=1) / np.maximum(n, 1e-300)[:, None]
    ex_tangent = np.array([1.0, 0.0, 0.0]) - f[:, :1] * f
    y = np.where((n > _DEGENERATE)[:, None], line, _unit(ex_tangent))
    return np.stack([np.cross(y, f), y, f], axis=2)


def rot_z(theta) -> np.ndarray:
    """(N, 3, 3) rotations about z by ``theta`` (N,) radians (equation 8)."""
    t = np.asarray(theta, dtype=np.float64).reshape(-1)
    c, s, o, i = np.cos(t), np.sin(t), np.zeros_like(t), np.ones_like(t)
    return np.stack([c, -s, o, s, c, o, o, o, i], axis=1).reshape(-1, 3, 3)


def _image_closing(P, f, theta, intr: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Tangent directions (N, 3) at P (N, 3) that project onto the image direction
    ``(cos theta, -sin theta)``, and (N,) bool where that direction exists."""
    a, b = np.cos(theta), -np.sin(theta)
    r1 = np.stack([a / intr.fx, b / intr.fy, np.zeros_like(a)], axis=1)
    y = np.cross(np.cross(P, r1), f)
    norm = np.linalg.norm(y, axis=1)
    ok = norm > _DEGENERATE * np.linalg.norm(P, axis=1) * np.linalg.norm(r1, axis=1)
    y = y / np.maximum(norm, 1e-300)[:, None]
    Z = P[:, 2]
    du = intr.fx * (y[:, 0] - P[:, 0] * y[:, 2] / Z)
    dv = intr.fy * (y[:, 1] - P[:, 1] * y[:, 2] / Z)
    return np.where((a * du + b * dv < 0)[:, None], -y, y), ok


def _widths(c: np.ndarray, P: np.ndarray, f: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """(N,) metres: distance between the tangent-plane hits of the rays through the diameter's
    endpoints ``(x, y) +/- d/2 (cos theta, -sin theta)``; ``d z / fx`` where a ray grazes the
    plane or hits it behind the camera."""
    half = 0.5 * c[:, 2:3] * np.stack([np.cos(c[:, 3]), -np.sin(c[:, 3])], axis=1)
    ends = [c[:, :2] + half, c[:, :2] - half]
    rays = [pixel_rays(e[:, 0], e[:, 1], intr) for e in ends]
    offset = np.einsum("ni,ni->n", f, P)
    hits, ok = [], np.ones(len(c), dtype=bool)
    for r in rays:
        fr = np.einsum("ni,ni->n", f, r)
        t = offset / np.where(fr == 0, 1.0, fr)
        ok &= (np.abs(fr) > _GRAZING_COS * np.linalg.norm(r, axis=1)) & (t > 0)
        hits.append(t[:, None] * r)
    return np.where(ok, np.linalg.norm(hits[0] - hits[1], axis=1), c[:, 2] * P[:, 2] / intr.fx)


def localize_circles(circles, depth, intrinsics: Intrinsics, *, normal_window_px: int = 7,
                     min_points: int = 6, closing: str = "paper") -> CirclePoses:
    """Algorithm 1 for each circle.

    Args:
        circles: (N, 4) ``[x, y, d, theta]`` pixels / radians (a single (4,) circle is allowed).
        depth: (H, W) depth registered to the image the circles were found on, stored units
            (``intrinsics.depth_scale`` metres per unit; None = metres); 0 / NaN = no depth.
        intrinsics: the depth camera's pinhole intrinsics, pixels.
        normal_window_px: side of the square pixel window around the centre whose back-projected
            valid pixels give the normal (PCA, smallest axis) and, if the centre pixel has no
            depth, P's depth (their median).
        min_points: fewest valid window pixels for a normal.
        closing: ``"paper"`` (y = the reference y turned by theta in the tangent plane, equation
            9) or ``"image"`` (y = the tangent direction that projects onto the image diameter;
            see the module docstring).

    Steps: (1) P = the ray through ``(x, y)`` (continuous pixels) at the depth of the nearest
    pixel (or the window median); (2) the normal, oriented towards the camera; (3-5) the
    reference frame; (6) the rotation by theta. Width: :func:`_widths`.
    """
    if closing not in CLOSING_MODES:
        raise ValueError(f"closing must be one of {CLOSING_MODES}, got {closing!r}")
    c = as_circles(circles)
    z = depth_in_metres(depth, intrinsics)
    u, v, zs, centre = window_depths(z, c[:, 0], c[:, 1], normal_window_px)
    zc = centre_depth(zs, centre)
    P = pixel_rays(c[:, 0], c[:, 1], intrinsics) * zc[:, None]
    f, ok = _fit_normals(pixel_rays(u, v, intrinsics) * zs[..., None], min_points)
    ok &= np.isfinite(zc) & np.all(np.isfinite(c), axis=1)
    f = np.where((np.einsum("ni,ni->n", f, P) > 0)[:, None], -f, f)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        R = reference_frames(f) @ rot_z(c[:, 3])
        if closing == "image":
            y, has = _image_closing(P, f, c[:, 3], intrinsics)
            y = np.where(has[:, None], y, R[:, :, 1])
            R = np.stack([np.cross(y, f), y, f], axis=2)
        width = _widths(c, P, f, intrinsics)
    T = np.zeros((len(c), 4, 4))
    T[:, :3, :3], T[:, :3, 3], T[:, 3, 3] = R, P, 1.0
    T[~ok] = np.nan
    return CirclePoses(T, _nan_rows(P, ok), _nan_rows(f, ok), _nan_rows(width, ok), ok)


def _nan_rows(a: np.ndarray, ok: np.ndarray) -> np.ndarray:
    return np.where(ok.reshape((-1,) + (1,) * (a.ndim - 1)), a, np.nan)


def to_hand_poses(poses: CirclePoses, hand: HandGeometry) -> np.ndarray:
    """(M, 4, 4) float64 ``T_camera_hand`` in the :mod:`gpd.types` hand convention for the M valid
    rows of ``poses`` (in order), camera frame, metres.

    approach = -z_grasp (into the surface), binormal = y_grasp (the closing direction),
    axis = approach x binormal (= x_grasp). The base centre is put at
    ``P - (hand.depth / 2) * approach``, so the fingers straddle P: the fingertip centre
    (``position + hand.depth * approach``) is ``hand.depth / 2`` beyond the surface point and the
    palm ``hand.depth / 2`` in front of it. The circle gives no grasp depth; half the finger length
    is a neutral choice for the search to refine.
    """
    T = poses.T_camera_grasp[poses.valid]
    approach, binormal = -T[:, :3, 2], T[:, :3, 1]
    out = np.zeros_like(T)
    out[:, :3, :3] = np.stack([approach, binormal, np.cross(approach, binormal)], axis=2)
    out[:, :3, 3] = T[:, :3, 3] - 0.5 * hand.depth * approach
    out[:, 3, 3] = 1.0
    return out
