"""One grasp attempt in simulation and its outcome (the VGN/GIGA execution, benchmarks.md section 3).

Steps, for a grasp ``T_world_hand`` (GPD hand frame, :mod:`gpd.types`):

1. spawn the open hand ``pregrasp`` metres back along the approach; a contact there is a failure
   ("collision_at_pregrasp": the hand could not even get there);
2. move in along the approach to the grasp, stopping at the first contact;
3. close the fingers for ``close_time`` seconds;
4. retreat ``retreat`` metres: straight up when the approach is more than ``side_angle`` from
   straight down (a side grasp), otherwise back along the approach;
5. success when the hand still touches a body with the fingers opened more than
   ``min_opening_fraction`` of the maximum; the bodies it holds are taken out of the world.

A failure is classified by what went wrong first: "collision_at_pregrasp"; "collision_on_approach"
(the hand touched the table, a wall or an object other than the target before reaching the grasp,
and the grasp then failed); "missed" (nothing was between the fingers: they closed to the
success threshold or :data:`EMPTY_OPENING`, whichever is larger, or less: on air, or the
object was pushed away or squeezed out while they closed); "slipped" (an object was between
the fingers after closing, but after the retreat nothing was held with the fingers opened more
than the threshold). A success that lifts another
object than the target is flagged ``wrong_object`` (it still counts as a success, as in VGN's
protocol).

The target is the object nearest to the middle of the grasp's closing region (within 3 cm).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..types import HandGeometry
from .hand import PANDA_MAX_OPENING, PandaHand, panda_target_extent, squeezed_out
from .world import SimWorld

FAILURES = ("no_grasp", "collision_at_pregrasp", "collision_on_approach", "missed", "slipped")


#: Metres: fingers closed to this or less held nothing between them (closing on air leaves the
#: Panda's fingers about 0.2 mm apart), so a failure then is "missed" whatever the success test's
#: opening; over it and under that opening, an object dropped on the way up is "missed" too.
EMPTY_OPENING = 0.002


@dataclass(frozen=True)
class ExecutionParams:
    """pregrasp, retreat: metres (VGN: 0.05, 0.10). side_angle_deg: degrees from straight down
    beyond which a grasp is a side grasp and is lifted straight up. min_opening_fraction: of the
    hand's maximum opening (VGN: 0.1). settle_steps: simulation steps after a success (the
    scene settles without the removed bodies)."""

    pregrasp: float = 0.05
    retreat: float = 0.10
    side_angle_deg: float = 60.0
    min_opening_fraction: float = 0.1
    settle_steps: int = 480

    @property
    def side_angle(self) -> float:
        return math.radians(self.side_angle_deg)


#: Metres: the success test's default, an object held after the retreat with the fingers more than
#: this far apart (:attr:`ExecutionParams.min_opening_fraction`, VGN's 10%, of the Panda's 0.08 m).
SUCCESS_OPENING = round(ExecutionParams.min_opening_fraction * PANDA_MAX_OPENING, 6)


@dataclass
class AttemptResult:
    """What one attempt did. target/lifted/touched are object names ("table", "wall" for the
    static bodies); opening in metres after closing; shortfall: metres along the approach by which
    the hand stopped short of the grasp pose (a contact on the way in); seconds of wall time.
    stop_contact: when the hand was stopped on its way in, its first contact: ``part`` ("palm",
    "finger+y" or "finger-y", the fingers by GPD's closing axis), ``body`` (the name of what it
    touched), ``point`` (3,) on that body in the world frame and ``in_hand`` (3,) in the hand
    frame where it stopped, metres; None otherwise. grip: how each finger pressed on the objects
    once closed, the +y finger first (:func:`gpd.sim.hand.finger_grip`: contacts, force in N,
    tip_distance in metres, lean in radians); None when the attempt did not get that far.
    squeezed: a finger leaned on the object beyond the friction cone then
    (:func:`gpd.sim.hand.squeezed_out`): it was being pushed out past the tips, as happens when
    an object's widest section lies beyond them; such a failure is still "slipped" or "missed".
    held_thin: a failure after which the fingers still touched an object at the end of the
    retreat, closed to the success threshold or less (a thin object may be held so: the opening
    test is VGN's, made for a simulator that does not report contacts); False otherwise.
    final_opening: metres between the fingers at the end of the retreat.
    target_extent: ``[low, high]``, metres along the hand's closing direction (+y), where the
    target's mesh really lay between the open Panda's fingers at the grasp pose before the hand
    moved (:func:`gpd.sim.hand.panda_target_extent`: the simulator's ground truth of the width the
    planner measured on the cloud; a pad at 0.04 m meets the object on its way in where the
    extent reaches it); None with no target or none of it there.
    target_com: (3,) the target's centre of mass in the hand frame at the grasp pose before the
    hand moved, metres (approach, closing, hand axis: GPD's x, y, z; the simulator's ground
    truth of where the weight hangs from the pads); None with no target."""

    success: bool
    failure: str | None
    target: str | None
    lifted: list[str] = field(default_factory=list)
    touched_on_approach: list[str] = field(default_factory=list)
    wrong_object: bool = False
    opening: float = 0.0
    shortfall: float = 0.0
    seconds: float = 0.0
    stop_contact: dict | None = None
    grip: list[dict] | None = None
    squeezed: bool = False
    held_thin: bool = False
    final_opening: float = 0.0
    target_extent: list[float] | None = None
    target_com: list[float] | None = None

    def to_dict(self) -> dict:
        return {"success": self.success, "failure": self.failure, "target": self.target, "lifted": list(self.lifted),
                "touched_on_approach": list(self.touched_on_approach), "wrong_object": self.wrong_object,
                "opening": round(float(self.opening), 5), "shortfall": round(float(self.shortfall), 5),
                "seconds": round(float(self.seconds), 3), "stop_contact": self.stop_contact,
                "grip": self.grip, "squeezed": bool(self.squeezed), "held_thin": bool(self.held_thin),
                "final_opening": round(float(self.final_opening), 5),
                "target_extent": None if self.target_extent is None else [round(float(v), 5) for v in self.target_extent],
                "target_com": None if self.target_com is None else [round(float(v), 5) for v in self.target_com]}


def _name(world: SimWorld, body: int) -> str:
    if body == world.table:
        return "table"
    if body in world.walls:
        return "wall"
    o = world.object_by_body(body)
    return o.name if o is not None else f"body{body}"


def target_indices(T_world_hand: np.ndarray, meshes, hand: HandGeometry = HandGeometry(),
                   max_distance: float = 0.03) -> np.ndarray:
    """(M,) int: for each grasp ``T_world_hand`` (M, 4, 4, or one (4, 4)), the index in
    ``meshes`` (world frame) of the mesh nearest to the centre of its closing region (``depth /
    2`` along the approach from the base), or -1 beyond ``max_distance`` metres."""
    from ..bench.detect import nearest_object

    T = np.asarray(T_world_hand, dtype=np.float64).reshape(-1, 4, 4)
    if not len(T) or not len(meshes):
        return np.full(len(T), -1, dtype=np.int64)
    return nearest_object(T[:, :3, 3] + T[:, :3, 0] * hand.depth / 2, meshes, None, max_distance)


def target_object(world: SimWorld, T_world_hand: np.ndarray, hand: HandGeometry = HandGeometry(),
                  max_distance: float = 0.03):
    """The :class:`~gpd.sim.world.SimObject` whose mesh is nearest to the centre of the grasp's
    closing region (:func:`target_indices`), or None beyond ``max_distance`` metres."""
    i = int(target_indices(T_world_hand, world.meshes_in_world(), hand, max_distance)[0])
    return world.objects[i] if i >= 0 else None


#: Metres from the hand's axis along the closing direction: a target reaching this far between
#: the open Panda's fingers meets a pad on the way in (the open pad's inner edge at the tip, where
#: the recorded stops touched; experiments/sim_width_oracle.py's default).
PAD_REACH = 0.0385


def target_reach(T_world_hand: np.ndarray, meshes, hand: HandGeometry = HandGeometry()) -> tuple[np.ndarray, np.ndarray]:
    """For each Panda pose ``T_world_hand`` (M, 4, 4, or one (4, 4); world frame, metres): its
    target's index in ``meshes`` (world frame; :func:`target_indices`, -1 with none within 3 cm)
    and how far that target's section between the open fingers reaches from the hand's axis on
    either side (:func:`gpd.sim.hand.panda_target_extent`; metres, NaN with no target or none of
    it between the fingers). Returns ``(target (M,) int64, reach (M,) float64)``: the simulator's
    ground truth of the width the planner estimates from the cloud."""
    T = np.asarray(T_world_hand, dtype=np.float64).reshape(-1, 4, 4)
    reach = np.full(len(T), np.nan)
    target = target_indices(T, meshes, hand)
    for k in np.flatnonzero(target >= 0):
        extent = panda_target_extent(T[k], meshes[int(target[k])])
        if extent is not None:
            reach[k] = max(-extent[0], extent[1])
    return target, reach


def target_reaches_pad(T_world_hand: np.ndarray, meshes, reach: float = PAD_REACH,
                       hand: HandGeometry = HandGeometry()) -> np.ndarray:
    """(M,) bool: whether each pose's target reaches ``reach`` metres or more from the hand's axis
    between the open fingers (:func:`target_reach`): an object the open fingers would meet on
    their way in rather than close on. False with no target, or none of it between the fingers."""
    extent = target_reach(T_world_hand, meshes, hand)[1]
    return np.nan_to_num(extent, nan=-np.inf) >= reach


def execute_grasp(world: SimWorld, panda: PandaHand, T_world_hand: np.ndarray,
                  params: ExecutionParams = ExecutionParams(), hand: HandGeometry = HandGeometry(),
                  remove: bool = True) -> AttemptResult:
    """Run one attempt (module doc) and, on success, remove the held objects from ``world``
    (unless ``remove`` is False: then they stay in the hand, e.g. to restore a saved state and try
    another grasp). ``hand`` is the detector's hand geometry (where its closing region is, for the
    target)."""
    import time

    t0 = time.perf_counter()
    T = np.asarray(T_world_hand, dtype=np.float64)
    approach = T[:3, 0]
    meshes = world.meshes_in_world()
    i = int(target_indices(T, meshes, hand)[0])  # target_object's, with its mesh kept for the extent
    target = world.objects[i] if i >= 0 else None
    target_name = target.name if target is not None else None
    extent = panda_target_extent(T, meshes[i]) if target is not None else None
    com = None
    if target is not None:
        T_world_object = world.object_pose(target)
        com = (T[:3, :3].T @ (T_world_object[:3, :3] @ target.com + T_world_object[:3, 3] - T[:3, 3])).tolist()

    def done(success, failure, **kw):
        panda.park()
        return AttemptResult(success, failure, target_name, seconds=time.perf_counter() - t0, target_extent=extent,
                             target_com=com, **kw)

    T_pre = T.copy()
    T_pre[:3, 3] = T[:3, 3] - params.pregrasp * approach
    panda.reset(T_pre)
    if panda.touching():
        return done(False, "collision_at_pregrasp")
    reached, touched = panda.move_linear(T, abort_on_contact=True)
    T_stop = panda.pose()
    shortfall = max(0.0, float(np.dot(T[:3, 3] - T_stop[:3, 3], approach)))
    stop = None
    if not reached and panda.stop_contacts:
        link, body, point = panda.stop_contacts[0]
        stop = {"part": {-1: "palm", 0: "finger+y", 1: "finger-y"}.get(link, f"link{link}"), "body": _name(world, body),
                "point": np.round(point, 5).tolist(),
                "in_hand": np.round(T_stop[:3, :3].T @ (point - T_stop[:3, 3]), 5).tolist()}
    touched_names = sorted({_name(world, b) for b in touched})
    others = [n for n in touched_names if n != target_name]
    opening = panda.close()
    grip = panda.grip()
    squeezed = squeezed_out(grip, panda.params.finger_friction * world.physics.lateral_friction)
    between = opening > max(params.min_opening_fraction * panda.params.max_opening, EMPTY_OPENING)
    # retreat
    angle = math.acos(float(np.clip(np.dot(approach, [0.0, 0.0, -1.0]), -1.0, 1.0)))
    T_ret = panda.pose()
    if angle > params.side_angle:
        T_ret[:3, 3] += [0.0, 0.0, params.retreat]
    else:
        T_ret[:3, 3] -= params.retreat * approach
    panda.move_linear(T_ret, abort_on_contact=False)
    held = [b for b in panda.contacts() if world.object_by_body(b) is not None]
    final = panda.opening()
    success = bool(held) and final > params.min_opening_fraction * panda.params.max_opening
    if success:
        names = [_name(world, b) for b in held]
        res = AttemptResult(True, None, target_name, lifted=names, touched_on_approach=touched_names,
                            wrong_object=target_name not in names, opening=opening, shortfall=shortfall,
                            stop_contact=stop, grip=grip, squeezed=squeezed, final_opening=final,
                            target_extent=extent, target_com=com)
        if remove:
            world.remove_bodies(held)
            panda.park()
            world.step(params.settle_steps)
        res.seconds = time.perf_counter() - t0
        return res
    if others:
        failure = "collision_on_approach"
    elif not between:
        failure = "missed"
    else:
        failure = "slipped"
    res = done(False, failure, touched_on_approach=touched_names, opening=opening, shortfall=shortfall,
               stop_contact=stop, grip=grip, squeezed=squeezed, held_thin=bool(held), final_opening=final)
    world.step(params.settle_steps)
    return res


__all__ = ["AttemptResult", "ExecutionParams", "EMPTY_OPENING", "FAILURES", "PAD_REACH", "SUCCESS_OPENING", "execute_grasp", "target_indices", "target_object",
           "target_reach", "target_reaches_pad"]
