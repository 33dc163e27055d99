"""Is the hand body (two fingers and the palm) in collision?

Two implementations of the same question, tested to agree:

* :func:`points_in_hand`: vectorised numpy points-in-boxes (:func:`points_in_boxes`), the fast
  path for clouds;
* :class:`FclHandChecker`: python-fcl, the hand boxes against the cloud (tiny spheres in a dynamic
  AABB tree) and against obstacle meshes (BVH models: a bin, a table).

Boxes are :meth:`HandGeometry.boxes`, closed, in the hand frame (module doc of :mod:`gpd.types`).
"""
from __future__ import annotations

from typing import Sequence

import numpy as np
from scipy.spatial import cKDTree

from ..transforms import invert
from ..types import HandGeometry


def hand_bounding_radius(hand: HandGeometry) -> float:
    """Radius (metres) of a sphere about the hand base centre that holds the whole hand body."""
    corners = np.array([b for box in hand.boxes().values() for b in box])
    return float(np.max(np.linalg.norm(np.abs(corners).max(axis=0))))


def hand_local_points(T_cloud_hand: np.ndarray, points: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                      tree: cKDTree | None = None):
    """For each hand ``T_cloud_hand`` (M, 4, 4) with points near the hand-frame box ``[lo, hi]``,
    yield ``(m, p)``: its index and those of ``points`` (N, 3, cloud frame, metres) within the
    box's bounding sphere, in the hand frame (K, 3). One KD-tree query for all hands (``tree``
    built on ``points`` when not given); only those points are transformed."""
    T = np.asarray(T_cloud_hand, dtype=np.float64).reshape(-1, 4, 4)
    if len(T) == 0 or len(points) == 0:
        return
    tree = tree or cKDTree(points)
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    centre = (lo + hi) / 2  # its half diagonal reaches every corner
    near = tree.query_ball_point(T[:, :3, 3] + T[:, :3, :3] @ centre, float(np.linalg.norm(hi - centre)) + 1e-9,
                                 workers=-1)
    T_hand_cloud = invert(T)
    for m, idx in enumerate(near):
        if idx:
            yield m, points[idx] @ T_hand_cloud[m, :3, :3].T + T_hand_cloud[m, :3, 3]


def _bounds(boxes) -> tuple[np.ndarray, np.ndarray]:
    return (np.min([np.asarray(lo, dtype=np.float64) for lo, _ in boxes], axis=0),
            np.max([np.asarray(hi, dtype=np.float64) for _, hi in boxes], axis=0))


def points_in_boxes(T_cloud_hand: np.ndarray, points: np.ndarray, boxes: Sequence[tuple[np.ndarray, np.ndarray]],
                    tree: cKDTree | None = None) -> np.ndarray:
    """(M,) bool: whether any of ``points`` (N, 3, cloud frame, metres) lies in one of ``boxes``
    (closed, ``(min (3,), max (3,))`` in the hand frame) of each hand ``T_cloud_hand`` (M, 4, 4).
    Only the points within the boxes' bounding sphere are transformed (:func:`hand_local_points`)."""
    T = np.asarray(T_cloud_hand, dtype=np.float64).reshape(-1, 4, 4)
    out = np.zeros(len(T), dtype=bool)
    if not len(boxes):
        return out
    for m, p in hand_local_points(T, points, *_bounds(boxes), tree):
        out[m] = any(np.any(np.all((p >= lo) & (p <= hi), axis=1)) for lo, hi in boxes)
    return out


def free_advance(T_cloud_hand: np.ndarray, points: np.ndarray, boxes: Sequence[tuple[np.ndarray, np.ndarray]],
                 max_advance: float, tree: cKDTree | None = None) -> np.ndarray:
    """(M,) metres: how far each hand ``T_cloud_hand`` (M, 4, 4) can move forward along its
    approach (hand +x) before one of ``boxes`` (``(min (3,), max (3,))``, hand frame) touches one of
    ``points`` (N, 3, cloud frame, metres), at most ``max_advance``. A box sweeps
    ``[min_x, max_x + a]`` moving by ``a``, so a point in a box's y-z footprint limits the advance
    to its x minus the box's ``max_x``; one already inside a box allows none (0)."""
    T = np.asarray(T_cloud_hand, dtype=np.float64).reshape(-1, 4, 4)
    out = np.full(len(T), max(0.0, float(max_advance)))
    if not len(boxes) or max_advance <= 0:
        return out
    lo_all, hi_all = _bounds(boxes)
    hi_all[0] += max_advance  # the swept boxes
    for m, p in hand_local_points(T, points, lo_all, hi_all, tree):
        for lo, hi in boxes:
            lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
            foot = np.all((p[:, 1:] >= lo[1:]) & (p[:, 1:] <= hi[1:]), axis=1) & (p[:, 0] >= lo[0])
            if foot.any():
                out[m] = min(out[m], max(0.0, float(np.min(p[foot, 0] - hi[0]))))
    return out


