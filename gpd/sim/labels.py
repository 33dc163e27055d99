"""Grasp labels from execution in the simulator: the planner's own hands, tried one by one from a
saved state, labelled by whether the Panda lifted an object (:func:`gpd.sim.execute.execute_grasp`).

The dataset builder (:mod:`gpd.dataset.build`) labels hands by geometry on the whole mesh (FULL
antipodal, no collision of GPD's box hand). What the benchmark asks is different: whether this
Panda, sent to the pose the planner makes of a scored hand (pushed forward and centred:
:meth:`gpd.sim.planners.GpdPlanner.feasible`), lifts something. :func:`label_scene` measures that
directly. Each exemplar is the 15-channel image the LeNet scored (at the detector's pose) with
the outcome of executing the planner's fitted pose.

One scene (a VGN pile or packed scene of ``objects`` train meshes, scaled as the protocol
scales them) gives up to ``states`` states: in each, the single side view is captured, the
planner's feasible hands are found with their images, ``random`` of the hands that selection
could choose (any score; width, collision and approach within the limits; Panda fingers
overlapping the object by ``min_overlap``) are drawn uniformly and ``top`` more are taken by
utility among those the score floor admits, and each is executed from the same saved state.
Then one succeeded grasp is executed for real (the object leaves the scene), or, when none
succeeded, a random object is taken away, and the next state is captured.

Those states are mostly easy ones: in nearly all of them some hand lifts something. The
benchmark's hard states are elsewhere: after a failure, and where the planner's first pass (a
first-tier hand scoring :data:`gpd.sim.planner_defaults.PREFER_SCORE` or more) is empty, so that its
lower tiers choose. With ``advance="planner"`` the next state is reached as the benchmark
reaches it (the planner's first grasp executed, failures remembered), with ``planner`` hands
per state from the planner's own order, and with ``hard_only`` only the states whose first
pass is empty are labelled (:class:`SimLabelConfig`).

With ``label="fit"`` (:data:`LABELS`) nothing is executed: each picked hand is labelled by
whether its target stays clear of the open pads in the simulation as the camera saw it (the
width oracle's ground truth), for a model of the width a single view hides.

:func:`build_sim_dataset` writes the scenes as a dataset directory in :mod:`gpd.dataset`'s format
(one shard per scene, the state index as the view, scenes held out whole for validation), so
that ``gpd train --init MODEL --split object`` fine-tunes the LeNet on it. In these shards
``T_cloud_hand`` holds the executed (fitted) poses in the world frame, ``view`` the state index and
``views/T_world_camera`` each state's camera; the attribute ``trials`` (JSON) has one record per
exemplar (:class:`SceneLabels`).
"""
from __future__ import annotations

import dataclasses
import json
import os
import time
from dataclasses import dataclass

import numpy as np

from ..errors import GpdInputError
from .world import VHACD_DEFAULT_CONCAVITY, VHACD_DEFAULT_RESOLUTION, ObjectPhysics

#: Scene kinds: "mixed" alternates pile (even scene index) and packed (odd).
SCENE_KINDS = ("pile", "packed", "mixed")

#: How one state leads to the next: "success", one of the state's succeeded hands is executed
#: again for real (or, when none succeeded, a random object is taken away); "planner", the
#: planner's own first grasp is executed as the benchmark executes it, so a failure leaves the
#: scene as the failure left it and the next state is the one the benchmark would see after it
#: (after 2 failures in a row, the VGN round's end, or when the planner has no grasp, a random
#: object is taken away instead).
ADVANCES = ("success", "planner")

#: What a label says: "execution", whether the Panda sent to the hand's fitted pose lifted an
#: object (:func:`gpd.sim.execute.execute_grasp`, from the saved state); "fit", whether the
#: hand's target stays clear of the open pads, the width oracle's test
#: (:func:`gpd.sim.execute.target_reaches_pad`: 1 when no part of the object between the open
#: fingers reaches :data:`gpd.sim.execute.PAD_REACH` from the hand's axis). Fit labels execute
#: nothing: they are the simulator's ground truth of the width the single view hides, for a
#: model that estimates it from the hand's image (``gpd bench clutter --fit-model``). A "fit"
#: scene's next state is reached by taking a random object away.
LABELS = ("execution", "fit")

