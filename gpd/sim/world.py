"""A pybullet world for grasping: a table, static walls and object meshes.

World frame: z up, the table's top face is the plane z = 0 (metres). Objects are rigid bodies whose
collision shape is a convex decomposition of the mesh (pybullet's V-HACD, computed once per mesh and
kept on disk: :func:`collision_cache_dir`) or, for a mesh that nearly fills its convex hull, that hull; each has a stated mass and
friction (:class:`ObjectPhysics`). The
meshes themselves (not their collision shapes) are what the simulated cameras see.

pybullet runs in DIRECT mode (no window, no server) and is deterministic: the same calls give the
same poses bit for bit.
"""
from __future__ import annotations

import contextlib
import hashlib
import math
import os
import tempfile
from dataclasses import dataclass
from typing import Sequence

import numpy as np


def import_pybullet():
    """The pybullet module, or ImportError with the install hint."""
    try:
        import pybullet
    except ImportError as e:  # pragma: no cover - exercised only without the extra
        raise ImportError("gpd.sim needs pybullet: pip install 'gpd[sim]' (pybullet==3.2.7)") from e
    return pybullet


@contextlib.contextmanager
def _quiet_stdout():
    """Silence C-level stdout (V-HACD prints its progress there)."""
    try:
        fd = os.dup(1)
    except OSError:  # no real stdout: nothing to silence
        yield
        return
    with open(os.devnull, "w") as null:
        try:
            import sys

            sys.stdout.flush()
            os.dup2(null.fileno(), 1)
            yield
        finally:
            os.dup2(fd, 1)
            os.close(fd)


#: pybullet's V-HACD default concavity (what ``pb.vhacd`` uses when not given one).
VHACD_DEFAULT_CONCAVITY = 0.0025

#: pybullet's V-HACD default voxel budget, which the objects' shapes had before the finer ones
#: (:data:`FINE_VHACD_RESOLUTION`) became the default.
VHACD_DEFAULT_RESOLUTION = 100_000

#: The objects' V-HACD settings by default: shapes that follow the meshes. Against pybullet's
#: defaults (0.0025, 100,000), on the YCB test objects (experiments/README.md, "Collision shapes
#: that follow the meshes" and "The finer collision shapes on the VGN protocol"): the standoff of
#: the decomposed meshes about halves (the mustard bottle 5.4 / 8.7 mm at p95 / max to 2.7 / 5.5,
#: the peg test 11.4 / 22.6 to 3.7 / 10.4); the paper's tray protocol
#: (active cloud, seeds 0-4) gave 85.6% success and 87.0% cleared against 80.5% and 81.4%; the VGN
#: protocol's 5 x 10 rounds were level or a little ahead (piles GSR 76.3 and DR 76.8 against 74.5
#: and 74.4, packed 92.5 and 84.8 against 91.8 and 82.4), with fewer hands stopped short on their
#: way in (28 of 239 pile attempts against 41 of 232). A mesh takes about 20 s to decompose at
#: these settings (6 test objects took 115 s in one benchmark process), once per machine: the files
#: are kept on disk (:func:`collision_cache_dir`).
FINE_VHACD_CONCAVITY = 0.0005
FINE_VHACD_RESOLUTION = 1_000_000


