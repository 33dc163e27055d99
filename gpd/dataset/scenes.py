"""Training views of an object on a table, alone or in a pile (``gpd dataset build --scene``).

The isolated views of :func:`gpd.dataset.build.build_object` show a mesh floating alone; a
detector run on a real table-top cloud also sees the table and the neighbours, and must learn
that a hand closing on the table's edge or driving into it is a bad grasp. Each view here is a
fresh scene, built like a ``gpd bench detect`` scene (:mod:`gpd.bench.scenes`):

* "table": the object is dropped alone onto the table and settles (pybullet,
  :func:`~gpd.bench.scenes.single_object_scene`);
* "pile": ``objects_per_scene - 1`` other meshes of the build's list, drawn without replacement
  for each view, are dropped with it (:func:`~gpd.bench.scenes.settle_pile`, the object first);
  should the object itself fall off the table, it is settled alone instead.

World frame: z up, the table's top face at z = 0. One noisy depth view
(:func:`~gpd.dataset.render.render_view`) looks at the centre of the object's bounding box from
``build.distance`` metres, ``build.tilt_deg`` degrees from straight down (uniform on that zone of
the sphere), over a tabletop of :data:`~gpd.bench.scenes.VIEW_TABLE_HALF` so that no table edge is
in range. The candidate search runs on the points whose x and y lie within ``build.scene_margin``
of the object's bounding box (the table around it and any neighbour in reach included: their
candidates are the negatives a table-top detector meets), and every candidate is labelled on all
the meshes of the scene plus the reachable part of the table
(:func:`~gpd.bench.scenes.label_table`) with the builder's labeller
(:func:`gpd.dataset.labels.ground_truth_labels`).

The shard stays the object's (one per mesh, so the per-object split holds): hand poses
``T_cloud_hand`` and camera poses ``views/T_world_camera`` are stored in the object's mesh frame,
like an isolated build's; the shard's ``scene_views`` attribute (JSON, one entry per view) holds
the object names of the scene, the object first, and each one's (4, 4) ``T_world_object``, so the
scene can be rebuilt. Every random choice comes from the object's generator, in a fixed order.
"""
from __future__ import annotations

import os
import time
from typing import Sequence

import numpy as np

#: Table and pile scenes: the objects are dropped onto a table of this half side, metres (as
#: ``gpd bench detect``).
TABLE_HALF = 0.3
#: Points lower than this (metres, world z) are left out of the candidate search: the table's
#: top face is at 0 and its noise is a few millimetres.
BELOW_TABLE = -0.05


def pick_neighbours(path: str, pool: Sequence[str], count: int, rng: np.random.Generator) -> list[str]:
    """``count`` distinct paths of ``pool`` other than ``path`` (fewer when the pool is smaller),
    drawn uniformly with ``rng``, in the order drawn."""
    others = [p for p in dict.fromkeys(pool) if os.path.abspath(p) != os.path.abspath(path)]
    if count <= 0 or not others:
        return []
    idx = rng.choice(len(others), size=min(count, len(others)), replace=False)
    return [others[int(i)] for i in idx]


class _Meshes:
    """Neighbour meshes loaded once per worker (:func:`gpd.dataset.meshes.load_mesh`); None for
    one that cannot be used."""

    def __init__(self, scale: float):
        self.scale = scale
        self._cache: dict[str, object] = {}

    def get(self, path: str):
        from .meshes import MeshSkipped, load_mesh

        if path not in self._cache:
            try:
                self._cache[path] = load_mesh(path, scale=self.scale)
            except (MeshSkipped, OSError):
                self._cache[path] = None
        return self._cache[path]


def crop_around(cloud, mesh_world, margin: float):
    """The points of ``cloud`` (world frame) whose x and y lie within ``margin`` metres of the
    bounding box of ``mesh_world`` and whose z is above :data:`BELOW_TABLE`."""
    v = np.asarray(mesh_world.vertices, dtype=np.float64)
    lo, hi = v[:, :2].min(axis=0) - margin, v[:, :2].max(axis=0) + margin
    p = cloud.points
    keep = np.all((p[:, :2] >= lo) & (p[:, :2] <= hi), axis=1) & (p[:, 2] >= BELOW_TABLE)
    return cloud.select(keep)