#: The objects' physics in labelled scenes: pybullet's V-HACD defaults, the shapes the labels of
#: the shipped ``models/gpd_lenet_15_sim.pt`` were made on (before the benchmark's default became
#: the finer :data:`gpd.sim.world.FINE_VHACD_CONCAVITY`), so that models/README.md's recipe still
#: makes the same labels.
LABEL_PHYSICS = ObjectPhysics(vhacd_resolution=VHACD_DEFAULT_RESOLUTION, vhacd_concavity=VHACD_DEFAULT_CONCAVITY)

#: The objects' collision shapes in labelled scenes (:attr:`SimLabelConfig.shapes`): "pybullet",
#: :data:`LABEL_PHYSICS` (the shipped model's labels); "fine", the benchmark's default
#: :class:`gpd.sim.world.ObjectPhysics` (finer V-HACD pieces), so labels come from the shapes the
#: benchmark executes on. Fine-tuning the shipped model on 60 piles labelled on "fine" lowered the
#: benchmark's pile GSR (74.8 against 80.7; experiments/README.md, "Labels on the finer shapes"),
#: so "pybullet" stays the default.
SHAPES = ("pybullet", "fine")


@dataclass(frozen=True)
class SimLabelConfig:
    """How scenes are labelled.

    scene: "pile", "packed" or "mixed" (:data:`SCENE_KINDS`); objects: meshes per scene;
    states: states per scene (one object leaves between two); random: hands drawn uniformly per
    state; top: further hands per state, best utility first among those with score at least
    the planner's floor; planner: further hands per state, the planner's own grasps in the
    order it would send them (:meth:`gpd.sim.planners.GpdPlanner.select`, which then ranks this
    many rather than its config's ``top_k``, 10, if more; its first grasp is the same); min_overlap: metres
    the Panda's fingers must overlap the object along the approach for a hand to be executed
    (the planner's lowest tier, :data:`gpd.sim.planner_defaults.FLOOR_OVERLAP`); object_scale: (low,
    high) or None for the protocol's (:data:`gpd.sim.clutter.VGN_OBJECT_SCALE`); val_every:
    every this-many-th scene (pair of scenes with "mixed") is held out for validation (0: none;
    :meth:`is_val`); advance: how the next state is reached (:data:`ADVANCES`); hard_only:
    label only the hard states, those where the planner's first pass (a first-tier hand
    scoring :data:`gpd.sim.planner_defaults.PREFER_SCORE` or more) leaves no grasp on one search, the
    states the benchmark's lower tiers serve; the other states are passed through unlabelled
    (needs ``advance="planner"``); shapes: the objects' collision shapes (:data:`SHAPES`,
    :meth:`physics`); label: what a label says (:data:`LABELS`).
    """

    scene: str = "mixed"
    objects: int = 5
    states: int = 3
    random: int = 10
    top: int = 6
    min_overlap: float = 0.005
    object_scale: tuple[float, float] | None = None
    val_every: int = 10
    planner: int = 0
    advance: str = "success"
    hard_only: bool = False
    shapes: str = "pybullet"
    label: str = "execution"

    def __post_init__(self):
        if self.scene not in SCENE_KINDS:
            raise GpdInputError(f"sim labels: scene must be one of {', '.join(SCENE_KINDS)}, got {self.scene!r}")
        for name in ("objects", "states"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise GpdInputError(f"sim labels: {name} must be a positive integer, got {v!r}")
        for name in ("random", "top", "val_every", "planner"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise GpdInputError(f"sim labels: {name} must be a non-negative integer, got {v!r}")
        if self.random + self.top + self.planner < 1:
            raise GpdInputError("sim labels: random + top + planner must be at least 1")
        if self.advance not in ADVANCES:
            raise GpdInputError(f"sim labels: advance must be one of {', '.join(ADVANCES)}, got {self.advance!r}")
        if self.shapes not in SHAPES:
            raise GpdInputError(f"sim labels: shapes must be one of {', '.join(SHAPES)}, got {self.shapes!r}")
        if self.label not in LABELS:
            raise GpdInputError(f"sim labels: label must be one of {', '.join(LABELS)}, got {self.label!r}")
        if self.label == "fit" and (self.advance != "success" or self.hard_only):
            raise GpdInputError("sim labels: fit labels execute nothing, so they take neither advance 'planner' "
                                "nor hard_only")
        if not isinstance(self.hard_only, bool):
            raise GpdInputError(f"sim labels: hard_only must be True or False, got {self.hard_only!r}")
        if self.hard_only and self.advance != "planner":
            raise GpdInputError("sim labels: hard_only needs advance 'planner' (the easy states are not labelled, "
                                "so no labelled success can lead out of them)")
        if not self.min_overlap >= 0:
            raise GpdInputError(f"sim labels: min_overlap must be >= 0 metres, got {self.min_overlap}")
        if self.object_scale is not None:
            lo, hi = self.object_scale
            if not 0 < lo <= hi:
                raise GpdInputError(f"sim labels: object_scale must be 0 < low <= high, got {self.object_scale}")

    def physics(self) -> ObjectPhysics:
        """The objects' physics in the labelled scenes: :data:`LABEL_PHYSICS` for shapes
        "pybullet", the benchmark's default :class:`gpd.sim.world.ObjectPhysics` for "fine"."""
        return LABEL_PHYSICS if self.shapes == "pybullet" else ObjectPhysics()

    def scene_kind(self, index: int) -> str:
        """The scene kind of scene ``index``."""
        if self.scene != "mixed":
            return self.scene
        return "pile" if index % 2 == 0 else "packed"

    def is_val(self, index: int) -> bool:
        """Whether scene ``index`` is held out: every ``val_every``-th scene, or with "mixed" every
        ``val_every``-th pair of scenes (a pile and a packed scene), so both kinds are held out."""
        k = index // 2 if self.scene == "mixed" else index
        return self.val_every > 0 and k % self.val_every == self.val_every - 1


@dataclass(frozen=True)
class SceneLabels:
    """The exemplars of one scene. images (M, C, S, S) uint8, the scored images; labels (M,)
    int8, 1 when the Panda lifted an object; T_world_hand (M, 4, 4) float64, the executed
    (fitted) poses, world frame, metres; width (M,) metres; state (M,) int16, the state index;
    T_world_camera (V, 4, 4) and points (V,): each state's camera and cloud size; trials: one
    dict per exemplar (score, how it was picked, failure class, target, overlap, unseen shares,
    contact depth, tip height); objects and scales: the scene's objects after settling."""

    name: str
    images: np.ndarray
    labels: np.ndarray
    T_world_hand: np.ndarray
    width: np.ndarray
    state: np.ndarray
    T_world_camera: np.ndarray
    points: np.ndarray
    trials: list
    objects: list
    scales: list
    seconds: float


def selectable(f, min_overlap: float) -> np.ndarray:
    """(M,) bool: the feasible hands (:class:`gpd.sim.feasible.FeasibleHands`) that selection
    could choose whatever their score: width and approach within the config's limits, no cloud
    point in the hand (the selection's margin), fingers overlapping the object by
    ``min_overlap`` metres."""
    from ..selection import approach_ok, collision_free, width_ok

    g, sel = f.grasps, f.config.selection
    ok = f.overlap >= min_overlap
    if not ok.any():
        return ok
    ok &= width_ok(g, f.config.hand, sel.min_width, sel.max_width)
    ok &= approach_ok(g, sel.approach_direction, sel.approach_max_angle, None)
    idx = np.flatnonzero(ok)
    if len(idx):
        ok[idx] = collision_free(g[idx], f.config.hand, f.cloud.points, sel.collision_margin)
    return ok


def pick_hands(f, ok: np.ndarray, random: int, top: int, min_score: float, rng: np.random.Generator,
               planned: np.ndarray | None = None, planner: int = 0):
    """Indices into ``f.grasps`` to execute and why each was picked: ``random`` drawn uniformly
    from ``ok`` (M,) bool, then up to ``top`` more of highest utility among ``ok`` hands scoring
    at least ``min_score``, then up to ``planner`` more from ``planned`` (K,) int, indices of
    the planner's grasps in its order. Returns ``(indices (K,) int, reasons list[str])``."""
    from ..selection import up_direction, utility

    idx = np.flatnonzero(ok)
    chosen = [int(i) for i in rng.permutation(idx)[:random]]
    why = ["random"] * len(chosen)
    if top and len(idx):
        up = up_direction(f.cloud, f.table_plane, f.config.selection.up_direction)
        u = utility(f.grasps, up, f.config.selection)
        ranked = [int(i) for i in idx[np.argsort(-u[idx], kind="stable")] if f.grasps.score[i] >= min_score]
        for i in [i for i in ranked if i not in chosen][:top]:
            chosen.append(i)
            why.append("top")
    if planner and planned is not None:
        for i in [i for i in dict.fromkeys(int(i) for i in planned) if i not in chosen][:planner]:
            chosen.append(i)
            why.append("planner")
    return np.array(chosen, dtype=np.int64), why


def _round(v, digits=5):
    return None if v is None else round(float(v), digits)


def _keep_exemplar(parts: dict, f, i: int, label: bool, state_index: int) -> None:
    """Append hand ``i`` of ``f`` (its scored image, fitted pose and width) with ``label`` and
    the labelled state's index to ``parts``, the shard's arrays being built."""
    parts["images"].append(f.images[i][None])
    parts["labels"].append(np.array([int(label)], np.int8))
    parts["T"].append(f.grasps.T_cloud_hand[i][None])
    parts["width"].append(np.array([f.grasps.width[i]]))
    parts["state"].append(np.array([state_index], np.int16))


def _fit_labels(world, f, picks, why, state_index: int, step: int, hard: bool, parts: dict, trials: list) -> None:
    """Append the fit labels of hands ``picks`` of ``f`` to ``parts`` and ``trials`` (the world
    as the cameras saw it: nothing is executed)."""
    from .execute import PAD_REACH, target_reach

    target, reach = target_reach(f.grasps.T_cloud_hand[picks], world.meshes_in_world())
    for k, (i, why_k) in enumerate(zip(picks, why)):
        fits = not reach[k] >= PAD_REACH  # NaN (no target, or none of it between the fingers) fits
        _keep_exemplar(parts, f, i, fits, state_index)
        trials.append({"state": state_index, "step": step, "hard": hard, "picked_by": why_k,
                       "score": _round(f.grasps.score[i], 4), "success": bool(fits), "failure": None,
                       "target": None if target[k] < 0 else world.objects[int(target[k])].name,
                       "reach": None if np.isnan(reach[k]) else _round(reach[k]), "overlap": _round(f.overlap[i])})


def label_scene(index: int, pool, config: SimLabelConfig, seed: int, model: str | None = None) -> SceneLabels:
    """Label the hands of scene ``index`` (see the module doc) with objects drawn from ``pool``
    ((name, trimesh) pairs, e.g. :func:`gpd.bench.clutter.object_pool`); everything random comes
    from ``numpy.random.default_rng([seed, index])``. ``model``: the LeNet checkpoint that scores
    the hands (default the planner's, :func:`gpd.shipped.sim_model_path`)."""
    from .cameras import capture_world
    from .clutter import camera_poses, draw_objects, scene_view, vgn_protocol
    from .execute import execute_grasp
    from .hand import PandaHand
    from .planners import Observation, planner_from_name
    from .world import SimWorld

    t0 = time.perf_counter()
    rng = np.random.default_rng([int(seed), int(index)])
    protocol = vgn_protocol(config.scene_kind(index), objects=config.objects, object_scale=config.object_scale)
    planner = planner_from_name("gpd", rng, model=model)
    if config.planner > planner.config.selection.top_k:  # more of its own hands than it ranks by default; the same first
        planner.config = planner.config.replace(selection=dataclasses.replace(planner.config.selection, top_k=config.planner))
    min_score = planner.config.selection.min_score
    chosen = draw_objects(pool, protocol.objects, rng)
    c, s = planner.config.image.channels, planner.config.image.size
    parts = {k: [] for k in ("images", "labels", "T", "width", "state")}
    cams_T, points, trials = [], [], []
    objects, scales = [], []
    with SimWorld(physics=config.physics()) as world:
        hand = PandaHand(world)
        hand.park()
        obs = scene_view(world, chosen, protocol, rng)
        objects = [o.name for o in world.objects]
        scales = [round(float(o.scale), 4) for o in world.objects]
        cams = camera_poses("side", [0.0, 0.0, 0.05])
        failures = 0  # the planner's failures in a row ("planner" advance)
        for state in range(config.states):
            if obs is None or not world.objects:
                break
            f = planner.feasible(obs, keep_images=True)
            planned, first_pass = planner.select(f, obs)
            hard = not first_pass
            succeeded = []
            if hard or not config.hard_only:
                saved = world.save()
                cams_T.append(cams[0])
                points.append(len(obs.cloud.points))
                picks, why = pick_hands(f, selectable(f, config.min_overlap), config.random, config.top, min_score,
                                        rng, f.rows(planned), config.planner)
                label = len(cams_T) - 1  # the labelled state's index (the view in the shard)
                if config.label == "fit":
                    _fit_labels(world, f, picks, why, label, state, hard, parts, trials)
                else:
                    for i, reason in zip(picks, why):
                        world.restore(saved)
                        hand.park()
                        res = execute_grasp(world, hand, f.grasps.T_cloud_hand[i], remove=False)
                        if res.success:
                            succeeded.append(int(i))
                        _keep_exemplar(parts, f, i, res.success, label)
                        trials.append({"state": label, "step": state, "hard": hard, "picked_by": reason,
                                       "score": _round(f.grasps.score[i], 4),
                                       "success": bool(res.success), "failure": res.failure, "target": res.target,
                                       "overlap": _round(f.overlap[i]), "unseen": _round(f.unseen[i], 4),
                                       "face_unseen": None if f.face_unseen is None else _round(f.face_unseen[i], 4),
                                       "contact_depth": None if f.contact_depth is None else _round(f.contact_depth[i]),
                                       "tip_height": None if f.tip_height is None else _round(f.tip_height[i])})
                world.restore(saved)
                hand.park()
            if state == config.states - 1:
                break
            # the next state (ADVANCES)
            if config.advance == "planner" and len(planned) and failures < 2:
                res = execute_grasp(world, hand, planned.T_cloud_hand[0])
                planner.outcome(planned.T_cloud_hand[0], res.success)
                failures = 0 if res.success else failures + 1
            elif config.advance == "success" and succeeded:  # never with fit labels (nothing executed)
                execute_grasp(world, hand, f.grasps.T_cloud_hand[succeeded[int(rng.integers(len(succeeded)))]])
            else:
                gone = world.objects[int(rng.integers(len(world.objects)))]
                world.remove_bodies([gone.body])
                world.settle()
                failures = 0
                planner.begin_round()
            world.remove_outside(protocol.workspace_half)
            if not world.objects:
                break
            obs = Observation(capture_world(world, cams, rng), obs.workspace, cams, obs.obstacles)
    cat = {k: (np.concatenate(v) if v else None) for k, v in parts.items()}
    return SceneLabels(
        name=f"scene_{index:05d}",
        images=cat["images"] if cat["images"] is not None else np.zeros((0, c, s, s), np.uint8),
        labels=cat["labels"] if cat["labels"] is not None else np.zeros(0, np.int8),
        T_world_hand=cat["T"] if cat["T"] is not None else np.zeros((0, 4, 4)),
        width=cat["width"] if cat["width"] is not None else np.zeros(0),
        state=cat["state"] if cat["state"] is not None else np.zeros(0, np.int16),
        T_world_camera=np.asarray(cams_T, dtype=np.float64).reshape(-1, 4, 4),
        points=np.asarray(points, dtype=np.int32), trials=trials, objects=objects, scales=scales,
        seconds=time.perf_counter() - t0)


def _settings(config: SimLabelConfig, seed: int, meshes_sha: str, model_sha: str) -> dict:
    return {"seed": int(seed), "sim_labels": dataclasses.asdict(config), "physics": dataclasses.asdict(config.physics()),
            "meshes_sha256": meshes_sha, "model_sha256": model_sha}


def _shard(labels: SceneLabels, settings: dict, index: int, config: SimLabelConfig, image):
    from ..dataset.shards import Shard

    attrs = {"channels": int(labels.images.shape[1]) if labels.images.ndim == 4 else 0,
             "image": dataclasses.asdict(image), "scene_index": int(index), "scene_kind": config.scene_kind(index),
             "settings": settings, "objects": labels.objects, "scales": labels.scales, "trials": labels.trials,
             "seconds": round(labels.seconds, 2), "mesh_path": "", "mesh_sha256": ""}
    return Shard(labels.name, labels.images, labels.labels, labels.T_world_hand, labels.width, labels.state,
                 labels.T_world_camera, labels.points, attrs)


def _finished(path: str, settings: dict):
    """The complete shard of a scene already labelled with the same settings, or None."""
    from ..dataset.shards import finished_shard

    shard = finished_shard(path)
    stored = None if shard is None else shard.attrs.get("settings")
    if stored is None:
        return None
    stored = json.loads(stored)
    # shards written before SimLabelConfig.shapes existed were labelled on pybullet's shapes
    stored.get("sim_labels", {}).setdefault("shapes", "pybullet")
    stored.get("sim_labels", {}).setdefault("label", "execution")  # and before fit labels existed
    stored.setdefault("physics", dataclasses.asdict(LABEL_PHYSICS))
    return shard if stored == settings else None


_POOLS: dict = {}  # per process: the object pool of each mesh list, loaded once


def _task(args):
    index, paths, config, seed, model, settings, out, image = args
    import torch

    torch.set_num_threads(1)
    from ..bench.clutter import object_pool
    from ..dataset.shards import shard_path, write_shard

    key = tuple(paths)
    if key not in _POOLS:
        _POOLS.clear()
        _POOLS[key] = object_pool(paths)
    pool = _POOLS[key]
    labels = label_scene(index, pool, config, seed, model)
    path = shard_path(out, labels.name)
    write_shard(path, _shard(labels, settings, index, config, image))
    return index, labels.name, int(len(labels.labels)), int(labels.labels.sum()), labels.seconds, len(labels.points)


def build_sim_dataset(meshes: list[str], out: str, scenes: int, config: SimLabelConfig = SimLabelConfig(),
                      seed: int = 0, model: str | None = None, workers: int = 1, log=print) -> dict:
    """Label ``scenes`` scenes (:func:`label_scene`, scene indices ``0 .. scenes-1``) of objects
    from ``meshes`` (paths) and write them to the dataset directory ``out`` (one shard per scene,
    each written whole or not at all; a rerun with the same settings keeps the finished scenes and
    labels the rest). ``workers`` processes label scenes in parallel. Returns the manifest."""
    import hashlib
    from concurrent.futures import as_completed

    from ..bench.clutter import object_pool
    from ..dataset.build import code_version
    from ..dataset.manifest import FORMAT, VERSION, manifest_path
    from ..dataset.shards import shard_checksum, shard_path
    from ..encoding.layout import channel_names
    from ..io.atomic import write_atomic
    from ..parallel import process_pool
    from ..shipped import sim_model_path
    from .planners import planner_from_name

    if isinstance(scenes, bool) or not isinstance(scenes, int) or scenes < 1:
        raise GpdInputError(f"scenes: must be a positive integer, got {scenes!r}")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise GpdInputError(f"workers: must be a positive integer, got {workers!r}")
    if os.path.exists(out) and not os.path.isdir(out):
        raise GpdInputError(f"{out}: exists and is not a directory")
    rejected = []
    pool = object_pool(meshes, report=lambda p, why: rejected.append((p, why)))
    if len(pool) < config.objects:
        raise GpdInputError(f"{len(pool)} usable meshes, fewer than the {config.objects} objects a scene needs")
    skipped = {p for p, _ in rejected}
    paths = [p for p in meshes if p not in skipped]
    _POOLS.clear()
    _POOLS[tuple(paths)] = pool  # this process's labelling (workers=1) reuses the pool just loaded
    model = os.path.abspath(model or sim_model_path())
    planner = planner_from_name("gpd", np.random.default_rng(0), model=model)
    image = planner.config.image
    meshes_sha = hashlib.sha256("\n".join(shard_checksum(p) for p in paths).encode()).hexdigest()
    settings = _settings(config, seed, meshes_sha, shard_checksum(model))
    os.makedirs(os.path.join(out, "shards"), exist_ok=True)
    done, todo = {}, []
    for i in range(scenes):
        shard = _finished(shard_path(out, f"scene_{i:05d}"), settings)
        if shard is None:
            todo.append(i)
        else:
            done[i] = (shard.object, len(shard), int(shard.labels.sum()), float(shard.attrs.get("seconds", 0.0)),
                       len(shard.views_points))
    if done:
        log(f"{out}: {len(done)} scene(s) already labelled with these settings; {len(todo)} to go")
    t0 = time.perf_counter()
    jobs = [(i, paths, config, seed, model, settings, out, image) for i in todo]

    def report(res):
        i, name, n, pos, sec, states = res
        done[i] = (name, n, pos, sec, states)
        total = sum(v[1] for v in done.values())
        log(f"scene {i}: {n} exemplars ({pos} positive) in {sec:.0f} s; {len(done)}/{scenes} scenes, {total} "
            f"exemplars, {time.perf_counter() - t0:.0f} s")

    if workers == 1:
        for job in jobs:
            report(_task(job))
    elif jobs:
        with process_pool(workers) as ex:
            for fut in as_completed([ex.submit(_task, job) for job in jobs]):
                report(fut.result())
    entries = []
    for i in sorted(done):
        name, n, pos, sec, states = done[i]
        path = shard_path(out, name)
        entries.append({"object": name, "status": "done", "reason": "", "shard": os.path.relpath(path, out),
                        "shard_sha256": shard_checksum(path), "counts": {"negative": n - pos, "positive": pos},
                        "views": states, "seconds": round(sec, 2), "val_object": config.is_val(i),
                        "mesh_path": "", "mesh_sha256": ""})
    neg = sum(e["counts"]["negative"] for e in entries)
    pos = sum(e["counts"]["positive"] for e in entries)
    manifest = {"format": FORMAT, "version": VERSION, "code_version": code_version(), "code_versions": [code_version()],
                **settings, "config": planner.config.to_dict(), "build": {"kind": "sim_labels", "label": config.label, "scenes": scenes},
                "channels": image.channels, "channel_names": list(channel_names(image.channels)),
                "scene": {"mode": f"sim_{config.scene}", "objects_per_scene": config.objects},
                "meshes": [os.path.abspath(p) for p in paths], "model": model,
                "objects": entries,
                "split": {"val_objects": [e["object"] for e in entries if e["val_object"]], "val_views": []},
                "counts": {"objects": len(entries), "skipped": 0, "exemplars": neg + pos, "negative": neg, "positive": pos}}
    write_atomic(manifest_path(out), lambda fh: json.dump(manifest, fh, indent=1), binary=False)
    return manifest


__all__ = ["ADVANCES", "LABEL_PHYSICS", "LABELS", "SCENE_KINDS", "SHAPES", "SceneLabels", "SimLabelConfig", "build_sim_dataset", "label_scene", "pick_hands",
           "selectable"]
