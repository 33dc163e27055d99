"""Algorithm 1, steps 1-3: only chains the stages (each lives in its own module)."""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
from scipy.spatial import cKDTree

from .config import Config
from .preprocess import PreprocessReport, fit_table_plane, preprocess, subsample
from .roi import RegionOfInterest
from .sampling.antipodal import label_antipodal
from .sampling.search import SearchStats, search_hands
from .types import Cloud, Grasps


@dataclass(frozen=True)
class CandidateResult:
    """What :func:`find_candidates` found, and why it is empty when it is.

    grasps: the candidates, antipodal labels filled in, score NaN.
    cloud: the preprocessed cloud (with normals) they were searched in.
    sample_indices: (S,) indices into ``cloud`` of the sample points.
    table_plane: (4,) plane ``[a, b, c, d]`` or None.
    timing_s: seconds per stage.
    message: a human-readable reason when no candidate was found, else "".
    """

    grasps: Grasps
    cloud: Cloud
    sample_indices: np.ndarray
    report: PreprocessReport
    stats: SearchStats
    table_plane: np.ndarray | None = None
    timing_s: dict = field(default_factory=dict)
    message: str = ""


def _why_empty(report: PreprocessReport, n_roi: int, stats: SearchStats) -> str:
    if report.input == 0:
        return "the cloud has no finite points"
    if report.after_crop == 0:
        return f"0 of {report.input} points left after the workspace crop"
    if report.after_outliers == 0:
        return "0 points left after outlier removal"
    if n_roi == 0:
        return "no point lies in the region of interest (or above the table plane)"
    if stats.free == 0:
        return f"no collision-free hand placement around {stats.samples} samples"
    if stats.after_width == 0:
        return f"{stats.hands} hands found, none within the aperture limits"
    if stats.after_approach == 0:
        return f"{stats.after_width} hands found, none within the workspace / approach limits"
    return "no hand survived the obstacle check"


def find_candidates(cloud: Cloud, config: Config = Config(), rng: np.random.Generator | None = None,
                    roi: RegionOfInterest | None = None, obstacles: Sequence = (),
                    label: bool = True) -> CandidateResult:
    """Steps 1-3 of Algorithm 1 on a viewpoint cloud.

    Args:
        cloud: the viewpoint cloud (any frame; cameras in the same frame).
        rng: drives the table-plane RANSAC and the sample subsampling; default seed 0.
        roi: where samples may be drawn (step 2); the whole cloud when None.
        obstacles: meshes (``vertices``, ``faces``) the hand must not touch (python-fcl).
        label: run the antipodal test on every candidate.
    """
    rng = rng if rng is not None else np.random.default_rng(0)
    timing = {}
    t = time.perf_counter()
    pre, report = preprocess(cloud, config.preprocess)
    timing["preprocess"] = time.perf_counter() - t
    # Step 2: region of interest, optionally only above the table plane.
    t = time.perf_counter()
    roi = roi or RegionOfInterest.whole()
    mask = roi.contains(pre.points)
    plane = None
    if config.table_plane.enabled and len(pre) >= 3:
        plane, _ = fit_table_plane(pre.points, rng, config.table_plane, up_hint=pre.camera_positions[0])
        if plane is not None:
            mask &= pre.points @ plane[:3] + plane[3] > config.table_plane.min_height
    candidates_idx = np.flatnonzero(mask)
    sample_idx = subsample(candidates_idx, config.search.num_samples, rng)
    timing["roi"] = time.perf_counter() - t
    # Step 3: hand search.
    t = time.perf_counter()
    tree = cKDTree(pre.points) if len(pre) else None
    if len(sample_idx):
        grasps, stats = search_hands(pre, sample_idx, config.hand, config.search, tree=tree)
    else:
        grasps, stats = Grasps.empty(cloud.frame), SearchStats()
    timing["search"] = time.perf_counter() - t
    if len(obstacles) and len(grasps):
        from .sampling.collision import FclHandChecker

        t = time.perf_counter()
        grasps = grasps[~FclHandChecker(config.hand, meshes=obstacles).in_collision(grasps.T_cloud_hand)]
        timing["obstacles"] = time.perf_counter() - t
    if label and len(grasps):
        t = time.perf_counter()
        grasps = grasps.with_antipodal(label_antipodal(grasps, pre, config.hand, config.antipodal, tree))
        timing["antipodal"] = time.perf_counter() - t
    message = "" if len(grasps) else _why_empty(report, len(candidates_idx), stats)
    return CandidateResult(grasps, pre, sample_idx, report, stats, plane, timing, message)
