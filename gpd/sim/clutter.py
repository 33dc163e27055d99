"""Clutter removal in simulation: rounds, stopping rules and metrics (benchmarks.md sections 2-3).

A round builds a scene (:mod:`gpd.sim.scenes`), then repeats: capture the fused cloud of the
protocol's cameras, ask the planner for grasps, execute the first (:func:`gpd.sim.execute.execute_grasp`),
until a stopping rule fires. Two protocols:

* ``vgn`` (VGN/GIGA): 5 objects, "pile" or "packed"; a round ends when no object is left, the
  cloud has no point above the table, the planner returns nothing, or after 2 consecutive
  failures. Metrics per seed: GSR = successes / attempts, DR = objects removed / objects present.
* ``paper`` (the dense-clutter paper, section V.A): 10 objects poured into a tray; a round ends
  when the tray is empty, when the planner has found no grasp 3 times in a row, or when the same
  failure happens on the same object 3 times in a row (grasps on no object count as one object).
  Reported: objects, attempts, successes, % success, % cleared.

An attempt succeeds when an object is still held after the retreat; VGN's protocol also asks for
the fingers more than 10% of the opening apart, the paper's does not (:data:`SUCCESS_OPENINGS`).

Objects knocked out of the workspace (or the tray) during a round are removed and counted as not
cleared ("fell out").
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from .execute import SUCCESS_OPENING, AttemptResult, ExecutionParams, execute_grasp
from .hand import PANDA_MAX_OPENING
from .planners import Observation, workspace_box


@dataclass(frozen=True)
class Protocol:
    """One benchmark protocol (module doc).

    name: "vgn" or "paper". scene: "pile", "packed" or "tray". objects: per round.
    max_consecutive_failures: failed attempts in a row that end a round (None: no limit).
    max_no_grasp: planner calls in a row that return nothing and end a round.
    same_failure_limit: the same failure class on the same target this many times in a row ends
        a round (None: no such rule).
    cameras: "side" (GIGA's single side view), "six" (VGN's 6 views), "passive" (two fixed
        cameras), "active" (a wrist sweep of 5 views).
    workspace_half, workspace_height: metres, the region the objects are in (and the cloud crop).
    object_scale: (low, high), each object's mesh is scaled by a factor drawn uniformly from it
        (dimensionless; :class:`~gpd.sim.scenes.SceneParams`): :data:`VGN_OBJECT_SCALE` for
        the VGN protocol, 1 (full size) for the paper's.
    max_attempts: safety limit per round (3 x objects + 5).
    """

    name: str
    scene: str
    objects: int
    cameras: str
    max_consecutive_failures: int | None
    max_no_grasp: int
    same_failure_limit: int | None
    workspace_half: float = 0.15
    workspace_height: float = 0.3
    object_scale: tuple[float, float] = (1.0, 1.0)

    @property
    def max_attempts(self) -> int:
        return 3 * self.objects + 5

    def to_dict(self) -> dict:
        """The fields and ``max_attempts``, as a results file records the protocol."""
        return self.__dict__ | {"max_attempts": self.max_attempts}


#: The VGN protocol's object scaling, by scene: VGN's ``ClutterRemovalSim`` (which GIGA's
#: benchmark reuses) loads each object with a scale drawn uniformly from 0.8-1.0 in piles and
#: 0.7-0.9 in packed scenes (times a global scaling of 1 for every object set but its blocks).
#: ``../shared/docs/benchmarks.md`` does not list it; the published figures were made with it.
VGN_OBJECT_SCALE = {"pile": (0.8, 1.0), "packed": (0.7, 0.9)}


def vgn_protocol(scene: str = "pile", cameras: str = "side", objects: int = 5,
                 object_scale: tuple[float, float] | None = None) -> Protocol:
    """The VGN/GIGA protocol (benchmarks.md section 3); ``object_scale`` None: the protocol's own
    (:data:`VGN_OBJECT_SCALE`), (1, 1): the meshes at full size."""
    if scene not in ("pile", "packed"):
        raise ValueError(f"vgn protocol: scene must be pile or packed, got {scene!r}")
    scale = VGN_OBJECT_SCALE[scene] if object_scale is None else (float(object_scale[0]), float(object_scale[1]))
    return Protocol("vgn", scene, objects, cameras, max_consecutive_failures=2, max_no_grasp=1,
                    same_failure_limit=None, object_scale=scale)


def paper_protocol(cameras: str = "active", objects: int = 10) -> Protocol:
    return Protocol("paper", "tray", objects, cameras, max_consecutive_failures=None, max_no_grasp=3,
                    same_failure_limit=3)


#: Metres: each protocol's success test, an object still held after the retreat with the fingers
#: more than this far apart. VGN's is 10% of the Panda's opening (:data:`SUCCESS_OPENING`,
#: benchmarks.md section 3), made for a simulator that reads the fingers' width. The paper's is 0,
#: any object held: its robot counted the objects it carried out of the tray (section V: the
#: failures were grasps that missed or collided and objects "dropping out after an initially
#: successful grasp"), and its 3-7 cm gripper could not close below 3 cm, so the width told it
#: nothing a hold did not. A thin tool the Panda carries out 5 mm apart is lifted by that count.
SUCCESS_OPENINGS = {"vgn": SUCCESS_OPENING, "paper": 0.0}


def protocol_execution(protocol: Protocol, success_opening: float | None = None) -> ExecutionParams:
    """The execution steps for ``protocol`` with its success test (:data:`SUCCESS_OPENINGS`), or
    with the fingers more than ``success_opening`` metres apart when that is given."""
    opening = SUCCESS_OPENINGS[protocol.name] if success_opening is None else float(success_opening)
    if not 0 <= opening < PANDA_MAX_OPENING:
        raise ValueError(f"success opening must be at least 0 and under the Panda's {PANDA_MAX_OPENING} m, got {opening}")
    return ExecutionParams(min_opening_fraction=opening / PANDA_MAX_OPENING)


def camera_poses(kind: str, target) -> np.ndarray:
    """(K, 4, 4) the cameras of ``kind`` (see :class:`Protocol`) looking at ``target`` (3,)."""
    from .cameras import circle_views, passive_views, side_view, wrist_sweep

    if kind == "side":
        return side_view(target)
    if kind == "six":
        return circle_views(target, 6)
    if kind == "passive":
        return passive_views(target)
    if kind == "active":
        return wrist_sweep(target)
    raise ValueError(f"unknown cameras {kind!r}: side, six, passive or active")


@dataclass
class RoundLog:
    """One round: the objects present after the scene settled (``scales``: the factor each one's
    mesh was scaled by, in the same order), each attempt, why it ended, and where the objects
    it left lay then (``left``, :func:`leftovers`)."""

    index: int
    objects: list[str]
    seed: int = 0
    scales: list[float] = field(default_factory=list)
    attempts: list[dict] = field(default_factory=list)
    removed: list[str] = field(default_factory=list)
    fell_out: list[str] = field(default_factory=list)
    dropped_at_setup: list[str] = field(default_factory=list)
    end: str = ""
    seconds: float = 0.0
    left: list[dict] = field(default_factory=list)

    def to_dict(self) -> dict:
        return {"index": self.index, "seed": self.seed, "objects": list(self.objects),
                "scales": [round(float(v), 4) for v in self.scales], "attempts": list(self.attempts),
                "removed": list(self.removed), "fell_out": list(self.fell_out),
                "dropped_at_setup": list(self.dropped_at_setup), "end": self.end, "seconds": round(self.seconds, 2),
                "left": [dict(o) for o in self.left]}


#: Metres: an object left at the end of a round that comes this close to a wall rests on it
#: (:func:`leftovers`).
WALL_CONTACT = 0.002


def leftovers(world, workspace_half: float, wall_contact: float = WALL_CONTACT) -> list[dict]:
    """Where each object still in ``world`` (:class:`gpd.sim.world.SimWorld`) lies, as JSON-ready
    dicts: ``name``; ``lo`` and ``hi``, its mesh's world-frame bounding box (metres, (3,)
    each); ``on_wall``, whether its collision shape comes within ``wall_contact`` metres of a
    wall (a tool leaning on the tray's rim); and ``past_workspace``, whether the box reaches more
    than ``wall_contact`` past the square ``+/- workspace_half`` metres about the origin, where
    the planner's cloud is cropped (so part of the object is never seen; the tray's inner walls
    stand on that square, and an object pressed against one is not past it)."""
    out = []
    for o, mesh in zip(world.objects, world.meshes_in_world()):
        lo, hi = mesh.bounds
        on_wall = any(world.contacts(o.body, w, max_distance=wall_contact) for w in world.walls)
        past = bool(np.any(np.abs(np.concatenate([lo[:2], hi[:2]])) > workspace_half + wall_contact))
        out.append({"name": o.name, "lo": np.round(lo, 4).tolist(), "hi": np.round(hi, 4).tolist(),
                    "on_wall": bool(on_wall), "past_workspace": past})
    return out


def cloud_has_objects(cloud, workspace, min_points: int = 50, above: float = 0.005) -> bool:
    """Whether ``cloud`` (world frame) has at least ``min_points`` points inside ``workspace``
    more than ``above`` metres over the table."""
    p = cloud.points
    x0, x1, y0, y1, _, z1 = workspace
    inside = (p[:, 0] > x0) & (p[:, 0] < x1) & (p[:, 1] > y0) & (p[:, 1] < y1) & (p[:, 2] > above) & (p[:, 2] < z1)
    return int(inside.sum()) >= min_points


def run_round(planner: Callable[[Observation], object], meshes: Sequence, names: Sequence[str], protocol: Protocol,
              rng: np.random.Generator, index: int = 0, physics=None, execution: ExecutionParams | None = None,
              sensor=None, on_attempt: Callable | None = None, seed: int = 0) -> RoundLog:
    """One round of ``protocol`` with the objects ``meshes`` (trimesh, own frames) named ``names``.

    ``planner(observation)`` returns grasps (:class:`gpd.types.Grasps`, world frame, best first).
    ``on_attempt(round_log, attempt_dict, observation, grasps)`` is called after each planner call
    (grasps empty when it found none), e.g. to save a snapshot. ``execution``: the attempts' steps
    and success test; None: :func:`protocol_execution`, the protocol's own.

    A planner may also have ``begin_round()``, called once the scene is built, and
    ``outcome(T_world_hand, success)``, called after each executed grasp with what a robot would
    know of it (whether it held an object after the retreat): a closed-loop planner can use them,
    a plain callable needs neither.
    """
    from ..dataset.render import DepthSensor
    from .cameras import capture_world
    from .hand import PandaHand
    from .scenes import SCENES, SceneParams
    from .world import ObjectPhysics, SimWorld

    t0 = time.perf_counter()
    sensor = sensor if sensor is not None else DepthSensor()
    execution = execution if execution is not None else protocol_execution(protocol)
    params = SceneParams(workspace_half=protocol.workspace_half, object_scale=protocol.object_scale)
    ws = workspace_box(protocol.workspace_half, protocol.workspace_height)
    log = RoundLog(index, [], seed=int(seed))
    with SimWorld(physics=physics if physics is not None else ObjectPhysics()) as world:
        hand = PandaHand(world)
        hand.park()
        gone = SCENES[protocol.scene](world, meshes, names, rng, params)
        log.dropped_at_setup = [o.name for o in gone]
        log.objects = [o.name for o in world.objects]
        log.scales = [o.scale for o in world.objects]
        obstacles = tuple(world.wall_meshes(include_table=False))
        target = np.array([0.0, 0.0, 0.05])
        cams = camera_poses(protocol.cameras, target)
        failures_in_row = 0
        no_grasp_in_row = 0
        if callable(getattr(planner, "begin_round", None)):
            planner.begin_round()
        outcome = getattr(planner, "outcome", None)
        same = ("", "", 0)  # (target, failure, count); a target of None (no object) counts as one
        while True:
            if not world.objects:
                log.end = "cleared"
                break
            if len(log.attempts) >= protocol.max_attempts:
                log.end = "attempt_limit"
                break
            cloud = capture_world(world, cams, rng, sensor)
            if not cloud_has_objects(cloud, ws):
                log.end = "cloud_empty"
                break
            obs = Observation(cloud, ws, cams, obstacles)
            t = time.perf_counter()
            grasps = planner(obs)
            plan_s = time.perf_counter() - t
            info = getattr(planner, "last", None)  # a planner may say what it did (GpdPlanner's counts)
            extra = {"planner": info} if isinstance(info, dict) else {}
            if len(grasps) == 0:
                no_grasp_in_row += 1
                entry = {"attempt": len(log.attempts), "planned": False, "plan_s": round(plan_s, 3), **extra,
                         **AttemptResult(False, "no_grasp", None).to_dict()}
                log.attempts.append(entry)
                if on_attempt is not None:
                    on_attempt(log, entry, obs, grasps)
                if no_grasp_in_row >= protocol.max_no_grasp:
                    log.end = "no_grasp"
                    break
                continue
            no_grasp_in_row = 0
            res = execute_grasp(world, hand, grasps.T_cloud_hand[0], execution)
            entry = {"attempt": len(log.attempts), "planned": True, "plan_s": round(plan_s, 3), **extra,
                     "score": float(grasps.score[0]), "width": float(grasps.width[0]),
                     "T_world_hand": np.round(grasps.T_cloud_hand[0], 6).tolist(), **res.to_dict()}
            log.attempts.append(entry)
            if callable(outcome):
                outcome(grasps.T_cloud_hand[0], bool(res.success))
            if res.success:
                log.removed += res.lifted
                failures_in_row = 0
                same = ("", "", 0)
            else:
                failures_in_row += 1
                key = (res.target, res.failure)
                same = (key[0], key[1], same[2] + 1 if same[:2] == key else 1)
            fell = world.remove_outside(protocol.workspace_half)
            log.fell_out += [o.name for o in fell]
            if on_attempt is not None:
                on_attempt(log, entry, obs, grasps)
            if protocol.max_consecutive_failures is not None and failures_in_row >= protocol.max_consecutive_failures:
                log.end = "consecutive_failures"
                break
            if protocol.same_failure_limit is not None and same[2] >= protocol.same_failure_limit:
                log.end = "same_failure"
                break
        log.left = leftovers(world, protocol.workspace_half)
    log.seconds = time.perf_counter() - t0
    return log


def scene_view(world, chosen: Sequence, protocol: Protocol, rng: np.random.Generator, cameras: str = "side",
               sensor=None) -> Observation | None:
    """Lay out ``protocol``'s scene in ``world`` with ``chosen`` ((name, mesh) pairs, e.g. from
    :func:`draw_objects`) and capture it from ``cameras`` (:func:`camera_poses`): the
    observation a planner gets (the tray's walls as obstacles), or None when no object stayed
    in the workspace. For studies that run a planner's steps on one view."""
    from .cameras import capture_world
    from .scenes import SCENES, SceneParams

    SCENES[protocol.scene](world, [m for _, m in chosen], [n for n, _ in chosen], rng,
                           SceneParams(workspace_half=protocol.workspace_half, object_scale=protocol.object_scale))
    if not world.objects:
        return None
    cams = camera_poses(cameras, [0.0, 0.0, 0.05])
    ws = workspace_box(protocol.workspace_half, protocol.workspace_height)
    cloud = capture_world(world, cams, rng) if sensor is None else capture_world(world, cams, rng, sensor)
    return Observation(cloud, ws, cams, tuple(world.wall_meshes(include_table=False)))


def failure_counts(attempts: Sequence[dict]) -> dict[str, int]:
    """How many of ``attempts`` (dicts with "success" and "failure") failed by each class, sorted
    by class name."""
    out: dict[str, int] = {}
    for a in attempts:
        if not a["success"]:
            out[a["failure"]] = out.get(a["failure"], 0) + 1
    return dict(sorted(out.items()))


#: Why a planner call came back empty (:func:`empty_plan_stage`), in the funnel's order.
EMPTY_PLAN_STAGES = ("candidates", "clear_of_obstacles", "width", "approach", "score", "panda_free", "shape_limits",
                     "tiers", "unknown")


def empty_plan_stage(attempt: dict) -> str:
    """Where an empty plan (an attempt entry with ``"planned": False``) lost its last hand: the
    first stage of the planner's funnel (:attr:`gpd.sim.feasible.FeasibleHands.funnel`,
    ``attempt["planner"]["funnel"]``) that counted none, e.g. ``"score"`` when hands within the
    width and approach limits were found but none scored at the floor; ``"tiers"`` when the
    Panda could reach some but none met a selection tier; ``"unknown"`` when the planner kept
    no funnel (another planner, or a results file made before the funnel was recorded). A stage
    the file did not record (``shape_limits``, before it was counted) is passed over."""
    from .feasible import FUNNEL_STAGES

    funnel = (attempt.get("planner") or {}).get("funnel")
    if not isinstance(funnel, dict):
        return "unknown"
    for stage in FUNNEL_STAGES:
        if stage in funnel and not funnel[stage]:
            return stage
    return "tiers"


def summarise(rounds: Sequence[dict]) -> dict:
    """Totals over rounds (their ``to_dict()``): objects (present after setup), attempts
    (executed grasps), successes, success rate, cleared rate (removed by grasps / objects), the
    planner's empty answers (``empty_plans``) and where each lost its last hand
    (``empty_plan_stages``, :func:`empty_plan_stage`), the failure classes, the round endings,
    seconds per round, and ``squeezed``: how many attempts ended each way ("success" or the
    failure class) with a finger pushing the object out past the tips once closed
    (:func:`gpd.sim.hand.squeezed_out`; attempts logged before that was recorded count as not),
    and ``held_thin``: the failures by class after which an object was still held, closed to the
    success threshold or less (:class:`gpd.sim.execute.AttemptResult`; the same for old logs),
    and the objects the rounds left (``left``) with how many rested on a wall (``left_on_wall``)
    or reached past the workspace (``left_past_workspace``; :func:`leftovers`), all three None
    when a round does not record them (a file made before they were)."""
    objects = sum(len(r["objects"]) for r in rounds)
    attempts = [a for r in rounds for a in r["attempts"] if a.get("planned", True)]
    empty = [a for r in rounds for a in r["attempts"] if not a.get("planned", True)]
    stages: dict[str, int] = {}
    for a in empty:
        k = empty_plan_stage(a)
        stages[k] = stages.get(k, 0) + 1
    successes = sum(1 for a in attempts if a["success"])
    removed = sum(len(r["removed"]) for r in rounds)
    failures = failure_counts(attempts)
    squeezed: dict[str, int] = {}
    for a in attempts:
        if a.get("squeezed"):
            k = "success" if a["success"] else a["failure"]
            squeezed[k] = squeezed.get(k, 0) + 1
    held_thin = failure_counts([a for a in attempts if a.get("held_thin")])
    ends: dict[str, int] = {}
    for r in rounds:
        ends[r["end"]] = ends.get(r["end"], 0) + 1
    recorded = all("left" in r for r in rounds)
    left = [o for r in rounds for o in r.get("left", ())]
    return {"rounds": len(rounds), "objects": objects, "attempts": len(attempts), "successes": successes,
            "success_rate": successes / len(attempts) if attempts else None,
            "cleared_rate": removed / objects if objects else None, "removed": removed,
            "fell_out": sum(len(r["fell_out"]) for r in rounds),
            "wrong_object": sum(1 for a in attempts if a.get("wrong_object")),
            "failures": failures, "squeezed": dict(sorted(squeezed.items())), "held_thin": held_thin,
            "ends": dict(sorted(ends.items())),
            "left": len(left) if recorded else None,
            "left_on_wall": sum(1 for o in left if o["on_wall"]) if recorded else None,
            "left_past_workspace": sum(1 for o in left if o["past_workspace"]) if recorded else None,
            "empty_plans": len(empty),
            "empty_plan_stages": {k: stages[k] for k in EMPTY_PLAN_STAGES if k in stages},
            "seconds_per_round": float(np.mean([r["seconds"] for r in rounds])) if rounds else None}


def mean_std(values: Sequence[float | None]) -> tuple[float | None, float | None]:
    """Mean and (population) standard deviation of the values that are not None."""
    v = [float(x) for x in values if x is not None]
    if not v:
        return None, None
    return float(np.mean(v)), float(np.std(v))


def draw_objects(pool: Sequence, k: int, rng: np.random.Generator) -> list:
    """``min(k, len(pool))`` distinct entries of ``pool``, uniformly."""
    idx = rng.choice(len(pool), size=min(int(k), len(pool)), replace=False)
    return [pool[int(i)] for i in idx]


def round_rng(seed: int, index: int) -> np.random.Generator:
    """Round ``index`` of seed ``seed``'s generator of objects and scene:
    ``np.random.default_rng(seed).spawn(index + 1)[index]``, the same child however many are
    spawned."""
    return np.random.default_rng(int(seed)).spawn(int(index) + 1)[int(index)]


def play_round(planner_factory: Callable[[np.random.Generator], Callable], pool: Sequence, protocol: Protocol,
               seed: int, index: int, physics=None, execution: ExecutionParams | None = None,
               on_attempt: Callable | None = None) -> dict:
    """Round ``index`` of seed ``seed`` as :func:`run_benchmark` plays it (its objects and scene from
    :func:`round_rng`, its planner made with ``np.random.default_rng([seed, 1, index])``), as a
    JSON-ready dict (:meth:`RoundLog.to_dict`)."""
    rr = round_rng(seed, index)
    planner = planner_factory(np.random.default_rng([int(seed), 1, int(index)]))
    chosen = draw_objects(pool, protocol.objects, rr)
    log = run_round(planner, [m for _, m in chosen], [n for n, _ in chosen], protocol, rr, int(index), physics,
                    execution, on_attempt=on_attempt, seed=int(seed))
    return log.to_dict()


#: What each worker process of :func:`run_benchmark` keeps between its rounds (set by
#: :func:`_worker_setup`): the planner factory, the object pool, the protocol and the rest.
_WORKER: dict = {}


def _worker_setup(setup: Callable | None, *shared) -> None:
    if setup is not None:
        setup()
    _WORKER["shared"] = shared


def _worker_round(seed: int, index: int) -> dict:
    factory, pool, protocol, physics, execution, on_attempt = _WORKER["shared"]
    return play_round(factory, pool, protocol, seed, index, physics, execution, on_attempt)


def run_benchmark(planner_factory: Callable[[np.random.Generator], Callable], pool: Sequence, protocol: Protocol,
                  rounds: int, seeds: Sequence[int], physics=None, execution: ExecutionParams | None = None,
                  on_round: Callable | None = None, on_attempt: Callable | None = None, first_round: int = 0,
                  workers: int = 1, worker_setup: Callable | None = None, finished: dict | None = None) -> dict:
    """``rounds`` rounds per seed, from round ``first_round``; ``planner_factory(rng)`` makes the
    planner for a round.

    ``pool``: (name, mesh) pairs to draw each round's objects from. Round r of seed s draws its
    objects and scene from ``np.random.default_rng(s).spawn(r + 1)[r]`` (the r-th child, the
    same however many are spawned) and its planner is made with ``np.random.default_rng([s, 1,
    r])``, so a round does not depend on the ones before it: two planners that differ in one
    decision of a round still start every other round alike, and ``first_round`` replays rounds
    of a longer run exactly as that run played them. ``execution`` None: the protocol's success
    test (:func:`protocol_execution`).

    ``workers`` > 1 plays the rounds in that many processes (spawned, so ``planner_factory``,
    ``pool``, ``physics``, ``execution``, ``on_attempt`` and ``worker_setup``, which each process
    calls once before its first round, e.g. to set torch's threads, must pickle). Since a round
    depends on nothing before it, the rounds are those of one process, and the results list them
    in the same order; ``on_round`` is then called in this process in the order rounds finish.

    ``finished``: ``{(seed, round): round log}`` of rounds already played (a resumed run's, e.g.
    :class:`gpd.bench.clutter.RoundJournal`); they are not played again, ``on_round`` is not
    called for them, and the results hold them where they belong.

    Returns a JSON-ready dict: ``protocol``, ``per_seed`` (each seed's :func:`summarise` and its
    rounds), and ``overall``: the totals over every round plus the mean and standard deviation
    over the seeds of the success rate (GSR) and the cleared rate (DR).
    """
    if rounds < 1 or not seeds or first_round < 0:
        raise ValueError("run_benchmark: need rounds >= 1, first_round >= 0 and at least one seed")
    if not pool:
        raise ValueError("run_benchmark: no objects")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"run_benchmark: workers must be a positive integer, got {workers!r}")
    wanted = [(int(s), r) for s in seeds for r in range(first_round, first_round + rounds)]
    done: dict[tuple[int, int], dict] = {k: finished[k] for k in wanted if finished and k in finished}
    jobs = [k for k in wanted if k not in done]
    if len(jobs) == 1 or (jobs and workers == 1):
        if worker_setup is not None:
            worker_setup()
        for s, r in jobs:
            done[s, r] = play_round(planner_factory, pool, protocol, s, r, physics, execution, on_attempt)
            if on_round is not None:
                on_round(done[s, r])
    elif jobs:
        from concurrent.futures import FIRST_COMPLETED, wait

        from ..parallel import process_pool

        shared = (planner_factory, pool, protocol, physics, execution, on_attempt)
        with process_pool(min(workers, len(jobs)), initializer=_worker_setup, initargs=(worker_setup, *shared)) as ex:
            pending = {ex.submit(_worker_round, s, r): (s, r) for s, r in jobs}
            while pending:
                ready, _ = wait(pending, return_when=FIRST_COMPLETED)
                for fut in ready:
                    key = pending.pop(fut)
                    done[key] = fut.result()
                    if on_round is not None:
                        on_round(done[key])
    per_seed = []
    for s in seeds:
        logs = [done[int(s), r] for r in range(first_round, first_round + rounds)]
        per_seed.append({"seed": int(s), "summary": summarise(logs), "rounds": logs})
    return {"protocol": protocol.to_dict(), "seeds": [int(s) for s in seeds],
            "rounds_per_seed": rounds, "first_round": int(first_round), "per_seed": per_seed,
            "overall": overall_summary(per_seed)}


