"""``gpd bench ...``: the command-line face of :mod:`gpd.bench`."""
from __future__ import annotations

import argparse
import dataclasses
import functools
import math
import os
import sys

from ..errors import GpdInputError
from ..io.atomic import check_output


# The Cornell folder's default, for --help (gpd.bench.circles.DEFAULT_CORNELL is the path itself;
# importing that module here would load torch for every `gpd` command).
DEFAULT_HELP = os.path.join("..", "shared", "data", "cornell")


def write_results(path: str | None, res: dict) -> None:
    """Write a benchmark's results to ``path`` atomically and say so; nothing when ``path`` is None."""
    if path:
        from ..io.grasps import write_json_atomic

        write_json_atomic(path, res)
        print(f"wrote {path}")


def cmd_bench_circles(args) -> int:
    import torch

    from ..graspcnn.checkpoint import load_circle_model
    from ..shipped import shipped_circle_model_path
    from .circles import DEFAULT_CORNELL, bench_circles

    check_output("--json", args.json)
    if args.threads is not None:
        if args.threads < 1:
            raise GpdInputError(f"--threads: must be >= 1, got {args.threads}")
        torch.set_num_threads(args.threads)
    if args.repeats < 1:
        raise GpdInputError(f"--repeats: must be >= 1, got {args.repeats}")
    model = args.model or shipped_circle_model_path()
    det = load_circle_model(model)
    res = bench_circles(det, args.cornell or DEFAULT_CORNELL, images=args.images, repeats=args.repeats)
    res["model"] = model
    print(f"{model}: {res['n_images']} {res['images']} Cornell images (split seed {res['split_seed']}, "
          f"{res['train_images']} used for training)")
    print(f"  circle metric    {100 * res['circle_accuracy']:5.1f} %   (angle < 30 deg, circle IoU > 0.5; paper 96.5 %)")
    print(f"  rectangle metric {100 * res['rectangle_accuracy']:5.1f} %   (angle < 30 deg, IoU > 0.25)")
    print(f"  speed            {res['fps']['median_fps']:5.1f} fps at {res['fps']['image'][1]}x{res['fps']['image'][0]}, "
          f"{res['threads']} threads (best {res['fps']['best_fps']:.1f})")
    write_results(args.json, res)
    return 0


def cmd_bench_recall(args) -> int:
    from .recall import bench_recall

    for flag, path in (("--json", args.json), ("--plot", args.plot)):
        check_output(flag, path)
    if not 0 < args.precision <= 1:
        raise GpdInputError(f"--precision: must be in (0, 1], got {args.precision}")
    if args.threads is not None and args.threads < 1:
        raise GpdInputError(f"--threads: must be >= 1, got {args.threads}")
    res = bench_recall(args.model, args.dataset, precision=args.precision, part=args.part, by=args.split,
                       threads=args.threads)
    pct = f"{100 * args.precision:g}%"
    print(f"{args.model} on {args.dataset} ({args.part}, {res['n']} exemplars, {res['positives']} positive, "
          f"{res['channels']} channels)")
    print(f"  accuracy {res['accuracy']:.3f}  recall {res['recall']:.3f}  recall at {pct} precision "
          f"{res['recall_at_precision']:.3f}  average precision {res['average_precision']:.3f}")
    worst = sorted(res["per_object"].items(), key=lambda kv: kv[1]["accuracy"])
    print(f"  per object ({len(worst)}): accuracy from {worst[0][1]['accuracy']:.3f} ({worst[0][0]}) "
          f"to {worst[-1][1]['accuracy']:.3f} ({worst[-1][0]})")
    if args.plot:
        from .. import viz

        c = res["pr_curve"]
        ra = res["recall_at_precision"]
        viz.write_pr_png(args.plot, {os.path.basename(args.model): (c["recall"], c["precision"])},
                         title=f"RA{pct.rstrip('%')}P {ra:.3f}",
                         marks={os.path.basename(args.model): (ra, args.precision)} if ra > 0 else None)
        print(f"wrote {args.plot}")
    write_results(args.json, res)
    return 0


class SnapshotWriter:
    """``on_attempt`` of :func:`gpd.sim.clutter.run_round`: one PNG per attempt in ``folder``, the
    camera's cloud near the workspace with the grasp sent (``hand``, :class:`gpd.types.HandGeometry`),
    named by seed, round, attempt and outcome. A class, so that benchmark workers can take it."""

    def __init__(self, folder: str, hand):
        os.makedirs(folder, exist_ok=True)
        self.folder, self.hand = folder, hand

    def __call__(self, log, entry, obs, grasps):
        from .. import viz

        tag = "success" if entry["success"] else entry["failure"]
        path = os.path.join(self.folder, f"seed{log.seed}_round{log.index:03d}_"
                                         f"attempt{entry['attempt']:02d}_{tag}.png")
        pts = obs.cloud.points
        x0, x1, y0, y1, z0, z1 = obs.workspace
        pts = pts[(pts[:, 0] > x0 - 0.05) & (pts[:, 0] < x1 + 0.05) & (pts[:, 1] > y0 - 0.05) &
                  (pts[:, 1] < y1 + 0.05) & (pts[:, 2] > z0 - 0.02) & (pts[:, 2] < z1)]
        viz.write_png(path, pts, grasps[:1] if len(grasps) else grasps, self.hand,
                      point_colors=viz.height_colors(pts))


def _torch_threads(n: int) -> None:
    """A benchmark worker's set-up: torch's CPU threads."""
    import torch

    torch.set_num_threads(int(n))


def _share_or_off(flag: str, value: float, what: str = "it") -> float | None:
    """A share option in [0, 1] where 1 turns ``what`` off (None); a one-line error otherwise."""
    if not 0 <= value <= 1:
        raise GpdInputError(f"{flag}: must be a share within 0-1 (1 turns {what} off), got {value}")
    return None if value >= 1 else float(value)


