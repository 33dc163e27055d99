"""Analytic scenes shared by the geometry tests (made here, no external data), the way tests
run the command line, and the way they load a script of experiments/."""
import importlib.util
import subprocess
import sys
from pathlib import Path

import numpy as np

from gpd.types import Cloud


def plate_cloud(thickness=0.04, size=0.2, step=0.004):
    """Both faces (x = +/- thickness/2) of a square plate, sampled on a grid, with exact outward
    normals, each face seen by a camera 0.5 m in front of it. Camera 0 sees x > 0."""
    u = np.arange(-size / 2, size / 2 + 1e-12, step)
    yy, zz = np.meshgrid(u, u, indexing="ij")
    face = np.stack([np.zeros(yy.size), yy.ravel(), zz.ravel()], axis=1)
    pos, neg = face + [thickness / 2, 0, 0], face + [-thickness / 2, 0, 0]
    a = Cloud.from_points(pos, camera_position=(0.5, 0, 0), normals=np.tile([1.0, 0, 0], (len(pos), 1)))
    b = Cloud.from_points(neg, camera_position=(-0.5, 0, 0), normals=np.tile([-1.0, 0, 0], (len(neg), 1)))
    return Cloud.merge([a, b])


def cylinder_cloud(radius=0.03, height=0.16, n_around=120, n_along=60, axis=(0, 0, 1)):
    """Points on a cylinder's side about ``axis`` through the origin, exact outward normals, seen
    by a camera on the +x side (all points marked as seen)."""
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    e1 = np.cross(axis, [1.0, 0, 0]) if abs(axis[0]) < 0.9 else np.cross(axis, [0, 1.0, 0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    phi = np.linspace(0, 2 * np.pi, n_around, endpoint=False)
    h = np.linspace(-height / 2, height / 2, n_along)
    P, H = np.meshgrid(phi, h, indexing="ij")
    radial = np.cos(P.ravel())[:, None] * e1 + np.sin(P.ravel())[:, None] * e2
    pts = radius * radial + H.ravel()[:, None] * axis
    return Cloud.from_points(pts, camera_position=(0.5, 0, 0), normals=radial), axis


def pad_reach_boxes():
    """The width oracle's fixture (trimesh needed): boxes 40 and 78 mm across (y) standing on the
    table at x = 0 and x = 0.3 m, and four top-down GPD hand poses (4, 4, 4), closing along y, base
    7 cm up: centred on the narrow box (its sides 20 mm from the hand's axis), 10 mm off its middle
    (a side 30 mm out), centred on the wide one (39 mm out, at the open Panda's pads), and over
    nothing (x = 0.6 m). Returns ``(narrow, wide, T)``."""
    import trimesh

    narrow = trimesh.creation.box(extents=(0.03, 0.04, 0.05))
    narrow.apply_translation((0.0, 0.0, 0.025))
    wide = trimesh.creation.box(extents=(0.03, 0.078, 0.05))
    wide.apply_translation((0.3, 0.0, 0.025))
    a, b = np.array([0.0, 0.0, -1.0]), np.array([0.0, 1.0, 0.0])
    T = np.tile(np.eye(4), (4, 1, 1))
    T[:, :3, 0], T[:, :3, 1], T[:, :3, 2] = a, b, np.cross(a, b)
    T[:, :3, 3] = [(0.0, 0.0, 0.07), (0.0, 0.01, 0.07), (0.3, 0.0, 0.07), (0.6, 0.0, 0.07)]
    return narrow, wide, T


def run_gpd(*args, cwd, timeout):
    """``python -m gpd.cli ARGS`` in ``cwd``, output captured as text, killed after ``timeout`` s."""
    return subprocess.run([sys.executable, "-m", "gpd.cli", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout)


#: The real meshes beside the checkout (``../shared/data/meshes``).
SHARED_MESHES = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "meshes"


def write_mesh_list(path: Path, names, collection: str = "kit", header: str | None = None) -> Path:
    """Write a mesh list file at ``path``: the shared meshes ``collection/NAME.obj`` of ``names``,
    one per line, after ``header`` as a comment line when given. Fails (AssertionError) when a
    mesh is missing from ``../shared``."""
    paths = [SHARED_MESHES / collection / f"{n}.obj" for n in names]
    for p in paths:
        assert p.exists(), f"shared data missing: {p}"
    path.write_text((f"# {header}\n" if header else "") + "\n".join(str(p) for p in paths) + "\n")
    return path


def kit_listing(tmp_path: Path, names=("Amicelli", "BakingSoda")) -> Path:
    """``tmp_path/objects.txt`` listing the shared KIT meshes ``names`` (:func:`write_mesh_list`);
    the test is skipped when ``../shared/data`` is not beside the checkout."""
    import pytest

    if not (SHARED_MESHES / "kit").is_dir():
        pytest.skip("../shared/data is not beside the checkout")
    return write_mesh_list(tmp_path / "objects.txt", names)


def load_experiment(name: str):
    """The module of ``experiments/<name>.py``, loaded from its file (experiments/ is not a
    package), so that a test can call the script's functions without running it."""
    path = Path(__file__).resolve().parents[1] / "experiments" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
