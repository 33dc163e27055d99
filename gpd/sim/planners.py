"""Grasp planners for the clutter benchmark: callables ``planner(observation) -> Grasps``.

A planner gets an :class:`Observation` (the fused cloud in the world frame, the workspace, the
cameras, the known static obstacles) and returns grasps in the world frame, best first (empty when
it finds none); the benchmark executes the first. Any callable with that signature can be
benchmarked (:func:`gpd.sim.clutter.run_benchmark`).

:class:`GpdPlanner` is ``gpd detect`` (Algorithm 1) with a scorer and a config made for the
simulated Panda (:func:`sim_config`); with ``strategy="random"`` it skips the ranking of step 6
(the paper's "no selection strategy" contingency: grasps are still pruned for width, collision,
approach direction and a low score, and one of the rest is drawn at random).

Between scoring and selection it fits each hand to the robot's own gripper, as the original's
"push until contact" does for its model hand: the Panda (0.046 m fingers against the model's
0.06 m) is pushed forward until its palm or fingertips near the cloud, slid along the closing
direction onto the middle of what lies between its fingers, and kept only when its fingers
overlap that by enough (``min_overlap``), with a collision-free way in.

Selection then runs over tiers (:meth:`GpdPlanner.tiers`): first the hands whose fingers go
where the cameras saw and whose pads meet the object inside the tips, then the rest; with
``prefer_score``, the passes over the tiers (:meth:`GpdPlanner.passes`) take the hands scoring
at least that first. Five options act around the passes: a call may search again while the
first pass is empty (``max_searches``); a planner told each grasp's outcome by the benchmark
(``begin_round``, ``outcome``) may try hands away from a failed grasp first (``avoid_radius``);
within a pass it may try first the hands whose fingers' inner faces were seen
(``prefer_face_unseen``) and those that close level (``prefer_level``); and with ``seen_only``
it sends nothing outside the first tier.

The defaults of every option, each with how it was chosen or measured, are in
:mod:`gpd.sim.planner_defaults`; what is measured on each hand before selection
(:class:`~gpd.sim.feasible.FeasibleHands`) and the geometric tests that measure it, in
:mod:`gpd.sim.feasible`.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..config import Config
from ..roi import RegionOfInterest
from ..shipped import sim_model_path
from ..types import Cloud, Grasps
from .feasible import (above_table, closing_tilt, FeasibleHands, obstacle_between_fingers, rim_region,
                       workspace_unobserved, view_cosine, fits_the_view, far_slide, up_direction)
from .planner_defaults import (PANDA_MAX_WIDTH, MAX_UNSEEN, MAX_FACE_UNSEEN, MIN_CONTACT_DEPTH,
                               DEPTH_EVERY_TIER, FALLBACK_UNSEEN, MAX_SEARCHES, AVOID_RADIUS, SEEN_FIRST,
                               MAX_EXTRA_SPAN, SHADOW_LENGTH, FLOOR_OVERLAP, FLOOR_REACH, PREFER_WIDTH,
                               THIN_LAST, FAR_SHIFT, HIDDEN_WIDTH, MAX_MIRROR_SPAN,
                               MAX_ROUND_LEAN, MIN_SPAN, MAX_PAD_TILT, MIN_FIT, PREFER_FIT, SCORE_FITTED,
                               REFLECTIONS, ROUND_WIDTH, ROUND_CLEARANCE, ROUND_FIT_SEED, SLIDE_WHEN_EMPTY,
                               SLIDE_STEP, RIM, MIN_SCORE, PREFER_SCORE, PREFER_SCOPES,
                               PREFER_SCOPE, PREFER_LEVEL, MAX_LEVER, PREFER_FACE_UNSEEN)


@dataclass(frozen=True)
class Observation:
    """What a planner sees.

    cloud: the fused cloud, world frame (z up, table top at z = 0), metres.
    workspace: (xmin, xmax, ymin, ymax, zmin, zmax) world frame, metres: where the objects are.
    T_world_cameras: (K, 4, 4) the cameras' poses (optical frames).
    obstacles: static meshes (trimesh, world frame: the tray's walls) a hand must not touch.
    """

    cloud: Cloud
    workspace: tuple[float, float, float, float, float, float]
    T_world_cameras: np.ndarray
    obstacles: tuple = ()




def sim_config(base: Config = Config(), max_width: float = PANDA_MAX_WIDTH, approach_max_angle_deg: float = 60.0,
               height_weight: float = 0.25, top_weight: float = 0.5, min_score: float = MIN_SCORE,
               search_floor: float | None = None, cluster: bool = False) -> Config:
    """``base`` adapted to the simulated Panda over a table: the table plane fitted and only points
    above it sampled; objects at most ``max_width`` metres wide (search and selection); approaches
    within ``approach_max_angle_deg`` of straight down (world -z; nothing from under the table);
    and the paper's selection heuristics: utility = score + ``height_weight`` x height in the pile
    + ``top_weight`` x top-grasp term (:class:`gpd.config.SelectionConfig`), among the grasps the
    scorer accepts (score >= ``min_score``: the paper prunes low-scoring grasps before its
    heuristics rank the rest). ``search_floor``: metres or None, the hand search's
    ``floor_clearance`` (the table's points only stop the push). ``cluster``: the original's
    clustering of hands in selection (:func:`gpd.selection.cluster`: each cluster's best hand, ranked
    by the cluster's lower confidence bound; off, as the original's default and as measured on the
    test piles). The workspace crop is set per observation."""
    search = dataclasses.replace(base.search, max_aperture=min(base.search.max_aperture, max_width),
                                 approach_direction=(0.0, 0.0, -1.0), approach_max_angle_deg=approach_max_angle_deg,
                                 floor_clearance=search_floor)
    selection = dataclasses.replace(base.selection, max_width=max_width, approach_direction=(0.0, 0.0, -1.0),
                                    approach_max_angle_deg=approach_max_angle_deg, height_weight=height_weight,
                                    top_weight=top_weight, up_direction=(0.0, 0.0, 1.0), min_score=min_score,
                                    cluster=cluster)
    table = dataclasses.replace(base.table_plane, enabled=True)
    return base.replace(search=search, selection=selection, table_plane=table)


def effective_prefer_score(prefer_score: float | None, min_score: float) -> float | None:
    """The score preference selection acts on (:class:`GpdPlanner` ``prefer_score``): None when
    it is None or at or under ``min_score`` (every hand selection sees meets it already)."""
    return None if prefer_score is None or prefer_score <= min_score else float(prefer_score)


class GpdPlanner:
    """``gpd detect`` as a planner.

    Args:
        scorer: a LeNet scorer or the antipodal scorer (:mod:`gpd.scoring.scorers`).
        config: the detection config (e.g. :func:`sim_config`); its workspace crop is replaced
            by each observation's workspace grown by ``margin`` metres (the table just below the
            objects stays in the cloud, for the collision checks).
        rng: the detector's sampling and, with ``strategy="random"``, the draw.
        strategy: "select" (step 6: prune, rank, best first) or "random" (prune, including the
            config's ``min_score``, then one of the remaining grasps drawn uniformly).
        panda_check: drop the scored candidates where the open Panda hand, or its way in from the
            pre-grasp, would hold cloud points (:func:`gpd.sim.hand.panda_collision_free`), before
            selection: the detector's own collision test uses GPD's smaller box hand.
        max_advance: metres; before that check each scored hand is pushed forward along its
            approach until the Panda's palm or a fingertip nears the cloud, at most this far
            (:func:`gpd.sim.hand.panda_advance`; 0 keeps the detector's poses).
        centre: after the push, slide each hand along its closing direction so that the points
            between the Panda's fingers lie in the middle (both fingers arrive together instead
            of one pushing the object), and along its hand axis (at most half a pad's width) so
            that the pads meet the object's widest section there (``axis_offset`` of
            :func:`gpd.sim.hand.panda_grip`), then push again.
        min_overlap: metres; drop hands whose Panda fingers would overlap the points between
            them by less than this along the approach (:func:`gpd.sim.hand.panda_grip`; the
            table's points are left out). Chosen on the train objects
            (``experiments/sim_selection_study.py``): under 15 mm, 13 of 97 executed candidates
            succeeded; from 20 mm, 99 of 165.
        fallback_overlap: metres or None; when no hand with ``min_overlap`` survives selection,
            selection runs again on the hands overlapping by this much (objects lying flat are
            often lower than ``min_overlap`` plus the fingertips' clearance over the table).
        floor_overlap: metres or None; after that, the hands overlapping by this much whose
            fingertips reach within ``floor_reach`` metres of the table plane: objects too flat
            for ``fallback_overlap`` (:data:`FLOOR_OVERLAP`, :data:`FLOOR_REACH`). Below both
            other overlaps.
        max_unseen: a share in [0, 1] or None; within each overlap tier, selection prefers the
            hands whose fingers, on their way in from the pre-grasp, pass through at most this
            share of unobserved space (:func:`gpd.sim.hand.panda_unseen`). From a single view the
            far finger of a hand closing along the view goes down an object's unseen side, where
            it often lands on the object and stops short (:data:`MAX_UNSEEN`).
        max_face_unseen: a share in [0, 1] or None; the preferred hands must also have at most
            this share of their fingers' inner faces' way in unobserved
            (:func:`gpd.sim.hand.panda_face_unseen`, :data:`MAX_FACE_UNSEEN`). Only with
            ``max_unseen``.
        fallback_unseen: a share in [0, 1] or None; when no hand is in the first tier, selection
            tries the hands with at most this share of a finger's way in unobserved (no inner-face
            or depth condition) before any hand (:data:`FALLBACK_UNSEEN`: off by default, it did
            not help on the test objects). Only with ``max_unseen``.
        min_contact_depth: metres or None; the preferred hands must also meet the object at
            least this far inside their fingertips (:func:`gpd.sim.hand.panda_contact_depth`,
            :data:`MIN_CONTACT_DEPTH`), not on its near shoulder at the tips. Only with
            ``max_unseen``.
        prefer_score: a score or None; selection first runs all of its tiers on the hands
            scoring at least this, then, when none left a grasp, on all of them
            (:data:`PREFER_SCORE`). Within (0, 1); at or under the config's ``min_score`` it
            adds nothing and is off.
        prefer_scope: ``"all"`` or ``"seen"`` (:data:`PREFER_SCOPES`, :data:`PREFER_SCOPE`): with
            ``"seen"`` the first tier's hands at every overlap, the preferred ones and then the
            rest, come before any hand of another tier; the order of the passes is
            :meth:`passes`.
        prefer_width: metres or None (default); within each overlap tier, selection prefers
            grasps at most this wide (measured on the cloud), meant to leave the Panda's fingers
            room for the part of the object the cameras did not see. It helped on the train
            objects and hurt on the test objects (:data:`PREFER_WIDTH`), so it is off. The order
            of the preferences is :meth:`tiers`.
        thin_last: metres or None (:data:`THIN_LAST`); the hands narrower than this (measured on
            the cloud) are left out of every one of the :meth:`passes`, which then run again with
            them only when none left a grasp; a thin hand so chosen is not the first pass's, so
            the planner searches again before sending it.
        far_shift: metres or None (:data:`FAR_SHIFT`); after centring, each hand slides along
            its closing direction towards the cameras' far side by ``far_shift`` times the
            cosine between its closing direction and the ray from the cameras' mean position
            to the hand, at most so far that :data:`FAR_CLEARANCE` is left between the seen
            points and the near finger's pad (the Panda's 0.08 m opening less what is seen
            between the fingers).
        max_mirror_span: metres or None (:data:`MAX_MIRROR_SPAN`); the fitted, collision-free
            hands whose mirror span (:func:`gpd.sim.hand.panda_mirror_span`, far side from the
            cameras' mean position) is wider than this are dropped before selection.
        hidden_width: metres or None (:data:`HIDDEN_WIDTH`); from a single view (an
            observation with one camera), the fitted, collision-free hands whose span between
            the fingers plus this times :func:`view_cosine` exceeds the width limit (the
            config's selection ``max_width``) are dropped before selection: the far side the
            view hides makes an object closed along the view wider than it looks. Several
            fused views see round it, so they get no allowance.
        round_width: whether a fitted, collision-free hand whose closing plane's circle
            (:func:`gpd.sim.hand.panda_round_fit`) is wider across than the width limit (the
            config's selection ``max_width``) is dropped before selection (:data:`ROUND_WIDTH`):
            a round object is as wide as its circle, whatever part of it the view saw.
        max_round_lean: radians or None (:data:`MAX_ROUND_LEAN`); the fitted, collision-free
            hands whose closing plane's circle (:func:`gpd.sim.hand.panda_round_fit`) predicts a
            pad lean beyond this or less than :data:`ROUND_CLEARANCE` of room for a finger on its
            way in are dropped before selection.
        min_span: metres or None (:data:`MIN_SPAN`); the fitted, collision-free hands whose span
            between the fingers is under this are dropped before selection.
        max_pad_tilt: radians in (0, pi/2) or None (:data:`MAX_PAD_TILT`); the fitted,
            collision-free hands whose pads would close on a surface tilted more than this across
            their width (:func:`gpd.sim.hand.panda_pad_tilt`: a box held across a corner) are
            dropped before selection.
        depth_every_tier: whether every tier, not only the first, asks for ``min_contact_depth``
            (:data:`DEPTH_EVERY_TIER`; nothing without ``min_contact_depth``).
        score_fitted: whether each fitted, collision-free hand is scored again on its image at the
            fitted pose, its score becoming the mean of the two (:data:`SCORE_FITTED`; image
            scorers only).
        slide_when_empty: metres or None (:data:`SLIDE_WHEN_EMPTY`); when the searches leave no
            grasp, one more search in which the hands the Panda check rejects slide along their
            hand axis, up to this far, to where they pass it (:meth:`feasible` ``slide``).
        max_searches: how many candidate searches (fresh draws of sample points on the same
            observation, their hands pooled) may run: a further one runs while selection finds no
            grasp in the first of the :meth:`passes` (:data:`MAX_SEARCHES`).
        avoid_radius: metres or None; after a failed grasp (:meth:`outcome`, told by the
            benchmark), the hands whose closing region's centre lies within this distance of a
            failed one's come after the rest in each tier, until a grasp succeeds or a round
            begins (:meth:`begin_round`) (:data:`AVOID_RADIUS`).
        seen_only: keep only the first tier's conditions (``max_unseen``, ``max_face_unseen``,
            ``min_contact_depth``) at each overlap: no unseen or middle tier, so that when no
            such hand is found the planner returns nothing (a precision operating point; under
            the VGN protocol that ends the round).
        seen_first: order the :meth:`tiers` by their unseen and width preferences first and by
            overlap within each: the first tier's conditions at ``fallback_overlap`` come before
            any hand at ``min_overlap`` (:data:`SEEN_FIRST`).
        max_extra_span: metres or None; in every tier, only the hands whose fingers at the
            fitted pose close on at most this much more than the width they were scored on
            (:meth:`FeasibleHands.fits_as_scored`, :data:`MAX_EXTRA_SPAN`): the push forward can
            carry a hand scored on a bottle's cap down onto its shoulder.
        shadow_length: metres; the unobserved volume behind each observed point reaches this far
            along the camera's ray (:func:`workspace_unobserved`, :data:`SHADOW_LENGTH`). From
            GIGA's side view, 30 degrees above the table, a tall object's shadow is longer than
            0.10 m.
        prefer_level: radians or None; within each of the :meth:`passes`, the hands whose closing
            direction leans at most this far out of the table plane (:func:`closing_tilt`) come
            before the others (:data:`PREFER_LEVEL`). It orders hands within a pass and does not
            make the planner search again.
        max_lever: metres or None (:data:`MAX_LEVER`); within each of the :meth:`passes`, and
            within the ``prefer_level`` groups, the hands whose weight would hang at most this far
            off the line between the pads (:meth:`FeasibleHands.short_lever`) come first. It
            orders hands within a pass and does not make the planner search again.
        prefer_face_unseen: a share in [0, 1] or None; within each of the :meth:`passes`, the
            hands whose fingers' inner faces are at most this share unobserved on their way in
            come first, before the ``prefer_level`` order (:data:`PREFER_FACE_UNSEEN`). Needs
            ``max_face_unseen``. Like the level preference, it orders hands within a pass.
        roi_inset: samples are drawn only inside the workspace shrunk by this many metres (the
            region of interest), so that none lies on a tray's walls; and a grasp whose closing
            region holds part of a known obstacle (a wall between the fingers) is dropped.
        rim: metres or None (:data:`RIM`); instead of ``roi_inset``, samples are drawn up to
            this far past the workspace's sides, at least :data:`RIM_CLEARANCE` from every known
            obstacle, and the cloud is cropped this much wider too (:func:`rim_region`); the
            unobserved volume the tiers read (``max_unseen``) is built over that wider square
            as well, since space outside it counts as seen (:meth:`reach`).
        fit_scorer: None (the default) or a scorer of images (a
            :class:`gpd.scoring.scorers.LeNetScorer` of a checkpoint trained on fit labels,
            ``gpd dataset sim --label fit``) whose ``probabilities(grasps, images)`` is each hand's
            chance that its target stays clear of the open pads; asked about every hand the
            shape limits leave, on the image the hand was scored on, it drops those under
            ``min_fit`` (:data:`MIN_FIT`) before selection: the width oracle's rule
            (experiments/sim_width_oracle.py) with an estimate in place of the truth.
        prefer_fit: a probability in (0, 1) or None (:data:`PREFER_FIT`); with ``fit_scorer``,
            within each of the :meth:`passes` the hands the fit model gives at least this chance
            of staying clear of the pads (:meth:`FeasibleHands.fitting`) come first, before the
            ``prefer_face_unseen`` order. It orders hands within a pass, drops none and does
            not make the planner search again.
    """

    def __init__(self, scorer, config: Config, rng: np.random.Generator, strategy: str = "select",
                 margin: float = 0.02, panda_check: bool = True, roi_inset: float = 0.01,
                 max_advance: float = 0.04, centre: bool = True, min_overlap: float = 0.02,
                 fallback_overlap: float | None = 0.01, max_unseen: float | None = MAX_UNSEEN,
                 prefer_width: float | None = PREFER_WIDTH, max_face_unseen: float | None = MAX_FACE_UNSEEN,
                 min_contact_depth: float | None = MIN_CONTACT_DEPTH,
                 fallback_unseen: float | None = FALLBACK_UNSEEN, max_searches: int = MAX_SEARCHES,
                 avoid_radius: float | None = AVOID_RADIUS, seen_only: bool = False,
                 seen_first: bool = SEEN_FIRST, max_extra_span: float | None = MAX_EXTRA_SPAN,
                 shadow_length: float = SHADOW_LENGTH, floor_overlap: float | None = FLOOR_OVERLAP,
                 floor_reach: float = FLOOR_REACH, prefer_score: float | None = PREFER_SCORE,
                 prefer_scope: str = PREFER_SCOPE, prefer_level: float | None = PREFER_LEVEL,
                 prefer_face_unseen: float | None = PREFER_FACE_UNSEEN, thin_last: float | None = THIN_LAST,
                 max_lever: float | None = MAX_LEVER,
                 far_shift: float | None = FAR_SHIFT, max_mirror_span: float | None = MAX_MIRROR_SPAN,
                 depth_every_tier: bool = DEPTH_EVERY_TIER, slide_when_empty: float | None = SLIDE_WHEN_EMPTY,
                 max_round_lean: float | None = MAX_ROUND_LEAN, min_span: float | None = MIN_SPAN,
                 max_pad_tilt: float | None = MAX_PAD_TILT,
                 score_fitted: bool = SCORE_FITTED, hidden_width: float | None = HIDDEN_WIDTH,
                 round_width: bool = ROUND_WIDTH, rim: float | None = RIM, fit_scorer=None,
                 min_fit: float = MIN_FIT, prefer_fit: float | None = PREFER_FIT):
        if strategy not in ("select", "random"):
            raise ValueError(f"GpdPlanner: strategy must be 'select' or 'random', got {strategy!r}")
        self.scorer, self.config, self.rng = scorer, config, rng
        self.strategy, self.margin = strategy, float(margin)
        self.panda_check = bool(panda_check)
        self.roi_inset = float(roi_inset)
        if rim is not None and not (math.isfinite(rim) and rim > 0):
            raise ValueError(f"GpdPlanner: rim must be positive metres or None, got {rim}")
        self.rim = None if rim is None else float(rim)
        self.max_advance = float(max_advance)
        self.centre, self.min_overlap = bool(centre), float(min_overlap)
        self.fallback_overlap = None if fallback_overlap is None else float(fallback_overlap)
        self.max_unseen = None if max_unseen is None else float(max_unseen)
        self.prefer_width = None if prefer_width is None else float(prefer_width)
        self.max_face_unseen = None if max_face_unseen is None else float(max_face_unseen)
        self.min_contact_depth = None if min_contact_depth is None else float(min_contact_depth)
        self.fallback_unseen = None if fallback_unseen is None else float(fallback_unseen)
        if int(max_searches) < 1:
            raise ValueError(f"GpdPlanner: max_searches must be >= 1, got {max_searches}")
        self.max_searches = int(max_searches)
        self.avoid_radius = None if avoid_radius is None else float(avoid_radius)
        if seen_only and max_unseen is None:
            raise ValueError("GpdPlanner: seen_only needs max_unseen")
        self.seen_only = bool(seen_only)
        self.seen_first = bool(seen_first)
        self.max_extra_span = None if max_extra_span is None else float(max_extra_span)
        if not shadow_length > 0:
            raise ValueError(f"GpdPlanner: shadow_length must be positive metres, got {shadow_length}")
        self.shadow_length = float(shadow_length)
        above = min([self.min_overlap] + ([] if self.fallback_overlap is None else [self.fallback_overlap]))
        if floor_overlap is not None and not 0 < floor_overlap < above:
            raise ValueError(f"GpdPlanner: floor_overlap must be positive and below the other overlaps ({above} m), "
                             f"got {floor_overlap}")
        if not floor_reach > 0:
            raise ValueError(f"GpdPlanner: floor_reach must be positive metres, got {floor_reach}")
        self.floor_overlap = None if floor_overlap is None else float(floor_overlap)
        self.floor_reach = float(floor_reach)
        if prefer_score is not None and not 0 < prefer_score < 1:
            raise ValueError(f"GpdPlanner: prefer_score must lie within (0, 1), got {prefer_score}")
        self.prefer_score = effective_prefer_score(prefer_score, config.selection.min_score)
        if prefer_scope not in PREFER_SCOPES:
            raise ValueError(f"GpdPlanner: prefer_scope must be one of {PREFER_SCOPES}, got {prefer_scope!r}")
        self.prefer_scope = prefer_scope
        if prefer_level is not None and not 0 <= prefer_level < math.pi / 2:
            raise ValueError(f"GpdPlanner: prefer_level must lie within [0, pi/2) radians, got {prefer_level}")
        self.prefer_level = None if prefer_level is None else float(prefer_level)
        if prefer_face_unseen is not None and not 0 <= prefer_face_unseen <= 1:
            raise ValueError(f"GpdPlanner: prefer_face_unseen must be a share in [0, 1], got {prefer_face_unseen}")
        if prefer_face_unseen is not None and self.max_face_unseen is None:
            raise ValueError("GpdPlanner: prefer_face_unseen needs max_face_unseen (the faces' shares are measured with it)")
        self.prefer_face_unseen = None if prefer_face_unseen is None else float(prefer_face_unseen)
        if thin_last is not None and not thin_last > 0:
            raise ValueError(f"GpdPlanner: thin_last must be positive metres, got {thin_last}")
        self.thin_last = None if thin_last is None else float(thin_last)
        if far_shift is not None and not far_shift > 0:
            raise ValueError(f"GpdPlanner: far_shift must be positive metres, got {far_shift}")
        self.far_shift = None if far_shift is None else float(far_shift)
        if max_mirror_span is not None and not max_mirror_span > 0:
            raise ValueError(f"GpdPlanner: max_mirror_span must be positive metres, got {max_mirror_span}")
        self.max_mirror_span = None if max_mirror_span is None else float(max_mirror_span)
        if max_lever is not None and not max_lever > 0:
            raise ValueError(f"GpdPlanner: max_lever must be positive metres, got {max_lever}")
        self.max_lever = None if max_lever is None else float(max_lever)
        if hidden_width is not None and not hidden_width >= 0:
            raise ValueError(f"GpdPlanner: hidden_width must be metres >= 0, got {hidden_width}")
        self.hidden_width = None if hidden_width is None else float(hidden_width)
        self.round_width = bool(round_width)
        if max_round_lean is not None and not 0 <= max_round_lean < math.pi / 2:
            raise ValueError(f"GpdPlanner: max_round_lean must lie within [0, pi/2) radians, got {max_round_lean}")
        self.max_round_lean = None if max_round_lean is None else float(max_round_lean)
        if min_span is not None and not min_span > 0:
            raise ValueError(f"GpdPlanner: min_span must be positive metres, got {min_span}")
        self.min_span = None if min_span is None else float(min_span)
        if max_pad_tilt is not None and not 0 < max_pad_tilt < math.pi / 2:
            raise ValueError(f"GpdPlanner: max_pad_tilt must lie within (0, pi/2) radians, got {max_pad_tilt}")
        self.max_pad_tilt = None if max_pad_tilt is None else float(max_pad_tilt)
        if fit_scorer is not None and not getattr(fit_scorer, "needs_images", False):
            raise ValueError("GpdPlanner: fit_scorer must score images (a LeNetScorer of a fit model)")
        if fit_scorer is not None and not scorer.needs_images:
            raise ValueError("GpdPlanner: fit_scorer reads the scored images, so it needs a scorer that scores images")
        if not 0 <= min_fit < 1:
            raise ValueError(f"GpdPlanner: min_fit must lie within [0, 1), got {min_fit}")
        if prefer_fit is not None and not 0 < prefer_fit < 1:
            raise ValueError(f"GpdPlanner: prefer_fit must lie within (0, 1), got {prefer_fit}")
        if prefer_fit is not None and fit_scorer is None:
            raise ValueError("GpdPlanner: prefer_fit needs a fit_scorer (the fit model's probabilities)")
        self.fit_scorer = fit_scorer
        self.min_fit = float(min_fit)
        self.prefer_fit = None if prefer_fit is None else float(prefer_fit)
        self.depth_every_tier = bool(depth_every_tier)
        if score_fitted and not scorer.needs_images:
            raise ValueError("GpdPlanner: score_fitted needs a scorer that scores images")
        self.score_fitted = bool(score_fitted)
        if slide_when_empty is not None and not slide_when_empty >= SLIDE_STEP:
            raise ValueError(f"GpdPlanner: slide_when_empty must be at least SLIDE_STEP ({SLIDE_STEP} m), got {slide_when_empty}")
        self.slide_when_empty = None if slide_when_empty is None else float(slide_when_empty)
        self._failed: list[np.ndarray] = []  # closing-region centres of the failed grasps (outcome)
        # the last observation's step 1 and unobserved volume, for the searches that follow on the
        # same cloud (:meth:`_preprocessed`, :meth:`_unobserved`)
        self._step1: tuple | None = None
        self._volume: tuple | None = None
        #: the last call: counts (candidates, searches, Panda-feasible, selection), the tier used
        #: (its index in :meth:`tiers` and its limits), and the first hand's overlap, unseen shares
        #: and contact depth
        self.last: dict | None = None

    def begin_round(self) -> None:
        """A new scene: forget the failed grasps (:meth:`outcome`)."""
        self._failed = []

    def outcome(self, T_world_hand: np.ndarray, success: bool) -> None:
        """What became of the grasp just executed (GPD hand pose (4, 4), world frame): with
        ``avoid_radius``, a failure is remembered until the next success or round, and the hands
        whose closing region's centre lies within ``avoid_radius`` of a remembered one's come
        after the others in each selection tier."""
        if success:
            self._failed = []
        elif self.avoid_radius is not None:
            self._failed.append(self._grip_centres(np.asarray(T_world_hand, dtype=np.float64).reshape(1, 4, 4))[0])

    @staticmethod
    def _grip_centres(T_cloud_hand: np.ndarray) -> np.ndarray:
        """(M, 3) metres: the middle of the Panda's closing region of each hand (M, 4, 4)."""
        from .hand import panda_closing_region

        lo, hi = panda_closing_region()
        return T_cloud_hand[:, :3, 3] + T_cloud_hand[:, :3, :3] @ ((lo + hi) / 2)

    def __call__(self, obs: Observation) -> Grasps:
        f = self.feasible(obs, prune=True)
        searches = 1
        while True:
            tier, away, keep, selection, limits, score_floor = self._select(f, obs)
            if self._first_pass_chose(selection, tier, away, score_floor, limits) or searches >= self.max_searches:
                break
            f = f.merged(self.feasible(obs, prune=True))  # nothing from the first pass: a fresh draw of samples
            searches += 1
        slid = False
        if not len(selection.grasps) and self.slide_when_empty is not None:
            # nothing at all: once more, with the hands the Panda check rejects slid clear along their axis
            f = self.feasible(obs, prune=True, slide=self.slide_when_empty)
            tier, away, keep, selection, limits, score_floor = self._select(f, obs)
            searches, slid = searches + 1, True
        overlap, unseen, face, depth, width, min_width = limits
        self.last = {"candidates": f.candidates, "searches": searches, "slid": slid, "tier": tier, "score_floor": score_floor,
                     "panda_feasible": int(keep.sum()),
                     "min_overlap": overlap, "max_unseen": unseen, "max_face_unseen": face, "min_contact_depth": depth,
                     "max_width": width, "min_width": min_width, "failures_avoided": len(self._failed),
                     "near_failure": not away and len(selection.grasps) > 0,
                     "selection": selection.counts, "funnel": f.funnel}
        grasps = selection.grasps
        if self.strategy == "random" and len(grasps):
            grasps = grasps[[int(self.rng.integers(len(grasps)))]]
        if len(grasps):  # what the planner knew of the hand it sends first
            from .hand import panda_closing_region, panda_mirror_span, panda_pad_tilt, panda_round_fit

            i = int(f.rows(grasps[:1])[0])
            above = f.cloud.points[above_table(f.cloud.points, f.table_plane)]
            camera = obs.T_world_cameras[:, :3, 3].mean(axis=0)
            mirror = panda_mirror_span(f.grasps.T_cloud_hand[i:i + 1], above, camera)
            fit = panda_round_fit(f.grasps.T_cloud_hand[i:i + 1], above, np.random.default_rng(ROUND_FIT_SEED))
            tip = float(panda_closing_region()[1][0])
            self.last["first"] = {"overlap": round(float(f.overlap[i]), 5), "unseen": round(float(f.unseen[i]), 4),
                                  "face_unseen": None if f.face_unseen is None else round(float(f.face_unseen[i]), 4),
                                  "contact_depth": None if f.contact_depth is None else round(float(f.contact_depth[i]), 5),
                                  "span": None if f.span is None else round(float(f.span[i]), 5),
                                  "tip_height": None if f.tip_height is None else round(float(f.tip_height[i]), 5),
                                  "tilt": round(float(closing_tilt(f.grasps.T_cloud_hand[i:i + 1], f.table_plane)[0]), 4),
                                  "mirror_span": round(float(mirror[0]), 5),
                                  "view_cos": round(float(view_cosine(f.grasps.T_cloud_hand[i:i + 1], camera)[0]), 4),
                                  "lever": round(float(f.lever([i])[0]), 5),
                                  "pad_tilt": round(float(panda_pad_tilt(f.grasps.T_cloud_hand[i:i + 1], above)[0]), 4),
                                  "round": None if not fit.fitted[0] else {
                                      "radius": round(float(fit.radius[0]), 5),
                                      "beyond_tips": round(float(fit.centre_x[0]) - tip, 5),
                                      "centre_y": round(float(fit.centre_y[0]), 5), "rms": round(float(fit.rms[0]), 5),
                                      "lean": round(float(fit.lean[0]), 4), "clearance": round(float(fit.clearance[0]), 5)},
                                  "slide": None if f.slide is None else round(float(f.slide[i]), 5),
                                  "fit": None if f.fit is None else round(float(f.fit[i]), 4)}
        return grasps

    def select(self, f: FeasibleHands, obs: Observation) -> tuple[Grasps, bool]:
        """Selection on the feasible hands of one search (:meth:`feasible`), as :meth:`__call__`
        runs it before searching again: the grasps selection admits, in its order (the
        ``"random"`` strategy then draws one of them), and whether the first of the
        :meth:`passes` left them away from remembered failures (when it did not,
        :meth:`__call__` would search again)."""
        tier, away, _, selection, limits, score_floor = self._select(f, obs)
        grasps = selection.grasps
        return grasps, self._first_pass_chose(selection, tier, away, score_floor, limits)

    def _first_pass_chose(self, selection, tier: int, away: bool, score_floor: float | None, limits: tuple) -> bool:
        """Whether :meth:`_select`'s answer (its selection, tier, away flag, score floor and
        limits) has grasps from the first of the :meth:`passes`, with the hands away from
        remembered failures and, with ``thin_last``, none of the thin ones admitted. (An empty
        answer has not chosen, even when the first pass is the only one.)"""
        return (bool(len(selection.grasps)) and away and (score_floor, tier) == self.passes()[0]
                and limits[-1] == self.thin_last)

    def _select(self, f: FeasibleHands, obs: Observation):
        """Selection (step 6) over the :meth:`passes` in turn until one leaves a grasp, each pass's
        hands away from remembered failures first (:meth:`outcome`; one go per pass while none
        is remembered) and, within those, in the groups of :meth:`_orders` (the preferences for
        seen inner faces, level closing and a short lever). Returns, for the pass that left a grasp (the last
        pass when none did): the index of its tier in :meth:`tiers`, whether it held the hands
        away from failures, the hands it admitted (M,) bool, the :class:`~gpd.selection.Selection`, the tier's limits
        (min overlap, max unseen, max face unseen, min contact depth, max width, min width; None: no
        limit), and the score the pass asked for beyond the config's (``prefer_score`` or
        None). With ``thin_last`` every pass runs first with it as the min width, then, when
        none left a grasp, again without."""
        from ..selection import select_grasps

        far = np.ones(len(f.grasps), dtype=bool)
        fits = f.fits_as_scored(self.max_extra_span)
        if self._failed and len(f.grasps):
            gap = np.linalg.norm(self._grip_centres(f.grasps.T_cloud_hand)[:, None] - np.array(self._failed)[None], axis=2)
            far = gap.min(axis=1) > self.avoid_radius
        aways = (True, False) if self._failed else (True,)
        orders = self._orders(f)
        tiers = self.tiers()
        sweeps = (None,) if self.thin_last is None else (self.thin_last, None)
        for min_width in sweeps:
            wide = f.grasps.width >= (0.0 if min_width is None else min_width)
            for score_floor, tier in self.passes():
                overlap, unseen, width = tiers[tier]
                first_tier = self._is_first(unseen)
                face = self.max_face_unseen if first_tier else None
                depth = self.min_contact_depth if first_tier or self.depth_every_tier else None
                scored = np.ones(len(f.grasps), dtype=bool) if score_floor is None else f.grasps.score >= score_floor
                admitted = (scored & (f.overlap >= overlap) & f.seen(unseen, face) & f.held_by_pads(depth) & fits
                            & (f.grasps.width <= (np.inf if width is None else width)) & wide)
                if self.floor_overlap is not None and overlap == self.floor_overlap:
                    admitted &= f.on_floor(self.floor_reach)
                limits = (overlap, unseen, face, depth, width, min_width)
                for away in aways:
                    for group in orders:
                        keep = admitted & (far if away else ~far) & group
                        selection = select_grasps(f.grasps[keep], f.cloud, f.config.hand, f.config.selection,
                                                  f.table_plane, list(obs.obstacles))
                        if len(selection.grasps):
                            return tier, away, keep, selection, limits, score_floor
        return tier, away, keep, selection, limits, score_floor

    def _orders(self, f: FeasibleHands) -> list[np.ndarray]:
        """The groups (each (M,) bool) that each selection pass tries in turn: with
        ``prefer_fit``, the hands the fit model gives at least that chance, then the rest; within
        each, with ``prefer_face_unseen``, the hands whose inner faces are at most that share unseen, then
        the rest; within each, with ``prefer_level``, the level hands, then the rest; within each,
        with ``max_lever``, the hands with a short lever, then the rest. One group of all the
        hands without any of these preferences."""
        groups = [np.ones(len(f.grasps), dtype=bool)]
        prefs = [f.fitting(self.prefer_fit) if self.prefer_fit is not None else None,
                 f.seen(None, self.prefer_face_unseen) if self.prefer_face_unseen is not None else None,
                 f.level(self.prefer_level) if self.prefer_level is not None else None,
                 f.short_lever(self.max_lever) if self.max_lever is not None and len(f.grasps) else None]
        for mask in prefs:
            if mask is not None:
                groups = [g & m for g in groups for m in (mask, ~mask)]
        return groups

    def _is_first(self, unseen: float | None) -> bool:
        """Whether a tier with this unseen limit is a first tier (``max_unseen``, with the
        inner-face and contact-depth conditions)."""
        return unseen is not None and unseen == self.max_unseen

    def passes(self) -> list[tuple[float | None, int]]:
        """The ``(score_floor, tier)`` passes selection runs in turn: the score each asks for beyond
        the config's (``prefer_score``, or None) and the index of its limits in :meth:`tiers`.
        Without ``prefer_score``, each tier once. With it and ``prefer_scope`` ``"all"``, every
        tier on the preferred hands, then every tier on all. With ``"seen"``, the same over the
        first tiers, then the same over the other tiers."""
        tiers = self.tiers()
        floors = (None,) if self.prefer_score is None else (self.prefer_score, None)
        if self.prefer_score is None or self.prefer_scope == "all":
            groups = [list(range(len(tiers)))]
        else:
            first = [t for t, (_, unseen, _) in enumerate(tiers) if self._is_first(unseen)]
            groups = [first, [t for t in range(len(tiers)) if t not in first]]
        return [(s, t) for group in groups for s in floors for t in group]

    def tiers(self) -> list[tuple[float, float | None, float | None]]:
        """The ``(min_overlap, max_unseen, max_width)`` limits selection tries in turn until one
        leaves a grasp (None: no limit). For each overlap (``min_overlap``, then
        ``fallback_overlap``, then ``floor_overlap``, whose tiers also ask for the fingertips
        on the floor) and each width preference (``prefer_width``, then none): the first
        tier (``max_unseen``, with the inner-face and contact-depth conditions), the middle one
        (``fallback_unseen``), then any hand (neither with ``seen_only``). A preference that is
        None drops out; without ``max_unseen`` there is no middle tier either. With
        ``seen_first`` the overlaps are the innermost loop instead: each unseen and width
        preference at ``min_overlap`` and then at ``fallback_overlap`` before the next
        preference."""
        overlaps = [self.min_overlap] + ([self.fallback_overlap] if self.fallback_overlap is not None
                                         and self.fallback_overlap < self.min_overlap else [])
        overlaps += [] if self.floor_overlap is None else [self.floor_overlap]
        unseens = [None]
        if self.max_unseen is not None:
            middle = ([self.fallback_unseen] if self.fallback_unseen is not None
                      and self.fallback_unseen > self.max_unseen else [])
            unseens = [self.max_unseen] + ([] if self.seen_only else middle + [None])
        prefs = []
        for width in (self.prefer_width, None):
            for unseen in unseens:
                if (unseen, width) not in prefs:
                    prefs.append((unseen, width))
        if self.seen_first:
            return [(o, u, w) for u, w in prefs for o in overlaps]
        return [(o, u, w) for o in overlaps for u, w in prefs]

    def feasible(self, obs: Observation, prune: bool = False, keep_images: bool = False,
                 slide: float | None = None) -> FeasibleHands:
        """Algorithm 1 up to selection, with the robot's own steps between scoring and selection:
        the scored hands the Panda can reach, pushed forward (``max_advance``), centred
        (``centre``) and collision-free, with their fingers' overlap and unseen shares (whole
        fingers and, with ``max_face_unseen``, their inner faces) and, with
        ``min_contact_depth``, where their pads would first meet the object. With ``prune``,
        the hands that selection would drop wherever they are pushed or slid (score under the
        config's ``min_score``, width or approach out of its limits:
        :func:`gpd.selection.kept_wherever`) are dropped before those steps, which leaves the
        selection unchanged and skips most of their cost. With ``keep_images``, each hand's scored
        image is kept (:attr:`FeasibleHands.images`; with a scorer that needs images). With
        ``slide`` (metres), a fitted hand the Panda check rejects slides along its hand axis to the
        nearest pose within that reach that passes it (:func:`gpd.sim.hand.panda_axis_slide`,
        :data:`SLIDE_STEP`; :attr:`FeasibleHands.slide`), and is dropped only when none does."""
        from ..pipeline import find_candidates, score_candidates
        from ..selection import pose_free_tests
        from .hand import (panda_axis_slide, panda_collision_free, panda_contact_depth, panda_face_unseen, panda_grip,
                           panda_tip_height, panda_unseen)

        if keep_images and not self.scorer.needs_images:
            raise ValueError("GpdPlanner.feasible: keep_images needs a scorer that scores images")
        reach = self.reach(obs.workspace)
        ws = reach + self.margin * np.array([-1, 1, -1, 1, -1, 1])
        cfg = self.config.replace(preprocess=dataclasses.replace(self.config.preprocess, workspace=tuple(ws)))
        if self.strategy == "random":
            cfg = cfg.replace(selection=dataclasses.replace(cfg.selection, top_k=10 ** 9, height_weight=0.0,
                                                            top_weight=0.0, cluster=False))
        # Algorithm 1 as gpd detect runs it, with the robot's own check between scoring and selection
        x0, x1, y0, y1, z0, z1 = obs.workspace
        d = self.roi_inset
        if self.rim is None:
            roi = RegionOfInterest.from_box((x0 + d, x1 - d, y0 + d, y1 - d, z0, z1))
        else:
            roi = rim_region(obs.cloud.points, obs.workspace, self.rim, obs.obstacles)
        cand = find_candidates(obs.cloud, cfg, self.rng, roi=roi, label=not self.scorer.needs_images,
                               preprocessed=self._preprocessed(obs.cloud, cfg.preprocess))
        grasps = cand.grasps
        if obs.obstacles and len(grasps):
            grasps = grasps[~obstacle_between_fingers(grasps.T_cloud_hand, obs.obstacles, cfg.hand)]
        scored, images, _ = score_candidates(grasps, cand.cloud, cfg, self.scorer, tree=cand.tree,
                                             keep_images=keep_images or self.fit_scorer is not None)
        tests = pose_free_tests(scored, cfg.hand, cfg.selection)
        limits = tests["width"] & tests["approach"]
        kept_anywhere = limits & tests["score"]  # gpd.selection.kept_wherever
        funnel = {"candidates": len(cand.grasps), "clear_of_obstacles": len(grasps), "width": int(tests["width"].sum()),
                  "approach": int(limits.sum()), "score": int(kept_anywhere.sum()),
                  "best_score": round(float(scored.score[limits].max()), 4) if limits.any() else None}
        rows = np.arange(len(scored))  # which scored hand (and image) each remaining one is
        if prune:
            rows = rows[kept_anywhere]
            scored = scored[rows]
        camera = obs.T_world_cameras[:, :3, 3].mean(axis=0)
        # the points over the table, for every step that measures what is between the fingers
        above = cand.cloud.points[above_table(cand.cloud.points, cand.table_plane)]
        scored, overlap, span = self._fit_panda(scored, cand.cloud.points, cand.table_plane, camera, above)
        slid = None
        if self.panda_check and len(scored):
            if slide is None:
                free = panda_collision_free(scored.T_cloud_hand, cand.cloud.points)
            else:
                slid, free = panda_axis_slide(scored.T_cloud_hand, cand.cloud.points, slide, SLIDE_STEP)
                moved = free & (slid != 0)
                if moved.any():  # the slid hands hold something else between their fingers now
                    T = np.array(scored.T_cloud_hand)
                    T[moved, :3, 3] += slid[moved, None] * T[moved, :3, 2]
                    scored = dataclasses.replace(scored, T_cloud_hand=T)
                    _, overlap[moved], _, _, span[moved] = panda_grip(T[moved], above)
                slid = slid[free]
            scored, overlap, span, rows = _masked(free, scored, overlap, span, rows)
        funnel["panda_free"] = int(kept_anywhere[rows].sum())
        if self.max_mirror_span is not None and len(scored):
            from .hand import panda_mirror_span

            narrow = panda_mirror_span(scored.T_cloud_hand, above, camera) <= self.max_mirror_span
            scored, overlap, span, rows, slid = _masked(narrow, scored, overlap, span, rows, slid)
        if (self.hidden_width is not None and len(scored) and cfg.selection.max_width is not None
                and len(obs.T_world_cameras) == 1):  # fused views see round the far side
            fits = fits_the_view(scored.T_cloud_hand, span, camera, self.hidden_width, cfg.selection.max_width,
                                 up_direction(cfg))
            scored, overlap, span, rows, slid = _masked(fits, scored, overlap, span, rows, slid)
        round_width = self.round_width and cfg.selection.max_width is not None
        if (self.max_round_lean is not None or round_width) and len(scored):
            from .hand import panda_round_fit

            fit = panda_round_fit(scored.T_cloud_hand, above, np.random.default_rng(ROUND_FIT_SEED))
            bad = np.zeros(len(scored), dtype=bool)
            if self.max_round_lean is not None:
                bad |= (fit.lean > self.max_round_lean) | (fit.clearance < ROUND_CLEARANCE)
            if round_width:
                bad |= 2 * fit.radius > cfg.selection.max_width
            ok = ~(fit.fitted & bad)
            scored, overlap, span, rows, slid = _masked(ok, scored, overlap, span, rows, slid)
        if self.min_span is not None and len(scored):
            scored, overlap, span, rows, slid = _masked(span >= self.min_span, scored, overlap, span, rows, slid)
        if self.max_pad_tilt is not None and len(scored):
            from .hand import panda_pad_tilt

            square = panda_pad_tilt(scored.T_cloud_hand, above) <= self.max_pad_tilt
            scored, overlap, span, rows, slid = _masked(square, scored, overlap, span, rows, slid)
        fit = None
        if self.fit_scorer is not None:  # the width the view hides, as the fit model reads the image
            fit = self.fit_scorer.probabilities(scored, images[rows]) if len(scored) else np.zeros(0)
            scored, overlap, span, rows, slid, fit = _masked(fit >= self.min_fit, scored, overlap, span, rows, slid, fit)
        funnel["shape_limits"] = int(kept_anywhere[rows].sum())
        if self.score_fitted and len(scored):  # the pose the Panda will take, scored too
            again = score_candidates(scored, cand.cloud, cfg, self.scorer, tree=cand.tree)[0].score
            scored = scored.with_scores((scored.score + again) / 2)
        unseen, face = np.zeros(len(scored)), None
        if self.max_unseen is not None and len(scored):
            volume = self._unobserved(cand.cloud, reach)  # over the rim too: outside it counts as seen
            unseen = panda_unseen(scored.T_cloud_hand, volume)
            if self.max_face_unseen is not None:
                face = panda_face_unseen(scored.T_cloud_hand, volume)
        depth = None
        if self.min_contact_depth is not None:
            depth = panda_contact_depth(scored.T_cloud_hand, above)
        tips = None
        if self.floor_overlap is not None and cand.table_plane is not None:
            tips = panda_tip_height(scored.T_cloud_hand, cand.table_plane)
        kept = None
        if images is not None and keep_images:
            kept = images[rows]
        elif keep_images:
            kept = np.zeros((0, cfg.image.channels, cfg.image.size, cfg.image.size), np.uint8)
        return FeasibleHands(scored, overlap, unseen, cand.cloud, cand.table_plane, cfg, len(cand.grasps), face, depth,
                             span, tips, kept, funnel, slid, fit)

    def _preprocessed(self, cloud: Cloud, config):
        """Step 1 of Algorithm 1 (:func:`gpd.preprocess.preprocess`) on ``cloud`` with the
        preprocessing ``config``: computed once for the same Cloud object and config and kept
        until another comes, so the searches a call runs again on one observation (and the
        slide's) share it. Step 1 draws nothing from the planner's generator, so the hands are
        those of computing it each time."""
        from ..preprocess import preprocess

        if self._step1 is None or self._step1[0] is not cloud or self._step1[1] != config:
            self._step1 = (cloud, config, preprocess(cloud, config))
        return self._step1[2]

    def reach(self, workspace) -> np.ndarray:
        """(6,) metres, xmin xmax ymin ymax zmin zmax: the ``workspace`` grown by ``rim`` on its
        four sides (not the top or bottom), or the workspace itself with no rim; the crop (plus
        ``margin``) and the unobserved volume (:func:`workspace_unobserved`) are built over it."""
        sides = np.array([-1.0, 1.0, -1.0, 1.0, 0.0, 0.0])
        return np.asarray(workspace, dtype=np.float64) + (0.0 if self.rim is None else self.rim) * sides

    def _unobserved(self, cloud: Cloud, workspace):
        """:func:`workspace_unobserved` of the preprocessed ``cloud`` over ``workspace`` with the
        planner's ``shadow_length``, kept like :meth:`_preprocessed` for the same Cloud object."""
        key = (tuple(float(v) for v in workspace), self.shadow_length)
        if self._volume is None or self._volume[0] is not cloud or self._volume[1] != key:
            self._volume = (cloud, key, workspace_unobserved(cloud, workspace, length=self.shadow_length))
        return self._volume[2]

    def _fit_panda(self, grasps: Grasps, points: np.ndarray, table_plane,
                   camera: np.ndarray | None = None, above: np.ndarray | None = None) -> tuple[Grasps, np.ndarray, np.ndarray]:
        """The robot's own push (``max_advance``), centring (``centre``) and slide to the far side
        (``far_shift``, from ``camera`` (3,), the cameras' mean position, cloud frame, metres) of
        the scored hands against the cloud ``points`` (N, 3), their fingers' overlap with what is
        between them (M,) and its span along the closing direction (M,), metres (the table left
        out: ``above``, the points over ``table_plane`` (:func:`above_table`), found here when not
        given)."""
        from .hand import advanced, panda_advance, panda_closing_region, panda_grip

        if not len(grasps):
            return grasps, np.zeros(0), np.zeros(0)
        pushed = np.zeros(len(grasps))
        if self.max_advance > 0:
            pushed = panda_advance(grasps.T_cloud_hand, points, self.max_advance)
            grasps = advanced(grasps, pushed)
        if above is None:  # the table is not something to hold
            above = points[above_table(points, table_plane)]
        if self.centre:
            _, _, offset, axis_offset, _ = panda_grip(grasps.T_cloud_hand, above)
            half_pad = float(panda_closing_region()[1][2])
            T = np.array(grasps.T_cloud_hand)
            T[:, :3, 3] += offset[:, None] * T[:, :3, 1] + np.clip(axis_offset, -half_pad, half_pad)[:, None] * T[:, :3, 2]
            if self.far_shift is not None and camera is not None:
                T[:, :3, 3] += far_slide(T, above, camera, self.far_shift)[:, None] * T[:, :3, 1]
            grasps = dataclasses.replace(grasps, T_cloud_hand=T)
            if self.max_advance > 0:  # what is ahead changed; the push stays within max_advance in all
                more = np.minimum(panda_advance(grasps.T_cloud_hand, points, self.max_advance), self.max_advance - pushed)
                grasps = advanced(grasps, more)
        _, overlap, _, _, span = panda_grip(grasps.T_cloud_hand, above)
        return grasps, overlap, span


def _masked(keep: np.ndarray, *arrays):
    """Each of ``arrays`` (the hands' Grasps and their parallel per-hand arrays) cut to the hands
    where ``keep`` ((M,) bool) holds; a None stays None."""
    return tuple(None if a is None else a[keep] for a in arrays)


def planner_from_name(name: str, rng: np.random.Generator, model: str | None = None, threads: int = 1,
                      samples: int | None = None, base: Config = Config(), min_score: float = MIN_SCORE,
                      max_width: float = PANDA_MAX_WIDTH, search_floor: float | None = None,
                      reflections: tuple[str, ...] = REFLECTIONS, cluster: bool = False, fit_model: str | None = None,
                      **options):
    """A :class:`GpdPlanner` by contingency name: "gpd" (the LeNet ``model``, default
    :func:`gpd.shipped.sim_model_path`, with selection), "random" (the same, no selection strategy),
    "antipodal" (no classification: the antipodal scorer with selection). ``options`` go to
    :class:`GpdPlanner` (e.g. ``max_advance``); ``min_score``, ``max_width``, ``search_floor``
    (metres) and ``cluster`` go to :func:`sim_config`; ``reflections`` (:data:`REFLECTIONS`) to the LeNet scorer
    (:class:`gpd.scoring.scorers.LeNetScorer`; the antipodal scorer takes none); ``fit_model``, a
    checkpoint trained on fit labels (``gpd dataset sim --label fit``), becomes the planner's
    ``fit_scorer``."""
    from ..config import ImageConfig
    from ..scoring.scorers import AntipodalScorer, LeNetScorer

    cfg = sim_config(base, min_score=min_score, max_width=max_width, search_floor=search_floor, cluster=cluster)
    if samples is not None:
        cfg = cfg.replace(search=dataclasses.replace(cfg.search, num_samples=int(samples)))
    if name == "antipodal":
        if reflections or fit_model is not None:
            raise ValueError("planner_from_name: the antipodal scorer scores no images, so it takes no reflections "
                             "and no fit model")
        return GpdPlanner(AntipodalScorer(), cfg, rng, **options)
    if name not in ("gpd", "random"):
        raise ValueError(f"unknown planner {name!r}: gpd, random or antipodal")
    scorer = LeNetScorer.from_path(model or sim_model_path(), threads=threads, reflections=reflections)
    if cfg.image == ImageConfig():
        cfg = cfg.replace(image=scorer.image_config)
    scorer.check_compatible(cfg.image, cfg.hand)
    fit_scorer = None
    if fit_model is not None:
        fit_scorer = LeNetScorer.from_path(fit_model, threads=threads)
        fit_scorer.check_compatible(cfg.image, cfg.hand)
    return GpdPlanner(scorer, cfg, rng, strategy="select" if name == "gpd" else "random", fit_scorer=fit_scorer,
                      **options)


def workspace_box(half: float, height: float) -> tuple[float, float, float, float, float, float]:
    """(xmin, xmax, ymin, ymax, zmin, zmax): the square ``+/- half`` metres over the table, up to
    ``height`` metres."""
    return (-half, half, -half, half, 0.0, height)


__all__ = ["effective_prefer_score", "GpdPlanner", "Observation", "planner_from_name", "sim_config", "workspace_box"]
