"""Reading viewpoint clouds from files: PCD, PLY, NPY/NPZ, depth images with intrinsics.

Every reader returns a :class:`gpd.types.Cloud` in the sensor's frame (or the file's frame), with
non-finite points dropped, and raises :class:`GpdInputError` naming the file on bad input.
"""
from __future__ import annotations

import contextlib
import math
import os
import tempfile
import zipfile
import zlib
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..errors import GpdInputError
from ..types import Cloud
from .pcd import read_pcd

CLOUD_EXTENSIONS = (".pcd", ".ply", ".npy", ".npz", ".png")
# Metres per stored depth unit when the intrinsics do not say: a 16-bit PNG holds millimetres,
# NPY/NPZ depth holds metres.
DEFAULT_DEPTH_SCALE = {".png": 0.001, ".npy": 1.0, ".npz": 1.0}


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics in pixels; ``depth_scale`` is metres per stored depth unit, or None for
    the depth file's default (:data:`DEFAULT_DEPTH_SCALE`: millimetres for a PNG, metres for
    NPY/NPZ). Raises :class:`GpdInputError` (a ValueError) unless fx, fy are finite and positive,
    cx, cy finite and depth_scale None or finite and positive."""

    fx: float
    fy: float
    cx: float
    cy: float
    depth_scale: float | None = None

    def __post_init__(self):
        for name in ("fx", "fy", "cx", "cy"):
            object.__setattr__(self, name, float(getattr(self, name)))
        if not all(math.isfinite(v) for v in (self.fx, self.fy, self.cx, self.cy)):
            raise GpdInputError(f"intrinsics: fx, fy, cx, cy must be finite, got "
                                f"{[self.fx, self.fy, self.cx, self.cy]}")
        if not (self.fx > 0 and self.fy > 0):
            raise GpdInputError(f"intrinsics: fx, fy must be positive pixels, got {self.fx}, {self.fy}")
        if self.depth_scale is not None:
            object.__setattr__(self, "depth_scale", float(self.depth_scale))
            if not (math.isfinite(self.depth_scale) and self.depth_scale > 0):
                raise GpdInputError(f"intrinsics: depth_scale must be positive metres per unit, got {self.depth_scale}")

    def with_depth_scale(self, depth_scale: float | None) -> "Intrinsics":
        return Intrinsics(self.fx, self.fy, self.cx, self.cy, depth_scale)

    @classmethod
    def from_matrix(cls, K, depth_scale: float | None = None) -> "Intrinsics":
        """From a 3x3 camera matrix ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]``."""
        K = np.asarray(K, dtype=np.float64)
        if K.size != 9:
            raise GpdInputError(f"intrinsics: K must be 3x3, got shape {K.shape}")
        K = K.reshape(3, 3)
        return cls(K[0, 0], K[1, 1], K[0, 2], K[1, 2], depth_scale)

    @classmethod
    def from_json(cls, path: str, default_depth_scale: float | None = None) -> "Intrinsics":
        """``{"fx", "fy", "cx", "cy"}`` or ``{"K": 3x3}`` (alias ``intrinsics_matrix``), optional
        ``"depth_scale"`` (metres per unit; else ``default_depth_scale``)."""
        from .grasps import read_json

        d = read_json(path, "JSON intrinsics file")
        if not isinstance(d, dict):
            raise GpdInputError(f"{path}: intrinsics need fx, fy, cx, cy or a 3x3 K")
        try:
            scale = d.get("depth_scale", default_depth_scale)
            scale = None if scale is None else float(scale)
            K = d.get("K", d.get("intrinsics_matrix"))
            if K is not None:
                return cls.from_matrix(K, scale)
            return cls(float(d["fx"]), float(d["fy"]), float(d["cx"]), float(d["cy"]), scale)
        except GpdInputError as e:
            raise GpdInputError(f"{path}: {e}") from None
        except (KeyError, TypeError, ValueError):
            raise GpdInputError(f"{path}: intrinsics need fx, fy, cx, cy or a 3x3 K") from None


def depth_to_points(depth: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """Back-project a depth image (H, W) (stored units, times ``depth_scale`` = metres; None counts
    as 1) into camera frame points (M, 3) float64, metres, x right, y down, z forward; zero,
    negative and non-finite depth pixels are dropped. Row-major pixel order."""
    z = np.asarray(depth, dtype=np.float64) * (1.0 if intr.depth_scale is None else intr.depth_scale)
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


@contextlib.contextmanager
def _quiet_stderr():
    """Send what C libraries print on file descriptor 2 (open3d's RPly and PNG readers) to an
    anonymous temporary file, so that bad input ends in one error line."""
    try:
        saved = os.dup(2)
    except OSError:  # no stderr to redirect
        yield
        return
    try:
        with tempfile.TemporaryFile() as sink:
            os.dup2(sink.fileno(), 2)
            try:
                yield
            finally:
                os.dup2(saved, 2)
    finally:
        os.close(saved)


def _read_png_depth(path: str) -> np.ndarray:
    import open3d as o3d

    with open(path, "rb") as fh:
        if fh.read(8) != b"\x89PNG\r\n\x1a\n":
            raise GpdInputError(f"{path}: not a PNG file (no PNG signature)")
    with _quiet_stderr():
        img = o3d.io.read_image(path)
    if img.is_empty():
        raise GpdInputError(f"{path}: could not read PNG image")
    arr = np.asarray(img)
    if arr.ndim != 2:
        raise GpdInputError(f"{path}: a depth PNG must have one channel, got shape {arr.shape}")
    return arr


def load_cloud(path: str, camera: Sequence[float] | None = None, intrinsics: Intrinsics | None = None) -> Cloud:
    """Read one viewpoint cloud.

    Args:
        path: a ``.pcd``, ``.ply``, ``.npy`` ((N,3) points, (N,6) points+normals, or any other
            (H,W) depth in metres), ``.npz`` (``points`` [+ ``normals``, ``camera_positions``,
            ``seen_by``], or ``depth`` + ``intrinsics_matrix``) or ``.png`` (16-bit depth in
            millimetres) file.
        camera: (3,) camera position in the cloud's frame, metres; overrides the file's own
            (PCD VIEWPOINT translation; the origin for depth images and files without one).
        intrinsics: needed for a depth PNG or NPY; an NPZ may carry ``intrinsics_matrix``. A
            ``depth_scale`` of None means the file kind's default (:data:`DEFAULT_DEPTH_SCALE`).

    Raises:
        GpdInputError: naming ``path`` (or ``--camera``) on a missing, unreadable or malformed file.
    """
    if not os.path.exists(path):
        raise GpdInputError(f"{path}: no such file")
    if os.path.isdir(path):
        raise GpdInputError(f"{path}: is a directory, not a cloud file")
    if os.path.getsize(path) == 0:
        raise GpdInputError(f"{path}: empty file")
    ext = os.path.splitext(path)[1].lower()
    if camera is not None:
        camera = np.asarray(camera, dtype=np.float64).reshape(-1)
        if camera.shape != (3,):
            raise GpdInputError(f"--camera: needs 3 numbers, got {camera.tolist()}")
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
        with _quiet_stderr():
            pc = o3d.io.read_point_cloud(path, format="ply")
        pts = np.asarray(pc.points)
        if len(pts) == 0:
            raise GpdInputError(f"{path}: PLY holds no vertices (or could not be parsed)")
        nrm = np.asarray(pc.normals) if pc.has_normals() else None
        return _finite_cloud(pts, nrm, np.zeros(3) if camera is None else camera, path)
    if ext in (".npy", ".npz"):
        try:
            return _load_numpy(path, ext, camera, intrinsics)
        except GpdInputError:
            raise
        except (ValueError, TypeError, OSError, EOFError, zipfile.BadZipFile, zlib.error) as e:
            first = (str(e).splitlines() or [type(e).__name__])[0]
            raise GpdInputError(f"{path}: not a readable {ext} cloud ({first})") from None
    if ext == ".png":
        if intrinsics is None:
            raise GpdInputError(f"{path}: a depth PNG needs intrinsics (--intrinsics FILE.json or --fx/--fy/--cx/--cy)")
        depth = _read_png_depth(path)
        return _finite_cloud(depth_to_points(depth, _with_default_scale(intrinsics, ext)), None,
                             np.zeros(3) if camera is None else camera, path)
    raise GpdInputError(f"{path}: unknown cloud file extension '{ext}' (expected one of {', '.join(CLOUD_EXTENSIONS)})")


def load_depth_image(path: str, intrinsics: Intrinsics | None = None) -> tuple[np.ndarray, Intrinsics]:
    """The depth image behind a depth-image cloud file, for work in pixel space (GraspCNN seeds):
    (H, W) float64 depth in stored units and the intrinsics (with their ``depth_scale`` filled
    in). Reads an ``.npz`` with ``depth`` (+ ``intrinsics_matrix``), an (H, W) ``.npy`` or a
    16-bit ``.png``; the last two need ``intrinsics``. GpdInputError naming ``path`` otherwise."""
    ext = os.path.splitext(path)[1].lower()
    if not os.path.isfile(path):
        raise GpdInputError(f"{path}: no such file")
    try:
        if ext == ".npz":
            with np.load(path, allow_pickle=False) as data:
                if "depth" not in data.files:
                    raise GpdInputError(f"{path}: NPZ has no 'depth' image (has {sorted(data.files)})")
                depth = np.asarray(data["depth"], dtype=np.float64)
                if intrinsics is None and "intrinsics_matrix" in data.files:
                    intrinsics = Intrinsics.from_matrix(data["intrinsics_matrix"])
        elif ext == ".npy":
            depth = np.asarray(np.load(path, allow_pickle=False), dtype=np.float64)
        elif ext == ".png":
            depth = _read_png_depth(path).astype(np.float64)
        else:
            raise GpdInputError(f"{path}: not a depth image (.npz with 'depth', .npy or .png)")
    except GpdInputError:
        raise
    except (ValueError, TypeError, OSError, EOFError, zipfile.BadZipFile, zlib.error) as e:
        first = (str(e).splitlines() or [type(e).__name__])[0]
        raise GpdInputError(f"{path}: not a readable depth image ({first})") from None
    if depth.ndim != 2:
        raise GpdInputError(f"{path}: depth must be (H, W), got shape {depth.shape}")
    if intrinsics is None:
        raise GpdInputError(f"{path}: a depth image needs intrinsics (--intrinsics or an 'intrinsics_matrix' key)")
    return depth, _with_default_scale(intrinsics, ext)


def _with_default_scale(intr: Intrinsics, ext: str) -> Intrinsics:
    return intr if intr.depth_scale is not None else intr.with_depth_scale(DEFAULT_DEPTH_SCALE[ext])


def _load_numpy(path: str, ext: str, camera, intrinsics: Intrinsics | None) -> Cloud:
    """The ``.npy`` / ``.npz`` part of :func:`load_cloud`; numpy's own errors are turned into
    :class:`GpdInputError` by the caller."""
    origin = np.zeros(3) if camera is None else camera
    if ext == ".npy":
        arr = np.asarray(np.load(path, allow_pickle=False))
        if arr.ndim == 2 and arr.shape[1] in (3, 6):
            nrm = arr[:, 3:6] if arr.shape[1] == 6 else None
            return _finite_cloud(arr[:, :3], nrm, origin, path)
        if arr.ndim == 2:
            if intrinsics is None:
                raise GpdInputError(f"{path}: a depth image (shape {arr.shape}) needs intrinsics (--intrinsics)")
            return _finite_cloud(depth_to_points(arr, _with_default_scale(intrinsics, ext)), None, origin, path)
        raise GpdInputError(f"{path}: expected (N,3), (N,6) points or an (H,W) depth image, got shape {arr.shape}")
    with np.load(path, allow_pickle=False) as data:
        keys = set(data.files)
        if "points" in keys:
            pts = np.asarray(data["points"], dtype=np.float64)
            if pts.ndim != 2 or pts.shape[1] != 3:
                raise GpdInputError(f"{path}: 'points' must be (N,3), got {pts.shape}")
            if camera is not None:
                cams = camera.reshape(1, 3)
            elif "camera_positions" in keys:
                cams = np.asarray(data["camera_positions"], dtype=np.float64)
                if cams.ndim not in (1, 2) or cams.shape[-1] != 3 or cams.size == 0:
                    raise GpdInputError(f"{path}: 'camera_positions' must be (K,3), got {cams.shape}")
                cams = cams.reshape(-1, 3)
            else:
                cams = np.zeros((1, 3))
            if not np.all(np.isfinite(cams)):
                raise GpdInputError(f"{path}: camera position is not finite")
            if "seen_by" in keys and camera is None:
                seen = np.asarray(data["seen_by"])
                if seen.dtype != bool and not (np.issubdtype(seen.dtype, np.integer) and np.all((seen == 0) | (seen == 1))):
                    raise GpdInputError(f"{path}: 'seen_by' must be boolean (or 0/1), got {seen.dtype}")
                seen = seen.astype(bool)
            else:
                seen = np.ones((len(pts), len(cams)), bool)
            if seen.shape != (len(pts), len(cams)):
                raise GpdInputError(f"{path}: 'seen_by' must be (N,K) = {(len(pts), len(cams))}, got {seen.shape}")
            ok = np.all(np.isfinite(pts), axis=1)
            nrm = None
            if "normals" in keys:
                nrm = np.asarray(data["normals"], dtype=np.float64)
                if nrm.shape != pts.shape:
                    raise GpdInputError(f"{path}: 'normals' must match 'points' {pts.shape}, got {nrm.shape}")
                ok &= np.all(np.isfinite(nrm), axis=1)
                nrm = nrm[ok]
            return Cloud(pts[ok], cams, seen[ok], nrm)
        if "depth" in keys:
            intr = intrinsics
            if intr is None and "intrinsics_matrix" in keys:
                try:
                    intr = Intrinsics.from_matrix(data["intrinsics_matrix"])
                except GpdInputError as e:
                    raise GpdInputError(f"{path}: 'intrinsics_matrix': {e}") from None
            if intr is None:
                raise GpdInputError(f"{path}: 'depth' needs intrinsics ('intrinsics_matrix' key or --intrinsics)")
            depth = np.asarray(data["depth"])
            if depth.ndim != 2:
                raise GpdInputError(f"{path}: 'depth' must be (H,W), got {depth.shape}")
            return _finite_cloud(depth_to_points(depth, _with_default_scale(intr, ext)), None, origin, path)
        raise GpdInputError(f"{path}: NPZ needs a 'points' or a 'depth' array (has {sorted(keys)})")


def load_clouds(paths: Sequence[str], cameras: Sequence[Sequence[float]] | None = None,
                intrinsics: Intrinsics | None = None) -> Cloud:
    """Read several clouds (one per camera, same frame) and merge them, keeping which camera saw
    each point. ``cameras``, when given, has one (3,) position per path."""
    if cameras is not None and len(cameras) not in (0, len(paths)):
        raise GpdInputError(f"--camera: given {len(cameras)} times for {len(paths)} cloud file(s)")
    clouds = [load_cloud(p, cameras[i] if cameras else None, intrinsics) for i, p in enumerate(paths)]
    return clouds[0] if len(clouds) == 1 else Cloud.merge(clouds)