def settle_scene(loaded, neighbours: Sequence, rng: np.random.Generator) -> tuple[list, list[np.ndarray]]:
    """Where the object (a :class:`gpd.dataset.meshes.LoadedMesh`) and its ``neighbours`` come to
    rest on the table: ``(kept, poses)``, the loaded meshes left on the table (the object first)
    and each one's (4, 4) ``T_world_object``. Neighbours that fall off are left out; when the
    object itself falls off, it is settled alone."""
    from ..bench.scenes import settle_pile, single_object_scene

    if not neighbours:
        return [loaded], [single_object_scene(loaded.mesh, rng, table_half=TABLE_HALF)]
    poses = settle_pile([loaded.mesh] + [m.mesh for m in neighbours], rng, table_half=TABLE_HALF)
    if poses[0] is None:
        return [loaded], [single_object_scene(loaded.mesh, rng, table_half=TABLE_HALF)]
    kept = [(m, T) for m, T in zip([loaded] + list(neighbours), poses) if T is not None]
    return [m for m, _ in kept], [T for _, T in kept]


_NEIGHBOURS: dict[float, _Meshes] = {}


def scene_object_result(path: str, loaded, build, config, rng: np.random.Generator, pool: Sequence[str],
                        t0: float):
    """The :class:`gpd.dataset.build.ObjectResult` of one mesh in table or pile scenes (see the
    module doc); ``loaded`` is the object's LoadedMesh, ``rng`` its generator, ``pool`` the build's
    mesh list (pile neighbours), ``t0`` when the object's work began (``time.perf_counter``)."""
    from ..bench.scenes import VIEW_TABLE_HALF, label_table, table_mesh, transformed_mesh
    from .build import ObjectResult, add_exemplars, assemble_shard, new_parts
    from .exemplars import exemplars_from_view
    from .render import MeshScene, render_view, views_around

    cache = _NEIGHBOURS.setdefault(float(build.scale), _Meshes(build.scale))
    view_table = table_mesh(VIEW_TABLE_HALF)
    lo_tilt, hi_tilt = build.tilt_deg
    parts = new_parts()
    points, views_T, scene_views = [], [], []
    for v in range(build.views_per_object):
        names = pick_neighbours(path, pool, build.objects_per_scene - 1, rng) if build.scene == "pile" else []
        neighbours = [m for m in (cache.get(p) for p in names) if m is not None]
        kept, poses = settle_scene(loaded, neighbours, rng)
        world = [transformed_mesh(m.mesh, T) for m, T in zip(kept, poses)]
        T_world_object = poses[0]
        T_object_world = np.linalg.inv(T_world_object)
        target = world[0]
        vw = np.asarray(target.vertices, dtype=np.float64)
        centre = (vw.min(axis=0) + vw.max(axis=0)) / 2
        T_world_camera = views_around(centre, rng, 1, distance=build.distance,
                                      elevation_deg=(90.0 - hi_tilt, 90.0 - lo_tilt))[0]
        view = render_view(MeshScene(world + [view_table]), T_world_camera, rng)
        cloud = crop_around(view.cloud, target, build.scene_margin)
        points.append(len(cloud))
        views_T.append(T_object_world @ T_world_camera)
        scene_views.append({"objects": [m.name for m in kept],
                            "T_world_object": [np.round(T, 9).tolist() for T in poses]})
        if len(cloud) < 10:
            continue
        ex = exemplars_from_view(cloud, world + [label_table(world)], config, rng, build.max_per_class)
        if len(ex.labels) == 0:
            continue
        add_exemplars(parts, ex, v, T_object_world)
    shard = assemble_shard(path, loaded, config, parts, views_T, points,
                           {"scene": build.scene, "objects_per_scene": int(build.objects_per_scene),
                            "scene_views": scene_views})
    return ObjectResult(path, loaded.name, loaded.sha256, shard, warnings=tuple(loaded.warnings),
                        seconds=time.perf_counter() - t0)


__all__ = ["BELOW_TABLE", "TABLE_HALF", "crop_around", "pick_neighbours", "scene_object_result", "settle_scene"]
