"""A free-floating Franka Panda hand in a :class:`~gpd.sim.world.SimWorld`.

Geometry from pybullet's own ``franka_panda`` data (``pybullet_data``, shipped with pybullet; the
same meshes as ``../shared/data/gripper/franka_panda_pybullet``): the hand's and the fingers'
collision meshes; the fingers are prismatic joints at z = 0.0584 m in the hand frame, along +y and
-y, 0-0.04 m each (0.08 m opening in all).

Panda hand frame: z along the approach, y along the closing direction, origin at the flange. The
palm's collision hull reaches z = :data:`PALM_Z`, and the fingertips z = 0.1122 m. GPD's hand
frame (:mod:`gpd.types`: x approach, y closing, z hand axis, origin at the finger roots) maps to it
by :func:`T_hand_panda`: the Panda's palm face is put at GPD's hand base.

The hand is held by a fixed constraint to the world whose target is moved along straight lines
(VGN's scheme), so it pushes objects with a bounded force instead of passing through them.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .world import SimWorld, pose_matrix, quaternion_xyzw

#: z of the palm's face (front of its collision hull) in the Panda hand frame, metres.
PALM_Z = 0.066
#: z of the finger joints (finger roots) in the Panda hand frame, metres.
FINGER_JOINT_Z = 0.0584

#: Metres between the Panda's fingers fully open (:class:`PandaParams` ``max_opening``).
PANDA_MAX_OPENING = 0.08


@dataclass(frozen=True)
class PandaParams:
    """The hand's limits and controller.

    max_opening: metres between the fingers fully open (each finger 0-max_opening/2).
    finger_force: N per finger (position control's force limit).
    finger_speed: m/s per finger (maximum joint velocity).
    hold_force: N, the constraint that carries the hand (VGN: 300).
    eef_step: metres between the waypoints of a straight move.
    speed: m/s along a straight move.
    close_time: seconds the fingers are given to close.
    hand_mass, finger_mass: kg.
    finger_friction: Coulomb coefficient of the finger pads.
    """

    max_opening: float = PANDA_MAX_OPENING
    finger_force: float = 40.0
    finger_speed: float = 0.1
    hold_force: float = 300.0
    eef_step: float = 0.002
    speed: float = 0.1
    close_time: float = 0.5
    hand_mass: float = 0.81
    finger_mass: float = 0.1
    finger_friction: float = 1.0

    def __post_init__(self):
        for name in ("max_opening", "finger_force", "finger_speed", "hold_force", "eef_step", "speed", "close_time",
                     "hand_mass", "finger_mass"):
            if not getattr(self, name) > 0:
                raise ValueError(f"Panda hand: {name} must be positive, got {getattr(self, name)}")


def panda_mesh_dir() -> str:
    """The folder of the Panda hand's collision meshes (``pybullet_data/franka_panda/meshes/collision``)."""
    import pybullet_data

    path = os.path.join(pybullet_data.getDataPath(), "franka_panda", "meshes", "collision")
    if not os.path.isfile(os.path.join(path, "hand.obj")):
        raise FileNotFoundError(f"{path}: no Panda hand meshes in pybullet_data")
    return path


def T_hand_panda(palm_z: float = PALM_Z) -> np.ndarray:
    """(4, 4) the Panda hand frame in GPD's hand frame: Panda z = GPD x (approach), Panda y =
    GPD y (closing), Panda x = -GPD z; the Panda's palm face (z = ``palm_z``) at GPD's base."""
    T = np.eye(4)
    T[:3, :3] = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
    T[:3, 3] = [-palm_z, 0.0, 0.0]
    return T


#: The palm's collision hull (the convex hull of ``hand.obj``) in GPD's hand frame, its bounding
#: box ``(min (3,), max (3,))``: 91.9 mm deep, 0.104 m along -y and 0.1004 m along +y, 31.6 mm
#: either side along the hand axis.
_PALM_BOX = (np.array([-0.09193, -0.10400, -0.03164]), np.array([0.0, 0.10043, 0.03164]))
#: The same hull as two boxes: it tapers, and the 21 mm behind its face are at most 21.9 mm thick
#: along the hand axis.
_PALM_TAPERED = ((np.array([-0.021, -0.10400, -0.02190]), np.array([0.0, 0.10043, 0.02190])),
                 (np.array([-0.09193, -0.10400, -0.03164]), np.array([-0.021, 0.10043, 0.03164])))
#: How far the fingers reach past their joints, metres (``finger.obj``).
FINGER_LENGTH = 0.05385


def _swept(boxes, pregrasp: float, margin: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """``boxes`` (hand frame) each grown by ``margin`` and reaching ``pregrasp`` metres further
    back along the approach; a face at x = 0 (the palm's, which the detector's hands touch the
    object with) stays there."""
    out = []
    for lo, hi in boxes:
        face = hi[0] == 0.0
        lo, hi = lo - margin, hi + margin
        lo[0] -= pregrasp
        if face:
            hi[0] = 0.0
        out.append((lo, hi))
    return out


def panda_palm_boxes(pregrasp: float = 0.0, margin: float = 0.0, tapered: bool = False) -> list[tuple[np.ndarray, np.ndarray]]:
    """The Panda's palm in GPD's hand frame (x approach, its face at x = 0): the collision
    hull's bounding box, or with ``tapered`` two boxes that follow its taper (the front 21 mm
    thinner along the hand axis). With ``pregrasp`` > 0 each also covers the way in from
    ``pregrasp`` metres back along the approach; every face grows by ``margin`` metres except the
    face at x = 0, which the detector's hands touch the object with.

    The planner checks the bounding box: with the tapered boxes, 5 x 10 VGN rounds on the YCB
    test objects gave packed GSR 69.8 +/- 14.8 against 76.5 +/- 10.5 with the box (both with the
    unseen preference), within the seeds' spread but not better; the box's extra 10 mm along the
    hand axis is also a margin for what a single view does not see."""
    return _swept(_PALM_TAPERED if tapered else (_PALM_BOX,), pregrasp, margin)


def panda_finger_boxes(pregrasp: float = 0.0, margin: float = 0.0) -> list[tuple[np.ndarray, np.ndarray]]:
    """The two fingers fully open, the +y one first, as boxes in GPD's hand frame, from their
    collision meshes' extents; ``pregrasp`` and ``margin`` as in :func:`panda_palm_boxes`."""
    tips = FINGER_LENGTH + FINGER_JOINT_Z - PALM_Z
    roots = FINGER_JOINT_Z - PALM_Z
    half = 0.04  # each finger fully open
    return _swept(((np.array([roots, half - 1.4e-4, -0.0105]), np.array([tips, half + 0.02641, 0.0105])),
                   (np.array([roots, -half - 0.02641, -0.0105]), np.array([tips, -half + 1.4e-4, 0.0105]))),
                  pregrasp, margin)


def panda_finger_faces(pregrasp: float = 0.0, front: float = 0.002, depth: float = 0.006) -> list[tuple[np.ndarray, np.ndarray]]:
    """The inner faces of the two open fingers (the +y one first) as thin boxes in GPD's hand
    frame: each finger's box (:func:`panda_finger_boxes`) cut down along the closing direction to
    the slab from ``front`` metres in front of its pad's face (between the fingers) to ``depth``
    metres into the finger, over the finger's whole length and width; with ``pregrasp`` > 0 also
    covering the way in from ``pregrasp`` metres back. This is the part of a finger that meets an
    object wider than it looked: in the VGN benchmark's single-view rounds, 28 of 30 hands that
    stopped short on the way in had first touched an object with a fingertip's inner face, 2-18 mm
    from the nearest observed point (:data:`gpd.sim.planner_defaults.MAX_FACE_UNSEEN`)."""
    out = []
    for lo, hi in panda_finger_boxes(pregrasp):  # fresh arrays, changed in place here
        if hi[1] > 0:  # the +y finger: its pad's face is its box's low y
            face = lo[1]
            lo[1], hi[1] = face - front, face + depth
        else:
            face = hi[1]
            lo[1], hi[1] = face - depth, face + front
        out.append((lo, hi))
    return out


def panda_boxes(pregrasp: float = 0.0, margin: float = 0.0, tapered: bool = False) -> list[tuple[np.ndarray, np.ndarray]]:
    """The open Panda hand as axis-aligned boxes in GPD's hand frame: :func:`panda_palm_boxes`
    (one, or two ``tapered``), then :func:`panda_finger_boxes` (the volume it sweeps from
    ``pregrasp`` metres back, grown by ``margin``)."""
    return panda_palm_boxes(pregrasp, margin, tapered) + panda_finger_boxes(pregrasp, margin)


def panda_collision_free(T_cloud_hand: np.ndarray, points: np.ndarray, pregrasp: float = 0.05,
                         margin: float = 0.003) -> np.ndarray:
    """(M,) bool: the open Panda hand at each GPD hand pose ``T_cloud_hand`` (M, 4, 4), and on its
    way in from ``pregrasp`` metres back, holds none of ``points`` (N, 3, same frame, metres):
    :func:`panda_boxes` grown by ``margin``. The robot's own feasibility check against the
    observed cloud (the paper prunes grasps "in collision" for its robot)."""
    from ..sampling.collision import points_in_boxes

    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    return ~points_in_boxes(T_cloud_hand, points, panda_boxes(pregrasp, margin))


def panda_axis_slide(T_cloud_hand: np.ndarray, points: np.ndarray, max_slide: float, step: float = 0.0025,
                     pregrasp: float = 0.05, margin: float = 0.003) -> tuple[np.ndarray, np.ndarray]:
    """(M,) metres and (M,) bool: for each GPD hand pose ``T_cloud_hand`` (M, 4, 4), the nearest
    slide along its hand axis (hand z, the fingers' thickness; multiples of ``step``, +z before -z,
    at most ``max_slide``) at which the open Panda and its way in hold none of ``points`` (N, 3,
    same frame, metres; :func:`panda_collision_free` with ``pregrasp`` and ``margin``), and whether
    one was found (0 and True for a pose already free; 0 and False when none within reach).

    The Panda's fingers are 21 mm thick: beside a tray's wall a hand centred on an object 10 mm
    from the wall holds the wall in a finger, where the same hand a few millimetres further out
    holds the object alone."""
    T = np.asarray(T_cloud_hand, dtype=np.float64).reshape(-1, 4, 4)
    if not step > 0 or max_slide < 0:
        raise ValueError(f"panda_axis_slide: need step > 0 and max_slide >= 0, got {step}, {max_slide}")
    slide = np.zeros(len(T))
    found = panda_collision_free(T, points, pregrasp, margin)
    n = int(math.floor(max_slide / step + 1e-9))
    for k in range(1, n + 1):
        for d in (k * step, -k * step):
            todo = np.flatnonzero(~found)
            if not len(todo):
                return slide, found
            moved = T[todo].copy()
            moved[:, :3, 3] += d * moved[:, :3, 2]
            ok = panda_collision_free(moved, points, pregrasp, margin)
            slide[todo[ok]] = d
            found[todo[ok]] = True
    return slide, found


def panda_advance(T_cloud_hand: np.ndarray, points: np.ndarray, max_advance: float = 0.04,
                  margin: float = 0.003) -> np.ndarray:
    """(M,) metres: how far the open Panda at each GPD hand pose ``T_cloud_hand`` (M, 4, 4) can
    move forward along the approach before its palm or a fingertip comes within ``margin`` of
    ``points`` (N, 3, same frame, metres), at most ``max_advance``
    (:func:`gpd.sampling.collision.free_advance` on :func:`panda_boxes` grown by ``margin``, as
    :func:`panda_collision_free` tests them, so a hand it pushes still passes that test).

    GPD's search pushes its model hand (0.06 m fingers) forward until contact; the Panda's fingers
    reach 0.046 m past its palm, so at the same pose they hold less of the object (on a box
    lying on the table, often just the top edge). Pushing the Panda itself forward restores the
    original's "push until contact" for the robot's own hand."""
    from ..sampling.collision import free_advance

    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    # the boxes of panda_collision_free(margin=margin): a hand pushed this far still passes it
    adv = free_advance(T_cloud_hand, points, panda_boxes(0.0, margin), max_advance + margin)
    return np.clip(adv - margin, 0.0, max_advance)


def panda_closing_region(max_opening: float = PANDA_MAX_OPENING) -> tuple[np.ndarray, np.ndarray]:
    """The box between the open Panda's fingers in GPD's hand frame (x approach from the palm's
    face to the fingertips, y closing, z the fingers' thickness), ``(min (3,), max (3,))``."""
    left, _ = panda_finger_boxes()
    half = max_opening / 2
    return np.array([0.0, -half, left[0][2]]), np.array([left[1][0], half, left[1][2]])


def clip_triangles_to_box(triangles: np.ndarray, lo, hi) -> tuple[np.ndarray, np.ndarray]:
    """The parts of ``triangles`` (F, 3, 3) inside the axis-aligned box ``[lo, hi]`` (same frame),
    by Sutherland-Hodgman clipping against its six planes: ``(polygons, counts)``, polygons (F, 9,
    3) float64 whose first ``counts`` (F,) int64 vertices (in order) are each triangle's convex
    section; 0 for a triangle outside the box."""
    tri = np.asarray(triangles, dtype=np.float64).reshape(-1, 3, 3)
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    f, cap = len(tri), 9  # a convex polygon gains at most one vertex per plane: 3 + 6
    poly = np.zeros((f, cap, 3))
    poly[:, :3] = tri
    count = np.full(f, 3, dtype=np.int64)
    rows = np.arange(f)
    for axis in range(3):
        for bound, sign in ((lo[axis], 1.0), (hi[axis], -1.0)):
            d = sign * (poly[:, :, axis] - bound)  # >= 0 inside this plane
            out = np.zeros_like(poly)
            n = np.zeros(f, dtype=np.int64)
            for k in range(cap):
                valid = k < count
                j = np.where(k + 1 < count, k + 1, 0)
                a, b, da, db = poly[:, k], poly[rows, j], d[:, k], d[rows, j]
                keep = valid & (da >= 0)
                out[rows[keep], n[keep]] = a[keep]
                n += keep
                cross = valid & ((da >= 0) != (db >= 0))
                t = np.where(cross, da / np.where(cross, da - db, 1.0), 0.0)
                out[rows[cross], n[cross]] = (a + t[:, None] * (b - a))[cross]
                n += cross
            poly, count = out, n
    return poly, count


def panda_target_extent(T_world_hand: np.ndarray, mesh_world) -> tuple[float, float] | None:
    """Where a mesh really lies along the closing direction of the open Panda at the GPD hand pose
    ``T_world_hand`` (4, 4): ``(low, high)``, metres along hand +y, the extremes of the mesh's
    section (``mesh_world``: trimesh or anything with ``vertices`` and ``faces``, world frame)
    between the outer faces of the open fingers, from the palm's face to the fingertips and over
    the fingers' thickness; None when no part of it is there. Exact (the triangles are clipped,
    not sampled).

    This is the simulator's ground truth of what the planner measures on the cloud: a pad at
    +/- half the opening (0.04 m) meets the object on its way in where ``high`` or ``-low``
    reaches it, and an object wider than the opening cannot be held across this section."""
    T = np.asarray(T_world_hand, dtype=np.float64).reshape(4, 4)
    plus, minus = panda_finger_boxes()
    lo = np.array([0.0, minus[0][1], plus[0][2]])
    hi = np.array([plus[1][0], plus[1][1], plus[1][2]])
    v = (np.asarray(mesh_world.vertices, dtype=np.float64) - T[:3, 3]) @ T[:3, :3]  # hand frame
    tri = v[np.asarray(mesh_world.faces, dtype=np.int64)]
    near = np.all((tri.max(axis=1) >= lo) & (tri.min(axis=1) <= hi), axis=1)
    poly, count = clip_triangles_to_box(tri[near], lo, hi)
    inside = np.arange(poly.shape[1])[None, :] < count[:, None]
    if not inside.any():
        return None
    y = poly[..., 1][inside]
    return float(y.min()), float(y.max())


def panda_grip(T_cloud_hand: np.ndarray, points: np.ndarray, max_opening: float = PANDA_MAX_OPENING,
               axis_reach: float = 0.03, contact_band: float = 0.002):
    """What the Panda at each GPD hand pose ``T_cloud_hand`` (M, 4, 4) would close on, from
    ``points`` (N, 3, same frame, metres) in :func:`panda_closing_region`.

    Returns ``(count, overlap, offset, axis_offset, span)``, each (M,):

    * count: how many points lie between the fingers;
    * overlap: how far along the approach the fingers overlap them (metres from the nearest such
      point to the fingertips: how much of the object the pads can hold; 0 with no point);
    * offset: the middle of their extent along the closing direction (metres, hand +y; 0 with no
      point): an object off the middle is pushed by one finger before the other arrives;
    * axis_offset: where along the hand axis (hand z, metres) the pads would touch: the mean z of
      the points within ``contact_band`` of the extreme y on each side, averaged over the two
      sides, looking ``axis_reach`` metres either side of the hand (0 with no point). On a ball
      or a lying cylinder that is its widest section; a hand off it holds the object at a pad's
      edge, where it slips;
    * span: their extent along the closing direction (metres; 0 with no point): how wide what the
      pads would close on is, at this pose (a hand pushed past the part it was scored on, such as
      a bottle's cap, closes on what is below it).
    """
    from ..sampling.collision import hand_local_points

    T = np.asarray(T_cloud_hand, dtype=np.float64).reshape(-1, 4, 4)
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    m = len(T)
    count, overlap, offset, axis_offset = np.zeros(m, dtype=np.int64), np.zeros(m), np.zeros(m), np.zeros(m)
    span = np.zeros(m)
    lo, hi = panda_closing_region(max_opening)
    wide_lo, wide_hi = lo.copy(), hi.copy()
    wide_lo[2], wide_hi[2] = -axis_reach, axis_reach
    for k, p in hand_local_points(T, points, wide_lo, wide_hi):
        wide = p[np.all((p >= wide_lo) & (p <= wide_hi), axis=1)]
        p = wide[(wide[:, 2] >= lo[2]) & (wide[:, 2] <= hi[2])]
        if len(p):
            count[k] = len(p)
            overlap[k] = hi[0] - p[:, 0].min()
            offset[k] = (p[:, 1].min() + p[:, 1].max()) / 2
            span[k] = p[:, 1].max() - p[:, 1].min()
        if len(wide):
            y = wide[:, 1]
            low, high = wide[y <= y.min() + contact_band], wide[y >= y.max() - contact_band]
            axis_offset[k] = (low[:, 2].mean() + high[:, 2].mean()) / 2
    return count, overlap, offset, axis_offset, span


def panda_lever(T_cloud_hand: np.ndarray, points: np.ndarray, down=(0.0, 0.0, -1.0), reach: float = 0.15,
                link: float = 0.008, max_opening: float = PANDA_MAX_OPENING) -> np.ndarray:
    """(M,) metres: how far from the line between the pads the weight of what they would close on
    hangs, estimated from the cloud, for each GPD hand pose ``T_cloud_hand`` (M, 4, 4); 0 with no
    point between the fingers.

    The object is taken as the ``points`` (N, 3, same frame, metres; the table left out) joined to
    those between the open fingers (:func:`panda_closing_region`) by steps of at most ``link``
    metres, within ``reach`` metres of the hand along its approach and its axis and within the
    fingers' opening along the closing direction plus ``link``; its weight as at the centroid c
    of those points (hand frame). The lever is the moment arm of that weight about the closing
    axis (hand y): ``|(c x g) . y|`` with g the unit ``down`` direction (same frame as the points)
    in the hand frame. Two pads pressing on a curved object hold it at a point each, so a weight
    hanging off their line turns it about them. Seen from one side, the centroid lies towards the
    camera; along the hand axis (a bar held off its middle) it is where the bar's seen length
    puts it.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    from ..sampling.collision import hand_local_points

    T = np.asarray(T_cloud_hand, dtype=np.float64).reshape(-1, 4, 4)
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    g = np.asarray(down, dtype=np.float64)
    g = g / np.linalg.norm(g)
    out = np.zeros(len(T))
    lo, hi = panda_closing_region(max_opening)
    box_lo = np.array([-reach, lo[1] - link, -reach])
    box_hi = np.array([reach, hi[1] + link, reach])
    for k, p in hand_local_points(T, points, box_lo, box_hi):
        p = p[np.all((p >= box_lo) & (p <= box_hi), axis=1)]
        seed = np.all((p >= lo) & (p <= hi), axis=1)
        if not seed.any():
            continue
        pairs = cKDTree(p).query_pairs(link, output_type="ndarray")
        graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(p), len(p)))
        _, label = connected_components(graph, directed=False)
        c = p[np.isin(label, np.unique(label[seed]))].mean(axis=0)
        g_hand = T[k, :3, :3].T @ g
        out[k] = abs(c[2] * g_hand[0] - c[0] * g_hand[2])
    return out


def panda_pad_tilt(T_cloud_hand: np.ndarray, points: np.ndarray, max_opening: float = PANDA_MAX_OPENING,
                   min_points: int = 3) -> np.ndarray:
    """(M,) radians: how far the object's surface that each pad closes on turns away from facing
    it across the pad's width, estimated from the cloud, for each GPD hand pose ``T_cloud_hand``
    (M, 4, 4); the larger of the two pads'. 0 where either half of the pads holds fewer than
    ``min_points`` of ``points`` (N, 3, same frame, metres; the table left out).

    The points between the open fingers (:func:`panda_closing_region`) are split at the pads'
    middle into the two halves of the fingers' thickness (hand z below and above 0). On each side
    a pad first meets, in each half, the point furthest towards it along the closing direction;
    when those two extremes differ by ``d``, the surface rises across the half-thickness ``h`` by
    ``d`` and the tilt is ``atan(d / h)``: 0 for a face square to the closing direction (a box
    side, a cylinder held at its widest section), 45 degrees for a box held across a corner. A pad
    pressing on a surface tilted beyond the friction cone's half-angle (``atan`` of the pad's and
    the object's coefficients' product) pushes the object sideways out of the grip along the hand
    axis.
    """
    from ..sampling.collision import hand_local_points

    T = np.asarray(T_cloud_hand, dtype=np.float64).reshape(-1, 4, 4)
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    out = np.zeros(len(T))
    lo, hi = panda_closing_region(max_opening)
    half = float(hi[2])
    for k, p in hand_local_points(T, points, lo, hi):
        p = p[np.all((p >= lo) & (p <= hi), axis=1)]
        below = p[:, 2] < 0.0
        if below.sum() < min_points or (~below).sum() < min_points:
            continue
        tilts = [abs(float((s * p[below, 1]).max() - (s * p[~below, 1]).max())) for s in (1.0, -1.0)]
        out[k] = math.atan(max(tilts) / half)
    return out


def panda_mirror_span(T_cloud_hand: np.ndarray, points: np.ndarray, camera: np.ndarray,
                      top_band: float = 0.003, max_opening: float = PANDA_MAX_OPENING) -> np.ndarray:
    """(M,) metres: how wide what lies between the open Panda's fingers would be if its far side
    (away from ``camera``, (3,), the cameras' mean position, same frame) mirrored its near side,
    for each GPD hand pose ``T_cloud_hand`` (M, 4, 4); 0 with no point between the fingers.

    From one view, the far side of a lying cylinder or a ball is seen only down to where the
    camera's rays graze it, above its widest section, so the ``points`` (N, 3, same frame,
    metres; the table left out) measure it narrower than it is. The mirror is the plane along
    the approach through the middle, along the closing direction, of the points within
    ``top_band`` metres of the first ones the approach meets (the object's top for a grasp from
    above: a cylinder's ridge, a box's top face, a ball's pole). The span is from the near
    side's extreme to the farther of the far side's seen extreme and the near one's mirror
    image, so it is never less than the seen span (:func:`panda_grip`). On a lying cylinder of
    radius r seen from its side it is 2 r where the seen span is about 1.5 r; on a box, whose
    top face is seen whole, it is the seen span.
    """
    from ..sampling.collision import hand_local_points

    T = np.asarray(T_cloud_hand, dtype=np.float64).reshape(-1, 4, 4)
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    camera = np.asarray(camera, dtype=np.float64).reshape(3)
    out = np.zeros(len(T))
    lo, hi = panda_closing_region(max_opening)
    for k, p in hand_local_points(T, points, lo, hi):
        p = p[np.all((p >= lo) & (p <= hi), axis=1)]
        if not len(p):
            continue
        cam_y = float(T[k, :3, 1] @ (camera - T[k, :3, 3]))
        y = p[:, 1] if cam_y >= 0 else -p[:, 1]  # the camera's side is +y from here on
        top = y[p[:, 0] <= p[:, 0].min() + top_band]
        middle = (top.min() + top.max()) / 2
        near, far = y.max(), y.min()
        out[k] = near - min(far, 2 * middle - near)
    return out


@dataclass(frozen=True)
class RoundFit:
    """A circle fitted, for each of M hands, to the cloud's points in the Panda's closing plane
    (:func:`panda_round_fit`), and what it predicts for the fingers. GPD's hand frame, metres and
    radians; every array (M,), NaN where no circle fits (``fitted`` False).

    fitted: bool, a circle fits (enough inliers, small residual, radius and arc in range).
    centre_x: the circle's centre along the approach (hand x; the fingertips are at
        :func:`panda_closing_region`'s high x).
    centre_y: its centre along the closing direction (hand y; the open pads at +/- half the opening).
    radius: its radius.
    rms: the inliers' root mean square distance from it.
    lean: where a pad closing on the circle would meet it: 0 when the centre lies within the
        fingers' reach, otherwise the angle (asin of the centre's distance beyond the tips over the
        radius) by which the surface there faces back towards the palm, so that the squeeze pushes
        the object out past the tips (:func:`finger_grip`'s ``lean``, predicted).
    clearance: the least room between the circle and either open pad over the fingers' reach
        (negative: a finger meets the circle on its way in, which the seen points alone may not show).
    """

    fitted: np.ndarray
    centre_x: np.ndarray
    centre_y: np.ndarray
    radius: np.ndarray
    rms: np.ndarray
    lean: np.ndarray
    clearance: np.ndarray


def fit_circle(xy: np.ndarray) -> tuple[float, float, float]:
    """The least-squares circle (algebraic, Kasa's) through points ``xy`` (K, 2), K >= 3:
    ``(centre x, centre y, radius)``, same unit; all NaN for collinear points."""
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    mean = xy.mean(axis=0)
    q = xy - mean  # centred, for conditioning
    a = np.c_[q, np.ones(len(q))]
    (d, e, f), _, rank, _ = np.linalg.lstsq(a, -(q ** 2).sum(axis=1), rcond=None)
    if rank < 3:  # collinear (or fewer than 3 distinct points): no circle
        return float("nan"), float("nan"), float("nan")
    cx, cy = -d / 2, -e / 2
    r2 = cx * cx + cy * cy - f
    return float(cx + mean[0]), float(cy + mean[1]), float(math.sqrt(r2)) if r2 > 0 else float("nan")


def circles_through(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """(T, 3): the circle ``(centre x, centre y, radius)`` through each triple of points ``a``,
    ``b``, ``c`` (T, 2 each); NaN for collinear triples."""
    a, b, c = (np.asarray(v, dtype=np.float64).reshape(-1, 2) for v in (a, b, c))
    ab, ac = b - a, c - a
    det = 2 * (ab[:, 0] * ac[:, 1] - ab[:, 1] * ac[:, 0])
    sab, sac = (ab ** 2).sum(axis=1), (ac ** 2).sum(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        ux = np.where(det != 0, (ac[:, 1] * sab - ab[:, 1] * sac) / det, np.nan)
        uy = np.where(det != 0, (ab[:, 0] * sac - ac[:, 0] * sab) / det, np.nan)
    return np.c_[a[:, 0] + ux, a[:, 1] + uy, np.hypot(ux, uy)]


def panda_round_fit(T_cloud_hand: np.ndarray, points: np.ndarray, rng: np.random.Generator, beyond: float = 0.03,
                    min_points: int = 20, max_rms: float = 0.002, min_arc: float = math.pi / 2,
                    radius_range: tuple[float, float] = (0.01, 0.05), min_inliers: float = 0.4, trials: int = 64,
                    max_opening: float = PANDA_MAX_OPENING) -> RoundFit:
    """A circle in the closing plane (GPD hand x, y) of each Panda hand ``T_cloud_hand`` (M, 4, 4),
    fitted to the ``points`` (N, 3, same frame, metres; the table left out) within the pads'
    thickness of that plane (:func:`panda_closing_region`'s z), between the open fingers'
    planes, from the palm's face to ``beyond`` metres past the fingertips, and what it predicts
    for the fingers (:class:`RoundFit`).

    From one view a ball, a fruit, a lying can or cup is seen on its near side only, down to
    where the rays graze it; where its widest section lies and how wide it is are then guesses
    from the seen points (:func:`panda_contact_depth`, :func:`panda_mirror_span`). The circle
    through its seen outline is a model of the whole section: it says whether the pads would
    close beyond its widest section (lean 0) or on its shoulder near the tips, and whether a
    finger coming down the unseen side would meet it. The circle is found by RANSAC (``trials``
    circles through three points drawn with ``rng``, the same shares of every hand's points, so
    that a hand's circle does not depend on the others in the batch; the one with the most
    points within 3 ``max_rms`` metres of it kept), then refitted by least squares
    (:func:`fit_circle`) to those points twice; a cup's inside seen through its mouth is then left out. It fits when at least
    ``min_points`` of the slab's points, and ``min_inliers`` of them, are within 3 ``max_rms``
    of it, their root mean square residual is at most ``max_rms``, its radius is within
    ``radius_range`` metres, and they cover at least ``min_arc`` radians of it (a box's faces
    or a flat object fit no such circle).
    """
    T = np.asarray(T_cloud_hand, dtype=np.float64).reshape(-1, 4, 4)
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    m = len(T)
    nan = np.full(m, np.nan)
    fitted = np.zeros(m, dtype=bool)
    cx, cy, rad, rms = nan.copy(), nan.copy(), nan.copy(), nan.copy()
    lo, hi = panda_closing_region(max_opening)
    tip, half, band = float(hi[0]), max_opening / 2, 3 * max_rms
    box_hi = hi.copy()
    box_hi[0] += beyond
    from ..neighbours import points_in_hand_box

    if m and len(points):
        owner, _, p = points_in_hand_box(T, points, lo, box_hi)
        starts = _hand_runs(owner) if len(owner) else np.zeros(0, dtype=np.int64)
        draw = rng.random((trials, 3))  # the same triples (as shares of each hand's points) for every hand
        for k, q in zip(owner[starts], np.split(p, starts[1:]) if len(owner) else []):
            if len(q) < min_points:
                continue
            xy = q[:, :2]
            pick = np.minimum((draw * len(xy)).astype(np.int64), len(xy) - 1)
            circles = circles_through(xy[pick[:, 0]], xy[pick[:, 1]], xy[pick[:, 2]])
            circles = circles[np.isfinite(circles[:, 2]) & (circles[:, 2] <= 2 * radius_range[1])]
            if not len(circles):
                continue
            dist = np.abs(np.hypot(xy[None, :, 0] - circles[:, :1], xy[None, :, 1] - circles[:, 1:2]) - circles[:, 2:])
            c = circles[int(np.argmax((dist <= band).sum(axis=1)))]
            for _ in range(2):  # least squares on the inliers, then on the new circle's
                inl = np.abs(np.hypot(xy[:, 0] - c[0], xy[:, 1] - c[1]) - c[2]) <= band
                if inl.sum() < 3:
                    break
                c = np.array(fit_circle(xy[inl]))
                if not np.isfinite(c[2]):
                    break
            if not np.isfinite(c[2]) or not radius_range[0] <= c[2] <= radius_range[1]:
                continue
            res = np.hypot(xy[:, 0] - c[0], xy[:, 1] - c[1]) - c[2]
            inl = np.abs(res) <= band
            if inl.sum() < max(min_points, min_inliers * len(xy)):
                continue
            e = float(np.sqrt(np.mean(res[inl] ** 2)))
            ang = np.sort(np.arctan2(xy[inl, 1] - c[1], xy[inl, 0] - c[0]))
            gaps = np.diff(np.r_[ang, ang[0] + 2 * math.pi])
            if e > max_rms or 2 * math.pi - gaps.max() < min_arc:
                continue
            fitted[k] = True
            cx[k], cy[k], rad[k], rms[k] = c[0], c[1], c[2], e
    beyond_tips = np.where(fitted, cx - tip, np.nan)
    with np.errstate(invalid="ignore"):
        lean = np.where(beyond_tips > 0, np.arcsin(np.clip(beyond_tips / rad, 0.0, 1.0)), 0.0)
        chord = np.where(beyond_tips > 0, np.sqrt(np.maximum(rad ** 2 - beyond_tips ** 2, 0.0)), rad)
    lean, clearance = np.where(fitted, lean, np.nan), np.where(fitted, half - np.abs(cy) - chord, np.nan)
    return RoundFit(fitted, cx, cy, rad, rms, lean, clearance)

def _hand_runs(owner: np.ndarray) -> np.ndarray:
    """(R,) int: where each hand's run of points begins in ``owner`` ((P,) hand index of each
    point from :func:`gpd.neighbours.points_in_hand_box`, which returns them grouped by hand),
    for ``np.split`` or ``ufunc.reduceat``; ``owner[starts]`` are the hands that hold points."""
    return np.flatnonzero(np.r_[True, owner[1:] != owner[:-1]])


def panda_contact_depth(T_cloud_hand: np.ndarray, points: np.ndarray, max_opening: float = PANDA_MAX_OPENING,
                        band: float = 0.003) -> np.ndarray:
    """(M,) metres: how far inside the fingertips the Panda's pads would first meet what is
    between them, for each GPD hand pose ``T_cloud_hand`` (M, 4, 4).

    On each side of the closing region (:func:`panda_closing_region`) the would-be contacts are
    the ``points`` (N, 3, same frame, metres) within ``band`` metres of the extreme point along
    the closing direction: the object's widest section there, which a closing pad touches first.
    A side's depth is the fingertips' x minus the median approach coordinate (hand x) of its
    contacts; the hand's is the shallower side's (0 for a hand with no point between its
    fingers).

    A box between the pads is met along its whole side (depth about half the overlap). A ball
    whose widest section lies beyond the fingertips is met at the tips themselves (depth near 0):
    held on its near shoulder, it is squeezed out past the tips, and in the simulator such grasps
    slip (:data:`gpd.sim.planner_defaults.MIN_CONTACT_DEPTH`).
    """
    from ..neighbours import points_in_hand_box

    T = np.asarray(T_cloud_hand, dtype=np.float64).reshape(-1, 4, 4)
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    m = len(T)
    depth = np.zeros(m)
    if m == 0 or len(points) == 0:
        return depth
    lo, hi = panda_closing_region(max_opening)
    owner, _, p = points_in_hand_box(T, points, lo, hi)
    if not len(owner):
        return depth
    starts = _hand_runs(owner)
    for k, q in zip(owner[starts], np.split(p, starts[1:])):
        y = q[:, 1]
        shallow_x = max(np.median(q[y >= y.max() - band, 0]), np.median(q[y <= y.min() + band, 0]))
        depth[k] = hi[0] - shallow_x
    return depth


def panda_unseen(T_cloud_hand: np.ndarray, volume, pregrasp: float = 0.05) -> np.ndarray:
    """(M,) float in [0, 1]: for the open Panda at each GPD hand pose ``T_cloud_hand`` (M, 4, 4),
    the larger over its two fingers of the share of the finger's swept box (:func:`panda_finger_boxes`,
    on its way in from ``pregrasp`` metres back) that lies in ``volume``
    (:class:`gpd.encoding.unobserved.UnobservedVolume`, same frame): where a finger must pass
    through space no camera saw. From a single view, the finger that closes from behind an
    object goes down its unseen side, where the object may be wider than it looked."""
    from ..encoding.unobserved import unobserved_fraction

    fingers = panda_finger_boxes(pregrasp)
    return unobserved_fraction(volume, T_cloud_hand, fingers).max(axis=1)


def panda_face_unseen(T_cloud_hand: np.ndarray, volume, pregrasp: float = 0.05) -> np.ndarray:
    """(M,) float in [0, 1]: like :func:`panda_unseen`, over the fingers' inner faces
    (:func:`panda_finger_faces`) instead of their whole boxes, so that a sliver of unseen space
    right where a finger meets the object is not diluted by the rest of the finger."""
    from ..encoding.unobserved import unobserved_fraction

    return unobserved_fraction(volume, T_cloud_hand, panda_finger_faces(pregrasp)).max(axis=1)


def panda_gap_unseen(T_cloud_hand: np.ndarray, points: np.ndarray, volume, tip_length: float = 0.01,
                     margin: float = 0.003, front: float = 0.002, cells: int = 6,
                     max_opening: float = PANDA_MAX_OPENING) -> np.ndarray:
    """(M,) float in [0, 1]: for the open Panda at each GPD hand pose ``T_cloud_hand`` (M, 4, 4),
    the larger over its two fingers of the share of the finger's closing gap near the tips that
    lies in ``volume`` (:class:`gpd.encoding.unobserved.UnobservedVolume`, same frame): where the
    object may reach out towards a pad beyond what the cameras saw.

    A finger's gap is the box from ``margin`` metres outside the cloud's extreme on its side (the
    ``points``, (N, 3), same frame, metres, in :func:`panda_closing_region`; the hand's middle
    when none are on that side) to ``front`` metres in front of its open pad (where
    :func:`panda_finger_faces`' slab begins), over the last ``tip_length`` metres of the finger
    along the approach and its whole thickness; empty (share 0) when the cloud already reaches
    that far. Each gap is sampled by ``cells`` cells per axis, whatever its size, so the share
    is per gap. From a single view an object's far side is often wider than seen: in three of
    the YCB test piles' slips a pad met the object at its tip 7-9 mm further out than half the
    cloud's width, in space the inner-face slab does not cover (experiments/README.md, "Wide
    hands that meet the object near their tips"). Measured on the train objects (the selection
    study, 40 pile and 40 packed scenes), it did not separate the first tier's successes from
    its failures, so the planner does not use it; the study records it.
    """
    from ..neighbours import points_in_hand_box

    T = np.asarray(T_cloud_hand, dtype=np.float64).reshape(-1, 4, 4)
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    m = len(T)
    lo, hi = panda_closing_region(max_opening)
    extreme = np.zeros((m, 2))  # (+y side's largest y, -y side's smallest y) per hand; 0: nothing there
    if m and len(points):
        owner, _, p = points_in_hand_box(T, points, lo, hi)
        if len(owner):
            starts = _hand_runs(owner)
            extreme[owner[starts], 0] = np.maximum(np.maximum.reduceat(p[:, 1], starts), 0.0)
            extreme[owner[starts], 1] = np.minimum(np.minimum.reduceat(p[:, 1], starts), 0.0)
    pad = max_opening / 2 - front
    u = (np.arange(cells) + 0.5) / cells
    gu, gv, gw = (a.ravel() for a in np.meshgrid(u, u, u, indexing="ij"))  # unit cube cells (C,)
    x = hi[0] - tip_length + gu * tip_length
    z = lo[2] + gw * (hi[2] - lo[2])
    out = np.zeros(m)
    for side, sign in ((0, 1.0), (1, -1.0)):
        start = np.abs(extreme[:, side]) + margin  # (M,) distance from the hand's middle
        length = pad - start
        has = length > 0
        if not has.any():
            continue
        y = sign * (start[has, None] + gv[None] * length[has, None])  # (m, C)
        local = np.stack([np.broadcast_to(x, y.shape), y, np.broadcast_to(z, y.shape)], axis=-1)
        Th = T[has]
        world = np.einsum("mij,mcj->mci", Th[:, :3, :3], local) + Th[:, None, :3, 3]
        out[has] = np.maximum(out[has], volume.contains(world).mean(axis=1))
    return out


def panda_tip_height(T_cloud_hand: np.ndarray, table_plane: np.ndarray) -> np.ndarray:
    """(M,) metres: how high above ``table_plane`` (4,: unit normal up, offset; the frame of
    ``T_cloud_hand``) the lowest corner of the open Panda's fingertips is, for each GPD hand pose
    ``T_cloud_hand`` (M, 4, 4); negative below it. A hand pushed down onto an object lying flat
    has its tips a few millimetres over the table."""
    T = np.asarray(T_cloud_hand, dtype=np.float64).reshape(-1, 4, 4)
    n, d = np.asarray(table_plane, dtype=np.float64)[:3], float(table_plane[3])
    corners = np.array([[hi[0], y, z] for lo, hi in panda_finger_boxes() for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    world = np.einsum("mij,kj->mki", T[:, :3, :3], corners) + T[:, None, :3, 3]
    return (world @ n + d).min(axis=1)


def advanced(grasps, advance: np.ndarray):
    """``grasps`` (:class:`gpd.types.Grasps`) with each hand moved ``advance`` (M,) metres forward
    along its approach; everything else kept."""
    from dataclasses import replace

    T = np.array(grasps.T_cloud_hand, dtype=np.float64)
    T[:, :3, 3] += np.asarray(advance, dtype=np.float64)[:, None] * T[:, :3, 0]
    return replace(grasps, T_cloud_hand=T)


def finger_grip(points: np.ndarray, normals: np.ndarray, forces: np.ndarray, side: float, tips: float) -> dict:
    """One finger's grip on what it touches, from its contacts in GPD's hand frame (x approach, y
    closing): ``points`` (K, 3) on the finger, metres; ``normals`` (K, 3) unit, from the object
    towards the finger; ``forces`` (K,) their normal forces, newtons; ``side`` +1 for the finger
    on the hand's +y side, -1 for the other; ``tips`` the fingertips' x, metres.

    Returns a JSON-ready dict: ``contacts`` (K), ``force`` (N, the sum), ``tip_distance`` (metres
    from the fingertips back to the contacts, weighted by force; None without force) and
    ``lean`` (radians, None without force): the angle in the (approach, closing) plane between
    the closing direction and the resultant push of the object on the finger, positive when
    the object's surface there faces back towards the palm. The finger then pushes the object
    out past the tips: beyond the friction cone's half-angle (``atan`` of the contact's friction
    coefficient) nothing holds it there once the table no longer does. A box side held flat
    between the pads has a lean of 0; a ball held with its widest section beyond the tips,
    ``asin(h / r)`` for a tip ``h`` metres past its centre.
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    normals = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    forces = np.asarray(forces, dtype=np.float64).reshape(-1)
    total = float(forces.sum())
    out = {"contacts": int(len(forces)), "force": round(total, 3), "tip_distance": None, "lean": None}
    if total > 0:
        push = (forces[:, None] * normals).sum(axis=0)
        out["tip_distance"] = round(float(tips - (forces @ points[:, 0]) / total), 5)
        out["lean"] = round(float(math.atan2(-push[0], side * push[1])), 4)
    return out


def squeezed_out(grip: Sequence[dict], friction: float) -> bool:
    """True when a finger of ``grip`` (:meth:`PandaHand.grip`) leans on the object by more than
    the friction cone's half-angle ``atan(friction)`` (the pad's and the object's coefficients
    combined, as pybullet does: their product): that finger pushes it out past the tips."""
    limit = math.atan(float(friction))
    return any(f["lean"] is not None and f["lean"] > limit for f in grip)


class PandaHand:
    """The hand in ``world``, parked far away until :meth:`reset` puts it somewhere.

    Poses given to and returned by the methods are GPD hand poses ``T_world_hand`` (4, 4).
    """

    def __init__(self, world: SimWorld, params: PandaParams = PandaParams()):
        self.world, self.params = world, params
        pb, c = world.pb, world.client
        self.pb, self.client = pb, c
        d = panda_mesh_dir()
        hand = pb.createCollisionShape(pb.GEOM_MESH, fileName=os.path.join(d, "hand.obj"), physicsClientId=c)
        finger = os.path.join(d, "finger.obj")
        left = pb.createCollisionShape(pb.GEOM_MESH, fileName=finger, physicsClientId=c)
        right = pb.createCollisionShape(pb.GEOM_MESH, fileName=finger, physicsClientId=c,
                                        collisionFrameOrientation=pb.getQuaternionFromEuler([0.0, 0.0, math.pi]))
        self._park = [0.0, 0.0, 5.0]
        self.body = pb.createMultiBody(
            baseMass=params.hand_mass, baseCollisionShapeIndex=hand, basePosition=self._park,
            # the base's inertial frame is its link frame: pybullet's base pose is the inertial frame's
            linkMasses=[params.finger_mass] * 2, linkCollisionShapeIndices=[left, right],
            linkVisualShapeIndices=[-1, -1], linkPositions=[[0.0, 0.0, FINGER_JOINT_Z]] * 2,
            linkOrientations=[[0.0, 0.0, 0.0, 1.0]] * 2,
            linkInertialFramePositions=[[0.0, 0.01, 0.02], [0.0, -0.01, 0.02]],
            linkInertialFrameOrientations=[[0.0, 0.0, 0.0, 1.0]] * 2, linkParentIndices=[0, 0],
            linkJointTypes=[pb.JOINT_PRISMATIC] * 2, linkJointAxis=[[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]],
            physicsClientId=c)
        from .world import COLLISION_MARGIN

        for link in (-1, 0, 1):
            pb.changeDynamics(self.body, link, lateralFriction=params.finger_friction, spinningFriction=0.1,
                              collisionMargin=COLLISION_MARGIN, physicsClientId=c)
        for j in (0, 1):
            pb.changeDynamics(self.body, j, jointLowerLimit=0.0, jointUpperLimit=params.max_opening / 2,
                              physicsClientId=c)
        self.constraint = pb.createConstraint(self.body, -1, -1, -1, pb.JOINT_FIXED, [0, 0, 0], [0, 0, 0],
                                              self._park, physicsClientId=c)
        self.T_hand_panda = T_hand_panda()
        self._T_panda_hand = np.linalg.inv(self.T_hand_panda)
        #: where the last :meth:`move_linear` that stopped on a contact touched
        #: (:meth:`_contact_points`); empty when it was not stopped
        self.stop_contacts: list[tuple[int, int, np.ndarray]] = []

    # -- state --------------------------------------------------------------------------------
    def _panda(self, T_world_hand: np.ndarray) -> tuple[list, list]:
        T = np.asarray(T_world_hand, dtype=np.float64) @ self.T_hand_panda
        return T[:3, 3].tolist(), quaternion_xyzw(T[:3, :3])

    def pose(self) -> np.ndarray:
        """The hand's ``T_world_hand`` now (GPD hand frame)."""
        p, q = self.pb.getBasePositionAndOrientation(self.body, physicsClientId=self.client)
        return pose_matrix(p, q) @ self._T_panda_hand

    def opening(self) -> float:
        """Distance between the fingers now, metres."""
        s = self.pb.getJointStates(self.body, [0, 1], physicsClientId=self.client)
        return float(s[0][0] + s[1][0])

    def _hold(self, T_world_hand: np.ndarray) -> None:
        pos, orn = self._panda(T_world_hand)
        self.pb.changeConstraint(self.constraint, jointChildPivot=pos, jointChildFrameOrientation=orn,
                                 maxForce=self.params.hold_force, physicsClientId=self.client)

    def _fingers(self, opening: float) -> None:
        q = float(np.clip(opening, 0.0, self.params.max_opening)) / 2
        self.pb.setJointMotorControlArray(self.body, [0, 1], self.pb.POSITION_CONTROL, targetPositions=[q, q],
                                          forces=[self.params.finger_force] * 2,
                                          physicsClientId=self.client)
        for j in (0, 1):
            self.pb.changeDynamics(self.body, j, maxJointVelocity=self.params.finger_speed,
                                   physicsClientId=self.client)

    def reset(self, T_world_hand: np.ndarray, opening: float | None = None) -> None:
        """Teleport the hand to ``T_world_hand`` with the fingers at ``opening`` metres (default
        fully open), at rest, and hold it there."""
        opening = self.params.max_opening if opening is None else float(opening)
        pos, orn = self._panda(T_world_hand)
        pb, c = self.pb, self.client
        pb.resetBasePositionAndOrientation(self.body, pos, orn, physicsClientId=c)
        pb.resetBaseVelocity(self.body, [0, 0, 0], [0, 0, 0], physicsClientId=c)
        for j in (0, 1):
            pb.resetJointState(self.body, j, opening / 2, 0.0, physicsClientId=c)
        self._hold(T_world_hand)
        self._fingers(opening)

    def park(self) -> None:
        """Move the hand far from everything (5 m up), open."""
        T = np.eye(4)
        T[:3, 3] = self._park
        self.reset(T)

    def touching(self, max_distance: float = 0.0) -> list[int]:
        """Bodies (not the hand) within ``max_distance`` metres of the hand or penetrating it now."""
        out = []
        for b in self.world.body_ids():
            if self.pb.getClosestPoints(self.body, b, float(max_distance), physicsClientId=self.client):
                out.append(b)
        return out

    def finger_contacts(self) -> list[int]:
        """Bodies touching either finger now (from the last step's contact points)."""
        out = set()
        for link in (0, 1):
            for cp in self.pb.getContactPoints(bodyA=self.body, linkIndexA=link, physicsClientId=self.client):
                out.add(int(cp[2]))
        out.discard(self.body)
        return sorted(out)

    def contacts(self) -> list[int]:
        """Bodies touching any part of the hand now (from the last step's contact points)."""
        out = {int(cp[2]) for cp in self.pb.getContactPoints(bodyA=self.body, physicsClientId=self.client)}
        out.discard(self.body)
        return sorted(out)

    # -- motion -------------------------------------------------------------------------------
    def move_linear(self, T_world_target: np.ndarray, abort_on_contact: bool = False) -> tuple[bool, list[int]]:
        """Move the hand in a straight line (position; orientation held at the target's) to
        ``T_world_target``, ``eef_step`` metres per waypoint at ``speed`` m/s.

        Returns ``(reached, touched)``: False when stopped by a contact (``abort_on_contact``),
        and the bodies the hand touched on the way. Where it was stopped is in
        :attr:`stop_contacts`.
        """
        p = self.params
        start = self.pose()
        target = np.asarray(T_world_target, dtype=np.float64)
        dist = float(np.linalg.norm(target[:3, 3] - start[:3, 3]))
        n = max(1, int(math.ceil(dist / p.eef_step)))
        steps_per = max(1, int(round(p.eef_step / p.speed / self.world.time_step)))
        touched: set[int] = set()
        self.stop_contacts = []
        for i in range(1, n + 1):
            T = target.copy()
            T[:3, 3] = start[:3, 3] + (target[:3, 3] - start[:3, 3]) * (i / n)
            self._hold(T)
            for _ in range(steps_per):
                self.world.step()
                now = self.contacts()
                touched.update(now)
                if abort_on_contact and now:
                    self.stop_contacts = self._contact_points()
                    return False, sorted(touched)
        return True, sorted(touched)

    def _contact_points(self) -> list[tuple[int, int, np.ndarray]]:
        """The hand's contact points now: (link: -1 palm, 0 the +y finger, 1 the -y finger; the
        other body; the point on the other body (3,), world frame, metres)."""
        return [(int(cp[3]), int(cp[2]), np.array(cp[6], dtype=np.float64))
                for cp in self.pb.getContactPoints(bodyA=self.body, physicsClientId=self.client) if cp[2] != self.body]

    def close(self) -> float:
        """Close the fingers for ``close_time`` seconds (holding the hand still); the opening after."""
        self._fingers(0.0)
        self.world.step(int(round(self.params.close_time / self.world.time_step)))
        return self.opening()

    def grip(self) -> list[dict]:
        """How each finger presses on the objects now (from the last step's contact points; it
        changes nothing), the +y finger (link 0) first, as :func:`finger_grip` summarises it."""
        tips = FINGER_LENGTH + FINGER_JOINT_Z - PALM_Z
        T_hand_world = np.linalg.inv(self.pose())
        R, t = T_hand_world[:3, :3], T_hand_world[:3, 3]
        out = []
        for link, side in ((0, 1.0), (1, -1.0)):
            points, normals, forces = [], [], []
            for cp in self.pb.getContactPoints(bodyA=self.body, linkIndexA=link, physicsClientId=self.client):
                if self.world.object_by_body(int(cp[2])) is None:
                    continue  # the table and the walls are not held
                points.append(R @ np.asarray(cp[5], dtype=np.float64) + t)
                normals.append(R @ np.asarray(cp[7], dtype=np.float64))
                forces.append(float(cp[9]))
            out.append(finger_grip(np.reshape(points, (-1, 3)), np.reshape(normals, (-1, 3)), np.asarray(forces), side, tips))
        return out


__all__ = ["advanced", "panda_lever", "clip_triangles_to_box", "panda_target_extent", "FINGER_JOINT_Z", "finger_grip", "squeezed_out", "panda_contact_depth", "FINGER_LENGTH", "PALM_Z", "panda_advance", "panda_axis_slide", "panda_closing_region", "panda_grip", "PANDA_MAX_OPENING", "PandaHand", "panda_boxes", "panda_face_unseen", "panda_finger_boxes", "panda_gap_unseen", "panda_finger_faces", "panda_mirror_span", "panda_round_fit", "fit_circle", "circles_through", "RoundFit", "panda_palm_boxes", "panda_collision_free", "panda_tip_height", "PandaParams", "T_hand_panda", "panda_mesh_dir", "panda_unseen"]
