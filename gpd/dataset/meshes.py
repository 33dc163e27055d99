"""Object meshes for training data: load, check, centre, orient; list a folder or a list file.

Every mesh comes out in metres (after ``scale``), centred so that its axis-aligned bounding box
is centred on the origin, with its faces wound so that their normals point outwards (the
ground-truth antipodal test of :mod:`gpd.dataset.labels` reads the face normals). Meshes that
cannot be used raise :class:`MeshSkipped` with the reason; usable but imperfect ones load with
warnings.
"""
from __future__ import annotations

import hashlib
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import GpdInputError

MESH_SUFFIXES = (".obj", ".stl", ".ply", ".off")
MAX_EXTENT = 1.0  # metres: a larger object is probably in the wrong units
MIN_EXTENT = 0.005

NOT_WATERTIGHT = "not watertight: the buried-finger check is skipped, surfaces are still checked"


class MeshSkipped(Exception):
    """A mesh that cannot be used for training data; the message says why."""


@dataclass(frozen=True, eq=False)
class LoadedMesh:
    """A checked object mesh.

    Attributes:
        mesh: the ``trimesh.Trimesh``, metres, bounding-box centre at the origin, outward normals.
        name: the file's stem.
        path: the file it was read from.
        sha256: hex digest of the file's bytes.
        watertight: whether the mesh is closed (then points can be tested for being inside it).
        warnings: human-readable notes on what is imperfect or was repaired.
        translation: (3,) metres, what was added to the (scaled) file vertices to centre them:
            ``mesh.vertices = scale * file_vertices + translation``.
        scale: the factor the file's vertices were multiplied by.
    """

    mesh: object
    name: str
    path: str
    sha256: str
    watertight: bool
    warnings: tuple[str, ...] = ()
    translation: np.ndarray = field(default_factory=lambda: np.zeros(3))
    scale: float = 1.0


def _fibonacci_sphere(n: int) -> np.ndarray:
    """(n, 3) unit vectors spread evenly over the sphere (deterministic)."""
    k = np.arange(n) + 0.5
    z = 1 - 2 * k / n
    phi = np.pi * (1 + 5 ** 0.5) * k
    r = np.sqrt(1 - z ** 2)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def outward_fraction(mesh, n_rays: int = 2000) -> float:
    """Fraction of rays, cast from outside the mesh towards it, whose first hit is on a face whose
    normal faces the ray's origin (1.0 for a mesh with outward normals, 0.0 when inside out).

    Deterministic: ray directions on a Fibonacci sphere, aimed at points spread over the bounding
    box. NaN when no ray hits.
    """
    import open3d as o3d

    v = np.asarray(mesh.vertices, dtype=np.float64)
    f = np.asarray(mesh.faces, dtype=np.int64)
    lo, hi = v.min(axis=0), v.max(axis=0)
    centre, radius = (lo + hi) / 2, float(np.linalg.norm(hi - lo)) + 1e-9
    dirs = _fibonacci_sphere(n_rays)
    # targets: a deterministic low-discrepancy spread over the box (golden-ratio sequences)
    k = np.arange(n_rays)[:, None]
    frac = (k * np.array([0.7548776662, 0.5698402910, 0.4301597090])) % 1.0
    targets = lo + frac * (hi - lo)
    origins = targets + 2 * radius * dirs
    rays = np.concatenate([origins - centre, targets - origins], axis=1).astype(np.float32)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor((v - centre).astype(np.float32)), o3d.core.Tensor(f.astype(np.uint32)))
    ans = scene.cast_rays(o3d.core.Tensor(rays))
    hit = np.isfinite(ans["t_hit"].numpy())
    if not hit.any():
        return float("nan")
    n = ans["primitive_normals"].numpy()[hit].astype(np.float64)
    return float(np.mean(np.einsum("ij,ij->i", n, rays[hit, 3:]) < 0))


def _scale_hint(extent: float, scale: float) -> str:
    if extent > MAX_EXTENT:
        hints = [f"--scale {scale * f:g} if the file is in {unit}" for f, unit in ((0.001, "millimetres"), (0.01, "centimetres"))
                 if MIN_EXTENT <= extent * f <= MAX_EXTENT]
    else:
        hints = [f"--scale {scale * f:g} if the file is in {unit}" for f, unit in ((1000.0, "kilometres"),)
                 if MIN_EXTENT <= extent * f <= MAX_EXTENT]
    return "; ".join(hints) if hints else "check --scale"


