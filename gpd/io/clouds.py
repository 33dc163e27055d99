"""Reading viewpoint clouds from files: PCD, PLY, NPY/NPZ, depth images with intrinsics.

Every reader returns a :class:`gpd.types.Cloud` in the sensor's frame (or the file's frame), with
non-finite points dropped, and raises :class:`GpdInputError` naming the file on bad input.
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..errors import GpdInputError
from ..types import Cloud
from .pcd import read_pcd

CLOUD_EXTENSIONS = (".pcd", ".ply", ".npy", ".npz", ".png")


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics in pixels; ``depth_scale`` is metres per stored depth unit."""

    fx: float
    fy: float
    cx: float
    cy: float
    depth_scale: float = 1.0

    @classmethod
    def from_matrix(cls, K, depth_scale: float = 1.0) -> "Intrinsics":
        K = np.asarray(K, dtype=np.float64).reshape(3, 3)
        return cls(K[0, 0], K[1, 1], K[0, 2], K[1, 2], depth_scale)

    @classmethod
    def from_json(cls, path: str, default_depth_scale: float = 1.0) -> "Intrinsics":
        """``{"fx", "fy", "cx", "cy"}`` or ``{"K": 3x3}`` (alias ``intrinsics_matrix``), optional
        ``"depth_scale"`` (metres per unit)."""
        try:
            with open(path) as f:
                d = json.load(f)
        except FileNotFoundError:
            raise GpdInputError(f"{path}: no such file") from None
        except (json.JSONDecodeError, UnicodeDecodeError):
            raise GpdInputError(f"{path}: not valid JSON intrinsics") from None
        scale = float(d.get("depth_scale", default_depth_scale)) if isinstance(d, dict) else default_depth_scale
        try:
            K = d.get("K", d.get("intrinsics_matrix"))
            if K is not None:
                return cls.from_matrix(K, scale)
            return cls(float(d["fx"]), float(d["fy"]), float(d["cx"]), float(d["cy"]), scale)
        except (KeyError, TypeError, ValueError, AttributeError):
            raise GpdInputError(f"{path}: intrinsics need fx, fy, cx, cy or a 3x3 K") from None


