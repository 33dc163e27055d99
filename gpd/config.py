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

    def __post_init__(self):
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
class Config:
    """Every parameter of the candidate pipeline."""

    hand: HandGeometry = field(default_factory=HandGeometry)
    preprocess: PreprocessConfig = field(default_factory=PreprocessConfig)
    table_plane: TablePlaneConfig = field(default_factory=TablePlaneConfig)
    search: SearchConfig = field(default_factory=SearchConfig)
    antipodal: AntipodalConfig = field(default_factory=AntipodalConfig)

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