def _mm_or_off(flag: str, value: float, upper: float, what: str = "it") -> float | None:
    """A millimetre option in [0, ``upper``] where 0 turns ``what`` off (None), in metres; a
    one-line error otherwise."""
    if not 0 <= value <= upper:
        raise GpdInputError(f"{flag}: must be within 0-{upper:g} mm (0 turns {what} off), got {value}")
    return None if value == 0 else value / 1000.0


def _deg_or_off(flag: str, value: float, what: str = "it") -> float | None:
    """A degree option in [0, 90) where 0 turns ``what`` off (None), in radians; a one-line error
    otherwise."""
    if not 0 <= value < 90:
        raise GpdInputError(f"{flag}: must be at least 0 and under 90 degrees (0 turns {what} off), got {value:g}")
    return None if value == 0 else math.radians(value)


def _positive_mm(flag: str, value: float, upper: float, what: str = "") -> float:
    """A millimetre option in (0, ``upper``] (``what`` names the upper bound), in metres; a
    one-line error otherwise."""
    if not 0 < value <= upper:
        raise GpdInputError(f"{flag}: must be within (0, {upper:g}] mm{what}, got {value:g}")
    return value / 1000.0


def _off_mm(metres: float | None) -> float:
    """A metre constant as the millimetre default of an option where 0 means off (None)."""
    return 0.0 if metres is None else metres * 1000


def _off_mm_words(metres: float | None) -> str:
    """How a help text gives :func:`_off_mm`'s default: ``"0: off"`` or the millimetres."""
    return "0: off" if metres is None else f"{metres * 1000:g}"


