"""Clutter scenes in a :class:`~gpd.sim.world.SimWorld` (world frame: z up, table top z = 0).

* :func:`pile_scene` (VGN/GIGA "pile"): a box on the table, objects dropped into it one by one
  from ``drop_height`` with a uniformly random orientation, each settled, then the box removed
  and the pile settled again.
* :func:`packed_scene` (VGN/GIGA "packed"): objects standing upright (their mesh frame's +z up)
  with a random yaw at random places where they touch no other, then settled.
* :func:`tray_pour_scene` (the dense-clutter paper): a tray on the table; the objects are dropped
  into a narrower box standing in the tray (the "pouring box"), which is then lifted away so the
  heap spreads in the tray; the tray stays.

Each object is scaled about its mesh frame's origin by a factor drawn uniformly from
``SceneParams.object_scale`` (VGN's scenes: 0.8-1.0 in piles, 0.7-0.9 packed; 1 for the paper's
tray), nothing drawn when the range is a single value.

Objects that end outside the workspace (``workspace_half`` metres around the centre in x and y,
or below the table) are removed and reported. Every random choice comes from the caller's
``numpy.random.Generator``.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..graspcnn.render import random_rotation
from .world import SimObject, SimWorld


@dataclass(frozen=True)
class SceneParams:
    """Sizes, metres: workspace_half (VGN: a 0.30 m cube, so 0.15), box_half (inner half side of
    the pile box), box_height, drop_height (lowest point above the table at the drop),
    drop_spread (uniform xy offset of a drop), tray_half (inner half side of the tray),
    tray_height (its walls), pour_half (the pouring box inside the tray). object_scale: (low,
    high), the range of the uniform factor each object's mesh is scaled by (dimensionless; a
    single value when equal, and then no draw)."""

    workspace_half: float = 0.15
    box_half: float = 0.09
    box_height: float = 0.2
    drop_height: float = 0.2
    drop_spread: float = 0.04
    tray_half: float = 0.15
    tray_height: float = 0.04
    pour_half: float = 0.08
    object_scale: tuple[float, float] = (1.0, 1.0)

    def __post_init__(self):
        lo, hi = self.object_scale
        if not 0 < lo <= hi:
            raise ValueError(f"scene params: object_scale must be 0 < low <= high, got {self.object_scale}")


def draw_scale(rng: np.random.Generator, params: SceneParams) -> float:
    """One object's scale factor: uniform in ``params.object_scale``, no draw when it is one value."""
    lo, hi = (float(v) for v in params.object_scale)
    return lo if lo == hi else float(rng.uniform(lo, hi))


def _drop(world: SimWorld, mesh, name: str, rng: np.random.Generator, params: SceneParams, centre_xy=(0.0, 0.0)) -> SimObject:
    scale = draw_scale(rng, params)
    R = random_rotation(rng)
    v = scale * np.asarray(mesh.vertices, dtype=np.float64) @ R.T
    top = max([float(world.meshes_in_world([o])[0].vertices[:, 2].max()) for o in world.objects] + [0.0])
    lowest = max(params.drop_height, top + 0.02)
    off = rng.uniform(-params.drop_spread, params.drop_spread, size=2)
    mid = (v[:, :2].min(axis=0) + v[:, :2].max(axis=0)) / 2
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = [centre_xy[0] + off[0] - mid[0], centre_xy[1] + off[1] - mid[1], lowest - v[:, 2].min()]
    obj = world.add_object(mesh, T, name, scale=scale)
    world.settle()
    return obj


def pile_scene(world: SimWorld, meshes: Sequence, names: Sequence[str], rng: np.random.Generator,
               params: SceneParams = SceneParams()) -> list[SimObject]:
    """Drop ``meshes`` (trimesh, own frames) into a box, remove the box; returns the objects
    removed for leaving the workspace."""
    box = world.add_walls((0.0, 0.0), params.box_half, params.box_height)
    for mesh, name in zip(meshes, names):
        _drop(world, mesh, name, rng, params)
    world.remove_bodies(box)
    world.settle()
    return world.remove_outside(params.workspace_half)


def _footprint(mesh, yaw: float, scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    v = scale * np.asarray(mesh.vertices, dtype=np.float64) @ R.T
    return R, v


def packed_scene(world: SimWorld, meshes: Sequence, names: Sequence[str], rng: np.random.Generator,
                 params: SceneParams = SceneParams(), gap: float = 0.005, tries: int = 50) -> list[SimObject]:
    """Stand ``meshes`` upright at random places in the workspace, ``gap`` metres apart at least
    (axis-aligned footprints); an object with no free place after ``tries`` draws is left out.
    Returns the objects removed for leaving the workspace (after settling)."""
    placed: list[tuple[np.ndarray, np.ndarray]] = []
    half = params.workspace_half - 0.02
    for mesh, name in zip(meshes, names):
        scale = draw_scale(rng, params)
        for _ in range(tries):
            R, v = _footprint(mesh, float(rng.uniform(0, 2 * np.pi)), scale)
            lo, hi = v[:, :2].min(axis=0), v[:, :2].max(axis=0)
            size = hi - lo
            if np.any(size > 2 * half):
                break
            xy = rng.uniform(-half + size / 2, half - size / 2)
            box = (xy - size / 2 - gap, xy + size / 2 + gap)
            if any(np.all(box[0] < b[1]) and np.all(b[0] < box[1]) for b in placed):
                continue
            placed.append(box)
            T = np.eye(4)
            T[:3, :3] = R
            T[:3, 3] = [xy[0] - (lo[0] + hi[0]) / 2, xy[1] - (lo[1] + hi[1]) / 2, 0.002 - v[:, 2].min()]
            world.add_object(mesh, T, name, scale=scale)
            break
    world.settle()
    return world.remove_outside(params.workspace_half)


def tray_pour_scene(world: SimWorld, meshes: Sequence, names: Sequence[str], rng: np.random.Generator,
                    params: SceneParams = SceneParams()) -> list[SimObject]:
    """A tray (kept) and the objects poured into it from a box (removed). Returns the objects
    removed for leaving the tray."""
    world.add_walls((0.0, 0.0), params.tray_half, params.tray_height)
    box = world.add_walls((0.0, 0.0), params.pour_half, params.box_height + 0.1, floor_z=0.0)
    for mesh, name in zip(meshes, names):
        _drop(world, mesh, name, rng, params)
    world.remove_bodies(box)
    world.settle()
    return world.remove_outside(params.tray_half)


SCENES = {"pile": pile_scene, "packed": packed_scene, "tray": tray_pour_scene}

__all__ = ["SCENES", "SceneParams", "draw_scale", "packed_scene", "pile_scene", "tray_pour_scene"]
