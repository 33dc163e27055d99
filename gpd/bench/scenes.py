"""Benchmark scenes: object meshes resting on a table, one or a pile, and a rendered view of them.

World frame: z up, the table's top face is the plane z = 0, the table spans
``[-table_half, table_half]`` in x and y. Resting poses come from a short rigid-body simulation
(pybullet, DIRECT mode: no window, no server): a static box table and each object as the convex
hull of its mesh, dropped one by one from ``drop_height`` with a uniformly random orientation and a
small random xy offset, and simulated until every object is at rest. Objects are convex in the
simulation only: a mug cannot hang on another's handle, but no resting object passes through the
table or its neighbours' hulls.

pybullet is imported inside :func:`settle_pile` only (the optional ``sim`` extra); the rendering
uses the project's depth sensor (:func:`gpd.dataset.render.render_view`).

Every random choice comes from the caller's ``numpy.random.Generator``; pybullet itself is
deterministic, so the same seed gives the same poses bit for bit.
"""
from __future__ import annotations

import logging
import math
from typing import Sequence

import numpy as np

from ..dataset.render import DepthSensor, render_view, views_around
from ..types import Cloud

log = logging.getLogger(__name__)

#: Table thickness of the rendered and labelled table, metres: thicker than any hand opening
#: (HandGeometry().max_opening = 0.10 m), so that the table's edge is not itself a graspable slab.
TABLE_THICKNESS = 0.15

#: pybullet's contact margin of the objects and the table, metres (its default, 1 mm each, would
#: leave resting objects floating 1 mm above the table).
COLLISION_MARGIN = 1e-4


def table_mesh(table_half: float = 0.3, thickness: float = TABLE_THICKNESS):
    """The table as a box mesh (trimesh): ``2 table_half`` metres square, top face at z = 0."""
    from ..graspcnn.render import table_box

    return table_box((0.0, 0.0), 2.0 * table_half, thickness)


#: Half the side of the tabletop in the rendered views, metres: large enough that no table edge is
#: within the sensor's range (1.5 m) of a camera 0.5-0.7 m from the objects.
VIEW_TABLE_HALF = 1.25


def label_table(meshes_in_world: Sequence, margin: float = 0.25, thickness: float = TABLE_THICKNESS):
    """The part of the table that a hand touching the objects can reach, for labelling: a box
    (trimesh, top face at z = 0) over the objects' xy footprint plus ``margin`` metres each side (no
    part of a hand whose closing region touches an object is more than about 0.15 m from it); sampling
    its surface is much cheaper than sampling the whole tabletop."""
    from ..graspcnn.render import table_box

    v = np.concatenate([np.asarray(m.vertices, dtype=np.float64) for m in meshes_in_world])
    lo, hi = v[:, :2].min(axis=0), v[:, :2].max(axis=0)
    return table_box((lo + hi) / 2, float(np.max(hi - lo)) + 2 * margin, thickness)


def _rotation_matrix(quaternion_xyzw) -> np.ndarray:
    x, y, z, w = (float(v) for v in quaternion_xyzw)
    n = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _quaternion_xyzw(R: np.ndarray) -> list[float]:
    from scipy.spatial.transform import Rotation

    return [float(v) for v in Rotation.from_matrix(np.asarray(R, dtype=np.float64)).as_quat()]


def _hull_and_com(mesh) -> tuple[np.ndarray, np.ndarray]:
    """(H, 3) vertices of the mesh's convex hull (all vertices when it has no 3-D hull) and (3,)
    the centre of mass: the mesh's as a uniform solid when it is watertight with positive volume,
    else its convex hull's."""
    import trimesh

    if not isinstance(mesh, trimesh.Trimesh):
        mesh = trimesh.Trimesh(vertices=np.asarray(mesh.vertices), faces=np.asarray(mesh.faces), process=False)
    v = np.asarray(mesh.vertices, dtype=np.float64)
    try:
        hull = mesh.convex_hull
        hull_v = np.asarray(hull.vertices, dtype=np.float64)
        hull_com = np.asarray(hull.center_mass, dtype=np.float64)
    except Exception:  # flat or degenerate: let pybullet make what it can of the vertices
        return v, (v.min(axis=0) + v.max(axis=0)) / 2
    if mesh.is_watertight and float(mesh.volume) > 1e-12:
        return hull_v, np.asarray(mesh.center_mass, dtype=np.float64)
    return hull_v, hull_com


