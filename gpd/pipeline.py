"""Algorithm 1: only chains the stages, each of which lives in its own module.

1-3. :func:`find_candidates`: preprocess (:mod:`gpd.preprocess`), region of interest
     (:mod:`gpd.roi`), hand search (:mod:`gpd.sampling`);
4.   grasp images (:mod:`gpd.encoding`);
5.   scores (:mod:`gpd.scoring`);
6.   selection (:mod:`gpd.selection`).

:func:`detect` runs them all and returns the chosen grasps; :func:`run_detection` also returns
what each stage made and how long it took.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Sequence

import numpy as np
from scipy.spatial import cKDTree

from .config import Config
from .preprocess import PreprocessReport, fit_table_plane, preprocess, subsample
from .roi import RegionOfInterest
from .sampling.antipodal import label_antipodal
from .sampling.search import SearchStats, search_hands
from .types import Cloud, Grasps

if TYPE_CHECKING:
    from .selection import Selection


@dataclass(frozen=True)
class CandidateResult:
    """What :func:`find_candidates` found, and why it is empty when it is.

    grasps: the candidates, antipodal labels filled in, score NaN.
    cloud: the preprocessed cloud (with normals) they were searched in.
    sample_indices: (S,) indices into ``cloud`` of the sample points.
    table_plane: (4,) plane ``[a, b, c, d]`` or None.
    timing_s: seconds per stage.
    message: a human-readable reason when no candidate was found, else "".
    tree: the cKDTree of ``cloud.points`` the search used (None for an empty cloud), for the
        stages after it.
    """

    grasps: Grasps
    cloud: Cloud
    sample_indices: np.ndarray
    report: PreprocessReport
    stats: SearchStats
    table_plane: np.ndarray | None = None
    timing_s: dict = field(default_factory=dict)
    message: str = ""
    tree: cKDTree | None = None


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
                    label: bool = True, preprocessed: tuple[Cloud, PreprocessReport] | None = None) -> CandidateResult:
    """Steps 1-3 of Algorithm 1 on a viewpoint cloud.

    Args:
        cloud: the viewpoint cloud (any frame; cameras in the same frame).
        rng: drives the table-plane RANSAC and the sample subsampling; default seed 0.
        roi: where samples may be drawn (step 2); the whole cloud when None.
        obstacles: meshes (``vertices``, ``faces``) the hand must not touch (python-fcl).
        label: run the antipodal test on every candidate.
        preprocessed: what :func:`gpd.preprocess.preprocess` returned for ``cloud`` and
            ``config.preprocess`` (step 1 draws nothing from ``rng``, so a caller that searches
            the same cloud again may pass it and skip the step); None: run it.
    """
    rng = rng if rng is not None else np.random.default_rng(0)
    timing = {}
    t = time.perf_counter()
    pre, report = preprocess(cloud, config.preprocess) if preprocessed is None else preprocessed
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
        grasps, stats = search_hands(pre, sample_idx, config.hand, config.search, tree=tree, table_plane=plane)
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
    return CandidateResult(grasps, pre, sample_idx, report, stats, plane, timing, message, tree)


@dataclass(frozen=True)
class Detection:
    """What :func:`run_detection` made.

    grasps: the selected grasps, best first (``selection.grasps``).
    candidates: steps 1-3 (all candidates, before scoring).
    scored: every candidate with its score.
    images: (M, C, S, S) uint8 grasp images of ``scored`` (None unless asked for with
        ``keep_images``, or when the scorer needs none).
    selection: step 6's result (utility, cluster sizes, pruning counts).
    timing_s: seconds per stage.
    """

    grasps: Grasps
    candidates: CandidateResult
    scored: Grasps
    images: np.ndarray | None
    selection: "Selection"
    timing_s: dict

    @property
    def message(self) -> str:
        if self.candidates.message:
            return self.candidates.message
        if len(self.grasps) == 0:
            c = self.selection.counts
            return "no candidate survived selection (" + ", ".join(f"{k} {v}" for k, v in c.items()) + ")"
        return ""


def default_scorer():
    """The antipodal scorer (the paper's "no classification" contingency)."""
    from .scoring.scorers import AntipodalScorer

    return AntipodalScorer()


def score_candidates(grasps: Grasps, cloud: Cloud, config: Config, scorer, chunk: int = 512,
                     keep_images: bool = False, tree: cKDTree | None = None):
    """Steps 4-5: encode (when the scorer needs images) and score ``grasps``, ``chunk`` hands at a
    time so that memory stays bounded; the unobserved volume is built once for all of them.

    A scorer with ``reflections`` (:attr:`gpd.scoring.scorers.LeNetScorer.reflections`) scores
    each hand as the mean of its probabilities over its own image and the images of its frame
    reflected so (:func:`gpd.encoding.images.reflected`): one more encoding and scoring per
    reflection. The images kept are the hands' own.

    Returns ``(scored grasps, images or None, {"images": s, "score": s})``; images are kept only
    with ``keep_images``.
    """
    from .encoding.images import encode_images, reflected, unobserved_for
    from .encoding.layout import needs_unobserved

    timing = {"images": 0.0, "score": 0.0}
    if len(grasps) == 0:
        return grasps.with_scores(np.zeros(0)), None, timing
    if not scorer.needs_images:
        t = time.perf_counter()
        scored = scorer.score(grasps, None)
        timing["score"] = time.perf_counter() - t
        del timing["images"]
        return scored, None, timing
    t = time.perf_counter()
    tree = tree if tree is not None else cKDTree(cloud.points)
    unobserved = unobserved_for(grasps, cloud, config.image) if needs_unobserved(config.image.channels) else None
    timing["images"] += time.perf_counter() - t
    reflections = tuple(getattr(scorer, "reflections", ()))
    scores, kept = [], []
    for c0 in range(0, len(grasps), chunk):
        part = grasps[c0:c0 + chunk]
        t = time.perf_counter()
        images = encode_images(part, cloud, config.image, tree, unobserved)
        timing["images"] += time.perf_counter() - t
        t = time.perf_counter()
        total = scorer.score(part, images).score
        timing["score"] += time.perf_counter() - t
        for name in reflections:
            mirrored = reflected(part, name)
            t = time.perf_counter()
            mirrored_images = encode_images(mirrored, cloud, config.image, tree, unobserved)
            timing["images"] += time.perf_counter() - t
            t = time.perf_counter()
            total = total + scorer.score(mirrored, mirrored_images).score
            timing["score"] += time.perf_counter() - t
        scores.append(total / (1 + len(reflections)))
        if keep_images:
            kept.append(images)
    return grasps.with_scores(np.concatenate(scores)), (np.concatenate(kept) if keep_images else None), timing


def run_detection(cloud: Cloud, config: Config = Config(), scorer=None, rng: np.random.Generator | None = None,
                  roi: RegionOfInterest | None = None, obstacles: Sequence = (), keep_images: bool = False) -> Detection:
    """Algorithm 1 on a viewpoint cloud; see :func:`detect`. ``keep_images`` keeps every
    candidate's grasp image in the result (otherwise they are made and dropped in chunks)."""
    from .selection import select_grasps

    scorer = scorer if scorer is not None else default_scorer()
    if scorer.needs_images and hasattr(scorer, "check_compatible"):
        scorer.check_compatible(config.image, config.hand)
    cand = find_candidates(cloud, config, rng, roi=roi, label=not scorer.needs_images)
    timing = dict(cand.timing_s)
    scored, images, t_score = score_candidates(cand.grasps, cand.cloud, config, scorer, keep_images=keep_images,
                                               tree=cand.tree)
    timing.update(t_score)
    t = time.perf_counter()
    selection = select_grasps(scored, cand.cloud, config.hand, config.selection, cand.table_plane, obstacles)
    timing["select"] = time.perf_counter() - t
    return Detection(selection.grasps, cand, scored, images, selection, timing)


def detect(cloud: Cloud, config: Config = Config(), scorer=None, rng: np.random.Generator | None = None,
           roi: RegionOfInterest | None = None, obstacles: Sequence = ()) -> Grasps:
    """Grasps in a viewpoint cloud, best first (Algorithm 1, steps 1-6).

    Args:
        cloud: points, cameras and which camera saw each point; any frame.
        config: every parameter (:class:`gpd.config.Config`).
        scorer: a :class:`gpd.scoring.scorers.LeNetScorer` (grasp images) or
            :class:`~gpd.scoring.scorers.AntipodalScorer` (the geometric test alone, the default).
        rng: the table-plane RANSAC and sample draw; default seed 0. Same seed, same grasps.
        roi: where to sample; obstacles: meshes the hand must not touch (python-fcl).

    Returns:
        At most ``config.selection.top_k`` grasps in the cloud's frame, best first.
    """
    return run_detection(cloud, config, scorer, rng, roi, obstacles).grasps