def cmd_bench_clutter(args) -> int:
    from ..dataset.build import code_version
    from ..dataset.meshes import mesh_list
    from .clutter import CONTINGENCIES, RoundJournal, journal_path, object_pool, pool_width
    from ..sim.clutter import SUCCESS_OPENINGS, paper_protocol, protocol_execution, run_benchmark, vgn_protocol
    from ..shipped import sim_model_path
    from ..sim.hand import PANDA_MAX_OPENING
    from ..sim.planner_defaults import SLIDE_STEP
    from ..sim.planners import effective_prefer_score, planner_from_name
    from ..sim.world import ObjectPhysics
    from ..scoring.scorers import parse_reflections
    from ..types import HandGeometry

    check_output("--json", args.json)
    if args.rounds < 1 or args.seeds < 1:
        raise GpdInputError("--rounds and --seeds: must be >= 1")
    if args.first_round < 0:
        raise GpdInputError(f"--first-round: must be >= 0, got {args.first_round}")
    if args.samples is not None and args.samples < 1:
        raise GpdInputError(f"--samples: must be >= 1, got {args.samples}")
    if args.threads is not None and args.threads < 1:
        raise GpdInputError(f"--threads: must be >= 1, got {args.threads}")
    if args.workers < 1:
        raise GpdInputError(f"--workers: must be >= 1, got {args.workers}")
    if not 0.0 <= args.min_score < 1.0:
        raise GpdInputError(f"--min-score: must be within [0, 1), got {args.min_score}")
    if not 0 <= args.prefer_score < 1:
        raise GpdInputError(f"--prefer-score: must be within [0, 1) (0 turns it off), got {args.prefer_score}")
    prefer_score = effective_prefer_score(args.prefer_score or None, args.min_score)  # 0: off
    if args.max_searches < 1:
        raise GpdInputError(f"--max-searches: must be >= 1, got {args.max_searches}")
    if not 0 <= args.max_advance_mm <= 100:
        raise GpdInputError(f"--max-advance-mm: must be within 0-100 mm, got {args.max_advance_mm}")
    max_advance = args.max_advance_mm / 1000.0
    max_unseen = _share_or_off("--max-unseen", args.max_unseen, "the preference")
    max_face_unseen = _share_or_off("--max-face-unseen", args.max_face_unseen)
    fallback_unseen = _share_or_off("--fallback-unseen", args.fallback_unseen)
    min_contact_depth = _mm_or_off("--min-contact-depth-mm", args.min_contact_depth_mm, 40)
    prefer_width = _mm_or_off("--prefer-width-mm", args.prefer_width_mm, 80, "the preference")
    thin_last = _mm_or_off("--thin-last-mm", args.thin_last_mm, 80, "the rule")
    far_shift = _mm_or_off("--far-shift-mm", args.far_shift_mm, 40, "the slide")
    max_mirror_span = _mm_or_off("--max-mirror-span-mm", args.max_mirror_span_mm, 80, "the limit")
    hidden_width = _mm_or_off("--hidden-width-mm", args.hidden_width_mm, 40, "the view's allowance")
    slide_when_empty = _mm_or_off("--slide-when-empty-mm", args.slide_when_empty_mm, 40, "the slide")
    rim = _mm_or_off("--rim-mm", args.rim_mm, 100, "the rim")
    if slide_when_empty is not None and slide_when_empty < SLIDE_STEP:
        raise GpdInputError(f"--slide-when-empty-mm: must be 0 (off) or at least the {SLIDE_STEP * 1000:g} mm step, "
                            f"got {args.slide_when_empty_mm:g}")
    prefer_level = _deg_or_off("--prefer-level-deg", args.prefer_level_deg, "the preference")
    if args.max_round_lean_deg is not None and not 0 <= args.max_round_lean_deg < 90:
        raise GpdInputError(f"--max-round-lean-deg: must be at least 0 and under 90 degrees, got {args.max_round_lean_deg:g}")
    max_round_lean = None if args.max_round_lean_deg is None else math.radians(args.max_round_lean_deg)
    max_pad_tilt = _deg_or_off("--max-pad-tilt-deg", args.max_pad_tilt_deg, "the limit")
    min_span = _mm_or_off("--min-span-mm", args.min_span_mm, 80, "the floor")
    max_lever = _mm_or_off("--max-lever-mm", args.max_lever_mm, 300, "the preference")
    reflections = parse_reflections("--reflect", args.reflect)
    prefer_face_unseen = _share_or_off("--prefer-face-unseen", args.prefer_face_unseen, "the preference")
    if prefer_face_unseen is not None and max_face_unseen is None:
        raise GpdInputError("--prefer-face-unseen: needs --max-face-unseen below 1 (the faces' shares are measured with it)")
    shadow_length = _positive_mm("--shadow-length-mm", args.shadow_length_mm, 1000)
    max_extra_span = _mm_or_off("--max-extra-span-mm", args.max_extra_span_mm, 80, "the check")
    avoid_radius = _mm_or_off("--avoid-failures-mm", args.avoid_failures_mm, 300, "the memory of failed grasps")
    floor_overlap = _mm_or_off("--floor-overlap-mm", args.floor_overlap_mm, 9, "the floor tier")
    search_floor = _mm_or_off("--search-floor-mm", args.search_floor_mm, 20, "the search's floor")
    max_width = _positive_mm("--max-width-mm", args.max_width_mm, PANDA_MAX_OPENING * 1000, " (the Panda's opening)")
    if args.success_opening_mm is not None and not 0 <= args.success_opening_mm < PANDA_MAX_OPENING * 1000:
        raise GpdInputError(f"--success-opening-mm: must be at least 0 and under the Panda's {PANDA_MAX_OPENING * 1000:g} mm "
                            f"opening, got {args.success_opening_mm:g}")
    success_opening = round((SUCCESS_OPENINGS[args.protocol] if args.success_opening_mm is None
                             else args.success_opening_mm / 1000.0), 6)  # metres, as the results record it
    if args.seen_only and max_unseen is None:
        raise GpdInputError("--seen-only: needs the first tier (--max-unseen below 1)")
    try:  # ObjectPhysics holds the limits
        physics = ObjectPhysics(vhacd_resolution=args.vhacd_resolution, vhacd_concavity=args.vhacd_concavity)
    except ValueError as e:
        raise GpdInputError(f"--vhacd-concavity / --vhacd-resolution: {e}") from None
    if args.protocol == "paper":
        if args.scene not in (None, "tray"):
            raise GpdInputError("--scene: the paper's protocol pours the objects into a tray (leave --scene out)")
        planner_name, cameras = CONTINGENCIES[args.contingency or "active"]
        planner_name = args.planner or planner_name
        cameras = args.cameras or cameras
        if args.object_scale is not None:
            raise GpdInputError("--object-scale: only for --protocol vgn (the paper's objects are full size)")
        protocol = paper_protocol(cameras, objects=args.objects_per_round or 10)
        label = f"paper, {args.contingency or 'active'}"
    else:
        if args.contingency:
            raise GpdInputError("--contingency: only for --protocol paper (use --planner and --cameras)")
        planner_name = args.planner or "gpd"
        if args.object_scale is not None and not 0 < args.object_scale[0] <= args.object_scale[1] <= 10:
            raise GpdInputError(f"--object-scale: need 0 < LOW <= HIGH <= 10, got {args.object_scale[0]:g} {args.object_scale[1]:g}")
        protocol = vgn_protocol(args.scene or "pile", args.cameras or "side", objects=args.objects_per_round or 5,
                                object_scale=args.object_scale)
        lo, hi = protocol.object_scale
        label = (f"vgn {protocol.scene}, {protocol.cameras} view(s), objects scaled {lo:g}-{hi:g}, "
                 f"planner {planner_name}")
    execution = protocol_execution(protocol, success_opening)
    if planner_name != "gpd" and planner_name != "random" and args.model:
        raise GpdInputError("--model: only for the gpd and random planners")
    if planner_name == "antipodal" and reflections:
        raise GpdInputError("--reflect: only for the gpd and random planners (the antipodal scorer scores no images)")
    if planner_name == "antipodal" and args.score_fitted:
        raise GpdInputError("--score-fitted: only for the gpd and random planners (the antipodal scorer scores no images)")
    if args.fit_model is not None:
        if planner_name == "antipodal":
            raise GpdInputError("--fit-model: only for the gpd and random planners (the antipodal scorer scores no images)")
        if not os.path.isfile(args.fit_model):
            raise GpdInputError(f"--fit-model {args.fit_model}: no such file")
    if not 0 <= args.min_fit < 1:
        raise GpdInputError(f"--min-fit: must be within [0, 1), got {args.min_fit:g}")
    if args.prefer_fit is not None:
        if args.fit_model is None:
            raise GpdInputError("--prefer-fit: needs --fit-model (the probabilities it orders the grasps by)")
        if not 0 < args.prefer_fit < 1:
            raise GpdInputError(f"--prefer-fit: must be within (0, 1), got {args.prefer_fit:g}")
    if args.pool_width_mm is None:
        widest = pool_width(args.protocol, max_width)
    else:
        widest = _positive_mm("--pool-width-mm", args.pool_width_mm, PANDA_MAX_OPENING * 1000, " (the Panda's opening)")
    paths = mesh_list(args.objects)
    skipped = {}
    pool = object_pool(paths, widest, report=lambda p, why: skipped.__setitem__(p, why))
    if not pool:
        raise GpdInputError(f"{args.objects}: none of the {len(paths)} meshes can be used ({len(skipped)} skipped)")
    if skipped:
        print(f"note: {len(skipped)} of {len(paths)} meshes skipped (see the JSON)", file=sys.stderr)
    import torch

    if args.threads is not None:
        torch.set_num_threads(args.threads)
    if args.model and not os.path.isfile(args.model):
        raise GpdInputError(f"--model {args.model}: no such file")

    # a partial, not a closure: --workers sends it to other processes
    factory = functools.partial(planner_from_name, planner_name, model=args.model, threads=args.threads or 1, samples=args.samples,
                                min_score=args.min_score, max_width=max_width, search_floor=search_floor,
                                max_advance=max_advance, max_unseen=max_unseen, prefer_width=prefer_width,
                                max_face_unseen=max_face_unseen, min_contact_depth=min_contact_depth,
                                fallback_unseen=fallback_unseen, max_searches=args.max_searches,
                                avoid_radius=avoid_radius, seen_only=args.seen_only, seen_first=args.seen_first,
                                max_extra_span=max_extra_span, shadow_length=shadow_length,
                                floor_overlap=floor_overlap, prefer_score=prefer_score,
                                prefer_scope=args.prefer_scope, prefer_level=prefer_level,
                                prefer_face_unseen=prefer_face_unseen, thin_last=thin_last, far_shift=far_shift,
                                max_mirror_span=max_mirror_span, depth_every_tier=args.depth_every_tier,
                                slide_when_empty=slide_when_empty, max_round_lean=max_round_lean,
                                max_pad_tilt=max_pad_tilt,
                                min_span=min_span, reflections=reflections, score_fitted=args.score_fitted,
                                hidden_width=hidden_width, round_width=args.round_width, cluster=args.cluster,
                                max_lever=max_lever, rim=rim, fit_model=args.fit_model, min_fit=args.min_fit,
                                prefer_fit=args.prefer_fit)

    model = None if planner_name == "antipodal" else os.path.abspath(args.model or sim_model_path())
    settings = dict(planner=planner_name, model=model, samples=args.samples, min_score=args.min_score,
                    prefer_score=prefer_score,
                    prefer_scope=args.prefer_scope if prefer_score is not None else None,  # no scope without a preference
                    max_advance=max_advance, max_unseen=max_unseen,
                    max_face_unseen=max_face_unseen, min_contact_depth=min_contact_depth, fallback_unseen=fallback_unseen,
                    max_searches=args.max_searches, avoid_radius=avoid_radius, seen_only=args.seen_only, seen_first=args.seen_first,
                    max_extra_span=max_extra_span, shadow_length=shadow_length, prefer_width=prefer_width,
                    floor_overlap=floor_overlap, max_width=max_width, prefer_level=prefer_level,
                    prefer_face_unseen=prefer_face_unseen, thin_last=thin_last, far_shift=far_shift,
                    max_mirror_span=max_mirror_span, depth_every_tier=args.depth_every_tier, slide_when_empty=slide_when_empty,
                    max_round_lean=max_round_lean, min_span=min_span, max_pad_tilt=max_pad_tilt,
                    reflections=list(reflections), score_fitted=args.score_fitted,
                    hidden_width=hidden_width, round_width=args.round_width, cluster=args.cluster, max_lever=max_lever,
                    rim=rim, search_floor=search_floor,
                    fit_model=None if args.fit_model is None else os.path.abspath(args.fit_model),
                    min_fit=None if args.fit_model is None else args.min_fit, prefer_fit=args.prefer_fit,
                    objects=args.objects, pool_width=widest, physics=dataclasses.asdict(physics), success_opening=success_opening,
                    pool=[n for n, _ in pool], skipped_meshes=skipped, label=label)
    total = args.rounds * args.seeds
    seeds = list(range(args.seed, args.seed + args.seeds))
    journal, finished = None, {}
    if args.json:  # a killed run resumes from the rounds it finished (the settings must be the same)
        journal = RoundJournal(journal_path(args.json), {
            **settings, "protocol": protocol.to_dict(), "seeds": seeds,
            "rounds_per_seed": args.rounds, "first_round": args.first_round, "code_version": code_version()})
        finished = journal.open()
        if finished:
            print(f"{journal.path}: {len(finished)} of {total} rounds already played with these settings; resuming",
                  file=sys.stderr)
    done = [len(finished)]

    def on_round(d):
        if journal is not None:
            journal.append(d)
        done[0] += 1
        n_att = sum(1 for a in d["attempts"] if a["planned"])
        ok = sum(1 for a in d["attempts"] if a["success"])
        if not args.no_progress:
            bar = "#" * int(20 * done[0] / total)
            print(f"[{bar:<20}] {done[0]}/{total} seed {d['seed']} round {d['index']}: {len(d['objects'])} objects, "
                  f"{n_att} attempts, {ok} successes, {len(d['removed'])} removed, end {d['end']} "
                  f"({d['seconds']:.0f} s)", file=sys.stderr, flush=True)

    on_attempt = SnapshotWriter(args.video, HandGeometry()) if args.video else None
    try:
        res = run_benchmark(factory, pool, protocol, args.rounds, seeds, physics=physics, execution=execution,
                            on_round=on_round, on_attempt=on_attempt, first_round=args.first_round, workers=args.workers,
                            worker_setup=functools.partial(_torch_threads, args.threads or 1), finished=finished)
    finally:
        if journal is not None:
            journal.close()
    res.update(settings, workers=args.workers)
    _print_clutter(res, label)
    write_results(args.json, res)
    if journal is not None:
        journal.remove()  # the results hold every round now
    return 0