def settle_pile(meshes: Sequence, rng: np.random.Generator, *, table_half: float = 0.3, drop_height: float = 0.2,
                xy_spread: float = 0.05, steps: int = 1500, time_step: float = 1.0 / 240.0, mass: float = 0.1,
                lateral_friction: float = 0.6, rolling_friction: float = 0.005, spinning_friction: float = 0.005,
                restitution: float = 0.0, rest_speed: float = 0.005, rest_angular_speed: float = 0.05,
                rest_steps: int = 24, fall_z: float = -0.05) -> list[np.ndarray | None]:
    """Drop ``meshes`` one by one onto a table and return where they come to rest.

    Args:
        meshes: objects (``vertices``, ``faces``, metres; e.g. ``load_mesh(path).mesh``), any frame.
        rng: draws each object's orientation (uniform) and xy offset.
        table_half: the table is a static box ``[-table_half, table_half]`` in x and y, metres,
            top face at z = 0.
        drop_height: each object starts with its lowest point this many metres above the table
            (or 2 cm above the highest point of the objects already dropped, whichever is higher).
        xy_spread: the object's bounding-box centre starts at a uniform xy offset of up to this
            many metres from the table's centre.
        steps: simulation steps allowed per drop (at ``time_step`` seconds each) before the
            objects are taken as they are.
        mass: kg per object; lateral_friction, rolling_friction, spinning_friction, restitution:
            pybullet contact coefficients of the objects and the table (dimensionless; rolling and
            spinning friction in metres).
        rest_speed, rest_angular_speed: an object is at rest when its linear speed is below
            ``rest_speed`` m/s and its angular speed below ``rest_angular_speed`` rad/s; a drop
            ends when every object on the table has been at rest for ``rest_steps`` consecutive
            steps.
        fall_z: an object whose centre of mass drops below this height (metres) fell off the
            table: it is removed from the simulation and its pose is None.

    Returns:
        One entry per mesh, in order: the (4, 4) ``T_world_object`` (the mesh's own frame in the
        world: ``world = R @ vertex + t``), or None when the object fell off the table (logged).
    """
    import pybullet as pb

    if not (table_half > 0 and drop_height >= 0 and xy_spread >= 0 and steps >= 1 and time_step > 0 and mass > 0):
        raise ValueError("settle_pile: need table_half > 0, drop_height >= 0, xy_spread >= 0, steps >= 1, "
                         "time_step > 0 and mass > 0")
    client = pb.connect(pb.DIRECT)
    if client < 0:
        raise RuntimeError("settle_pile: cannot start pybullet")
    bodies: list[int | None] = []
    coms: list[np.ndarray] = []
    try:
        pb.resetSimulation(physicsClientId=client)
        pb.setGravity(0, 0, -9.81, physicsClientId=client)
        pb.setTimeStep(time_step, physicsClientId=client)
        table_shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[table_half, table_half, 0.025],
                                              physicsClientId=client)
        table = pb.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=table_shape,
                                   basePosition=[0.0, 0.0, -0.025], physicsClientId=client)
        contact = dict(collisionMargin=COLLISION_MARGIN, lateralFriction=lateral_friction,
                       rollingFriction=rolling_friction, spinningFriction=spinning_friction, restitution=restitution)
        pb.changeDynamics(table, -1, physicsClientId=client, **contact)
        for k, mesh in enumerate(meshes):
            hull_v, com = _hull_and_com(mesh)
            local = hull_v - com  # body frame: the centre of mass at the origin
            R = _random_rotation(rng)
            offset = rng.uniform(-xy_spread, xy_spread, size=2)
            w = local @ R.T
            top = _pile_top(pb, client, bodies)
            lowest = max(drop_height, top + 0.02)
            centre_xy = (w[:, :2].min(axis=0) + w[:, :2].max(axis=0)) / 2
            pos = [float(offset[0] - centre_xy[0]), float(offset[1] - centre_xy[1]), float(lowest - w[:, 2].min())]
            shape = pb.createCollisionShape(pb.GEOM_MESH, vertices=local.tolist(), physicsClientId=client)
            if shape < 0:
                raise RuntimeError(f"settle_pile: pybullet refused the convex hull of mesh {k}")
            body = pb.createMultiBody(baseMass=mass, baseCollisionShapeIndex=shape, basePosition=pos,
                                      baseOrientation=_quaternion_xyzw(R), physicsClientId=client)
            pb.changeDynamics(body, -1, physicsClientId=client, **contact)
            bodies.append(body)
            coms.append(com)
            _simulate_to_rest(pb, client, bodies, steps, rest_speed, rest_angular_speed, rest_steps, fall_z)
        poses: list[np.ndarray | None] = []
        for k, (body, com) in enumerate(zip(bodies, coms)):
            if body is None:
                log.info("settle_pile: object %d fell off the table", k)
                poses.append(None)
                continue
            p, q = pb.getBasePositionAndOrientation(body, physicsClientId=client)
            R = _rotation_matrix(q)
            T = np.eye(4)
            T[:3, :3] = R
            T[:3, 3] = np.asarray(p, dtype=np.float64) - R @ com
            poses.append(T)
        return poses
    finally:
        pb.disconnect(physicsClientId=client)


def _random_rotation(rng: np.random.Generator) -> np.ndarray:
    from ..graspcnn.render import random_rotation

    return random_rotation(rng)


