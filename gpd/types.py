"""The data that flows between the stages: clouds, the gripper and batches of hands.

The hand frame (written down here once; every module refers to this docstring)
-------------------------------------------------------------------------------
GPD's convention. A hand pose ``T_cloud_hand`` (4x4, float64) maps hand coordinates to cloud
coordinates, ``p_cloud = T_cloud_hand @ p_hand``. Its rotation columns are

* column 0, **approach**: the direction the hand moves in to grasp, from the palm towards the
  fingertips (into the object);
* column 1, **binormal**: the closing direction, along which the two fingers move;
* column 2, **axis**: the hand axis, ``approach x binormal``, along the fingers' height.

Its translation is the **centre of the hand base**: the point between the two finger roots, on the
palm face. The fingertips are at ``position + hand_depth * approach``; the fingers sit at
``position +/- (outer_diameter - finger_width) / 2 * binormal``.

::

          binormal (closing) ^
                             |
       +----------------+    |   +==========+  right finger   (y in [OD/2 - fw, OD/2])
       |                |    |
       |   palm         | base centre  ------------------->  approach (x)
       |  (palm_depth)  |    |        closing region
       +----------------+    |   +==========+  left finger    (y in [-OD/2, -OD/2 + fw])
                             |   <-- hand_depth -->
              axis (z) points out of the page; fingers are hand_height tall along it.

The other common convention ("z = approach", used by VGN, 6-DOF GraspNet, Contact-GraspNet):
columns ``[x, y, z] = [binormal x approach, binormal, approach]``; see :func:`gpd_to_z_approach`.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np

from .transforms import transform_points, transform_vectors

ANTIPODAL_UNKNOWN = -1
ANTIPODAL_NONE = 0
ANTIPODAL_HALF = 1
ANTIPODAL_FULL = 2


def _frozen(a: np.ndarray) -> np.ndarray:
    """A read-only copy of ``a``, so no stage can change another stage's data in place."""
    a = np.array(a, copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Cloud:
    """A viewpoint cloud: points seen from one or more cameras.

    Attributes:
        points: (N, 3) float64, metres, in the cloud frame ``frame``.
        camera_positions: (K, 3) float64, metres, camera centres in the same frame; K >= 1.
        seen_by: (N, K) bool, ``seen_by[i, k]`` when camera k observed point i.
        normals: (N, 3) float64 unit vectors in the cloud frame, or None before estimation.
        frame: name of the frame the points are expressed in.

    Instances are immutable: every operation returns a new cloud.
    """

    points: np.ndarray
    camera_positions: np.ndarray
    seen_by: np.ndarray
    normals: np.ndarray | None = None
    frame: str = "cloud"

    def __post_init__(self):
        pts = np.asarray(self.points, dtype=np.float64).reshape(-1, 3)
        cams = np.asarray(self.camera_positions, dtype=np.float64).reshape(-1, 3)
        seen = np.asarray(self.seen_by, dtype=bool)
        if cams.shape[0] < 1:
            raise ValueError("a cloud needs at least one camera position")
        if seen.shape != (pts.shape[0], cams.shape[0]):
            raise ValueError(f"seen_by has shape {seen.shape}, expected {(pts.shape[0], cams.shape[0])}")
        if not np.all(np.isfinite(cams)):
            raise ValueError("camera position is not finite")
        object.__setattr__(self, "points", _frozen(pts))
        object.__setattr__(self, "camera_positions", _frozen(cams))
        object.__setattr__(self, "seen_by", _frozen(seen))
        if self.normals is not None:
            nrm = np.asarray(self.normals, dtype=np.float64).reshape(-1, 3)
            if nrm.shape != pts.shape:
                raise ValueError(f"normals have shape {nrm.shape}, expected {pts.shape}")
            object.__setattr__(self, "normals", _frozen(nrm))

    @classmethod
    def from_points(cls, points, camera_position=(0.0, 0.0, 0.0), normals=None, frame="cloud") -> "Cloud":
        """A cloud seen entirely by one camera at ``camera_position`` (3,), metres."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        return cls(pts, np.asarray(camera_position, dtype=np.float64).reshape(1, 3),
                   np.ones((pts.shape[0], 1), dtype=bool), normals, frame)

    def __len__(self) -> int:
        return int(self.points.shape[0])

    @property
    def num_cameras(self) -> int:
        return int(self.camera_positions.shape[0])

    def select(self, index) -> "Cloud":
        """The points picked by a boolean mask (N,) or an integer index array."""
        index = np.asarray(index)
        return Cloud(self.points[index], self.camera_positions, self.seen_by[index],
                     None if self.normals is None else self.normals[index], self.frame)

    def with_normals(self, normals: np.ndarray | None) -> "Cloud":
        return replace(self, normals=normals)

    def transformed(self, T_new_cloud: np.ndarray, frame: str | None = None) -> "Cloud":
        """The same cloud expressed in another frame: ``p_new = T_new_cloud @ p_cloud``."""
        return Cloud(transform_points(T_new_cloud, self.points),
                     transform_points(T_new_cloud, self.camera_positions), self.seen_by,
                     None if self.normals is None else transform_vectors(T_new_cloud, self.normals),
                     frame or self.frame)

    @staticmethod
    def merge(clouds: Sequence["Cloud"]) -> "Cloud":
        """Concatenate clouds (same frame) keeping which camera saw each point.

        Cameras are stacked in order: camera k of cloud j becomes camera ``sum(K_<j) + k``.
        Normals are kept only when every cloud has them.
        """
        if not clouds:
            raise ValueError("nothing to merge")
        frames = {c.frame for c in clouds}
        if len(frames) > 1:
            raise ValueError(f"cannot merge clouds in different frames {sorted(frames)}")
        total_k = sum(c.num_cameras for c in clouds)
        seen = []
        k0 = 0
        for c in clouds:
            s = np.zeros((len(c), total_k), dtype=bool)
            s[:, k0:k0 + c.num_cameras] = c.seen_by
            seen.append(s)
            k0 += c.num_cameras
        normals = None
        if all(c.normals is not None for c in clouds):
            normals = np.concatenate([c.normals for c in clouds])
        return Cloud(np.concatenate([c.points for c in clouds]),
                     np.concatenate([c.camera_positions for c in clouds]),
                     np.concatenate(seen), normals, clouds[0].frame)


@dataclass(frozen=True)
class HandGeometry:
    """A two-finger parallel-jaw hand, GPD's box model. All lengths in metres.

    Attributes:
        finger_width: finger thickness along the closing direction.
        outer_diameter: outer span of the open hand (max aperture + 2 finger widths).
        depth: finger length along the approach.
        height: finger extent along the hand axis; the fingers span ``[-height/2, height/2]``
            around the sample (the original crops at ``+/-height``, a 4 cm slab: see README).
        init_bite: how far the fingertips start past the sample before the push.
        palm_depth: thickness of the palm (hand base) behind the finger roots along the approach,
            across the whole outer diameter and height. Not in the original, which instead rejects
            any point behind the base within its neighbourhood.
    """

    finger_width: float = 0.01
    outer_diameter: float = 0.12
    depth: float = 0.06
    height: float = 0.02
    init_bite: float = 0.01
    palm_depth: float = 0.02

    def __post_init__(self):
        for name in ("finger_width", "outer_diameter", "depth", "height", "palm_depth"):
            if not getattr(self, name) > 0:
                raise ValueError(f"hand geometry: {name} must be positive, got {getattr(self, name)}")
        if self.outer_diameter <= 2 * self.finger_width:
            raise ValueError("hand geometry: outer_diameter must exceed two finger widths")
        if not 0 <= self.init_bite <= self.depth:
            raise ValueError("hand geometry: init_bite must lie in [0, depth]")

    @property
    def max_opening(self) -> float:
        """Inner distance between the open fingers, metres."""
        return self.outer_diameter - 2 * self.finger_width

    def boxes(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """The hand body as axis-aligned boxes in the hand frame: name -> (min (3,), max (3,)).

        x along the approach (base at 0), y along the closing direction, z along the hand axis.
        """
        od, fw, d, h, pd = self.outer_diameter, self.finger_width, self.depth, self.height, self.palm_depth
        return {
            "left_finger": (np.array([0.0, -od / 2, -h / 2]), np.array([d, -od / 2 + fw, h / 2])),
            "right_finger": (np.array([0.0, od / 2 - fw, -h / 2]), np.array([d, od / 2, h / 2])),
            "palm": (np.array([-pd, -od / 2, -h / 2]), np.array([0.0, od / 2, h / 2])),
        }

    def closing_region(self) -> tuple[np.ndarray, np.ndarray]:
        """The volume between the fingers, hand frame, (min (3,), max (3,)); open in y."""
        od, fw, d, h = self.outer_diameter, self.finger_width, self.depth, self.height
        return np.array([0.0, -od / 2 + fw, -h / 2]), np.array([d, od / 2 - fw, h / 2])


def _as_index(index, m: int) -> np.ndarray:
    if isinstance(index, slice):
        return np.arange(m)[index]
    index = np.asarray(index)
    if index.dtype == bool:
        if index.shape != (m,):
            raise IndexError(f"boolean mask of shape {index.shape} for {m} grasps")
        return np.flatnonzero(index)
    return np.atleast_1d(index).astype(np.int64)


@dataclass(frozen=True, eq=False)
class Grasps:
    """M hands (candidates or grasps) in one batch; never changed in place.

    Attributes:
        T_cloud_hand: (M, 4, 4) float64 hand poses in the cloud frame (hand frame: module doc).
        width: (M,) float64, metres: extent of the cloud points in the closing region along the
            binormal (the opening the object needs).
        score: (M,) float64, NaN when not scored.
        sample: (M, 3) float64, metres, the sampled cloud point each hand was searched from.
        antipodal: (M,) int8: -1 unknown, 0 none, 1 half, 2 full (see ``sampling.antipodal``).
        frame: name of the frame of the poses.
    """

    T_cloud_hand: np.ndarray
    width: np.ndarray
    score: np.ndarray
    sample: np.ndarray
    antipodal: np.ndarray
    frame: str = "cloud"

    def __post_init__(self):
        T = np.asarray(self.T_cloud_hand, dtype=np.float64).reshape(-1, 4, 4)
        m = T.shape[0]
        fields = {
            "T_cloud_hand": T,
            "width": np.asarray(self.width, dtype=np.float64).reshape(m),
            "score": np.asarray(self.score, dtype=np.float64).reshape(m),
            "sample": np.asarray(self.sample, dtype=np.float64).reshape(m, 3),
            "antipodal": np.asarray(self.antipodal, dtype=np.int8).reshape(m),
        }
        for name, value in fields.items():
            object.__setattr__(self, name, _frozen(value))

    @classmethod
    def empty(cls, frame: str = "cloud") -> "Grasps":
        return cls(np.zeros((0, 4, 4)), np.zeros(0), np.zeros(0), np.zeros((0, 3)), np.zeros(0, np.int8), frame)

    @classmethod
    def concatenate(cls, batches: Sequence["Grasps"]) -> "Grasps":
        batches = list(batches)
        if not batches:
            return cls.empty()
        return cls(np.concatenate([b.T_cloud_hand for b in batches]),
                   np.concatenate([b.width for b in batches]),
                   np.concatenate([b.score for b in batches]),
                   np.concatenate([b.sample for b in batches]),
                   np.concatenate([b.antipodal for b in batches]), batches[0].frame)

    def __len__(self) -> int:
        return int(self.T_cloud_hand.shape[0])

    def __getitem__(self, index) -> "Grasps":
        idx = _as_index(index, len(self))
        return Grasps(self.T_cloud_hand[idx], self.width[idx], self.score[idx], self.sample[idx],
                      self.antipodal[idx], self.frame)

    # Named views of the pose columns, each (M, 3).
    @property
    def position(self) -> np.ndarray:
        return self.T_cloud_hand[:, :3, 3]

    @property
    def approach(self) -> np.ndarray:
        return self.T_cloud_hand[:, :3, 0]

    @property
    def binormal(self) -> np.ndarray:
        return self.T_cloud_hand[:, :3, 1]

    @property
    def axis(self) -> np.ndarray:
        return self.T_cloud_hand[:, :3, 2]

    def with_scores(self, score: np.ndarray) -> "Grasps":
        return replace(self, score=score)

    def with_antipodal(self, antipodal: np.ndarray) -> "Grasps":
        return replace(self, antipodal=antipodal)

    def sorted_by_score(self, descending: bool = True) -> "Grasps":
        """Stable sort by score; unscored (NaN) hands go last."""
        if descending:
            key = -np.where(np.isnan(self.score), -np.inf, self.score)
        else:
            key = np.where(np.isnan(self.score), np.inf, self.score)
        order = np.argsort(key, kind="stable")
        return self[order]

    def transformed(self, T_new_cloud: np.ndarray, frame: str | None = None) -> "Grasps":
        """Poses and samples expressed in another frame: ``T_new_hand = T_new_cloud @ T_cloud_hand``."""
        T_new_cloud = np.asarray(T_new_cloud, dtype=np.float64)
        return Grasps(T_new_cloud[None] @ self.T_cloud_hand, self.width, self.score,
                      transform_points(T_new_cloud, self.sample), self.antipodal, frame or self.frame)


def gpd_to_z_approach(T_cloud_hand: np.ndarray, approach_offset: float = 0.0) -> np.ndarray:
    """Convert GPD hand poses (M,4,4) to the "z = approach" convention.

    The result has columns ``[binormal x approach, binormal, approach]`` and its origin at
    ``position + approach_offset * approach`` (metres; e.g. ``hand.depth`` for the fingertip line,
    or the distance from the base to a robot's TCP).
    """
    T = np.asarray(T_cloud_hand, dtype=np.float64).reshape(-1, 4, 4)
    a, b = T[:, :3, 0], T[:, :3, 1]
    out = np.zeros_like(T)
    out[:, :3, 0] = np.cross(b, a)
    out[:, :3, 1] = b
    out[:, :3, 2] = a
    out[:, :3, 3] = T[:, :3, 3] + approach_offset * a
    out[:, 3, 3] = 1.0
    return out


def z_approach_to_gpd(T_cloud_grasp: np.ndarray, approach_offset: float = 0.0) -> np.ndarray:
    """Inverse of :func:`gpd_to_z_approach` (same ``approach_offset``, metres)."""
    T = np.asarray(T_cloud_grasp, dtype=np.float64).reshape(-1, 4, 4)
    y, z = T[:, :3, 1], T[:, :3, 2]
    out = np.zeros_like(T)
    out[:, :3, 0] = z
    out[:, :3, 1] = y
    out[:, :3, 2] = np.cross(z, y)
    out[:, :3, 3] = T[:, :3, 3] - approach_offset * z
    out[:, 3, 3] = 1.0
    return out


__all__ = ["Cloud", "HandGeometry", "Grasps", "gpd_to_z_approach", "z_approach_to_gpd",
           "ANTIPODAL_UNKNOWN", "ANTIPODAL_NONE", "ANTIPODAL_HALF", "ANTIPODAL_FULL"]