def _print_clutter(res: dict, label: str) -> None:
    """A clutter benchmark's table (the paper's Table I row with GSR and DR over seeds) and its
    failure and ending counts."""
    from ..sim.clutter import format_table

    o = res["overall"]
    print(format_table(res, label))
    print(f"failures: {o['failures']}; round endings: {o['ends']}; objects fallen out: {o['fell_out']}; "
          f"wrong object lifted: {o['wrong_object']}; {o['seconds_per_round']:.1f} s per round")
    if o.get("left"):
        print(f"objects left at the end: {o['left']}, {o['left_on_wall']} resting on a wall, "
              f"{o['left_past_workspace']} reaching past the workspace")
    if o.get("empty_plans"):
        print(f"empty plans: {o['empty_plans']}, by the stage that left none: {o.get('empty_plan_stages', {})}")
    if o.get("squeezed"):
        print(f"a finger pushing the object out past the tips once closed: {o['squeezed']}")
    if o.get("held_thin"):
        print(f"failures still holding an object after the retreat, closed to the success threshold or less: {o['held_thin']}")


def cmd_bench_merge(args) -> int:
    from .clutter import merge_results, read_results

    check_output("--json", args.json)
    res = merge_results([read_results(p) for p in args.results], list(args.results))
    _print_clutter(res, res.get("label") or "merged")
    write_results(args.json, res)
    return 0


