"""What the clutter planner measures on each hand before selection: the per-hand arrays of one
observation (:class:`FeasibleHands`, with the tests the selection tiers ask of them) and the geometric
tests on hands, a cloud and the scene's obstacles that build them (the table, the closing tilt, an
obstacle between the fingers, the tray's rim, the unobserved volume, the view's hidden side).
Arrays are in the cloud's frame (the world frame in the benchmark), metres."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..config import Config
from ..roi import RegionOfInterest
from ..types import Cloud, Grasps
from .planner_defaults import FAR_CLEARANCE, RIM_CLEARANCE, TABLE_CLEARANCE


#: The counted stages of :attr:`FeasibleHands.funnel`, in order (each at most the one before).
FUNNEL_STAGES = ("candidates", "clear_of_obstacles", "width", "approach", "score", "panda_free", "shape_limits")


def up_direction(config: Config) -> np.ndarray:
    """(3,) the config's selection ``up_direction`` (world +z when it has none), as float64."""
    up = config.selection.up_direction
    return np.asarray((0.0, 0.0, 1.0) if up is None else up, dtype=np.float64)


def above_table(points: np.ndarray, table_plane: np.ndarray | None, clearance: float = TABLE_CLEARANCE) -> np.ndarray:
    """(N,) bool: the ``points`` (N, 3, metres) more than ``clearance`` metres above
    ``table_plane`` (4,: unit normal up, offset), all of them when it is None."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if table_plane is None:
        return np.ones(len(points), dtype=bool)
    return points @ table_plane[:3] + table_plane[3] > clearance


def closing_tilt(T_cloud_hand: np.ndarray, table_plane: np.ndarray | None) -> np.ndarray:
    """(M,) radians in [0, pi/2]: how far the closing direction (the hand's +y, :mod:`gpd.types`)
    of each hand ``T_cloud_hand`` (M, 4, 4) leans out of the table plane (4,: normal up, any
    length, and offset; the frame of the hands), or out of the frame's xy plane without one.
    0: the fingers close level; pi/2: one finger above the other."""
    T = np.asarray(T_cloud_hand, dtype=np.float64).reshape(-1, 4, 4)
    up = np.array([0.0, 0.0, 1.0]) if table_plane is None else np.asarray(table_plane, dtype=np.float64)[:3]
    up = up / np.linalg.norm(up)
    return np.arcsin(np.clip(np.abs(T[:, :3, 1] @ up), 0.0, 1.0))


@dataclass(frozen=True, eq=False)
class FeasibleHands:
    """What :meth:`~gpd.sim.planners.GpdPlanner.feasible` found in one observation, before selection.

    grasps: the scored hands the Panda can reach (world frame), fitted to it.
    overlap: (M,) metres the Panda's fingers overlap the object along the approach
        (:func:`gpd.sim.hand.panda_grip`).
    unseen: (M,) the larger share of a finger's way in that no camera saw
        (:func:`gpd.sim.hand.panda_unseen`; zeros when the planner has no ``max_unseen``).
    face_unseen: (M,) the same over the fingers' inner faces (:func:`gpd.sim.hand.panda_face_unseen`;
        None, read as zeros, when the planner has no ``max_face_unseen``).
    contact_depth: (M,) metres inside the fingertips where the pads would first meet the object
        (:func:`gpd.sim.hand.panda_contact_depth`; None when the planner has no
        ``min_contact_depth``, which then sets no limit).
    cloud: the preprocessed cloud (world frame); table_plane: the fitted plane (4,) or None.
    span: (M,) metres, the extent along the closing direction of the points between the Panda's
        fingers at the fitted pose (:func:`gpd.sim.hand.panda_grip`), against ``grasps.width``
        measured where the hand was scored; None when not measured (read as the width).
    tip_height: (M,) metres, how high over the table plane the fingertips' lowest corner is
        (:func:`gpd.sim.hand.panda_tip_height`); None without a table plane or a floor tier
        (then no hand is on the floor).
    images: (M, C, S, S) uint8, the image each hand was scored on (at the detector's pose, before
        the Panda's push and centring), with ``feasible(keep_images=True)``; None otherwise.
    slide: (M,) metres each hand was slid along its hand axis to clear the Panda check
        (``feasible(slide=...)``, :func:`gpd.sim.hand.panda_axis_slide`); None without slides.
    fit: (M,) the fit model's probability that each hand's target stays clear of the open pads
        (:attr:`~gpd.sim.planners.GpdPlanner.fit_scorer`, on the hand's scored image); None without a fit model.
    config: the config used (this observation's workspace; for ``strategy="random"`` no ranking).
    candidates: how many candidates the search found.
    funnel: where the candidates went (:data:`FUNNEL_STAGES`, counts over all of them whether or
        not ``feasible`` pruned): how many were found (``candidates``), had no known obstacle
        between the fingers (``clear_of_obstacles``), then passed selection's width test
        (``width``), then its approach cone (``approach``), then the score floor (``score``), and
        how many of those the Panda could reach collision-free once fitted (``panda_free``), and
        how many of those the limits on the cloud between the fingers kept (``shape_limits``: the
        pad tilt, on by default, and the optional mirror span, view allowance, circle fit, span
        floor and fit model; the hands the selection tiers then choose from); ``best_score``, the highest score
        among the hands within the width and approach limits (None when there were none). So an
        empty plan tells whether the search, the limits, the classifier, the Panda's fit or the
        shape limits left nothing.
    """

    grasps: Grasps
    overlap: np.ndarray
    unseen: np.ndarray
    cloud: Cloud
    table_plane: np.ndarray | None
    config: Config
    candidates: int
    face_unseen: np.ndarray | None = None
    contact_depth: np.ndarray | None = None
    span: np.ndarray | None = None
    tip_height: np.ndarray | None = None
    images: np.ndarray | None = None
    funnel: dict | None = None
    slide: np.ndarray | None = None
    fit: np.ndarray | None = None

    def seen(self, max_unseen: float | None, max_face_unseen: float | None) -> np.ndarray:
        """(M,) bool: the hands whose fingers' way in is at most ``max_unseen`` unobserved and
        whose inner faces' at most ``max_face_unseen`` (None: no limit)."""
        ok = self.unseen <= (np.inf if max_unseen is None else max_unseen)
        if self.face_unseen is not None and max_face_unseen is not None:
            ok &= self.face_unseen <= max_face_unseen
        return ok

    def rows(self, grasps: Grasps) -> np.ndarray:
        """(K,) int: the index in ``self.grasps`` of each hand of ``grasps`` (a subset of them,
        as selection returns it), matched by pose."""
        if not len(grasps):
            return np.zeros(0, dtype=np.int64)
        gap = np.abs(self.grasps.T_cloud_hand[None] - grasps.T_cloud_hand[:, None]).sum(axis=(2, 3))
        return np.argmin(gap, axis=1).astype(np.int64)

    def merged(self, other: "FeasibleHands") -> "FeasibleHands":
        """These hands and ``other``'s (a later search on the same observation) in one batch,
        with this search's cloud, table plane and config; the candidates counted over both. A
        share or depth that only one of them has is dropped (None)."""
        def both(a, b):
            return None if a is None or b is None else np.concatenate([a, b])

        funnel = None
        if self.funnel is not None and other.funnel is not None:
            funnel = {k: self.funnel[k] + other.funnel[k] for k in FUNNEL_STAGES}
            best = [b for b in (self.funnel["best_score"], other.funnel["best_score"]) if b is not None]
            funnel["best_score"] = max(best) if best else None
        return FeasibleHands(Grasps.concatenate([self.grasps, other.grasps]), np.concatenate([self.overlap, other.overlap]),
                             np.concatenate([self.unseen, other.unseen]), self.cloud, self.table_plane, self.config,
                             self.candidates + other.candidates, both(self.face_unseen, other.face_unseen),
                             both(self.contact_depth, other.contact_depth), both(self.span, other.span),
                             both(self.tip_height, other.tip_height), both(self.images, other.images), funnel,
                             both(self.slide, other.slide), both(self.fit, other.fit))

    def subset(self, keep: np.ndarray) -> "FeasibleHands":
        """These hands cut to those where ``keep`` ((M,) bool or indices) holds, every per-hand
        array with them; the cloud, table plane, config, candidate count and funnel as they are."""
        def cut(a):
            return None if a is None else a[keep]

        return dataclasses.replace(self, grasps=self.grasps[keep], overlap=self.overlap[keep], unseen=self.unseen[keep],
                                   face_unseen=cut(self.face_unseen), contact_depth=cut(self.contact_depth),
                                   span=cut(self.span), tip_height=cut(self.tip_height), images=cut(self.images),
                                   slide=cut(self.slide), fit=cut(self.fit))

    def on_floor(self, max_tip_height: float) -> np.ndarray:
        """(M,) bool: the hands whose fingertips reach within ``max_tip_height`` metres of the
        table plane (none without tip heights)."""
        if self.tip_height is None:
            return np.zeros(len(self.overlap), dtype=bool)
        return self.tip_height <= max_tip_height

    def held_by_pads(self, min_contact_depth: float | None) -> np.ndarray:
        """(M,) bool: the hands whose pads would first meet the object at least
        ``min_contact_depth`` metres inside the fingertips (None, or no depths: all)."""
        if self.contact_depth is None or min_contact_depth is None:
            return np.ones(len(self.overlap), dtype=bool)
        return self.contact_depth >= min_contact_depth

    def level(self, max_tilt: float | None) -> np.ndarray:
        """(M,) bool: the hands whose closing direction leans at most ``max_tilt`` radians out of
        the table plane (:func:`closing_tilt`; None: all)."""
        if max_tilt is None:
            return np.ones(len(self.overlap), dtype=bool)
        return closing_tilt(self.grasps.T_cloud_hand, self.table_plane) <= max_tilt

    def fitting(self, min_fit: float | None) -> np.ndarray:
        """(M,) bool: the hands the fit model gives at least ``min_fit`` chance that their target
        stays clear of the open pads (None, or no fit model: all)."""
        if self.fit is None or min_fit is None:
            return np.ones(len(self.overlap), dtype=bool)
        return self.fit >= min_fit

    def lever(self, rows=None) -> np.ndarray:
        """(M,) metres, or one per index of ``rows``: each hand's lever (:func:`gpd.sim.hand.panda_lever`
        on the points over the table plane, gravity along the config's ``up_direction`` reversed)."""
        from .hand import panda_lever

        above = self.cloud.points[above_table(self.cloud.points, self.table_plane)]
        T = self.grasps.T_cloud_hand if rows is None else self.grasps.T_cloud_hand[rows]
        return panda_lever(T, above, -up_direction(self.config))

    def short_lever(self, max_lever: float | None) -> np.ndarray:
        """(M,) bool: the hands whose :meth:`lever` is at most ``max_lever`` metres (None: all)."""
        if max_lever is None:
            return np.ones(len(self.overlap), dtype=bool)
        return self.lever() <= max_lever

    def fits_as_scored(self, max_extra_span: float | None) -> np.ndarray:
        """(M,) bool: the hands whose fingers, at the fitted pose, close on at most
        ``max_extra_span`` metres more than the width they were scored on (None, or no spans:
        all)."""
        if self.span is None or max_extra_span is None:
            return np.ones(len(self.overlap), dtype=bool)
        return self.span <= self.grasps.width + max_extra_span


def obstacle_between_fingers(T_cloud_hand: np.ndarray, obstacles, hand, spacing: float = 0.004) -> np.ndarray:
    """(M,) bool: whether the closing region of each hand (M, 4, 4; ``hand`` a
    :class:`~gpd.types.HandGeometry`) holds a point of an obstacle's surface (meshes, same frame),
    the surfaces sampled on a deterministic grid of about ``spacing`` metres
    (:func:`gpd.sampling.collision.points_in_boxes` with the closing region as the only box)."""
    from ..sampling.collision import points_in_boxes

    return points_in_boxes(T_cloud_hand, _obstacle_surface(obstacles, spacing), [hand.closing_region()])


def _obstacle_surface(obstacles, spacing: float) -> np.ndarray:
    """(K, 3) points on the surfaces of all ``obstacles`` (meshes), :func:`_surface_grid` of each."""
    return np.concatenate([_surface_grid(m, spacing) for m in obstacles]) if len(obstacles) else np.zeros((0, 3))


def _surface_grid(mesh, spacing: float) -> np.ndarray:
    """Points on the triangles of ``mesh`` (vertices, faces), a barycentric grid per triangle with
    edges at most ``spacing`` metres apart: deterministic, no random draw."""
    v = np.asarray(mesh.vertices, dtype=np.float64)
    out = []
    for a, b, c in v[np.asarray(mesh.faces)]:
        n = max(1, int(np.ceil(max(np.linalg.norm(b - a), np.linalg.norm(c - a), np.linalg.norm(c - b)) / spacing)))
        i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
        keep = i + j <= n
        u, w = i[keep] / n, j[keep] / n
        out.append(a + u[:, None] * (b - a) + w[:, None] * (c - a))
    return np.concatenate(out) if out else np.zeros((0, 3))


def rim_region(points: np.ndarray, workspace, rim: float, obstacles=(), clearance: float = RIM_CLEARANCE,
               spacing: float = 0.004, radius: float = 0.003) -> RegionOfInterest:
    """Where the planner with ``rim`` draws samples: the ``workspace`` box (xmin, xmax, ymin,
    ymax, zmin, zmax, metres) grown by ``rim`` metres on its four sides, and there only within
    ``radius`` of the ``points`` (N, 3, the observed cloud, same frame) that lie more than
    ``clearance`` metres from every obstacle's surface (meshes; sampled on a grid of about
    ``spacing`` metres, :func:`_surface_grid`), so that none is drawn on a tray's walls; and,
    outside the workspace's own square, only among the points more than ``clearance`` over the
    obstacles' top, so that none is drawn on the table round a tray, only on what leans over
    its rim. With no obstacles (or none with faces), the grown box alone."""
    x0, x1, y0, y1, z0, z1 = (float(v) for v in workspace)
    box = (x0 - rim, x1 + rim, y0 - rim, y1 + rim, z0, z1)
    surface = _obstacle_surface(obstacles, spacing)
    if not len(surface):
        return RegionOfInterest.from_box(box)
    from scipy.spatial import cKDTree

    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    pts = pts[RegionOfInterest.from_box(np.array(box) + radius * np.array([-1, 1, -1, 1, -1, 1])).contains(pts)]
    inside = RegionOfInterest.from_box((x0, x1, y0, y1, -np.inf, np.inf)).contains(pts)  # the workspace's square
    pts = pts[inside | (pts[:, 2] > surface[:, 2].max() + clearance)]
    # Bounded: a point with no surface point within the clearance gets inf at once, where an
    # unbounded nearest-neighbour search from far off the walls visits much of the tree.
    gap, _ = cKDTree(surface).query(pts, k=1, distance_upper_bound=clearance * (1 + 1e-9) + 1e-12)
    return RegionOfInterest(box=box, seeds=pts[gap > clearance], radius=radius)


def workspace_unobserved(cloud: Cloud, workspace, margin: float = 0.05, voxel: float = 0.003, length: float = 0.10):
    """The unobserved volume (:func:`gpd.encoding.unobserved.unobserved_volume`: behind what the
    cameras saw, ``length`` metres deep, ``voxel`` metres cells) over ``workspace`` (xmin, xmax,
    ymin, ymax, zmin, zmax, the cloud's frame) grown by ``margin`` metres: where a hand's fingers
    can go on their way to a grasp."""
    from ..encoding.unobserved import unobserved_volume

    ws = np.asarray(workspace, dtype=np.float64)
    return unobserved_volume(cloud, ws[0::2] - margin, ws[1::2] + margin, length, voxel)


def view_cosine(T_cloud_hand: np.ndarray, camera: np.ndarray, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """(M,) in [0, 1]: for each hand ``T_cloud_hand`` (M, 4, 4), the absolute cosine between its
    closing direction (hand y) and the ray from ``camera`` (3,) to its base, both projected on
    the plane normal to ``up`` (3,; all in the cloud frame): 1 when the hand closes along what the
    camera looks at, its far finger going down the side the camera cannot see; 0 when it closes
    across the view, both fingers beside silhouettes. 0 where either projection vanishes."""
    T = np.asarray(T_cloud_hand, dtype=np.float64).reshape(-1, 4, 4)
    up = np.asarray(up, dtype=np.float64).reshape(3)
    up = up / np.linalg.norm(up)

    def level(v):
        v = v - (v @ up)[:, None] * up[None]
        n = np.linalg.norm(v, axis=1, keepdims=True)
        return np.where(n > 1e-9, v / np.maximum(n, 1e-12), 0.0)

    ray = level(T[:, :3, 3] - np.asarray(camera, dtype=np.float64).reshape(1, 3))
    return np.abs(np.einsum("ij,ij->i", level(T[:, :3, 1]), ray))


def fits_the_view(T_cloud_hand: np.ndarray, span: np.ndarray, camera: np.ndarray, hidden_width: float,
                  max_width: float, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """(M,) bool: the hands ``T_cloud_hand`` (M, 4, 4) whose ``span`` (M,), metres, between the
    fingers on the cloud plus ``hidden_width`` metres times their :func:`view_cosine` from
    ``camera`` (3,) about ``up`` is at most ``max_width`` metres (:class:`~gpd.sim.planners.GpdPlanner`
    ``hidden_width``)."""
    span = np.asarray(span, dtype=np.float64).reshape(-1)
    return span + float(hidden_width) * view_cosine(T_cloud_hand, camera, up) <= float(max_width)


def far_slide(T_cloud_hand: np.ndarray, points: np.ndarray, camera: np.ndarray, far_shift: float,
              clearance: float = FAR_CLEARANCE) -> np.ndarray:
    """(M,) metres along each hand's closing direction (hand +y) that moves centred Panda hands
    ``T_cloud_hand`` (M, 4, 4) towards the side a camera at ``camera`` (3,) did not see:
    ``far_shift`` times the cosine between the closing direction and the camera's ray to the
    hand, at most half the room the Panda's opening leaves beside the ``points`` (N, 3, cloud
    frame) between its fingers, less ``clearance`` (never below 0)."""
    from .hand import PANDA_MAX_OPENING, panda_grip

    T = np.asarray(T_cloud_hand, dtype=np.float64).reshape(-1, 4, 4)
    if not len(T):
        return np.zeros(0)
    ray = T[:, :3, 3] - np.asarray(camera, dtype=np.float64).reshape(1, 3)
    ray /= np.maximum(np.linalg.norm(ray, axis=1, keepdims=True), 1e-12)
    cos = np.einsum("ij,ij->i", T[:, :3, 1], ray)
    _, _, _, _, span = panda_grip(T, points)
    room = np.maximum(0.0, (PANDA_MAX_OPENING - span) / 2 - clearance)
    return np.sign(cos) * np.minimum(far_shift * np.abs(cos), room)


__all__ = ["FUNNEL_STAGES", "above_table", "closing_tilt", "FeasibleHands", "obstacle_between_fingers", "rim_region", "workspace_unobserved", "view_cosine", "fits_the_view", "far_slide", "up_direction"]
