"""Simulated depth cameras over a :class:`~gpd.sim.world.SimWorld`.

The views are ray cast (open3d) against the objects' meshes where the simulation has put them,
plus the table and the walls, with the dataset builder's sensor model
(:class:`gpd.dataset.render.DepthSensor`: range-dependent noise, disparity quantisation, grazing and
random dropout), so that the detector sees the same kind of cloud it was trained on. Several views
are fused by registering them in the world frame (exact poses) and keeping which camera saw each
point (:meth:`gpd.types.Cloud.merge`), not by a TSDF.

Camera poses (optical frame: x right, y down, z forward), all looking at ``target`` (metres,
world frame, z up):

* :func:`side_view`: GIGA's single side view, ``distance`` metres away, ``tilt_deg`` from vertical;
* :func:`circle_views`: VGN's ``n`` views on a circle, ``tilt_deg`` from vertical;
* :func:`passive_views`: the paper's two fixed sensors, left and right in front of the tray;
* :func:`wrist_sweep`: the paper's active strategy, ``n`` views along an arc of ``arc_length``
  metres on the sphere of radius ``distance`` (at least 0.4 m) around ``target``.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from ..dataset.render import DepthSensor, MeshScene, render_view
from ..synthetic import look_at
from ..types import Cloud


def _on_sphere(target, distance: float, tilt: float, azimuth: float) -> np.ndarray:
    t = np.asarray(target, dtype=np.float64)
    d = np.array([math.sin(tilt) * math.cos(azimuth), math.sin(tilt) * math.sin(azimuth), math.cos(tilt)])
    return look_at(t + distance * d, t)


def side_view(target, distance: float = 0.6, tilt_deg: float = 60.0, azimuth_deg: float = -90.0) -> np.ndarray:
    """(1, 4, 4): one camera ``distance`` metres from ``target``, ``tilt_deg`` degrees from
    vertical, at azimuth ``azimuth_deg`` (degrees from +x about z; -90: on the -y side)."""
    return _on_sphere(target, distance, math.radians(tilt_deg), math.radians(azimuth_deg))[None]


def circle_views(target, n: int = 6, distance: float = 0.6, tilt_deg: float = 30.0) -> np.ndarray:
    """(n, 4, 4): ``n`` cameras evenly spaced in azimuth on a circle, ``tilt_deg`` from vertical."""
    return np.stack([_on_sphere(target, distance, math.radians(tilt_deg), 2 * math.pi * k / n) for k in range(n)])


def passive_views(target, distance: float = 0.75, tilt_deg: float = 45.0, spread_deg: float = 35.0) -> np.ndarray:
    """(2, 4, 4): two fixed cameras ``distance`` metres from ``target``, ``tilt_deg`` from vertical,
    in front of it (the -y side, where the robot stands) at azimuths -90 +/- ``spread_deg``."""
    return np.stack([_on_sphere(target, distance, math.radians(tilt_deg), math.radians(-90.0 + s * spread_deg))
                     for s in (-1, 1)])


def wrist_sweep(target, n: int = 5, distance: float = 0.45, tilt_deg: float = 35.0,
                arc_length: float = 0.46) -> np.ndarray:
    """(n, 4, 4): a wrist camera moved along an arc of ``arc_length`` metres (the paper: about
    0.46 m) at ``tilt_deg`` from vertical on the sphere of radius ``distance`` (>= 0.4 m, the
    sensor's minimum range is 0.35 m) around ``target``, centred in front of it (azimuth -90)."""
    if distance < 0.4:
        raise ValueError(f"wrist_sweep: distance must be >= 0.4 m, got {distance}")
    tilt = math.radians(tilt_deg)
    span = arc_length / (distance * math.sin(tilt))
    az = -math.pi / 2 + np.linspace(-span / 2, span / 2, n)
    return np.stack([_on_sphere(target, distance, tilt, a) for a in az])


def capture(meshes: Sequence, T_world_cameras: np.ndarray, rng: np.random.Generator,
            sensor: DepthSensor = DepthSensor()) -> Cloud:
    """The fused cloud (world frame) of every view in ``T_world_cameras`` (K, 4, 4) of
    ``meshes`` (trimesh, world frame): one camera per view, ``seen_by`` per point."""
    scene = MeshScene(list(meshes))
    clouds = [render_view(scene, T, rng, sensor).cloud for T in np.asarray(T_world_cameras).reshape(-1, 4, 4)]
    cloud = Cloud.merge(clouds)
    return cloud.transformed(np.eye(4), frame="world")


def capture_world(world, T_world_cameras: np.ndarray, rng: np.random.Generator,
                  sensor: DepthSensor = DepthSensor()) -> Cloud:
    """:func:`capture` of a :class:`~gpd.sim.world.SimWorld` as it is now: its objects, walls
    and table (the hand is not rendered: it is parked out of view)."""
    return capture(world.meshes_in_world() + world.wall_meshes(), T_world_cameras, rng, sensor)


__all__ = ["capture", "capture_world", "circle_views", "passive_views", "side_view", "wrist_sweep"]