def overall_summary(per_seed: Sequence[dict]) -> dict:
    """The totals over every round of ``per_seed`` (each ``{"seed", "summary", "rounds"}``, as
    :func:`run_benchmark` returns them; :func:`summarise`) plus the mean and (population)
    standard deviation over the seeds of the success rate (``gsr_mean``, ``gsr_std``) and the
    cleared rate (``dr_mean``, ``dr_std``), as fractions."""
    overall = summarise([r for p in per_seed for r in p["rounds"]])
    gsr = mean_std([p["summary"]["success_rate"] for p in per_seed])
    dr = mean_std([p["summary"]["cleared_rate"] for p in per_seed])
    overall.update(gsr_mean=gsr[0], gsr_std=gsr[1], dr_mean=dr[0], dr_std=dr[1])
    return overall


def format_table(result: dict, label: str) -> str:
    """The paper's Table I row for ``result`` (markdown): objects, attempts, successes, % success,
    % cleared, plus GSR/DR mean +/- std over seeds."""
    o = result["overall"]

    def pct(v):
        return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{100 * v:.1f}%"

    def pm(m, s):
        return "-" if m is None else f"{100 * m:.1f} +/- {100 * s:.1f}"

    return ("| setting | objects | attempts | successes | % success | % cleared | GSR (seeds) | DR (seeds) |\n"
            "|---|---|---|---|---|---|---|---|\n"
            f"| {label} | {o['objects']} | {o['attempts']} | {o['successes']} | {pct(o['success_rate'])} | "
            f"{pct(o['cleared_rate'])} | {pm(o['gsr_mean'], o['gsr_std'])} | {pm(o['dr_mean'], o['dr_std'])} |")


__all__ = ["EMPTY_PLAN_STAGES", "Protocol", "RoundLog", "VGN_OBJECT_SCALE", "WALL_CONTACT", "leftovers", "camera_poses", "cloud_has_objects", "draw_objects",
           "empty_plan_stage", "failure_counts", "format_table", "mean_std", "overall_summary",
           "paper_protocol", "play_round", "protocol_execution", "round_rng", "run_benchmark", "SUCCESS_OPENINGS", "run_round", "summarise", "vgn_protocol"]