@dataclass(frozen=True)
class ObjectPhysics:
    """Physical parameters of the objects.

    mass: kg per object (the meshes carry no mass; the paper's and VGN's objects weigh 0.05-1 kg).
    lateral_friction: Coulomb coefficient (dimensionless), combined by pybullet with the other
        body's (product).
    rolling_friction, spinning_friction: metres (pybullet's torsional coefficients).
    restitution: bounciness, 0 = none.
    collision: "auto" (the convex hull when the mesh fills at least ``convex_fill`` of its hull's
        volume, else a V-HACD convex decomposition), "vhacd" or "hull" (one convex hull per mesh).
    convex_fill: see "auto".
    vhacd_resolution: V-HACD voxel budget (10,000-16,000,000).
    vhacd_concavity: V-HACD's largest concavity left in a piece (its own unit: a fraction of the
        mesh's size, 0-1); lower gives more pieces that follow the mesh more closely.
    """

    mass: float = 0.1
    lateral_friction: float = 0.8
    rolling_friction: float = 0.005
    spinning_friction: float = 0.005
    restitution: float = 0.0
    collision: str = "auto"
    convex_fill: float = 0.9
    vhacd_resolution: int = FINE_VHACD_RESOLUTION
    vhacd_concavity: float = FINE_VHACD_CONCAVITY

    def __post_init__(self):
        if not self.mass > 0:
            raise ValueError(f"object physics: mass must be positive kg, got {self.mass}")
        if not 10_000 <= int(self.vhacd_resolution) <= 16_000_000:
            raise ValueError(f"object physics: vhacd_resolution must be 10,000-16,000,000 voxels, got {self.vhacd_resolution}")
        if not 0.0 < self.vhacd_concavity <= 1.0:
            raise ValueError(f"object physics: vhacd_concavity must be in (0, 1], got {self.vhacd_concavity}")
        if self.collision not in ("auto", "vhacd", "hull"):
            raise ValueError(f"object physics: collision must be 'auto', 'vhacd' or 'hull', got {self.collision!r}")
        if min(self.lateral_friction, self.rolling_friction, self.spinning_friction, self.restitution) < 0:
            raise ValueError("object physics: friction and restitution must be >= 0")


@dataclass
class SimObject:
    """One object in the world: its pybullet body and its mesh.

    mesh: trimesh, the object's own frame, metres, as simulated (scaled). com: (3,) its centre of
    mass in that frame (the body's frame is the mesh frame moved to the centre of mass, axes
    unchanged). scale: the factor the source mesh was scaled by about its frame's origin.
    """

    name: str
    body: int
    mesh: object
    com: np.ndarray
    scale: float = 1.0


#: Margin pybullet keeps around every shape, metres (its default, 1 mm per shape, would leave
#: resting objects floating above the table and fingers 2 mm from what they grasp).
COLLISION_MARGIN = 1e-4


def _mesh_key(mesh) -> str:
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes())
    return h.hexdigest()[:24]


#: Environment variable naming the folder of cached collision files (a ``collision`` folder is
#: made in it); unset, ``$XDG_CACHE_HOME/gpd`` or ``~/.cache/gpd``; set but empty, a temporary
#: folder of the process's own, removed at exit (nothing kept between runs).
CACHE_ENV = "GPD_CACHE_DIR"

_TEMP_DIR: list[str] = []


def _process_dir() -> str:
    """This process's own folder of collision files, made on first use and removed at exit."""
    if not _TEMP_DIR:
        import atexit
        import shutil

        path = tempfile.mkdtemp(prefix="gpd-sim-")
        atexit.register(shutil.rmtree, path, True)
        _TEMP_DIR.append(path)
    return _TEMP_DIR[0]


