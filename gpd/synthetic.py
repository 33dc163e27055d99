"""A built-in synthetic scene: simple shapes on a table seen by a simulated depth camera.

The scene frame has the table top at z = 0 and z up. The camera is a pinhole depth camera whose
rays are cast against the meshes with open3d's RaycastingScene; depth noise grows with range like
a structured-light sensor's (sigma = 1.2 mm + 1.9 mm/m^2 (z - 0.4 m)^2), drawn from the given
generator, so the same seed gives the same cloud bit for bit.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .types import Cloud


@dataclass(frozen=True)
class DepthCamera:
    """Pinhole camera: ``width`` x ``height`` pixels, focal lengths and principal point in pixels,
    valid range ``[min_range, max_range]`` metres."""

    width: int = 320
    height: int = 240
    fx: float = 290.0
    fy: float = 290.0
    cx: float = 159.5
    cy: float = 119.5
    min_range: float = 0.2
    max_range: float = 2.0


def look_at(camera_position, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """``T_world_camera`` (4, 4) for a camera at ``camera_position`` looking at ``target`` (x right,
    y down, z forward, the optical convention)."""
    eye = np.asarray(camera_position, dtype=np.float64)
    z = np.asarray(target, dtype=np.float64) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, dtype=np.float64))
    if np.linalg.norm(x) < 1e-9:
        x = np.cross(z, [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, y, z], axis=1)
    T[:3, 3] = eye
    return T


def render_cloud(meshes: Sequence, T_world_camera: np.ndarray, rng: np.random.Generator,
                 camera: DepthCamera = DepthCamera(), noise: bool = True) -> Cloud:
    """Cast one ray per pixel against ``meshes`` (objects with ``vertices`` (V,3), ``faces`` (F,3),
    world frame, metres) and return the hit points as a :class:`Cloud` in the world frame, seen
    by one camera at ``T_world_camera[:3, 3]``."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    for mesh in meshes:
        scene.add_triangles(o3d.core.Tensor(np.asarray(mesh.vertices, dtype=np.float32)),
                            o3d.core.Tensor(np.asarray(mesh.faces, dtype=np.uint32)))
    v, u = np.mgrid[0:camera.height, 0:camera.width]
    d_cam = np.stack([(u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, np.ones(u.shape)], axis=-1).reshape(-1, 3)
    R, eye = T_world_camera[:3, :3], T_world_camera[:3, 3]
    d_world = d_cam @ R.T
    rays = np.concatenate([np.broadcast_to(eye, d_world.shape), d_world], axis=1).astype(np.float32)
    t_hit = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy().astype(np.float64)
    depth = t_hit  # ray direction has unit z in the camera frame, so t is the depth
    ok = np.isfinite(depth) & (depth >= camera.min_range) & (depth <= camera.max_range)
    depth = depth[ok]
    if noise:
        sigma = 0.0012 + 0.0019 * (depth - 0.4) ** 2
        depth = depth + rng.normal(size=depth.shape) * sigma
    points = eye + d_world[ok] * depth[:, None]
    return Cloud.from_points(points, camera_position=eye, frame="world")


def demo_meshes() -> dict:
    """The demo scene's meshes (trimesh), world frame, metres: a table and three objects."""
    import trimesh

    def at(mesh, xyz):
        mesh = mesh.copy()
        mesh.apply_translation(xyz)
        return mesh

    return {
        "table": at(trimesh.creation.box((0.6, 0.6, 0.02)), (0.0, 0.0, -0.01)),
        "box": at(trimesh.creation.box((0.05, 0.08, 0.10)), (-0.12, 0.02, 0.05)),
        "cylinder": at(trimesh.creation.cylinder(radius=0.03, height=0.12, sections=64), (0.0, 0.06, 0.06)),
        "sphere": at(trimesh.creation.icosphere(subdivisions=3, radius=0.035), (0.12, -0.02, 0.035)),
    }


DEMO_CAMERA_POSITION = (0.0, -0.45, 0.45)
DEMO_WORKSPACE = (-0.3, 0.3, -0.3, 0.3, -0.05, 0.3)


def demo_scene(rng: np.random.Generator) -> tuple[Cloud, dict]:
    """The demo cloud (one camera, world frame) and its meshes."""
    meshes = demo_meshes()
    T = look_at(DEMO_CAMERA_POSITION, (0.0, 0.0, 0.05))
    return render_cloud(list(meshes.values()), T, rng), meshes


def random_scene(rng: np.random.Generator, num_objects: tuple[int, int] = (2, 4),
                 camera: DepthCamera = DepthCamera()) -> tuple[Cloud, dict]:
    """A random table-top scene of simple shapes, seen by one noisy depth camera.

    Boxes (edges 3-9 cm), cylinders (radius 2-4 cm, height 6-15 cm) and spheres (radius 2-4.5 cm)
    stand on a table (z = 0) larger than :data:`DEMO_WORKSPACE`, so that no table edge is in
    view, at random places (apart) and yaws; the camera sits 0.45-0.7 m from the centre, 35-75
    degrees above the table, at a random azimuth. Returns the cloud (world frame) and the meshes.
    """
    import trimesh

    meshes = {"table": trimesh.creation.box((1.2, 1.2, 0.02))}
    meshes["table"].apply_translation((0.0, 0.0, -0.01))
    placed = []
    n = int(rng.integers(num_objects[0], num_objects[1] + 1))
    for k in range(n):
        kind = ("box", "cylinder", "sphere")[int(rng.integers(3))]
        if kind == "box":
            ext = rng.uniform(0.03, 0.09, size=3)
            mesh, radius, z = trimesh.creation.box(ext), float(np.linalg.norm(ext[:2]) / 2), ext[2] / 2
        elif kind == "cylinder":
            r, h = rng.uniform(0.02, 0.04), rng.uniform(0.06, 0.15)
            mesh, radius, z = trimesh.creation.cylinder(radius=r, height=h, sections=48), r, h / 2
        else:
            r = rng.uniform(0.02, 0.045)
            mesh, radius, z = trimesh.creation.icosphere(subdivisions=3, radius=r), r, r
        for _ in range(50):  # rejection: keep objects 1 cm apart
            xy = rng.uniform(-0.15, 0.15, size=2)
            if all(np.linalg.norm(xy - p) > radius + q + 0.01 for p, q in placed):
                break
        placed.append((xy, radius))
        yaw = rng.uniform(0, 2 * np.pi)
        T = np.eye(4)
        T[:3, :3] = [[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]]
        T[:3, 3] = (xy[0], xy[1], z)
        mesh.apply_transform(T)
        meshes[f"{kind}_{k}"] = mesh
    azimuth, elevation = rng.uniform(0, 2 * np.pi), np.radians(rng.uniform(35, 75))
    dist = rng.uniform(0.45, 0.7)
    eye = dist * np.array([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)])
    T_world_camera = look_at(eye, (0.0, 0.0, 0.04))
    return render_cloud(list(meshes.values()), T_world_camera, rng, camera), meshes
