"""``gpd bench detect``: detection-level precision on rendered scenes of test meshes.

Each scene is a table (:mod:`gpd.bench.scenes`, top face z = 0) with one object resting on it
("single") or ``objects_per_scene`` objects dropped onto it in a pile ("pile"), their resting
poses from a pybullet settle on a 0.6 m square table (objects that roll off it leave the scene).
One noisy depth view is rendered from a camera looking down at the objects from 0.5-0.7 m, 30-60
degrees from vertical, over a tabletop large enough that its edges are out of range; the cloud
(table included) is handed to the detector in the camera's frame, exactly as ``gpd detect`` gets
a sensor's cloud: the same :class:`~gpd.config.Config` defaults (workspace crop, voxel grid, no
table plane, 500 samples, top 10), the same scorer set-up (the shipped LeNet model with its image
settings, or the antipodal scorer). ``table_plane=True`` is ``gpd detect --table-plane``. Every
scorer gets the same cloud and the same detection seed.

The selected grasps are labelled on the true geometry (:func:`label_detections`): positive when
the hand is antipodal (FULL) on points sampled densely over every object and the table, with their
true normals, and the hand body touches no object and not the table
(:func:`gpd.dataset.labels.ground_truth_labels`, the labeller of the training sets).

precision@k of a scene = positives among its first ``min(k, found)`` grasps / ``min(k, found)``;
a scene where the detector returns no grasp is counted under "no grasp" and left out of the
precision means. The overall figures are means over the scenes.
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import time
from typing import Callable, Sequence

import numpy as np

from ..errors import GpdInputError
from ..types import Grasps, HandGeometry


PRECISION_AT = (1, 5, 10)
#: a grasp's sample point further than this from every object (metres) is on no object
OBJECT_DISTANCE = 0.02


def nearest_object(points: np.ndarray, object_meshes: Sequence, table=None,
                   max_distance: float = OBJECT_DISTANCE) -> np.ndarray:
    """(N,) int: the index of the object mesh nearest to each of ``points`` (N, 3), or -1 when the
    nearest surface is the table's or none lies within ``max_distance`` metres (open3d closest
    points on the triangles)."""
    import open3d as o3d

    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    out = np.full(len(points), -1, dtype=np.int64)
    if len(points) == 0 or not len(object_meshes):
        return out
    scene = o3d.t.geometry.RaycastingScene()
    for mesh in list(object_meshes) + ([table] if table is not None else []):
        scene.add_triangles(o3d.core.Tensor(np.asarray(mesh.vertices, dtype=np.float32)),
                            o3d.core.Tensor(np.asarray(mesh.faces, dtype=np.uint32)))
    ans = scene.compute_closest_points(o3d.core.Tensor(points.astype(np.float32)))
    geometry = ans["geometry_ids"].numpy().astype(np.int64)
    distance = np.linalg.norm(ans["points"].numpy().astype(np.float64) - points, axis=1)
    on_object = (geometry < len(object_meshes)) & (distance <= max_distance)
    out[on_object] = geometry[on_object]
    return out


def label_detections(grasps: Grasps, object_meshes_world: Sequence, table_mesh, rng: np.random.Generator,
                     hand: HandGeometry = HandGeometry(), antipodal=None,
                     max_distance: float = OBJECT_DISTANCE) -> tuple[np.ndarray, np.ndarray]:
    """Ground-truth labels of detected grasps in a scene.

    Args:
        grasps: the hands, world frame (the meshes' frame).
        object_meshes_world: the objects where they rest, world frame.
        table_mesh: the table (or None for a scene without one).
        rng: draws the dense surface samples (as :func:`gpd.dataset.labels.ground_truth_labels`).
        hand: the hand geometry the grasps were detected with.
        antipodal: the :class:`~gpd.config.AntipodalConfig` of the test (default: the default).
        max_distance: see :func:`nearest_object`.

    Returns:
        ``(labels, object_index)``: (M,) int8, 1 when the hand is FULL antipodal on the surfaces of
        all the objects and the table together and touches none of them (a hand that closes on
        one object but hits a neighbour or the table is 0); (M,) int64, the object the grasp is on
        (the object nearest to its sample point), -1 when that is the table or nothing.
    """
    from ..config import AntipodalConfig
    from ..dataset.labels import ground_truth_labels

    meshes = list(object_meshes_world) + ([table_mesh] if table_mesh is not None else [])
    labels = ground_truth_labels(grasps, meshes, rng, hand, antipodal if antipodal is not None else AntipodalConfig())
    index = nearest_object(grasps.sample, object_meshes_world, table_mesh, max_distance)
    return labels, index


def precision_at(labels: np.ndarray, k: int) -> float | None:
    """Positives among the first ``min(k, len(labels))`` labels over that count; None when empty."""
    n = min(int(k), len(labels))
    return float(np.mean(np.asarray(labels[:n]) == 1)) if n else None


def _mean(values) -> float | None:
    values = [v for v in values if v is not None]
    return float(np.mean(values)) if values else None


def _with_limits(config, top: int, samples: int | None, table_plane: bool):
    sel = dataclasses.replace(config.selection, top_k=int(top))
    search = config.search if samples is None else dataclasses.replace(config.search, num_samples=int(samples))
    table = dataclasses.replace(config.table_plane, enabled=True) if table_plane else config.table_plane
    return config.replace(selection=sel, search=search, table_plane=table)


class _MeshCache:
    """Meshes loaded once (:func:`gpd.dataset.meshes.load_mesh`); skipped ones remembered."""

    def __init__(self, paths: Sequence[str]):
        self.paths = list(paths)
        self._loaded: dict[int, object] = {}
        self.skipped: dict[str, str] = {}

    def get(self, i: int):
        from ..dataset.meshes import MeshSkipped, load_mesh

        if i not in self._loaded:
            try:
                self._loaded[i] = load_mesh(self.paths[i])
            except MeshSkipped as e:
                self._loaded[i] = None
                self.skipped[self.paths[i]] = str(e)
        return self._loaded[i]


def bench_detect(mesh_paths: Sequence[str], rng: np.random.Generator, *, scenes: int, objects_per_scene: int,
                 scorers: dict, top: int = 10, samples: int | None = None, table_plane: bool = False,
                 table_half: float = 0.3, view_table_half: float | None = None,
                 report: Callable[[dict], None] | None = None) -> dict:
    """Detection-level precision of each scorer on ``scenes`` rendered scenes.

    Args:
        mesh_paths: the meshes to draw objects from (each scene draws ``objects_per_scene``
            distinct ones, uniformly; fewer when there are fewer meshes; meshes that cannot be
            loaded are skipped and reported).
        rng: every random choice; scene s uses ``rng.spawn(scenes)[s]``, so a scene does not
            depend on the scorers or on the scenes before it.
        scenes: how many scenes.
        objects_per_scene: 1 gives "single" scenes, more a "pile".
        scorers: name -> ``(scorer, config)``, e.g. as ``gpd detect`` builds them
            (:func:`detect_scorers`); ``top`` and ``samples`` override the configs' ``top_k`` and
            ``num_samples`` (``samples`` None: keep the config's); ``table_plane`` True turns the
            table-plane filter on (samples only 1 cm or more above a fitted plane, as
            ``gpd detect --table-plane``).
        table_half: half the side of the table the objects are dropped on, metres.
        view_table_half: half the side of the rendered tabletop (default
            :data:`gpd.bench.scenes.VIEW_TABLE_HALF`); the labels use the part of it around the
            objects (:func:`gpd.bench.scenes.label_table`).
        report: called with each scene's entry as it is done (progress).

    Returns:
        A JSON-ready dict: ``settings``, ``scenes`` (per scene: objects, dropped objects, points,
        seconds, and per scorer the grasps found, their labels, scores, objects, precision@k and
        seconds) and ``overall`` (per scorer: mean precision@1/5/10 over the scenes with a grasp,
        scenes with no grasp, grasps and positives per object, the fraction of objects with a
        positive grasp, the fractions of the grasps on no object and of those whose hand touches
        the table, seconds per scene).
    """
    from ..dataset.labels import hand_hits_meshes
    from ..pipeline import run_detection
    from .scenes import (VIEW_TABLE_HALF, label_table, render_scene, settle_pile, single_object_scene, table_mesh,
                         transformed_mesh)

    if scenes < 1 or objects_per_scene < 1 or top < 1 or (samples is not None and samples < 1):
        raise GpdInputError("bench detect: scenes, objects per scene, top and samples must be >= 1")
    if not mesh_paths:
        raise GpdInputError("bench detect: no meshes")
    if not scorers:
        raise GpdInputError("bench detect: no scorer")
    kind = "single" if objects_per_scene == 1 else "pile"
    configs = {name: _with_limits(cfg, top, samples, table_plane) for name, (_, cfg) in scorers.items()}
    cache = _MeshCache(mesh_paths)
    view_table = table_mesh(view_table_half if view_table_half is not None else VIEW_TABLE_HALF)
    entries = []
    for s, child in enumerate(rng.spawn(scenes)):
        entry = {"index": s, "kind": kind}
        t = time.perf_counter()
        chosen = child.choice(len(mesh_paths), size=min(objects_per_scene, len(mesh_paths)), replace=False)
        loaded = [cache.get(int(i)) for i in chosen]
        loaded = [m for m in loaded if m is not None]
        entry["objects"] = [m.name for m in loaded]
        if not loaded:
            entry.update(skipped="no mesh of the scene could be loaded", scorers={})
            entries.append(entry)
            continue
        if kind == "single":
            poses = [single_object_scene(loaded[0].mesh, child, table_half=table_half)]
        else:
            poses = settle_pile([m.mesh for m in loaded], child, table_half=table_half)
        entry["dropped"] = [m.name for m, T in zip(loaded, poses) if T is None]
        kept = [(m, T) for m, T in zip(loaded, poses) if T is not None]
        entry["objects"] = [m.name for m, _ in kept]
        entry["poses"] = [T.round(6).tolist() for _, T in kept]
        world = [transformed_mesh(m.mesh, T) for m, T in kept]
        entry["settle_s"] = time.perf_counter() - t
        if not world:
            entry.update(skipped="every object fell off the table", scorers={})
            entries.append(entry)
            continue
        t = time.perf_counter()
        cloud_world, T_world_camera = render_scene(world, child, table=view_table)
        table = label_table(world)
        entry["render_s"] = time.perf_counter() - t
        entry["points"] = len(cloud_world)
        entry["T_world_camera"] = T_world_camera.round(6).tolist()
        # the detector sees the cloud as a sensor gives it: in the camera's frame
        cloud = cloud_world.transformed(np.linalg.inv(T_world_camera), frame="camera")
        det_seed, label_seed = (int(v) for v in child.integers(0, 2 ** 63 - 1, size=2))
        entry["scorers"] = {}
        for name, (scorer, _) in scorers.items():
            cfg = configs[name]
            t = time.perf_counter()
            det = run_detection(cloud, cfg, scorer, np.random.default_rng(det_seed))
            detect_s = time.perf_counter() - t
            grasps = det.grasps.transformed(T_world_camera, frame="world")
            t = time.perf_counter()
            labels, index = label_detections(grasps, world, table, np.random.default_rng(label_seed), cfg.hand,
                                             cfg.antipodal)
            label_s = time.perf_counter() - t
            hits_table = hand_hits_meshes(grasps, [table], cfg.hand) if len(grasps) else np.zeros(0, bool)
            entry["scorers"][name] = {
                "found": len(grasps), "candidates": len(det.scored), "labels": labels.tolist(),
                "object_index": index.tolist(), "hits_table": hits_table.tolist(),
                "scores": [round(float(v), 6) for v in grasps.score],
                "precision": {f"@{k}": precision_at(labels, k) for k in PRECISION_AT},
                "detect_s": detect_s, "label_s": label_s, "message": det.message}
        entries.append(entry)
        if report is not None:
            report(entry)
    return {"settings": {"kind": kind, "scenes": scenes, "objects_per_scene": objects_per_scene, "top": top,
                         "samples": {n: c.search.num_samples for n, c in configs.items()}, "table_plane": table_plane,
                         "table_half": table_half,
                         "meshes": len(mesh_paths)},
            "skipped_meshes": dict(cache.skipped), "scenes": entries,
            "overall": summarise(entries, list(scorers))}


def summarise(entries: list[dict], names: Sequence[str]) -> dict:
    """The overall figures of :func:`bench_detect` from its scene entries."""
    done = [e for e in entries if e.get("scorers")]
    out = {"scenes": len(done), "scenes_skipped": len(entries) - len(done),
           "objects": int(sum(len(e["objects"]) for e in done)),
           "dropped_objects": int(sum(len(e.get("dropped", ())) for e in entries)),
           "settle_s_per_scene": _mean([e.get("settle_s") for e in done]),
           "render_s_per_scene": _mean([e.get("render_s") for e in done]),
           "points_per_scene": _mean([e.get("points") for e in done]), "scorers": {}}
    n_objects = max(out["objects"], 1)
    for name in names:
        runs = [(e, e["scorers"][name]) for e in done if name in e["scorers"]]
        found = [r for _, r in runs if r["found"]]
        grasps = sum(r["found"] for _, r in runs)
        positives = sum(int(np.sum(np.asarray(r["labels"]) == 1)) for _, r in runs)
        on_none = sum(int(np.sum(np.asarray(r["object_index"]) < 0)) for _, r in runs)
        on_table = sum(int(np.sum(r["hits_table"])) for _, r in runs)
        grasped = 0
        for e, r in runs:
            lab, idx = np.asarray(r["labels"]), np.asarray(r["object_index"])
            grasped += len(set(idx[(lab == 1) & (idx >= 0)].tolist()))
        out["scorers"][name] = {
            **{f"precision@{k}": _mean([r["precision"][f"@{k}"] for r in found]) for k in PRECISION_AT},
            "scenes": len(runs), "no_grasp": len(runs) - len(found),
            "grasps_per_object": grasps / n_objects, "positives_per_object": positives / n_objects,
            "objects_with_positive": grasped / n_objects,
            "on_no_object": on_none / grasps if grasps else None,
            "hits_table": on_table / grasps if grasps else None,
            "detect_s_per_scene": _mean([r["detect_s"] for _, r in runs]),
            "label_s_per_scene": _mean([r["label_s"] for _, r in runs])}
    return out


# ---- command line -------------------------------------------------------------------------

SCORERS = ("lenet", "antipodal")


def detect_scorers(names: Sequence[str], model: str | None = None, threads: int | None = None) -> dict:
    """name -> ``(scorer, config)`` as ``gpd detect`` builds them from its defaults: "lenet" the
    LeNet checkpoint ``model`` (default: the shipped model) with its image settings, "antipodal"
    the geometric test."""
    from ..cli import scorer_from_args
    from ..config import Config

    out = {}
    for name in names:
        if name not in SCORERS:
            raise GpdInputError(f"--scorers: unknown scorer {name!r} (choose from {', '.join(SCORERS)})")
        ns = argparse.Namespace(scorer=name, model=model if name == "lenet" else None, threads=threads)
        scorer, cfg, _ = scorer_from_args(ns, Config())
        out[name] = (scorer, cfg)
    return out


def add_bench_detect_parser(bsub) -> None:
    """Add ``detect`` to the ``gpd bench`` subcommands ``bsub``."""
    d = bsub.add_parser("detect", help="detection precision@1/5/10 on rendered scenes of meshes resting on a table "
                                       "(single objects or pybullet piles), labelled on the meshes")
    d.add_argument("--meshes", required=True, metavar="DIR_OR_LIST",
                   help="a folder of meshes (obj stl ply off) or a text file listing them, metres")
    d.add_argument("--scenes", type=int, default=10, help="scenes to render (default 10)")
    d.add_argument("--objects-per-scene", type=int, default=1,
                   help="1: one object on the table (default); more: a pile dropped onto it")
    d.add_argument("--top", type=int, default=10, help="grasps kept per scene, as gpd detect --top (default 10)")
    d.add_argument("--samples", type=int, help="samples per scene (default: gpd detect's, 500)")
    d.add_argument("--table-plane", action="store_true",
                   help="fit a table plane and sample only above it, as gpd detect --table-plane")
    d.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    d.add_argument("--model", metavar="PATH", help="LeNet checkpoint (default: the model shipped in models/)")
    d.add_argument("--scorers", nargs="+", choices=SCORERS, default=list(SCORERS),
                   help="which scorers to run, side by side on the same scenes (default: lenet antipodal)")
    d.add_argument("--threads", type=int, help="CPU threads for the network (default: all)")
    d.add_argument("--json", metavar="FILE", help="write the per-scene and overall results here")
    d.set_defaults(func=cmd_bench_detect)


def _fmt(v, spec=".3f") -> str:
    return "-" if v is None else format(v, spec)


def cmd_bench_detect(args) -> int:
    from ..dataset.meshes import mesh_list

    from ..io.atomic import check_output

    check_output("--json", args.json)
    for flag, v in (("--scenes", args.scenes), ("--objects-per-scene", args.objects_per_scene), ("--top", args.top),
                    ("--samples", args.samples), ("--threads", args.threads)):
        if v is not None and v < 1:
            raise GpdInputError(f"{flag}: must be >= 1, got {v}")
    names = list(dict.fromkeys(args.scorers))
    if args.model and "lenet" not in names:
        raise GpdInputError("--model: only with the lenet scorer (--scorers lenet ...)")
    if args.model and not os.path.isfile(args.model):
        raise GpdInputError(f"--model {args.model}: no such file")
    scorers = detect_scorers(names, args.model, args.threads)
    paths = mesh_list(args.meshes)
    kind = "single" if args.objects_per_scene == 1 else "pile"

    def progress(e):
        parts = [f"{n} {r['found']} grasps P@1 {_fmt(r['precision']['@1'], '.2f')} "
                 f"P@5 {_fmt(r['precision']['@5'], '.2f')} ({r['detect_s']:.1f} s)" for n, r in e["scorers"].items()]
        dropped = f", {len(e['dropped'])} fell off" if e.get("dropped") else ""
        print(f"scene {e['index'] + 1}/{args.scenes} {kind}: {', '.join(e['objects'])}{dropped}; "
              f"{e['points']} points; " + "; ".join(parts), flush=True)

    t = time.perf_counter()
    res = bench_detect(paths, np.random.default_rng(args.seed), scenes=args.scenes,
                       objects_per_scene=args.objects_per_scene, scorers=scorers, top=args.top, samples=args.samples,
                       table_plane=args.table_plane, report=progress)
    res["settings"].update(seed=args.seed, meshes_source=args.meshes,
                           model=(args.model or _shipped()) if "lenet" in names else None)
    o = res["overall"]
    for path, why in res["skipped_meshes"].items():
        print(f"skipped {path}: {why}")
    print(f"{o['scenes']} {kind} scenes of {args.objects_per_scene} object(s) from {len(paths)} meshes, "
          f"top {args.top}{', table plane' if args.table_plane else ''}, seed {args.seed}; "
          f"{o['dropped_objects']} object(s) fell off the table; "
          f"settle {_fmt(o['settle_s_per_scene'], '.2f')} s, render {_fmt(o['render_s_per_scene'], '.2f')} s per scene")
    print(f"{'scorer':<10} {'P@1':>6} {'P@5':>6} {'P@10':>6} {'no grasp':>8} {'grasps/obj':>10} "
          f"{'obj w/ pos':>10} {'off obj':>7} {'hit tbl':>7} {'detect s':>9}")
    for name, r in o["scorers"].items():
        print(f"{name:<10} {_fmt(r['precision@1']):>6} {_fmt(r['precision@5']):>6} {_fmt(r['precision@10']):>6} "
              f"{r['no_grasp']:>8d} {r['grasps_per_object']:>10.2f} {r['objects_with_positive']:>10.2f} "
              f"{_fmt(r['on_no_object'], '.2f'):>7} {_fmt(r['hits_table'], '.2f'):>7} "
              f"{_fmt(r['detect_s_per_scene'], '.2f'):>9}")
    print("P@k: mean over the scenes with a grasp; obj w/ pos: objects with a positive grasp among the selected; "
          "off obj, hit tbl: fraction of the selected grasps on no object, touching the table")
    print(f"total {time.perf_counter() - t:.1f} s")
    from .commands import write_results

    write_results(args.json, res)
    return 0


def _shipped() -> str:
    from ..shipped import shipped_model_path

    return shipped_model_path()


__all__ = ["add_bench_detect_parser", "bench_detect", "cmd_bench_detect", "detect_scorers", "label_detections",
           "nearest_object", "precision_at", "summarise"]