def collision_cache_dir() -> str:
    """The folder :func:`collision_file` keeps its files in, made when missing: ``collision``
    under ``$GPD_CACHE_DIR`` (:data:`CACHE_ENV`), else under ``$XDG_CACHE_HOME/gpd`` or
    ``~/.cache/gpd``, so a mesh is decomposed once per machine rather than once per process. With
    ``GPD_CACHE_DIR`` set to an empty string, or where that folder cannot be made or written, a
    temporary folder of this process's own (removed at exit)."""
    env = os.environ.get(CACHE_ENV)
    if env is not None and not env.strip():
        return _process_dir()
    if env:
        root = env
    else:
        root = os.path.join(os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"), "gpd")
    path = os.path.join(root, "collision")
    try:
        os.makedirs(path, exist_ok=True)
    except OSError:
        return _process_dir()
    if not os.access(path, os.W_OK | os.X_OK):
        return _process_dir()
    return path


def _pybullet_version() -> str:
    """The installed pybullet's version (its V-HACD is part of the cache key), or "unknown"."""
    from importlib import metadata

    try:
        return metadata.version("pybullet")
    except metadata.PackageNotFoundError:
        return "unknown"


def _fill(mesh) -> float:
    """Volume of the mesh over the volume of its convex hull (1 for a convex solid); 0 when the
    mesh is not a closed solid (then it cannot be told)."""
    import trimesh

    m = trimesh.Trimesh(vertices=np.asarray(mesh.vertices), faces=np.asarray(mesh.faces), process=False)
    try:
        if not m.is_watertight:
            return 0.0
        return float(abs(m.volume) / max(float(m.convex_hull.volume), 1e-12))
    except Exception:
        return 0.0


def collision_file(pb, mesh_local, physics: ObjectPhysics) -> str:
    """An OBJ file of the collision geometry of ``mesh_local`` (vertices already in the body
    frame) by ``physics.collision``: its V-HACD decomposition (several convex pieces, one ``o`` block each) or the mesh
    itself (pybullet then takes its convex hull). Cached on disk (:func:`collision_cache_dir`) by
    the mesh's content, the kind, the V-HACD settings and pybullet's version: a file there is
    complete (each is written under a name of its own and renamed into place), so processes
    running side by side share the folder, and a cached decomposition is the very file V-HACD
    wrote the first time."""
    import trimesh

    kind = physics.collision
    if kind == "auto":
        kind = "hull" if _fill(mesh_local) >= physics.convex_fill else "vhacd"
    key = (_mesh_key(mesh_local) + f"-{kind}-{physics.vhacd_resolution}-{physics.vhacd_concavity:g}"
           + f"-pybullet{_pybullet_version()}")
    folder = collision_cache_dir()
    out = os.path.join(folder, key + ".obj")
    if os.path.exists(out):
        return out
    fd, src = tempfile.mkstemp(prefix=key + ".", suffix=".in.obj", dir=folder)
    os.close(fd)
    tmp, log = src[:-len(".in.obj")] + ".out.obj", src[:-len(".in.obj")] + ".log"
    try:
        trimesh.Trimesh(vertices=np.asarray(mesh_local.vertices), faces=np.asarray(mesh_local.faces),
                        process=False).export(src, file_type="obj")
        if kind == "vhacd":
            with _quiet_stdout():
                # V-HACD's own default concavity is left to the binding: passing 0.0025 explicitly cuts some
                # meshes differently (the bowl into 60 pieces instead of 63), which would change every scene
                # made before the setting existed
                extra = ({} if physics.vhacd_concavity == VHACD_DEFAULT_CONCAVITY
                         else {"concavity": float(physics.vhacd_concavity)})
                pb.vhacd(src, tmp, log, resolution=int(physics.vhacd_resolution), **extra)
        if kind == "hull" or not os.path.exists(tmp) or os.path.getsize(tmp) == 0:
            os.replace(src, out)  # the mesh itself (or V-HACD failed): pybullet takes its hull
        else:
            os.replace(tmp, out)
    finally:
        for leftover in (src, tmp, log):
            with contextlib.suppress(OSError):
                os.remove(leftover)
    return out


def convex_pieces(path: str) -> list[np.ndarray]:
    """The vertices (P, 3), metres, of each convex piece of a collision OBJ file
    (:func:`collision_file`): one ``o`` block per piece (V-HACD's output), or the whole file as one
    piece (a mesh pybullet takes the convex hull of); pieces of fewer than 4 vertices are left out."""
    pieces: list[list[list[float]]] = []
    current = None
    with open(path) as fh:
        for line in fh:
            if line.startswith("o "):
                current = []
                pieces.append(current)
            elif line.startswith("v "):
                if current is None:
                    current = []
                    pieces.append(current)
                current.append([float(x) for x in line.split()[1:4]])
    return [np.asarray(p, dtype=np.float64) for p in pieces if len(p) >= 4]


def _com(mesh) -> np.ndarray:
    """Centre of mass: the mesh's as a uniform solid when watertight with positive volume, else the
    centre of its convex hull (or of its bounding box when it has no 3-D hull)."""
    import trimesh

    m = mesh if isinstance(mesh, trimesh.Trimesh) else trimesh.Trimesh(
        vertices=np.asarray(mesh.vertices), faces=np.asarray(mesh.faces), process=False)
    try:
        if m.is_watertight and float(m.volume) > 1e-9:
            return np.asarray(m.center_mass, dtype=np.float64)
        return np.asarray(m.convex_hull.center_mass, dtype=np.float64)
    except Exception:
        v = np.asarray(m.vertices, dtype=np.float64)
        return (v.min(axis=0) + v.max(axis=0)) / 2


def quaternion_xyzw(R: np.ndarray) -> list[float]:
    from scipy.spatial.transform import Rotation

    return [float(v) for v in Rotation.from_matrix(np.asarray(R, dtype=np.float64)).as_quat()]


def pose_matrix(position, quaternion_xyzw_) -> np.ndarray:
    """(4, 4) from a position (3,) and a pybullet quaternion (x, y, z, w)."""
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(np.asarray(quaternion_xyzw_, dtype=np.float64)).as_matrix()
    T[:3, 3] = np.asarray(position, dtype=np.float64)
    return T


class SimWorld:
    """A pybullet DIRECT world: table (top face z = 0), walls, objects. Use as a context manager
    or call :meth:`close`.

    Args:
        time_step: seconds per simulation step (VGN: 1/240).
        physics: the objects' :class:`ObjectPhysics`.
        table_half: the table is ``[-table_half, table_half]`` in x and y, metres.
    """

    def __init__(self, time_step: float = 1.0 / 240.0, physics: ObjectPhysics = ObjectPhysics(),
                 table_half: float = 0.5):
        if not time_step > 0:
            raise ValueError("SimWorld: time_step must be positive seconds")
        self.pb = import_pybullet()
        self.time_step = float(time_step)
        self.physics = physics
        self.client = self.pb.connect(self.pb.DIRECT)
        if self.client < 0:
            raise RuntimeError("SimWorld: cannot start pybullet")
        self.objects: list[SimObject] = []
        self.walls: list[int] = []
        self.table_half = float(table_half)
        pb, c = self.pb, self.client
        pb.resetSimulation(physicsClientId=c)
        pb.setGravity(0, 0, -9.81, physicsClientId=c)
        pb.setTimeStep(self.time_step, physicsClientId=c)
        pb.setPhysicsEngineParameter(numSolverIterations=150, physicsClientId=c)
        self.table = self.add_box((0.0, 0.0, -0.025), (table_half, table_half, 0.025))
        self.walls.remove(self.table)

    # -- bodies -------------------------------------------------------------------------------
    def _contact(self, body: int, link: int = -1) -> None:
        p = self.physics
        self.pb.changeDynamics(body, link, lateralFriction=p.lateral_friction, rollingFriction=p.rolling_friction,
                               spinningFriction=p.spinning_friction, restitution=p.restitution,
                               collisionMargin=COLLISION_MARGIN, physicsClientId=self.client)

    def add_box(self, centre, half_extents, yaw: float = 0.0) -> int:
        """A static box (a wall, the table): centre (3,) and half extents (3,) metres, turned by
        ``yaw`` radians about z. Returns its body id (kept in :attr:`walls`)."""
        pb, c = self.pb, self.client
        shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[float(v) for v in half_extents], physicsClientId=c)
        body = pb.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=shape,
                                  basePosition=[float(v) for v in centre],
                                  baseOrientation=pb.getQuaternionFromEuler([0.0, 0.0, float(yaw)]),
                                  physicsClientId=c)
        self._contact(body)
        self.walls.append(body)
        return body

    def add_walls(self, centre_xy, inner_half: float, height: float, thickness: float = 0.01,
                  floor_z: float = 0.0) -> list[int]:
        """Four static walls around the square ``centre_xy +/- inner_half`` (metres), from
        ``floor_z`` up to ``floor_z + height``: a tray (low walls) or a box (high ones)."""
        cx, cy = (float(v) for v in centre_xy)
        h, t, a = float(height), float(thickness), float(inner_half)
        z = floor_z + h / 2
        ids = [self.add_box((cx + s * (a + t / 2), cy, z), (t / 2, a + t, h / 2)) for s in (-1, 1)]
        ids += [self.add_box((cx, cy + s * (a + t / 2), z), (a + t, t / 2, h / 2)) for s in (-1, 1)]
        return ids

    def remove_bodies(self, bodies: Sequence[int]) -> None:
        """Remove walls or objects by body id."""
        for b in list(bodies):
            self.pb.removeBody(int(b), physicsClientId=self.client)
            if b in self.walls:
                self.walls.remove(b)
            self.objects = [o for o in self.objects if o.body != b]

    def add_object(self, mesh, T_world_object: np.ndarray, name: str = "", scale: float = 1.0) -> SimObject:
        """Add ``mesh`` (trimesh, its own frame, metres), scaled by ``scale`` about its frame's
        origin, at ``T_world_object`` (4, 4), at rest. The collision geometry is the unscaled
        mesh's (cached, :func:`collision_file`) with pybullet's mesh scale, so a scaled object
        costs no new convex decomposition."""
        import trimesh

        if not scale > 0:
            raise ValueError(f"SimWorld.add_object: scale must be positive, got {scale}")
        pb, c = self.pb, self.client
        com = _com(mesh)
        local = trimesh.Trimesh(vertices=np.asarray(mesh.vertices, dtype=np.float64) - com,
                                faces=np.asarray(mesh.faces), process=False)
        path = collision_file(pb, local, self.physics)
        s = float(scale)
        shape = pb.createCollisionShape(pb.GEOM_MESH, fileName=path, meshScale=[s, s, s], physicsClientId=c)
        if shape < 0:
            raise RuntimeError(f"SimWorld: pybullet refused the collision shape of {name or 'a mesh'}")
        if s != 1.0:
            mesh = trimesh.Trimesh(vertices=np.asarray(mesh.vertices, dtype=np.float64) * s,
                                   faces=np.asarray(mesh.faces), process=False)
            com = com * s
        T = np.asarray(T_world_object, dtype=np.float64)
        body = pb.createMultiBody(baseMass=self.physics.mass, baseCollisionShapeIndex=shape,
                                  basePosition=(T[:3, :3] @ com + T[:3, 3]).tolist(),
                                  baseOrientation=quaternion_xyzw(T[:3, :3]), physicsClientId=c)
        self._contact(body)
        obj = SimObject(name, body, mesh, com, s)
        self.objects.append(obj)
        return obj

    def object_pose(self, obj: SimObject) -> np.ndarray:
        """(4, 4) ``T_world_object`` of the object's mesh frame now."""
        p, q = self.pb.getBasePositionAndOrientation(obj.body, physicsClientId=self.client)
        T = pose_matrix(p, q)
        T[:3, 3] -= T[:3, :3] @ obj.com
        return T

    def object_by_body(self, body: int) -> SimObject | None:
        for o in self.objects:
            if o.body == body:
                return o
        return None

    def meshes_in_world(self, objects: Sequence[SimObject] | None = None) -> list:
        """The objects' meshes (trimesh) where they are now, world frame."""
        import trimesh

        out = []
        for o in (self.objects if objects is None else objects):
            T = self.object_pose(o)
            v = np.asarray(o.mesh.vertices, dtype=np.float64) @ T[:3, :3].T + T[:3, 3]
            out.append(trimesh.Trimesh(vertices=v, faces=np.asarray(o.mesh.faces), process=False))
        return out

    def wall_meshes(self, include_table: bool = True) -> list:
        """The table (optionally) and the walls as box meshes (trimesh, world frame)."""
        import trimesh

        out = []
        for b in ([self.table] if include_table else []) + list(self.walls):
            shape = self.pb.getCollisionShapeData(b, -1, physicsClientId=self.client)[0]
            extents = np.asarray(shape[3], dtype=np.float64)  # full extents for a box
            p, q = self.pb.getBasePositionAndOrientation(b, physicsClientId=self.client)
            out.append(trimesh.creation.box(extents=extents, transform=pose_matrix(p, q)))
        return out

    # -- stepping -----------------------------------------------------------------------------
    def step(self, n: int = 1) -> None:
        for _ in range(int(n)):
            self.pb.stepSimulation(physicsClientId=self.client)

    def settle(self, max_steps: int = 2400, rest_speed: float = 0.01, rest_angular_speed: float = 0.1,
               rest_steps: int = 24) -> int:
        """Step until every object has moved slower than ``rest_speed`` m/s and
        ``rest_angular_speed`` rad/s for ``rest_steps`` consecutive steps, or ``max_steps``
        steps; returns the steps taken."""
        still = 0
        for step in range(1, int(max_steps) + 1):
            self.pb.stepSimulation(physicsClientId=self.client)
            moving = False
            for o in self.objects:
                v, w = self.pb.getBaseVelocity(o.body, physicsClientId=self.client)
                if math.hypot(*v) >= rest_speed or math.hypot(*w) >= rest_angular_speed:
                    moving = True
                    break
            still = 0 if moving else still + 1
            if still >= rest_steps:
                return step
        return int(max_steps)

    def remove_outside(self, xy_half: float, centre_xy=(0.0, 0.0), min_z: float = -0.02) -> list[SimObject]:
        """Remove and return the objects whose centre of mass lies outside the square
        ``centre_xy +/- xy_half`` (metres) or below ``min_z`` (fell off the table)."""
        gone = []
        for o in list(self.objects):
            p, _ = self.pb.getBasePositionAndOrientation(o.body, physicsClientId=self.client)
            if abs(p[0] - centre_xy[0]) > xy_half or abs(p[1] - centre_xy[1]) > xy_half or p[2] < min_z:
                gone.append(o)
        self.remove_bodies([o.body for o in gone])
        return gone

    def contacts(self, body_a: int, body_b: int | None = None, link_a: int | None = None,
                 max_distance: float = 0.0) -> list:
        """pybullet contact points of ``body_a`` (optionally only its link ``link_a``) with
        ``body_b`` (or any body), penetrating or closer than ``max_distance`` metres (closest
        points, computed now, no stepping needed)."""
        pb, c = self.pb, self.client
        others = [body_b] if body_b is not None else [b for b in self.body_ids() if b != body_a]
        out = []
        for b in others:
            kw = {} if link_a is None else {"linkIndexA": int(link_a)}
            out += list(pb.getClosestPoints(body_a, b, float(max_distance), physicsClientId=c, **kw) or ())
        return out

    def body_ids(self) -> list[int]:
        return [self.table] + list(self.walls) + [o.body for o in self.objects]

    def save(self) -> int:
        return self.pb.saveState(physicsClientId=self.client)

    def restore(self, state: int) -> None:
        self.pb.restoreState(stateId=state, physicsClientId=self.client)

    def close(self) -> None:
        if self.client is not None and self.client >= 0:
            try:
                self.pb.disconnect(physicsClientId=self.client)
            except Exception:
                pass
            self.client = -1

    def __enter__(self) -> "SimWorld":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


__all__ = ["COLLISION_MARGIN", "FINE_VHACD_CONCAVITY", "FINE_VHACD_RESOLUTION", "ObjectPhysics", "SimObject", "SimWorld",
           "VHACD_DEFAULT_CONCAVITY", "VHACD_DEFAULT_RESOLUTION", "CACHE_ENV", "collision_cache_dir", "collision_file", "convex_pieces", "import_pybullet",
           "pose_matrix", "quaternion_xyzw"]