def depth_to_points(depth: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """Back-project a depth image (H, W) (stored units, times ``depth_scale`` = metres) into camera
    frame points (M, 3) float64, metres, x right, y down, z forward; zero and non-finite depth
    pixels are dropped. Row-major pixel order."""
    z = np.asarray(depth, dtype=np.float64) * intr.depth_scale
    h, w = z.shape
    v, u = np.mgrid[0:h, 0:w]
    ok = np.isfinite(z) & (z > 0)
    z = z[ok]
    x = (u[ok] - intr.cx) * z / intr.fx
    y = (v[ok] - intr.cy) * z / intr.fy
    return np.stack([x, y, z], axis=1)


def _finite_cloud(points, normals, camera, path) -> Cloud:
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    ok = np.all(np.isfinite(points), axis=1)
    if normals is not None:
        normals = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
        ok &= np.all(np.isfinite(normals), axis=1)
        normals = normals[ok]
    cam = np.asarray(camera, dtype=np.float64).reshape(-1, 3)
    if not np.all(np.isfinite(cam)):
        raise GpdInputError(f"{path}: camera position {cam.ravel().tolist()} is not finite")
    pts = points[ok]
    return Cloud(pts, cam, np.ones((len(pts), cam.shape[0]), dtype=bool), normals)


def _read_png_depth(path: str) -> np.ndarray:
    import open3d as o3d

    img = o3d.io.read_image(path)
    arr = np.asarray(img)
    if arr.size == 0:
        raise GpdInputError(f"{path}: could not read PNG image")
    if arr.ndim != 2:
        raise GpdInputError(f"{path}: a depth PNG must have one channel, got shape {arr.shape}")
    return arr


def load_cloud(path: str, camera: Sequence[float] | None = None, intrinsics: Intrinsics | None = None) -> Cloud:
    """Read one viewpoint cloud.

    Args:
        path: a ``.pcd``, ``.ply``, ``.npy`` ((N,3) points, (N,6) points+normals, or (H,W) depth
            in metres), ``.npz`` (``points`` [+ ``normals``, ``camera_positions``, ``seen_by``], or
            ``depth`` + ``intrinsics_matrix``) or ``.png`` (16-bit depth in millimetres) file.
        camera: (3,) camera position in the cloud's frame, metres; overrides the file's own
            (PCD VIEWPOINT translation; the origin for depth images and files without one).
        intrinsics: needed for a depth PNG or NPY; an NPZ may carry ``intrinsics_matrix``.
    """
    if not os.path.exists(path):
        raise GpdInputError(f"{path}: no such file")
    if os.path.isdir(path):
        raise GpdInputError(f"{path}: is a directory, not a cloud file")
    if os.path.getsize(path) == 0:
        raise GpdInputError(f"{path}: empty file")
    ext = os.path.splitext(path)[1].lower()
    if camera is not None:
        camera = np.asarray(camera, dtype=np.float64).reshape(3)
        if not np.all(np.isfinite(camera)):
            raise GpdInputError(f"--camera: position {camera.tolist()} is not finite")
    if ext == ".pcd":
        pcd = read_pcd(path)
        f = pcd.fields
        pts = np.stack([f["x"], f["y"], f["z"]], axis=1)
        nrm = None
        if all(k in f for k in ("normal_x", "normal_y", "normal_z")):
            nrm = np.stack([f["normal_x"], f["normal_y"], f["normal_z"]], axis=1)
        cam = pcd.viewpoint[:3] if camera is None else camera
        return _finite_cloud(pts, nrm, cam, path)
    if ext == ".ply":
        import open3d as o3d

        with open(path, "rb") as fh:
            if fh.read(3) != b"ply":
                raise GpdInputError(f"{path}: not a PLY file (no 'ply' magic)")
        pc = o3d.io.read_point_cloud(path, format="ply")
        pts = np.asarray(pc.points)
        if len(pts) == 0:
            raise GpdInputError(f"{path}: PLY holds no vertices (or could not be parsed)")
        nrm = np.asarray(pc.normals) if pc.has_normals() else None
        return _finite_cloud(pts, nrm, np.zeros(3) if camera is None else camera, path)
    if ext in (".npy", ".npz"):
        try:
            data = np.load(path, allow_pickle=False)
        except (ValueError, OSError, EOFError) as e:
            raise GpdInputError(f"{path}: not a readable {ext} file ({str(e).splitlines()[0]})") from None
        if ext == ".npy":
            arr = np.asarray(data)
            if arr.ndim == 2 and arr.shape[1] in (3, 6) and intrinsics is None:
                nrm = arr[:, 3:6] if arr.shape[1] == 6 else None
                return _finite_cloud(arr[:, :3], nrm, np.zeros(3) if camera is None else camera, path)
            if arr.ndim == 2:
                if intrinsics is None:
                    raise GpdInputError(f"{path}: a depth image (shape {arr.shape}) needs intrinsics (--intrinsics)")
                return _finite_cloud(depth_to_points(arr, intrinsics), None,
                                     np.zeros(3) if camera is None else camera, path)
            raise GpdInputError(f"{path}: expected (N,3), (N,6) points or an (H,W) depth image, got shape {arr.shape}")
        keys = set(data.files)
        if "points" in keys:
            pts = np.asarray(data["points"], dtype=np.float64)
            if pts.ndim != 2 or pts.shape[1] != 3:
                raise GpdInputError(f"{path}: 'points' must be (N,3), got {pts.shape}")
            nrm = data["normals"] if "normals" in keys else None
            cams = np.asarray(data["camera_positions"], dtype=np.float64).reshape(-1, 3) if "camera_positions" in keys else np.zeros((1, 3))
            if camera is not None:
                cams = camera.reshape(1, 3)
            if not np.all(np.isfinite(cams)):
                raise GpdInputError(f"{path}: camera position is not finite")
            seen = np.asarray(data["seen_by"], dtype=bool) if "seen_by" in keys and camera is None else np.ones((len(pts), len(cams)), bool)
            if seen.shape != (len(pts), len(cams)):
                raise GpdInputError(f"{path}: 'seen_by' must be (N,K) = {(len(pts), len(cams))}, got {seen.shape}")
            ok = np.all(np.isfinite(pts), axis=1)
            if nrm is not None:
                nrm = np.asarray(nrm, dtype=np.float64)
                if nrm.shape != pts.shape:
                    raise GpdInputError(f"{path}: 'normals' must match 'points' {pts.shape}, got {nrm.shape}")
                ok &= np.all(np.isfinite(nrm), axis=1)
                nrm = nrm[ok]
            return Cloud(pts[ok], cams, seen[ok], nrm)
        if "depth" in keys:
            intr = intrinsics
            if intr is None and "intrinsics_matrix" in keys:
                intr = Intrinsics.from_matrix(data["intrinsics_matrix"])
            if intr is None:
                raise GpdInputError(f"{path}: 'depth' needs intrinsics ('intrinsics_matrix' key or --intrinsics)")
            depth = np.asarray(data["depth"])
            if depth.ndim != 2:
                raise GpdInputError(f"{path}: 'depth' must be (H,W), got {depth.shape}")
            return _finite_cloud(depth_to_points(depth, intr), None, np.zeros(3) if camera is None else camera, path)
        raise GpdInputError(f"{path}: NPZ needs a 'points' or a 'depth' array (has {sorted(keys)})")
    if ext == ".png":
        if intrinsics is None:
            raise GpdInputError(f"{path}: a depth PNG needs intrinsics (--intrinsics FILE.json or --fx/--fy/--cx/--cy)")
        depth = _read_png_depth(path)
        return _finite_cloud(depth_to_points(depth, intrinsics), None, np.zeros(3) if camera is None else camera, path)
    raise GpdInputError(f"{path}: unknown cloud file extension '{ext}' (expected one of {', '.join(CLOUD_EXTENSIONS)})")


def load_clouds(paths: Sequence[str], cameras: Sequence[Sequence[float]] | None = None,
                intrinsics: Intrinsics | None = None) -> Cloud:
    """Read several clouds (one per camera, same frame) and merge them, keeping which camera saw
    each point. ``cameras``, when given, has one (3,) position per path."""
    if cameras is not None and len(cameras) not in (0, len(paths)):
        raise GpdInputError(f"--camera: given {len(cameras)} times for {len(paths)} cloud file(s)")
    clouds = [load_cloud(p, cameras[i] if cameras else None, intrinsics) for i, p in enumerate(paths)]
    return clouds[0] if len(clouds) == 1 else Cloud.merge(clouds)