def points_in_hand(T_cloud_hand: np.ndarray, points: np.ndarray, hand: HandGeometry,
                   tree: cKDTree | None = None, margin: float = 0.0) -> np.ndarray:
    """(M,) bool: whether any of ``points`` (N, 3, cloud frame, metres) lies inside a finger or the
    palm of each hand ``T_cloud_hand`` (M, 4, 4), the boxes grown by ``margin`` metres."""
    boxes = [(lo - margin, hi + margin) for lo, hi in hand.boxes().values()]
    return points_in_boxes(T_cloud_hand, points, boxes, tree)


def _fcl_transform(T: np.ndarray):
    import fcl

    return fcl.Transform(np.asarray(T[:3, :3], dtype=np.float64), np.asarray(T[:3, 3], dtype=np.float64))


class FclHandChecker:
    """python-fcl collision checks of the hand body.

    Args:
        hand: the hand geometry; its three boxes are the collision body.
        points: (N, 3) cloud points, metres, each a sphere of ``point_radius`` metres; or None.
        meshes: obstacle meshes (objects with ``vertices`` (V,3) and ``faces`` (F,3), e.g.
            trimesh), in the cloud frame.
    """

    def __init__(self, hand: HandGeometry, points: np.ndarray | None = None,
                 meshes: Sequence = (), point_radius: float = 1e-5):
        import fcl

        self._fcl = fcl
        self.hand = hand
        self._box_shapes = []
        for lo, hi in hand.boxes().values():
            centre = (lo + hi) / 2
            self._box_shapes.append((fcl.Box(*(hi - lo)), centre))
        self._managers = []
        self._objects = []  # the managers do not own their objects: keep them alive here
        if points is not None and len(points):
            sphere = fcl.Sphere(point_radius)
            objs = [fcl.CollisionObject(sphere, fcl.Transform(np.asarray(p, dtype=np.float64)))
                    for p in np.asarray(points, dtype=np.float64)]
            self._managers.append(self._manager(objs))
        for mesh in meshes:
            bvh = fcl.BVHModel()
            v = np.asarray(mesh.vertices, dtype=np.float64)
            f = np.asarray(mesh.faces, dtype=np.int32)
            bvh.beginModel(len(v), len(f))
            bvh.addSubModel(v, f)
            bvh.endModel()
            self._managers.append(self._manager([fcl.CollisionObject(bvh, fcl.Transform())]))

    def _manager(self, objs):
        manager = self._fcl.DynamicAABBTreeCollisionManager()
        manager.registerObjects(objs)
        manager.setup()
        self._objects.append(objs)
        return manager

    def in_collision(self, T_cloud_hand: np.ndarray) -> np.ndarray:
        """(M,) bool for hands ``T_cloud_hand`` (M, 4, 4): any box touches a point or a mesh."""
        fcl = self._fcl
        T = np.asarray(T_cloud_hand, dtype=np.float64).reshape(-1, 4, 4)
        out = np.zeros(len(T), dtype=bool)
        for m in range(len(T)):
            for shape, centre in self._box_shapes:
                T_box = T[m].copy()
                T_box[:3, 3] = T[m, :3, :3] @ centre + T[m, :3, 3]
                obj = fcl.CollisionObject(shape, _fcl_transform(T_box))
                for manager in self._managers:
                    data = fcl.CollisionData(request=fcl.CollisionRequest())
                    manager.collide(obj, data, fcl.defaultCollisionCallback)
                    if data.result.is_collision:
                        out[m] = True
                        break
                if out[m]:
                    break
        return out