def load_mesh(path, scale: float = 1.0) -> LoadedMesh:
    """Read, check, scale, centre and orient one object mesh.

    Args:
        path: an .obj, .stl, .ply or .off file (anything ``trimesh.load`` reads); loaded with
            ``process=False`` (which keeps e.g. the YCB scans watertight) and ``force="mesh"``.
        scale: multiplies the file's coordinates to give metres (0.001 for millimetres).

    Raises:
        MeshSkipped: unreadable file, no faces, non-finite vertices, zero surface area, or a
            largest extent above 1 m or below 5 mm after scaling (probably the wrong units).
    """
    import trimesh

    path = Path(path)
    if not (isinstance(scale, (int, float)) and math.isfinite(scale) and scale > 0):
        raise MeshSkipped(f"{path}: scale must be a positive number, got {scale}")
    try:
        data = path.read_bytes()
    except OSError as e:
        raise MeshSkipped(f"{path}: cannot read the file ({e.strerror or e})") from None
    sha = hashlib.sha256(data).hexdigest()
    try:
        mesh = trimesh.load(str(path), process=False, force="mesh")
    except Exception as e:  # trimesh raises many types for unreadable files
        raise MeshSkipped(f"{path}: cannot read the mesh ({' '.join(str(e).split())[:120]})") from None
    faces = np.asarray(getattr(mesh, "faces", np.zeros((0, 3))))
    if not isinstance(mesh, trimesh.Trimesh) or len(faces) == 0:
        raise MeshSkipped(f"{path}: the mesh has no faces")
    v = np.asarray(mesh.vertices, dtype=np.float64)
    if len(v) == 0 or not np.all(np.isfinite(v)):
        raise MeshSkipped(f"{path}: {int(np.sum(~np.isfinite(v).all(axis=1)))} vertices are not finite (NaN or inf)")
    if faces.min() < 0 or faces.max() >= len(v):
        raise MeshSkipped(f"{path}: faces refer to vertices that do not exist")
    v = v * float(scale)
    extent = float((v.max(axis=0) - v.min(axis=0)).max())
    a, b, c = v[faces[:, 0]], v[faces[:, 1]], v[faces[:, 2]]
    area = float(np.linalg.norm(np.cross(b - a, c - a), axis=1).sum() / 2)
    if not area > 0:
        raise MeshSkipped(f"{path}: the mesh has zero surface area")
    if extent > MAX_EXTENT or extent < MIN_EXTENT:
        what = "larger than 1 m" if extent > MAX_EXTENT else "smaller than 5 mm"
        raise MeshSkipped(f"{path}: largest extent {extent:.4g} m after scale {scale:g} is {what}, "
                          f"probably the wrong units ({_scale_hint(extent, scale)})")
    translation = -(v.min(axis=0) + v.max(axis=0)) / 2
    mesh = trimesh.Trimesh(vertices=v + translation, faces=faces, process=False)
    warnings = []
    if not mesh.is_winding_consistent:
        trimesh.repair.fix_winding(mesh)
        if mesh.is_winding_consistent:
            warnings.append("face winding was inconsistent: repaired")
        else:
            warnings.append("face winding is inconsistent: some normals point inwards, labels near those faces are unreliable")
    watertight = bool(mesh.is_watertight)
    if watertight:
        inside_out = mesh.volume < 0
    else:
        inside_out = outward_fraction(mesh) < 0.5
        warnings.append(NOT_WATERTIGHT)
    if inside_out:
        mesh.invert()
        warnings.append("faces were inside out (normals pointing inwards): flipped")
    return LoadedMesh(mesh, path.stem, str(path), sha, watertight, tuple(warnings), translation, float(scale))


def mesh_list(source) -> list[str]:
    """The mesh files named by ``source``.

    source: a folder (searched recursively for .obj, .stl, .ply and .off files, sorted by path),
        a mesh file (itself), or a text file with one mesh path per line (relative paths resolved
        against the list file's folder; blank lines and ``#`` comments ignored).

    Raises:
        GpdInputError: the source does not exist, a listed file does not exist, or nothing is named.
    """
    src = Path(source)
    if not src.exists():
        raise GpdInputError(f"meshes: {src} does not exist")
    if src.is_dir():
        out = sorted(str(p) for p in src.rglob("*") if p.is_file() and p.suffix.lower() in MESH_SUFFIXES)
        if not out:
            raise GpdInputError(f"meshes: no {'/'.join(s[1:] for s in MESH_SUFFIXES)} file under {src}")
        return out
    if src.suffix.lower() in MESH_SUFFIXES:
        return [str(src)]
    try:
        lines = src.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as e:
        raise GpdInputError(f"meshes: cannot read the list file {src} ({e})") from None
    out = []
    for number, line in enumerate(lines, 1):
        entry = line.split("#", 1)[0].strip()
        if not entry:
            continue
        p = Path(entry).expanduser()
        if not p.is_absolute():
            p = src.parent / p
        if not p.is_file():
            raise GpdInputError(f"meshes: {src} line {number}: {p} does not exist")
        out.append(os.path.normpath(p))
    if not out:
        raise GpdInputError(f"meshes: the list file {src} names no mesh")
    return out


__all__ = ["LoadedMesh", "MeshSkipped", "MESH_SUFFIXES", "NOT_WATERTIGHT", "load_mesh", "mesh_list", "outward_fraction"]
