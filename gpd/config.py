"""One frozen parameter object per stage, with the original's defaults; YAML-friendly dicts in and out.

Lengths are metres. A value in other units says so in its name (``*_deg``) and is converted to
radians once, by the property without the suffix.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

from .errors import GpdInputError
from .types import HandGeometry


@dataclass(frozen=True)
class PreprocessConfig:
    """Step 1 of Algorithm 1.

    workspace: (xmin, xmax, ymin, ymax, zmin, zmax) metres in the cloud frame, or None for no crop;
        points are kept when strictly inside (as the original).
    voxel_size: edge of the voxel grid, metres; each occupied cell becomes its centroid; 0 disables.
    outlier_neighbors / outlier_std_ratio: statistical outlier removal: a point goes when its mean
        distance to its ``outlier_neighbors`` nearest neighbours exceeds the cloud's mean of that
        figure by ``outlier_std_ratio`` standard deviations; ``remove_outliers=False`` skips it.
    normals_radius: neighbourhood radius for normal estimation, metres.
    """

    workspace: tuple[float, float, float, float, float, float] | None = (-1.0, 1.0, -1.0, 1.0, -1.0, 2.0)
    voxel_size: float = 0.003
    remove_outliers: bool = True
    outlier_neighbors: int = 20
    outlier_std_ratio: float = 3.0
    normals_radius: float = 0.03

    def __post_init__(self):
        if self.workspace is not None:
            ws = tuple(float(v) for v in self.workspace)
            if len(ws) != 6 or not all(math.isfinite(v) for v in ws):
                raise GpdInputError("workspace: needs 6 finite numbers xmin xmax ymin ymax zmin zmax")
            if ws[0] >= ws[1] or ws[2] >= ws[3] or ws[4] >= ws[5]:
                raise GpdInputError(f"workspace: each min must be below its max, got {list(ws)}")
            object.__setattr__(self, "workspace", ws)
        if not (self.voxel_size >= 0 and math.isfinite(self.voxel_size)):
            raise GpdInputError(f"voxel_size: must be >= 0 metres, got {self.voxel_size}")
        if self.outlier_neighbors < 1:
            raise GpdInputError("outlier_neighbors: must be >= 1")
        if not self.outlier_std_ratio > 0:
            raise GpdInputError("outlier_std_ratio: must be positive")
        if not self.normals_radius > 0:
            raise GpdInputError(f"normals_radius: must be positive metres, got {self.normals_radius}")


@dataclass(frozen=True)
class TablePlaneConfig:
    """RANSAC table plane; with ``enabled`` only points above it are sampled.

    distance_threshold: inlier distance to the plane, metres (original: 0.01).
    min_height: how far above the plane a sample point must lie, metres.
    iterations: RANSAC hypotheses.
    """

    enabled: bool = False
    distance_threshold: float = 0.01
    min_height: float = 0.01
    iterations: int = 200

    def __post_init__(self):
        if not self.distance_threshold > 0:
            raise GpdInputError("table_plane.distance_threshold: must be positive metres")
        if self.iterations < 1:
            raise GpdInputError("table_plane.iterations: must be >= 1")


@dataclass(frozen=True)
class SearchConfig:
    """Step 3 of Algorithm 1: the hand search (atenpas/gpd ``hand_search`` defaults).

    num_samples: points sampled from the region of interest (uniformly at random).
    nn_radius: radius of the normals used for the local (Darboux) frame, metres.
    num_orientations: hand rotations per axis, angles linspace(-pi/2, pi/2, n+1)[:n].
    hand_axes: which local axes to rotate about: 0 normal, 1 binormal, 2 curvature axis.
    num_finger_placements: lateral offsets of the hand over the outer diameter.
    deepen_step: push step along the approach, metres.
    min_aperture / max_aperture: allowed width of the closing-region points, metres.
    approach_direction: (3,) unit vector in the cloud frame, or None; with it, hands whose approach
        is more than ``approach_max_angle_deg`` from it are dropped.
    hand_workspace: (xmin, xmax, ymin, ymax, zmin, zmax) metres the hand base centre must lie in,
        or None.
    floor_clearance: metres, or None (off, as the original). With a fitted table plane, the points
        less than this above it are the table: they do not block a finger placement at the
        initial bite (3b) and are not part of the width (3d), but they still stop the push (3c).
        Objects lying flat, thinner than the initial bite, then get hands whose model fingertips
        reach the table; a shorter real finger (the Panda's is 14 mm shorter than the model's)
        closes above it.
    """

    num_samples: int = 500
    nn_radius: float = 0.01
    num_orientations: int = 8
    hand_axes: tuple[int, ...] = (2,)
    num_finger_placements: int = 10
    deepen_step: float = 0.005
    min_aperture: float = 0.0
    max_aperture: float = 0.085
    approach_direction: tuple[float, float, float] | None = None
    approach_max_angle_deg: float = 90.0
    hand_workspace: tuple[float, float, float, float, float, float] | None = None
    floor_clearance: float | None = None

    def __post_init__(self):
        if self.floor_clearance is not None and not (math.isfinite(self.floor_clearance) and self.floor_clearance > 0):
            raise GpdInputError(f"floor_clearance: must be positive metres or None, got {self.floor_clearance}")
        if self.num_samples < 0:
            raise GpdInputError(f"samples: must be >= 0, got {self.num_samples}")
        if not self.nn_radius > 0:
            raise GpdInputError("nn_radius: must be positive metres")
        if self.num_orientations < 1 or self.num_finger_placements < 2:
            raise GpdInputError("num_orientations must be >= 1 and num_finger_placements >= 2")
        axes = tuple(int(a) for a in self.hand_axes)
        if not axes or any(a not in (0, 1, 2) for a in axes):
            raise GpdInputError(f"hand_axes: each must be 0, 1 or 2, got {list(self.hand_axes)}")
        object.__setattr__(self, "hand_axes", axes)
        if not self.deepen_step > 0:
            raise GpdInputError("deepen_step: must be positive metres")
        if self.approach_direction is not None:
            d = tuple(float(v) for v in self.approach_direction)
            n = math.sqrt(sum(v * v for v in d))
            if len(d) != 3 or not math.isfinite(n) or n == 0:
                raise GpdInputError("approach_direction: needs a finite non-zero 3-vector")
            object.__setattr__(self, "approach_direction", tuple(v / n for v in d))
        if self.hand_workspace is not None:
            if len(self.hand_workspace) != 6:
                raise GpdInputError("hand_workspace: needs 6 numbers xmin xmax ymin ymax zmin zmax")
            object.__setattr__(self, "hand_workspace", tuple(float(v) for v in self.hand_workspace))

    @property
    def approach_max_angle(self) -> float:
        """``approach_max_angle_deg`` in radians."""
        return math.radians(self.approach_max_angle_deg)


@dataclass(frozen=True)
class AntipodalConfig:
    """The antipodal test (original: friction_coeff = 20, which is a cone half-angle in degrees).

    friction_cone_half_angle_deg: a point is viable for a finger when its normal is within this
        angle of the finger's outward closing direction.
    extremal_distance: viable points lie within this distance of the extreme closing-region
        points on their side, metres.
    min_viable: viable points each side needs inside the overlap of the two sides for FULL.
    """

    friction_cone_half_angle_deg: float = 20.0
    extremal_distance: float = 0.003
    min_viable: int = 6

    @property
    def friction_cone_half_angle(self) -> float:
        return math.radians(self.friction_cone_half_angle_deg)


@dataclass(frozen=True)
class ImageConfig:
    """Step 4 of Algorithm 1: the grasp image of each candidate's closing region.

    channels: the channel layout, by name (:data:`gpd.encoding.layout.CHANNEL_LAYOUTS`): 15, 12,
        3 or 1 (the count-named layouts, held as integers; "15" is read as 15) or "approach3" (the
        approach-axis encoding: occupied, unobserved, their union). :attr:`num_channels` is the
        image's channel count, :attr:`layout` the name as a string.
    size: image edge in pixels.
    depth / width / height: the imaged volume in the hand frame, metres: approach in
        ``[0, depth]`` from the hand base, closing in ``[-width/2, width/2]``, hand axis in
        ``[-height/2, height/2]`` (the original crops ``[-height, height]``, a 4 cm slab: see the
        encoder's notes).
    unobserved_length: how far each observed point is extended away from the cameras that saw it
        to make the unobserved volume, metres.
    unobserved_voxel: the voxel edge of the unobserved volume, metres.
    dilate: 3x3 grey dilation of every channel (as the original), filling the gaps between points.
    """

    channels: int | str = 15
    size: int = 60
    depth: float = 0.06
    width: float = 0.10
    height: float = 0.02
    unobserved_length: float = 0.10
    unobserved_voxel: float = 0.003
    dilate: bool = True

    def __post_init__(self):
        from .encoding.layout import CHANNEL_LAYOUTS, layout_key

        try:
            object.__setattr__(self, "channels", layout_key(self.channels))
        except ValueError:
            raise GpdInputError(f"image.channels: must be one of {', '.join(CHANNEL_LAYOUTS)}, "
                                f"got {self.channels!r}") from None
        if not (isinstance(self.size, int) and 8 <= self.size <= 512):
            raise GpdInputError(f"image.size: must be an integer number of pixels in [8, 512], got {self.size}")
        for name in ("depth", "width", "height", "unobserved_length", "unobserved_voxel"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise GpdInputError(f"image.{name}: must be positive metres, got {v}")

    @property
    def layout(self) -> str:
        """The channel layout's name, e.g. "15" or "approach3"."""
        return str(self.channels)

    @property
    def num_channels(self) -> int:
        """Channels per image (3 for "approach3")."""
        from .encoding.layout import num_channels

        return num_channels(self.channels)

    @property
    def channel_names(self) -> tuple[str, ...]:
        """The ordered channel names of the layout."""
        from .encoding.layout import channel_names

        return channel_names(self.channels)


@dataclass(frozen=True)
class SelectionConfig:
    """Step 6 of Algorithm 1: prune, rank and keep the best grasps (paper section V.D).

    Pruning:
        min_width / max_width: allowed object width between the fingers, metres (the paper's
            Baxter: 0.03-0.07); max_width None means the hand's maximum opening.
        collision_margin: when > 0, hands whose boxes grown by this many metres touch the cloud
            are dropped (the candidate search already keeps hands off the cloud itself).
        approach_direction: (3,) direction in the frame ``T_cloud_frame`` (default the cloud
            frame) that approaches must lie within ``approach_max_angle_deg`` of; None: no cone.
        T_cloud_frame: 16 numbers, row-major 4x4 pose of that frame in the cloud frame (e.g. the
            robot base seen from the camera), or None.
        min_score: hands scoring below it are dropped (the original has no threshold).
    Ranking, utility = score_weight * score + height_weight * height + top_weight * top
    - distance_weight * distance, each term in [0, 1]:
        score: the scorer's probability (or the cluster's bound), as it is;
        height: of the sample point along ``up``, min-max scaled over the remaining grasps (top
            of the pile first);
        top: (1 + cos(angle between approach and -up)) / 2 (top grasps over side grasps);
        distance: of the hand base from ``current_position`` (metres, cloud frame; the hand's
            current place), divided by the largest such distance among the remaining grasps.
        up_direction: (3,) cloud frame; None: the table plane's normal when one was fitted,
            else the direction from the cloud's centroid towards the cameras.
    Clustering (the original's, optional): hands whose axes are within
        ``cluster_axis_angle_deg``, base centres within ``cluster_distance`` metres and whose
        offset orthogonal to the axis is below ``cluster_orthogonal_distance`` metres form a
        cluster (greedy, best score first); its best hand stands for it with, as score, the
        lower confidence bound ``mean - z sqrt(mean (1 - mean) / n)`` of its members' scores;
        clusters under ``min_inliers`` hands are dropped.
    top_k: how many grasps to keep.
    """

    min_width: float = 0.0
    max_width: float | None = None
    collision_margin: float = 0.0
    approach_direction: tuple[float, float, float] | None = None
    approach_max_angle_deg: float = 90.0
    T_cloud_frame: tuple[float, ...] | None = None
    min_score: float = 0.0
    score_weight: float = 1.0
    height_weight: float = 0.0
    top_weight: float = 0.0
    distance_weight: float = 0.0
    up_direction: tuple[float, float, float] | None = None
    current_position: tuple[float, float, float] | None = None
    cluster: bool = False
    cluster_axis_angle_deg: float = 12.0
    cluster_distance: float = 0.05
    cluster_orthogonal_distance: float = 0.005
    cluster_confidence_z: float = 1.645
    min_inliers: int = 1
    top_k: int = 10

    def __post_init__(self):
        def finite(name, value):
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise GpdInputError(f"selection.{name}: must be a finite number, got {value!r}")

        for name in ("min_width", "collision_margin", "min_score", "score_weight", "height_weight",
                     "top_weight", "distance_weight", "cluster_distance", "cluster_orthogonal_distance",
                     "cluster_confidence_z", "approach_max_angle_deg", "cluster_axis_angle_deg"):
            finite(name, getattr(self, name))
        if self.max_width is not None:
            finite("max_width", self.max_width)
            if self.max_width <= self.min_width:
                raise GpdInputError(f"selection.max_width: must exceed min_width ({self.min_width} m), got {self.max_width}")
        if self.min_width < 0 or self.collision_margin < 0:
            raise GpdInputError("selection.min_width and collision_margin: must be >= 0 metres")
        if not 0 <= self.approach_max_angle_deg <= 180:
            raise GpdInputError(f"selection.approach_max_angle_deg: must be within [0, 180], got {self.approach_max_angle_deg}")
        if min(self.score_weight, self.height_weight, self.top_weight, self.distance_weight) < 0:
            raise GpdInputError("selection weights: must be >= 0")
        if self.distance_weight > 0 and self.current_position is None:
            raise GpdInputError("selection.distance_weight: needs current_position (the hand's place, metres)")
        if not (isinstance(self.top_k, int) and self.top_k >= 1):
            raise GpdInputError(f"selection.top_k: must be an integer >= 1, got {self.top_k!r}")
        if not (isinstance(self.min_inliers, int) and self.min_inliers >= 1):
            raise GpdInputError(f"selection.min_inliers: must be an integer >= 1, got {self.min_inliers!r}")
        for name in ("approach_direction", "up_direction", "current_position"):
            v = getattr(self, name)
            if v is not None:
                v = tuple(float(x) for x in v)
                if len(v) != 3 or not all(math.isfinite(x) for x in v):
                    raise GpdInputError(f"selection.{name}: needs 3 finite numbers")
                if name != "current_position" and not any(v):
                    raise GpdInputError(f"selection.{name}: must be a non-zero direction")
                object.__setattr__(self, name, v)
        if self.T_cloud_frame is not None:
            T = tuple(float(x) for x in self.T_cloud_frame)
            if len(T) != 16 or not all(math.isfinite(x) for x in T) or T[12:] != (0.0, 0.0, 0.0, 1.0):
                raise GpdInputError("selection.T_cloud_frame: needs 16 finite numbers, a row-major 4x4 pose ending 0 0 0 1")
            object.__setattr__(self, "T_cloud_frame", T)

    @property
    def approach_max_angle(self) -> float:
        return math.radians(self.approach_max_angle_deg)

    @property
    def cluster_axis_angle(self) -> float:
        return math.radians(self.cluster_axis_angle_deg)


@dataclass(frozen=True)
class Config:
    """Every parameter of the candidate pipeline."""

    hand: HandGeometry = field(default_factory=HandGeometry)
    preprocess: PreprocessConfig = field(default_factory=PreprocessConfig)
    table_plane: TablePlaneConfig = field(default_factory=TablePlaneConfig)
    search: SearchConfig = field(default_factory=SearchConfig)
    antipodal: AntipodalConfig = field(default_factory=AntipodalConfig)
    image: ImageConfig = field(default_factory=ImageConfig)
    selection: SelectionConfig = field(default_factory=SelectionConfig)

    def to_dict(self) -> dict[str, Any]:
        return _to_plain(dataclasses.asdict(self))

    @classmethod
    def from_dict(cls, data: dict[str, Any] | None, source: str = "config") -> "Config":
        """Build from a nested dict (e.g. parsed YAML); unknown keys are an error naming ``source``."""
        data = dict(data or {})
        kwargs = {}
        for f in dataclasses.fields(cls):
            if f.name in data:
                sub = data.pop(f.name)
                sub_cls = f.default_factory  # type: ignore[misc]
                known = {g.name for g in dataclasses.fields(sub_cls)}
                if not isinstance(sub, dict):
                    raise GpdInputError(f"{source}: '{f.name}' must be a mapping")
                unknown = set(sub) - known
                if unknown:
                    raise GpdInputError(f"{source}: unknown key(s) {sorted(unknown)} in '{f.name}'")
                conv = {k: (tuple(v) if isinstance(v, list) else v) for k, v in sub.items()}
                try:
                    kwargs[f.name] = sub_cls(**conv)
                except (TypeError, ValueError, AttributeError) as e:  # includes wrongly typed values
                    raise GpdInputError(f"{source}: invalid '{f.name}' ({' '.join(str(e).split())})") from None
        if data:
            raise GpdInputError(f"{source}: unknown section(s) {sorted(data)}")
        return cls(**kwargs)

    def replace(self, **sections) -> "Config":
        return dataclasses.replace(self, **sections)


def _to_plain(x):
    if isinstance(x, dict):
        return {k: _to_plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_to_plain(v) for v in x]
    return x


def load_yaml(path: str) -> Config:
    import yaml

    try:
        with open(path) as f:
            data = yaml.safe_load(f)
    except FileNotFoundError:
        raise GpdInputError(f"{path}: no such file") from None
    except OSError as e:
        raise GpdInputError(f"{path}: cannot read ({e.strerror or e})") from None
    except yaml.YAMLError as e:
        raise GpdInputError(f"{path}: not valid YAML ({str(e).splitlines()[0]})") from None
    if data is not None and not isinstance(data, dict):
        raise GpdInputError(f"{path}: the top level must be a mapping")
    return Config.from_dict(data, source=path)