def _pile_top(pb, client: int, bodies: list) -> float:
    """Height of the highest point (axis-aligned bounding box) of the objects on the table, or 0."""
    top = 0.0
    for body in bodies:
        if body is not None:
            top = max(top, float(pb.getAABB(body, physicsClientId=client)[1][2]))
    return top


def _simulate_to_rest(pb, client: int, bodies: list, steps: int, rest_speed: float, rest_angular: float,
                      rest_steps: int, fall_z: float) -> None:
    """Step until every object left on the table has been at rest for ``rest_steps`` steps (or for
    ``steps`` steps); objects below ``fall_z`` are removed (their entry in ``bodies`` becomes None)."""
    still = 0
    for step in range(steps):
        pb.stepSimulation(physicsClientId=client)
        resting = True
        for i, body in enumerate(bodies):
            if body is None:
                continue
            if pb.getBasePositionAndOrientation(body, physicsClientId=client)[0][2] < fall_z:
                pb.removeBody(body, physicsClientId=client)
                bodies[i] = None
                continue
            v, w = pb.getBaseVelocity(body, physicsClientId=client)
            if np.linalg.norm(v) >= rest_speed or np.linalg.norm(w) >= rest_angular:
                resting = False
        still = still + 1 if resting else 0
        if still >= rest_steps and step >= rest_steps:
            return


def transformed_mesh(mesh, T_world_object: np.ndarray):
    """A copy of ``mesh`` (trimesh) with its vertices moved by ``T_world_object`` (4, 4)."""
    import trimesh

    T = np.asarray(T_world_object, dtype=np.float64)
    v = np.asarray(mesh.vertices, dtype=np.float64) @ T[:3, :3].T + T[:3, 3]
    return trimesh.Trimesh(vertices=v, faces=np.asarray(mesh.faces), process=False)


def single_object_scene(mesh, rng: np.random.Generator, **settle) -> np.ndarray:
    """(4, 4) ``T_world_object`` of ``mesh`` resting alone on the table (a one-object
    :func:`settle_pile`; keyword arguments go to it). Should the object roll off the table, it is
    instead put on a statically stable face of its convex hull at the table's centre
    (:func:`gpd.graspcnn.render.stable_rotation`)."""
    T = settle_pile([mesh], rng, **settle)[0]
    if T is not None:
        return T
    from ..graspcnn.render import stable_rotation

    v = np.asarray(mesh.vertices, dtype=np.float64)
    R = stable_rotation(v, rng)
    w = v @ R.T
    lo, hi = w.min(axis=0), w.max(axis=0)
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = -np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])
    return T


def scene_centre(meshes_in_world: Sequence) -> np.ndarray:
    """(3,) centre of the axis-aligned bounding box of the meshes (world frame)."""
    v = np.concatenate([np.asarray(m.vertices, dtype=np.float64) for m in meshes_in_world])
    return (v.min(axis=0) + v.max(axis=0)) / 2


def render_scene(meshes_in_world: Sequence, rng: np.random.Generator, *, table=None, table_half: float = 0.3,
                 distance: tuple[float, float] = (0.5, 0.7), tilt_deg: tuple[float, float] = (30.0, 60.0),
                 sensor: DepthSensor = DepthSensor()) -> tuple[Cloud, np.ndarray]:
    """One noisy depth view of the objects and the table.

    Args:
        meshes_in_world: the objects where they rest (world frame, metres).
        rng: draws the camera pose and the sensor noise.
        table: the table mesh to render; default :func:`table_mesh` (``table_half``).
        distance: (min, max) metres from the camera to the centre of the objects' bounding box,
            which it looks at.
        tilt_deg: (min, max) angle between the optical axis and straight down, degrees (uniform on
            that zone of the sphere, azimuth uniform).
        sensor: the depth camera (:class:`gpd.dataset.render.DepthSensor`).

    Returns:
        ``(cloud, T_world_camera)``: the returns in the world frame (``frame="world"``, the camera
        at ``T_world_camera[:3, 3]``, table points included) and the (4, 4) camera pose, optical
        frame (x right, y down, z forward).
    """
    lo, hi = float(tilt_deg[0]), float(tilt_deg[1])
    if not 0 <= lo <= hi <= 90:
        raise ValueError(f"render_scene: tilt_deg must satisfy 0 <= min <= max <= 90, got {tilt_deg}")
    table = table if table is not None else table_mesh(table_half)
    centre = scene_centre(meshes_in_world)
    T = views_around(centre, rng, 1, distance=distance, elevation_deg=(90.0 - hi, 90.0 - lo))[0]
    view = render_view(list(meshes_in_world) + [table], T, rng, sensor)
    return view.cloud, view.T_world_camera


__all__ = ["COLLISION_MARGIN", "TABLE_THICKNESS", "VIEW_TABLE_HALF", "label_table", "render_scene", "scene_centre",
           "settle_pile", "single_object_scene", "table_mesh", "transformed_mesh"]