def cmd_bench_compare(args) -> int:
    import numpy as np

    from .clutter import compare_results, format_comparison, read_results

    check_output("--json", args.json)
    if args.resamples < 1:
        raise GpdInputError(f"--resamples: must be >= 1, got {args.resamples}")
    res = compare_results(read_results(args.base), read_results(args.other), (args.base, args.other),
                          resamples=args.resamples, rng=np.random.default_rng(args.seed))
    print(format_comparison(res))
    write_results(args.json, res)
    return 0


def _add_bench_clutter_parser(bsub) -> None:
    from ..sim.planner_defaults import (AVOID_RADIUS, FALLBACK_UNSEEN, FLOOR_OVERLAP, FLOOR_REACH, MAX_EXTRA_SPAN,
                                        MAX_FACE_UNSEEN, MAX_SEARCHES, MAX_UNSEEN, MIN_CONTACT_DEPTH, MIN_SCORE,
                                        PANDA_MAX_WIDTH, PREFER_FACE_UNSEEN, PREFER_LEVEL, PREFER_SCOPE,
                                        PREFER_SCOPES, PREFER_SCORE, PREFER_WIDTH, SEEN_FIRST, SHADOW_LENGTH,
                                        THIN_LAST, FAR_SHIFT, HIDDEN_WIDTH, ROUND_WIDTH, MAX_MIRROR_SPAN,
                                        DEPTH_EVERY_TIER, SLIDE_WHEN_EMPTY, MAX_ROUND_LEAN, MIN_SPAN, REFLECTIONS,
                                        SCORE_FITTED, MAX_LEVER, MAX_PAD_TILT, MIN_FIT, PREFER_FIT, RIM,
                                        RIM_CLEARANCE)
    from ..sim.execute import SUCCESS_OPENING
    from ..sim.hand import PANDA_MAX_OPENING
    from ..sim.world import VHACD_DEFAULT_CONCAVITY, VHACD_DEFAULT_RESOLUTION, ObjectPhysics
    from .clutter import CONTINGENCIES

    c = bsub.add_parser("clutter", help="clutter removal in pybullet: the paper's tray protocol or VGN/GIGA's "
                                        "pile/packed protocol (needs the sim extra)")
    c.add_argument("--protocol", choices=("vgn", "paper"), default="vgn")
    c.add_argument("--scene", choices=("pile", "packed"), help="vgn: pile (default) or packed")
    c.add_argument("--objects", required=True, metavar="DIR_OR_LIST",
                   help="a folder of meshes or a text file listing them (metres); each round draws from them")
    c.add_argument("--objects-per-round", type=int, help="default 5 (vgn) or 10 (paper)")
    c.add_argument("--object-scale", type=float, nargs=2, metavar=("LOW", "HIGH"),
                   help="vgn: scale each object's mesh by a factor drawn uniformly from LOW-HIGH (default the "
                        "protocol's, as VGN's scenes do: 0.8 1.0 in piles, 0.7 0.9 packed; 1 1 keeps full size)")
    c.add_argument("--rounds", type=int, default=10, help="rounds per seed (default 10)")
    c.add_argument("--seed", type=int, default=0, help="first seed (default 0)")
    c.add_argument("--seeds", type=int, default=1, help="how many seeds from --seed (default 1)")
    c.add_argument("--first-round", type=int, default=0,
                   help="start at this round of each seed (default 0): rounds are played exactly as in a run "
                        "from round 0, so a round of a longer run can be replayed alone")
    c.add_argument("--contingency", choices=tuple(CONTINGENCIES), help="paper: active (default), passive, "
                                                                        "no-selection, no-classification")
    c.add_argument("--planner", choices=("gpd", "random", "antipodal"),
                   help="gpd (LeNet + selection), random (LeNet, random accepted grasp), antipodal (no classification)")
    c.add_argument("--cameras", choices=("side", "six", "passive", "active"),
                   help="side: one view 0.6 m away 60 deg from vertical (vgn default); six: VGN's 6 views; "
                        "passive: two fixed cameras; active: a 5-view wrist sweep (paper default)")
    c.add_argument("--model", metavar="PATH", help="LeNet checkpoint (default: models/gpd_lenet_15_sim.pt, the "
                                                    "shipped model fine-tuned on this simulator's grasps)")
    c.add_argument("--samples", type=int, help="points sampled per detection (default: the config's, 500)")
    c.add_argument("--threads", type=int, help="CPU threads for torch (default 1; per worker with --workers)")
    c.add_argument("--workers", type=int, default=1,
                   help="play the rounds in this many processes (default 1); each round depends only on its seed "
                        "and index, so the rounds and results are those of one process")
    c.add_argument("--min-score", type=float, default=MIN_SCORE,
                   help=f"drop grasps the scorer rates under this before selection (default {MIN_SCORE})")
    c.add_argument("--prefer-score", type=float, default=0.0 if PREFER_SCORE is None else PREFER_SCORE,
                   help="run selection on the grasps scoring at least this first, and on all over --min-score "
                        "only when those leave none; 0, or a value --min-score reaches, turns it off (default "
                        + ("0" if PREFER_SCORE is None else f"{PREFER_SCORE}") + ")")
    c.add_argument("--prefer-scope", choices=PREFER_SCOPES, default=PREFER_SCOPE,
                   help="where --prefer-score acts: all (every tier on the preferred grasps before any tier on the "
                        "rest) or seen (the first tier's grasps, preferred then the rest, before any other tier; "
                        f"default {PREFER_SCOPE})")
    c.add_argument("--max-advance-mm", type=float, default=40.0,
                   help="push each grasp forward until the Panda's palm or fingertips near the cloud, at most this "
                        "many millimetres (default 40; 0 keeps the detector's poses)")
    c.add_argument("--max-unseen", type=float, default=MAX_UNSEEN,
                   help="prefer grasps whose fingers pass through at most this share of space no camera saw on "
                        f"their way in (default {MAX_UNSEEN}; 1 turns the preference off)")
    c.add_argument("--shadow-length-mm", type=float, default=SHADOW_LENGTH * 1000,
                   help="the space no camera saw reaches this many millimetres behind each observed point along "
                        f"its camera ray (default {SHADOW_LENGTH * 1000:g})")
    c.add_argument("--max-face-unseen", type=float, default=MAX_FACE_UNSEEN,
                   help="with --max-unseen, the preferred grasps must also have at most this share of their "
                        f"fingers' inner faces' way in unseen (default {MAX_FACE_UNSEEN}; 1 turns it off)")
    c.add_argument("--min-contact-depth-mm", type=float, default=MIN_CONTACT_DEPTH * 1000,
                   help="with --max-unseen, the preferred grasps' pads must also first meet the object at least this "
                        f"many millimetres inside the fingertips (default {MIN_CONTACT_DEPTH * 1000:g}; 0 turns it off)")
    c.add_argument("--fallback-unseen", type=float, default=1.0 if FALLBACK_UNSEEN is None else FALLBACK_UNSEEN,
                   help="with --max-unseen, when no grasp is in the first tier, try those with at most this share of "
                        "their fingers' way in unseen before any (default 1: off; 0.1 helped on the train objects "
                        "and the primitives, not on the test ones)")
    c.add_argument("--floor-overlap-mm", type=float, default=_off_mm(FLOOR_OVERLAP),
                   help="when no grasp overlaps the object by 10 mm, try those overlapping it by this many millimetres "
                        f"whose fingertips reach within {FLOOR_REACH * 1000:g} mm of the table: objects lying flat "
                        f"(default {_off_mm(FLOOR_OVERLAP):g}; 0 is off; below 10)")
    c.add_argument("--search-floor-mm", type=float, default=0.0,
                   help="in the hand search, points less than this many millimetres above the fitted table plane only "
                        "stop the push: they block no finger placement and are not part of the width, so objects "
                        "thinner than the 10 mm initial bite get hands (default 0: off, as the original)")
    c.add_argument("--vhacd-concavity", type=float, default=ObjectPhysics.vhacd_concavity,
                   help="the objects' collision shapes: V-HACD's concavity for the meshes that are not nearly convex "
                        f"(default {ObjectPhysics.vhacd_concavity:g}; lower: more pieces, closer to the mesh; "
                        f"pybullet's own default, which every run before this default had, is {VHACD_DEFAULT_CONCAVITY:g})")
    c.add_argument("--vhacd-resolution", type=int, default=ObjectPhysics.vhacd_resolution,
                   help=f"V-HACD's voxel budget (default {ObjectPhysics.vhacd_resolution:,}; "
                        f"pybullet's own {VHACD_DEFAULT_RESOLUTION:,})")
    c.add_argument("--max-searches", type=int, default=MAX_SEARCHES,
                   help="search for candidates again (fresh samples, hands pooled) while no grasp is in the first "
                        f"tier, at most this many searches per attempt (default {MAX_SEARCHES})")
    c.add_argument("--avoid-failures-mm", type=float, default=_off_mm(AVOID_RADIUS),
                   help="after a failed grasp, try grasps closing farther than this many millimetres from it first, "
                        f"until one succeeds (the planner is told each grasp's outcome; default {_off_mm(AVOID_RADIUS):g}: "
                        "0 is off)")
    c.add_argument("--seen-only", action="store_true",
                   help="send only grasps of the first tier (fingers' way in and inner faces seen, pads inside the "
                        "tips); find nothing otherwise, which ends a VGN round: fewer failures, fewer objects removed")
    c.add_argument("--seen-first", action=argparse.BooleanOptionalAction, default=SEEN_FIRST,
                   help="try the first tier's conditions at the 10 mm fallback overlap before any grasp at 20 mm "
                        f"(default: {'on' if SEEN_FIRST else 'off'})")
    c.add_argument("--max-extra-span-mm", type=float, default=_off_mm(MAX_EXTRA_SPAN),
                   help="drop grasps whose fingers, once pushed in and centred, would close on more than this many "
                        f"millimetres beyond the width they were scored on (default {_off_mm(MAX_EXTRA_SPAN):g}: 0 is off)")
    c.add_argument("--max-width-mm", type=float, default=PANDA_MAX_WIDTH * 1000,
                   help="widest object, as measured on the cloud between the fingers, that the planner searches and "
                        f"selects grasps for, in millimetres (default {PANDA_MAX_WIDTH * 1000:g}; at most the Panda's "
                        f"{PANDA_MAX_OPENING * 1000:g} mm opening)")
    c.add_argument("--pool-width-mm", type=float, metavar="MM",
                   help="widest object the scenes take, in millimetres across its narrowest side at full size "
                        "(default: --max-width-mm for --protocol paper, whose gripper opened 3-7 cm, so its objects fit it; "
                        f"the Panda's {PANDA_MAX_OPENING * 1000:g} mm opening for --protocol vgn, whose scenes "
                        "scale them down); the meshes left out are listed in the JSON")
    c.add_argument("--prefer-width-mm", type=float, default=_off_mm(PREFER_WIDTH),
                   help="prefer grasps at most this many millimetres wide, as measured on the cloud "
                        "(default 0: no preference; 50 helped on the train objects and hurt on the test ones)")
    c.add_argument("--thin-last-mm", type=float, default=_off_mm(THIN_LAST),
                   help="try the grasps narrower than this many millimetres, as measured on the cloud, only when no "
                        "selection pass leaves a wider one (default " + _off_mm_words(THIN_LAST)
                        + "; 8 is the VGN success test's 10%% of the Panda's opening)")
    c.add_argument("--far-shift-mm", type=float, default=_off_mm(FAR_SHIFT),
                   help="after centring, slide each grasp up to this many millimetres along its closing direction "
                        "towards the side the cameras did not see, scaled by how far that direction points along "
                        "their ray, keeping 5 mm between the seen points and the near finger (default "
                        + _off_mm_words(FAR_SHIFT) + ")")
    c.add_argument("--hidden-width-mm", type=float, default=_off_mm(HIDDEN_WIDTH), metavar="MM",
                   help="from a single view, drop the grasps whose width on the cloud plus this many millimetres, "
                        "times how far their closing direction points along the camera's ray (level), exceeds the "
                        "width limit: the view hides the far side of what it closes on (fused views get no "
                        "allowance; default "
                        + _off_mm_words(HIDDEN_WIDTH) + ")")
    c.add_argument("--max-mirror-span-mm", type=float, default=_off_mm(MAX_MIRROR_SPAN),
                   help="drop the grasps whose span, with the far side taken as the near side's mirror image "
                        "(a single view sees a lying cylinder's far side only above its widest section), is wider "
                        "than this many millimetres (default " + _off_mm_words(MAX_MIRROR_SPAN)
                        + "; 65 is the width limit)")
    c.add_argument("--rim-mm", type=float, default=_off_mm(RIM), metavar="MM",
                   help="sample up to this many millimetres past the workspace's sides, with the sample points "
                        f"{RIM_CLEARANCE * 1000:g} mm or more from the walls, and crop the cloud as much wider: an "
                        "object leaning on the tray's rim can be held by its part over the rim (default "
                        + _off_mm_words(RIM) + "; at most 100)")
    c.add_argument("--slide-when-empty-mm", type=float, default=_off_mm(SLIDE_WHEN_EMPTY), metavar="MM",
                   help="when the searches leave no grasp, search once more with every hand the Panda check rejects "
                        "slid along its hand axis, up to this many millimetres, to where it clears what it touched "
                        "(a tray's wall beside an object; default " + _off_mm_words(SLIDE_WHEN_EMPTY) + ")")
    c.add_argument("--max-pad-tilt-deg", type=float, metavar="DEG",
                   default=0.0 if MAX_PAD_TILT is None else round(math.degrees(MAX_PAD_TILT), 6),
                   help="drop the grasps whose pads would close on a surface turned more than this from facing "
                        "them across their width, as a box held across a corner (38.7 = atan 0.8, the bench's "
                        "friction cone; default " + ("0: off" if MAX_PAD_TILT is None
                                                     else f"{math.degrees(MAX_PAD_TILT):g}; 0 is off") + ")")
    c.add_argument("--max-round-lean-deg", type=float, metavar="DEG",
                   default=None if MAX_ROUND_LEAN is None else math.degrees(MAX_ROUND_LEAN),
                   help="drop the grasps for which a circle fits the cloud in the closing plane (a ball, a fruit, a "
                        "lying can) and predicts the pads meeting it on its shoulder, leaning back towards the palm by "
                        "more than this many degrees, or a finger meeting it on the way in (default "
                        + ("off" if MAX_ROUND_LEAN is None else f"{math.degrees(MAX_ROUND_LEAN):g}") + ")")
    c.add_argument("--min-span-mm", type=float, default=_off_mm(MIN_SPAN), metavar="MM",
                   help="drop the grasps whose fingers, at the fitted pose, would close on less than this many "
                        "millimetres of cloud (an object held thinner than the success test's opening fails it; "
                        "default " + _off_mm_words(MIN_SPAN) + ")")
    c.add_argument("--reflect", default=",".join(REFLECTIONS) or "none", metavar="NAMES",
                   help="score each hand also on the images of its frame reflected across its closing plane "
                        "(closing), across its fingers' middle plane (axis) or both (closing+axis), comma separated, "
                        "and average the network's probabilities: the same physical grasp seen in the mirror "
                        "(default " + (",".join(REFLECTIONS) or "none") + ")")
    c.add_argument("--fit-model", metavar="PATH",
                   help="a LeNet checkpoint trained on fit labels (gpd dataset sim --label fit): drop the grasps whose "
                        "target it gives less than --min-fit chance of staying clear of the open pads, the width a "
                        "single view hides (default none)")
    c.add_argument("--min-fit", type=float, default=MIN_FIT,
                   help=f"the fit model's probability floor (default {MIN_FIT:g}; only with --fit-model)")
    c.add_argument("--prefer-fit", type=float, default=PREFER_FIT, metavar="P",
                   help="with --fit-model, within each selection pass first the grasps it gives at least P chance "
                        "of staying clear of the open pads, then the rest (default " +
                        ("none" if PREFER_FIT is None else f"{PREFER_FIT:g}") + ")")
    c.add_argument("--round-width", action=argparse.BooleanOptionalAction, default=ROUND_WIDTH,
                   help="drop the grasps whose closing plane's fitted circle (a ball, a fruit, a lying cup) is wider "
                        "across than the width limit, whatever part of it the view saw (default "
                        + ("on" if ROUND_WIDTH else "off") + ")")
    c.add_argument("--max-lever-mm", type=float, default=_off_mm(MAX_LEVER), metavar="MM",
                   help="within each selection pass, first the grasps whose object's weight, estimated from the "
                        "cloud's points joined to those between the fingers, hangs at most this many millimetres "
                        "off the line between the pads (default " + _off_mm_words(MAX_LEVER) + ")")
    c.add_argument("--cluster", action=argparse.BooleanOptionalAction, default=False,
                   help="the original's clustering in selection: hands with axes within 12 degrees and centres "
                        "within 5 cm and 5 mm of each other's axis form a cluster, and its best hand is ranked by the "
                        "cluster's lower confidence bound (default off; on the test piles it lost 6 points of GSR)")
    c.add_argument("--score-fitted", action=argparse.BooleanOptionalAction, default=SCORE_FITTED,
                   help="score each grasp the Panda can reach again on its image at the pose it will take (pushed in "
                        "and centred) and rank it by the mean of that score and the detector's "
                        f"(default: {'on' if SCORE_FITTED else 'off'})")
    c.add_argument("--success-opening-mm", type=float, metavar="MM",
                   help="the success test: an object still held after the retreat with the fingers more than this many "
                        f"millimetres apart (default: the protocol's; {SUCCESS_OPENING * 1000:g} for vgn, VGN's 10%% of the "
                        "Panda's opening; 0 for paper, any object held, thin tools included, as the paper's robot "
                        "counted the objects it carried out of the tray)")
    c.add_argument("--depth-every-tier", action=argparse.BooleanOptionalAction, default=DEPTH_EVERY_TIER,
                   help="ask every selection tier, not only the first, for the pads to meet the object at least "
                        "--min-contact-depth-mm inside the fingertips: an object with only tip grasps ends in an "
                        f"empty plan instead of failed attempts (default: {'on' if DEPTH_EVERY_TIER else 'off'})")
    c.add_argument("--prefer-level-deg", type=float, default=0.0 if PREFER_LEVEL is None else math.degrees(PREFER_LEVEL),
                   help="within each selection pass, try first the grasps whose fingers close within this many degrees "
                        "of the table plane (default " + ("0: no preference" if PREFER_LEVEL is None
                                                          else f"{math.degrees(PREFER_LEVEL):g}") + ")")
    c.add_argument("--prefer-face-unseen", type=float, default=1.0 if PREFER_FACE_UNSEEN is None else PREFER_FACE_UNSEEN,
                   help="within each selection pass, try first the grasps with at most this share of their fingers' "
                        "inner faces' way in unseen (default " + ("1: no preference" if PREFER_FACE_UNSEEN is None
                                                                   else f"{PREFER_FACE_UNSEEN:g}") + "; 0: seen faces first)")
    c.add_argument("--json", metavar="FILE", help="write every attempt and the summaries here")
    c.add_argument("--video", metavar="DIR", help="write a PNG per attempt: the fused cloud and the chosen grasp")
    c.add_argument("--no-progress", action="store_true", help="no progress lines")
    c.set_defaults(func=cmd_bench_clutter)
    m = bsub.add_parser("merge", help="one result from gpd bench clutter runs on disjoint seeds, or on disjoint "
                                      "rounds of the same seeds (--first-round), with the same settings: each seed's "
                                      "rounds together, GSR and DR over all of them")
    m.add_argument("results", nargs="+", metavar="RESULTS_JSON", help="files written by gpd bench clutter --json")
    m.add_argument("--json", metavar="FILE", help="write the merged results here")
    m.set_defaults(func=cmd_bench_merge)
    k = bsub.add_parser("compare", help="two gpd bench clutter runs of the same seeds and rounds, round by round: "
                                        "rounds played differently, and a paired bootstrap interval on the GSR and DR "
                                        "differences")
    k.add_argument("base", metavar="BASE_JSON", help="results of gpd bench clutter --json (e.g. the default planner)")
    k.add_argument("other", metavar="OTHER_JSON", help="results of the run compared with it (same seeds and rounds)")
    k.add_argument("--resamples", type=int, default=10_000, help="bootstrap draws of the rounds (default 10000)")
    k.add_argument("--seed", type=int, default=0, help="the bootstrap's random seed (default 0)")
    k.add_argument("--json", metavar="FILE", help="write the comparison here")
    k.set_defaults(func=cmd_bench_compare)


