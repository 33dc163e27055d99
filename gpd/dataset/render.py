"""A realistic depth sensor for training views: rays cast against meshes, corrupted like an RGB-D
camera's depth.

The camera frame is the optical one (x right, y down, z forward), as :func:`gpd.synthetic.look_at`.
A pixel ``(u, v)`` (column, row) looks along ``((u - cx) / fx, (v - cy) / fy, 1)``; its depth is the
z coordinate of the hit in the camera frame, metres.

The corruptions, each off with ``DepthSensor(noise=False)`` (exact depths) or its own parameter:

* Gaussian depth noise with a range-dependent sigma ``sigma_a + sigma_b * (z - sigma_z0)^2``
  (structured-light sensors: 1.2 mm + 1.9 mm/m^2 (z - 0.4 m)^2, as :mod:`gpd.synthetic`);
* quantisation of the disparity (1/z) in steps of ``disparity_step`` 1/m, so that the depth step
  grows with z^2 like a Kinect's: ``disparity_step = 0.0015`` gives 1.5 mm at 1 m, 0.375 mm at
  0.5 m;
* dropout at grazing angles: a pixel whose ray meets the surface at an angle theta from the normal
  is lost with probability ``clip((theta - grazing_start) / (grazing_end - grazing_start), 0, 1)``;
* random dropout of a fraction ``dropout`` of the pixels.

The range limits ``[min_range, max_range]`` apply to the measured depth and stay on without noise.

Speed: only the pixels inside the projection of the scene's bounding box are cast (the result is
the same as casting every pixel), so a single object at 0.5-0.7 m takes a few milliseconds at
640 x 480; build a :class:`MeshScene` once to render many views of the same meshes.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np

from ..synthetic import look_at
from ..types import Cloud


@dataclass(frozen=True)
class DepthSensor:
    """A depth camera: pinhole intrinsics (pixels), range (metres) and corruption model.

    Attributes:
        width, height: image size of the full-resolution sensor, pixels.
        fx, fy, cx, cy: focal lengths and principal point, pixels.
        min_range, max_range: depths outside are no return (0), metres.
        noise: False turns every corruption (noise, quantisation, dropout) off.
        sigma_a, sigma_b, sigma_z0: depth noise sigma = sigma_a + sigma_b * (z - sigma_z0)^2;
            metres, 1/m and metres.
        disparity_step: quantisation step of 1/z, 1/m (the depth step at 1 m in metres); 0 disables.
        grazing_start_deg, grazing_end_deg: the grazing dropout probability rises linearly from 0
            at ``grazing_start_deg`` to 1 at ``grazing_end_deg`` (angle between the ray and the
            surface normal, degrees).
        dropout: probability that any pixel is lost at random.
        subsample: render every ``subsample``-th pixel along rows and columns (stride; output
            image ``ceil(height / s) x ceil(width / s)``; see :meth:`intrinsics`).
    """

    width: int = 640
    height: int = 480
    fx: float = 540.0
    fy: float = 540.0
    cx: float = 319.5
    cy: float = 239.5
    min_range: float = 0.2
    max_range: float = 1.5
    noise: bool = True
    sigma_a: float = 0.0012
    sigma_b: float = 0.0019
    sigma_z0: float = 0.4
    disparity_step: float = 0.0015
    grazing_start_deg: float = 75.0
    grazing_end_deg: float = 90.0
    dropout: float = 0.005
    subsample: int = 1

    def __post_init__(self):
        if not (int(self.width) == self.width > 0 and int(self.height) == self.height > 0):
            raise ValueError("depth sensor: width and height must be positive integers")
        if not (self.fx > 0 and self.fy > 0):
            raise ValueError("depth sensor: focal lengths must be positive")
        if not 0 <= self.min_range < self.max_range:
            raise ValueError("depth sensor: need 0 <= min_range < max_range")
        if self.sigma_a < 0 or self.sigma_b < 0 or self.disparity_step < 0:
            raise ValueError("depth sensor: sigma_a, sigma_b and disparity_step must be >= 0")
        if not 0 <= self.grazing_start_deg < self.grazing_end_deg <= 90:
            raise ValueError("depth sensor: need 0 <= grazing_start_deg < grazing_end_deg <= 90")
        if not 0 <= self.dropout < 1:
            raise ValueError("depth sensor: dropout must be in [0, 1)")
        if not (int(self.subsample) == self.subsample >= 1):
            raise ValueError("depth sensor: subsample must be an integer >= 1")

    def sigma(self, z) -> np.ndarray:
        """Depth noise standard deviation (metres) at depth ``z`` (metres)."""
        z = np.asarray(z, dtype=np.float64)
        return self.sigma_a + self.sigma_b * (z - self.sigma_z0) ** 2

    def depth_step(self, z) -> np.ndarray:
        """The quantisation step of the depth (metres) at depth ``z`` (metres): about
        ``disparity_step * z^2``."""
        return self.disparity_step * np.asarray(z, dtype=np.float64) ** 2

    def intrinsics(self) -> tuple[int, int, float, float, float, float]:
        """``(width, height, fx, fy, cx, cy)`` of the rendered image (after ``subsample``):
        output pixel (i, j) is full-resolution pixel (s i, s j)."""
        s = int(self.subsample)
        return (-(-self.width // s), -(-self.height // s), self.fx / s, self.fy / s, self.cx / s, self.cy / s)

    def exact(self) -> "DepthSensor":
        """The same camera with every corruption off."""
        return replace(self, noise=False)


@functools.lru_cache(maxsize=8)
def _pixel_rays(sensor: DepthSensor) -> np.ndarray:
    """(h, w, 3) float64 camera-frame ray directions with unit z, of the rendered pixels."""
    s = int(sensor.subsample)
    u = np.arange(0, sensor.width, s, dtype=np.float64)
    v = np.arange(0, sensor.height, s, dtype=np.float64)
    uu, vv = np.meshgrid(u, v)
    d = np.stack([(uu - sensor.cx) / sensor.fx, (vv - sensor.cy) / sensor.fy, np.ones_like(uu)], axis=-1)
    d.setflags(write=False)
    return d


class MeshScene:
    """The meshes of one scene in an open3d RaycastingScene, built once and rendered many times.

    meshes: objects with ``vertices`` (V, 3) and ``faces`` (F, 3) (e.g. trimesh), world frame,
    metres; geometry id k is ``meshes[k]``.
    """

    def __init__(self, meshes: Sequence):
        import open3d as o3d

        self._o3d = o3d
        self.scene = o3d.t.geometry.RaycastingScene()
        self.num_meshes = 0
        lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
        for mesh in meshes:
            v = np.asarray(mesh.vertices, dtype=np.float32)
            f = np.asarray(mesh.faces, dtype=np.uint32)
            self.scene.add_triangles(o3d.core.Tensor(v), o3d.core.Tensor(f))
            self.num_meshes += 1
            if len(v) and len(f):
                lo, hi = np.minimum(lo, v.min(axis=0)), np.maximum(hi, v.max(axis=0))
        #: (8, 3) corners of the scene's bounding box (world frame), or None for an empty scene
        self.corners = None if not np.all(lo <= hi) else np.array(
            [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])], dtype=np.float64)

    def window(self, T_world_camera: np.ndarray, sensor: "DepthSensor") -> tuple[slice, slice] | None:
        """The rows and columns of the rendered image (after ``subsample``) that can see the scene:
        the pixel box around the projection of its bounding box, a pixel wider each side; the
        whole image when a corner is not in front of the camera; None when nothing can be hit."""
        w, h = sensor.intrinsics()[:2]
        if self.corners is None:
            return None
        R, eye = T_world_camera[:3, :3], T_world_camera[:3, 3]
        c = (self.corners - eye) @ R  # camera frame
        if np.all(c[:, 2] <= 0):
            return None
        if np.any(c[:, 2] <= 1e-6):
            return slice(0, h), slice(0, w)
        s = int(sensor.subsample)
        u = (sensor.fx * c[:, 0] / c[:, 2] + sensor.cx) / s
        v = (sensor.fy * c[:, 1] / c[:, 2] + sensor.cy) / s
        j0, j1 = max(int(np.floor(u.min())) - 1, 0), min(int(np.ceil(u.max())) + 2, w)
        i0, i1 = max(int(np.floor(v.min())) - 1, 0), min(int(np.ceil(v.max())) + 2, h)
        if j0 >= j1 or i0 >= i1:
            return None
        return slice(i0, i1), slice(j0, j1)

    def cast(self, origins: np.ndarray, directions: np.ndarray) -> dict:
        """First hits of rays ``origins + t directions`` ((N, 3) each, world frame):
        ``t`` (N,) float64 in units of the direction's length (inf: no hit), ``normals`` (N, 3)
        float32 unit face normals (their sign follows the winding), ``geometry`` (N,) int64 mesh
        index (-1: no hit)."""
        o3d = self._o3d
        rays = np.empty((len(directions), 6), dtype=np.float32)
        rays[:, :3] = origins
        rays[:, 3:] = directions
        ans = self.scene.cast_rays(o3d.core.Tensor(rays))
        t = ans["t_hit"].numpy().astype(np.float64)
        geometry = ans["geometry_ids"].numpy().astype(np.int64)
        geometry[~np.isfinite(t)] = -1
        return {"t": t, "normals": ans["primitive_normals"].numpy(), "geometry": geometry}


@dataclass(frozen=True, eq=False)
class RenderedView:
    """One rendered depth view.

    Attributes:
        cloud: the returns as a :class:`Cloud` in the world frame (``frame="world"``), one camera
            at ``T_world_camera[:3, 3]``, every point seen by it; normals None (estimate them
            from the cloud, as detection does).
        depth: (h, w) float32 depth image, metres, 0 where there is no return (``h, w`` from
            :meth:`DepthSensor.intrinsics`).
        T_world_camera: (4, 4) camera pose, optical frame (x right, y down, z forward).
        pixels: (N, 2) int64 ``(row, column)`` of each cloud point in ``depth``.
        geometry: (N,) int64 index of the mesh each point was measured on.
        sensor: the sensor that made the view.
    """

    cloud: Cloud
    depth: np.ndarray
    T_world_camera: np.ndarray
    pixels: np.ndarray
    geometry: np.ndarray
    sensor: DepthSensor


def render_view(meshes, T_world_camera: np.ndarray, rng: np.random.Generator,
                sensor: DepthSensor = DepthSensor()) -> RenderedView:
    """Render one depth view of ``meshes`` from the camera at ``T_world_camera``.

    Args:
        meshes: a :class:`MeshScene` (reuse it across the views of one scene: the ray-casting
            structure is built once) or a sequence of meshes (``vertices``, ``faces``, world frame,
            metres).
        T_world_camera: (4, 4) camera-to-world pose, optical frame.
        rng: draws the noise and the dropout (the same seed gives the same view bit for bit).
        sensor: intrinsics and corruption model.
    """
    scene = meshes if isinstance(meshes, MeshScene) else MeshScene(meshes)
    T = np.asarray(T_world_camera, dtype=np.float64).reshape(4, 4)
    R, eye = T[:3, :3], T[:3, 3]
    d_cam = _pixel_rays(sensor)
    h, w = d_cam.shape[:2]
    # only the pixels around the scene's projected bounding box can see it: cast those alone
    win = scene.window(T, sensor)
    if win is None:
        rows, cols = np.zeros(0, np.int64), np.zeros(0, np.int64)
    else:
        rows, cols = np.arange(h)[win[0]], np.arange(w)[win[1]]
    d_world = d_cam[win[0], win[1]].reshape(-1, 3) @ R.T if win is not None else np.zeros((0, 3))
    pixel = (rows[:, None] * w + cols[None, :]).reshape(-1)  # flat index of each cast ray
    hit = scene.cast(np.broadcast_to(eye, d_world.shape), d_world) if len(d_world) else \
        {"t": np.zeros(0), "normals": np.zeros((0, 3)), "geometry": np.zeros(0, np.int64)}
    z = hit["t"]  # the directions have unit z in the camera frame, so t is the depth
    ray = np.flatnonzero(np.isfinite(z))  # index into the cast rays, in image (row-major) order
    z = z[ray]
    if sensor.noise and len(ray):
        # every draw has a fixed size and order, so the same seed gives the same view
        n = hit["normals"][ray].astype(np.float64)
        d = d_world[ray]
        cos = np.abs(np.einsum("ij,ij->i", n, d)) / np.linalg.norm(d, axis=1) / np.maximum(np.linalg.norm(n, axis=1), 1e-12)
        theta = np.degrees(np.arccos(np.clip(cos, 0.0, 1.0)))
        p_drop = np.clip((theta - sensor.grazing_start_deg) / (sensor.grazing_end_deg - sensor.grazing_start_deg), 0.0, 1.0)
        p_drop = 1 - (1 - p_drop) * (1 - sensor.dropout)
        keep = rng.random(len(ray)) >= p_drop
        noise = rng.standard_normal(len(ray))
        z = z + noise * sensor.sigma(z)
        if sensor.disparity_step > 0:
            q = sensor.disparity_step
            disparity = np.round((1.0 / np.maximum(z, 1e-9)) / q)
            keep &= disparity > 0
            z = 1.0 / (np.maximum(disparity, 1.0) * q)
        ray, z = ray[keep], z[keep]
    in_range = (z >= sensor.min_range) & (z <= sensor.max_range)
    ray, z = ray[in_range], z[in_range]
    idx = pixel[ray]
    depth = np.zeros(h * w, dtype=np.float32)
    depth[idx] = z
    points = eye + d_world[ray] * z[:, None]
    cloud = Cloud.from_points(points, camera_position=eye, frame="world")
    pixels = np.stack([idx // w, idx % w], axis=1).astype(np.int64)
    return RenderedView(cloud, depth.reshape(h, w), T.copy(), pixels, hit["geometry"][ray], sensor)


def views_around(center, rng: np.random.Generator, n: int, distance=(0.5, 0.7),
                 elevation_deg: tuple[float, float] | None = None, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """(n, 4, 4) camera poses ``T_world_camera`` (optical frame) looking at ``center``.

    Args:
        center: (3,) the point every camera looks at, world frame, metres.
        rng: draws the directions and distances.
        n: number of poses.
        distance: metres from ``center``; a number, or ``(lo, hi)`` drawn uniformly.
        elevation_deg: ``(lo, hi)`` degrees above the plane through ``center`` normal to ``up``
            (90: straight above); None for directions uniform on the whole sphere. Directions are
            uniform on the spherical zone either way.
        up: (3,) the world's up direction, which also fixes the image's roll (camera y, down in
            the image, points away from ``up`` as far as it can).
    """
    center = np.asarray(center, dtype=np.float64).reshape(3)
    up = np.asarray(up, dtype=np.float64).reshape(3)
    up = up / np.linalg.norm(up)
    lo_d, hi_d = (float(distance), float(distance)) if np.ndim(distance) == 0 else map(float, distance)
    if not 0 < lo_d <= hi_d:
        raise ValueError(f"views_around: distance must be positive with lo <= hi, got {distance}")
    if elevation_deg is None:
        s_lo, s_hi = -1.0, 1.0
    else:
        e_lo, e_hi = map(float, elevation_deg)
        if not -90 <= e_lo <= e_hi <= 90:
            raise ValueError(f"views_around: elevation_deg must satisfy -90 <= lo <= hi <= 90, got {elevation_deg}")
        s_lo, s_hi = math.sin(math.radians(e_lo)), math.sin(math.radians(e_hi))
    # uniform on a zone of the sphere: the height along `up` is uniform (Archimedes)
    height = rng.uniform(s_lo, s_hi, size=n)
    azimuth = rng.uniform(0.0, 2 * np.pi, size=n)
    dist = rng.uniform(lo_d, hi_d, size=n)
    e1 = np.cross(up, [1.0, 0.0, 0.0])
    if np.linalg.norm(e1) < 1e-6:
        e1 = np.cross(up, [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(up, e1)
    r = np.sqrt(np.clip(1 - height ** 2, 0.0, 1.0))
    dirs = (r * np.cos(azimuth))[:, None] * e1 + (r * np.sin(azimuth))[:, None] * e2 + height[:, None] * up
    return np.stack([look_at(center + dist[k] * dirs[k], center, up=tuple(up)) for k in range(n)]) if n else np.zeros((0, 4, 4))


__all__ = ["DepthSensor", "MeshScene", "RenderedView", "render_view", "views_around"]