def add_bench_parser(sub) -> None:
    p = sub.add_parser("bench", help="benchmarks: recall (classifier PR), detect (precision on rendered scenes), clutter (simulated clutter removal), merge (clutter runs on disjoint seeds or rounds), compare (two clutter runs, round by round), circles (GraspCNN)")
    bsub = p.add_subparsers(dest="bench_command", required=True)
    r = bsub.add_parser("recall", help="precision-recall of a LeNet model on a labelled dataset (RA99P)")
    r.add_argument("--dataset", required=True, metavar="DIR", help="a dataset made by `gpd dataset build`")
    r.add_argument("--model", required=True, metavar="PATH", help="LeNet checkpoint")
    r.add_argument("--precision", type=float, default=0.99, help="target precision (default 0.99)")
    r.add_argument("--part", choices=("all", "train", "val"), default="all",
                   help="which exemplars of the dataset (default all: a test set)")
    r.add_argument("--split", choices=("view", "object"), default="view", help="split that --part refers to")
    r.add_argument("--plot", metavar="PNG", help="write the PR curve here")
    r.add_argument("--json", metavar="FILE", help="write the results (curve and per object) here")
    r.add_argument("--threads", type=int, help="CPU threads for torch (default: all)")
    r.set_defaults(func=cmd_bench_recall)
    from .detect import add_bench_detect_parser

    add_bench_detect_parser(bsub)
    _add_bench_clutter_parser(bsub)
    c = bsub.add_parser("circles", help="GraspCNN accuracy (circle and rectangle metrics) and fps on Cornell")
    c.add_argument("--model", metavar="PATH", help="circle model (default: models/graspcnn_cornell.pt)")
    c.add_argument("--cornell", metavar="DIR", help=f"Cornell images (default {os.path.normpath(DEFAULT_HELP)})")
    c.add_argument("--images", choices=("held-out", "all"), default="held-out",
                   help="the model's held-out 15%% (default) or every image")
    c.add_argument("--repeats", type=int, default=50, help="timed runs for the fps figure (default 50)")
    c.add_argument("--threads", type=int, help="CPU threads for torch (default: all)")
    c.add_argument("--json", metavar="FILE", help="write the results here")
    c.set_defaults(func=cmd_bench_circles)
