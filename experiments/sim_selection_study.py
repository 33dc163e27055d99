"""Which of the planner's candidates succeed in the simulator, and which selection rule finds them?

For each scene (a VGN pile or packed scene of ``--objects`` meshes, settled in pybullet), the
single side view is captured and :class:`gpd.sim.planners.GpdPlanner`'s steps run on it up to
selection: candidates, the wall check, LeNet scores, the Panda check, and the selection's pruning
(width, collision, approach cone) but not its score threshold. Each remaining candidate gets its
features: the LeNet score, the antipodal label on the observed cloud (what the planner can know),
the label on the true meshes (what it cannot), width, angle from straight down, height, the
fingers' overlap with the object, and how much of a finger's way in no camera saw (``unseen``,
swept from the pre-grasp, and ``unseen_final``, at the pose; :func:`gpd.sim.hand.panda_unseen`),
the same over the fingers' inner faces (``face_unseen``, :func:`gpd.sim.hand.panda_face_unseen`)
and over their closing gaps near the tips (``gap_unseen``, :func:`gpd.sim.hand.panda_gap_unseen`;
absent from runs made before it),
the closing direction's angle to the view (``view_cos``), and how far inside the fingertips the
pads would first meet the object (``contact_depth``, :func:`gpd.sim.hand.panda_contact_depth`).

Then, from the same saved state each time, the simulator executes

* up to ``--random`` candidates drawn uniformly (an unbiased sample: P(success | feature));
* the first grasp of each selection rule (:data:`RULES`), the rules' answers in the benchmark.

Prints success rates per feature bin, the first tier's hands by width and contact depth, and
per rule; ``--json`` keeps every trial, and ``--summary`` prints a kept file's tables again
without simulating. Use train objects (``experiments/mesh_split.py train``) to choose rules, so
that the test objects stay unseen.

    .venv/bin/python experiments/sim_selection_study.py /tmp/train_meshes.txt --scenes 20 --json out.json
    .venv/bin/python experiments/sim_selection_study.py --summary out.json
"""
from __future__ import annotations

import argparse
import json
import time
from collections import Counter

import numpy as np

from gpd.sim.planner_defaults import MAX_FACE_UNSEEN, MAX_UNSEEN, MIN_CONTACT_DEPTH


def candidate_features(planner, obs, world, rng):
    """The planner's pruned candidates (world frame) and a dict of (M,) feature arrays."""
    from gpd.bench.detect import label_detections
    from gpd.sampling.antipodal import label_antipodal
    from gpd.selection import approach_ok, collision_free, up_direction, utility, width_ok

    f = planner.feasible(obs)
    g, cloud, table_plane, cfg = f.grasps[f.overlap >= planner.min_overlap], f.cloud, f.table_plane, f.config
    sel = cfg.selection
    if len(g):
        g = g[width_ok(g, cfg.hand, sel.min_width, sel.max_width)]
    if len(g):
        g = g[collision_free(g, cfg.hand, cloud.points, sel.collision_margin, list(obs.obstacles))]
    if len(g):
        g = g[approach_ok(g, sel.approach_direction, sel.approach_max_angle, None)]
    if not len(g):
        return g, {}
    observed = label_antipodal(g, cloud, cfg.hand, cfg.antipodal)
    true, _ = label_detections(g, world.meshes_in_world(), world.wall_meshes()[0], rng, cfg.hand, cfg.antipodal)
    up = up_direction(cloud, table_plane, sel.up_direction)
    angle = np.degrees(np.arccos(np.clip(g.approach @ np.array([0.0, 0.0, -1.0]), -1, 1)))
    from gpd.sim.hand import panda_contact_depth, panda_face_unseen, panda_gap_unseen, panda_grip, panda_unseen
    from gpd.sim.feasible import above_table, workspace_unobserved

    count, overlap, offset, _, _ = panda_grip(g.T_cloud_hand, cloud.points)
    above = cloud.points[above_table(cloud.points, table_plane)]
    span = panda_grip(g.T_cloud_hand, above)[4]  # as the planner measures it: the table left out
    volume = workspace_unobserved(cloud, obs.workspace)
    long_volume = workspace_unobserved(cloud, obs.workspace, length=LONG_SHADOW)
    view = g.position - cloud.camera_positions[0]
    view_cos = np.abs(np.einsum("mi,mi->m", g.T_cloud_hand[:, :3, 1], view / np.linalg.norm(view, axis=1, keepdims=True)))
    feats = {"count": count, "overlap": overlap, "offset": offset, "span": span, "score": g.score, "observed": observed.astype(int), "true": true.astype(int), "width": g.width,
             "angle_deg": angle, "height": g.sample[:, 2], "utility": utility(g, up, sel),
             "unseen": panda_unseen(g.T_cloud_hand, volume), "unseen_final": panda_unseen(g.T_cloud_hand, volume, 0.0),
             "face_unseen": panda_face_unseen(g.T_cloud_hand, volume), "view_cos": view_cos,
             "unseen_long": panda_unseen(g.T_cloud_hand, long_volume),
             "face_unseen_long": panda_face_unseen(g.T_cloud_hand, long_volume),
             "contact_depth": panda_contact_depth(g.T_cloud_hand, above),
             "gap_unseen": panda_gap_unseen(g.T_cloud_hand, above, volume)}
    return g, feats


#: Metres: the longer shadow behind observed points that the ``*_long`` unseen shares use.
LONG_SHADOW = 0.30

#: Metres: the width from which the table of the first tier's hands counts a hand as wide, and
#: the contact depth bands (metres, [low, high)) it splits them by.
WIDE = 0.055
DEPTH_BANDS = ((0.003, 0.005), (0.005, 0.01), (0.01, 1.0))


def _planner_rule(min_score=0.5, max_extra_span=None, long_shadow=False, thin_last=None):
    """The planner's first tier, then any hand (both at 20 mm of overlap), by utility, with a
    score floor, a span check (:meth:`gpd.sim.feasible.FeasibleHands.fits_as_scored`), the
    unseen shares from :data:`LONG_SHADOW` shadows and, with ``thin_last`` (metres), the hands
    narrower than that after all others (``GpdPlanner(thin_last=...)``) as options."""
    def rule(f):
        unseen, face = (f["unseen_long"], f["face_unseen_long"]) if long_shadow else (f["unseen"], f["face_unseen"])
        ok = f["score"] >= min_score
        if max_extra_span is not None:
            ok &= f["span"] <= f["width"] + max_extra_span
        first = (unseen <= MAX_UNSEEN) & (face <= MAX_FACE_UNSEEN) & (f["contact_depth"] >= MIN_CONTACT_DEPTH)
        wide = np.ones(len(f["width"]), dtype=bool) if thin_last is None else f["width"] >= thin_last
        return np.where(ok, f["utility"] + 1e3 * first + 2e3 * wide, -np.inf)
    return rule


#: The planner's rule and its variants (``--rules planner``).
PLANNER_RULES = {
    "planner: first tier, then any": _planner_rule(),
    "planner, score>=0.7": _planner_rule(min_score=0.7),
    "planner, span <= width + 10 mm": _planner_rule(max_extra_span=0.01),
    "planner, 0.3 m shadows": _planner_rule(long_shadow=True),
    "planner, all three": _planner_rule(min_score=0.7, max_extra_span=0.01, long_shadow=True),
    "planner, thin hands (< 8 mm) last": _planner_rule(thin_last=0.008),
}

#: Selection rules: name -> (M,) priority (higher first; -inf = not allowed), from the features.
RULES = {
    "utility, score>=0.5, seen and held by the pads, then <= 10% unseen (--fallback-unseen 0.1)": lambda f: np.where(
        f["score"] >= 0.5, f["utility"] + 2e3 * ((f["unseen"] <= MAX_UNSEEN) & (f["face_unseen"] <= MAX_FACE_UNSEEN)
                                                 & (f["contact_depth"] >= MIN_CONTACT_DEPTH))
        + 1e3 * (f["unseen"] <= 0.1), -np.inf),
    "utility, score>=0.5, seen and held by the pads first (the planner)": lambda f: np.where(
        f["score"] >= 0.5, f["utility"] + 1e3 * ((f["unseen"] <= MAX_UNSEEN) & (f["face_unseen"] <= MAX_FACE_UNSEEN)
                                                 & (f["contact_depth"] >= MIN_CONTACT_DEPTH)), -np.inf),
    "utility, score>=0.5, seen first, inner faces too": lambda f: np.where(
        f["score"] >= 0.5, f["utility"] + 1e3 * ((f["unseen"] <= MAX_UNSEEN) & (f["face_unseen"] <= MAX_FACE_UNSEEN)),
        -np.inf),
    "utility, score>=0.5, seen first (whole fingers only)":
        lambda f: np.where(f["score"] >= 0.5, f["utility"] + 1e3 * (f["unseen"] <= MAX_UNSEEN), -np.inf),
    "utility, score>=0.5, narrow (<= 0.05 m) and seen first": lambda f: np.where(
        f["score"] >= 0.5, f["utility"] + 2e3 * (f["width"] <= 0.05) + 1e3 * (f["unseen"] <= MAX_UNSEEN), -np.inf),
    "utility, score>=0.5 (no preference)": lambda f: np.where(f["score"] >= 0.5, f["utility"], -np.inf),
    "utility, score>=0.9": lambda f: np.where(f["score"] >= 0.9, f["utility"], -np.inf),
    "best score": lambda f: f["score"],
    "utility, score>=0.5, observed FULL": lambda f: np.where((f["score"] >= 0.5) & (f["observed"] == 2), f["utility"], -np.inf),
    "best score, observed FULL": lambda f: np.where(f["observed"] == 2, f["score"], -np.inf),
    "oracle: utility, true label": lambda f: np.where(f["true"] == 1, f["utility"], -np.inf),
}


def report(trials: list[dict], rules: dict) -> None:
    """Print the success rates of the uniformly drawn ``trials`` per feature bin, the width and
    contact depth table of the first tier's hands, and each rule's first grasps (only the rules
    the trials were run with have picks)."""
    from gpd.sim.clutter import failure_counts

    def rate(rows):
        return f"{sum(r['success'] for r in rows)}/{len(rows)} ({100 * np.mean([r['success'] for r in rows]):.0f}%)" if rows else "-"

    rand = [t for t in trials if "random" in t["picked_by"]]
    print(f"\nuniform sample: {rate(rand)}")
    bins = [("score < 0.5", lambda r: r["score"] < 0.5), ("0.5 <= score < 0.9", lambda r: 0.5 <= r["score"] < 0.9),
            ("score >= 0.9", lambda r: r["score"] >= 0.9), ("observed NONE", lambda r: r["observed"] == 0),
            ("observed HALF", lambda r: r["observed"] == 1), ("observed FULL", lambda r: r["observed"] == 2),
            ("true label 1", lambda r: r["true"] == 1), ("true label 0", lambda r: r["true"] == 0),
            ("true 1, angle < 30", lambda r: r["true"] == 1 and r["angle_deg"] < 30),
            ("true 1, angle >= 30", lambda r: r["true"] == 1 and r["angle_deg"] >= 30),
            ("true 1, width >= 0.05", lambda r: r["true"] == 1 and r["width"] >= 0.05),
            ("score >= 0.5 and observed FULL", lambda r: r["score"] >= 0.5 and r["observed"] == 2),
            ("score >= 0.5, width < 8 mm", lambda r: r["score"] >= 0.5 and r["width"] < 0.008),
            ("score >= 0.5, width 8-15 mm", lambda r: r["score"] >= 0.5 and 0.008 <= r["width"] < 0.015),
            ("score >= 0.5, width >= 15 mm", lambda r: r["score"] >= 0.5 and r["width"] >= 0.015)]
    for key, label in (("unseen", "finger unseen"), ("unseen_final", "final unseen"), ("face_unseen", "inner face unseen")):
        for lo, hi in ((0, 0.02), (0.02, 0.1), (0.1, 0.3), (0.3, 1.01)):
            bins.append((f"{label} {lo:.2f}-{hi:.2f}", lambda r, key=key, lo=lo, hi=hi: lo <= r[key] < hi))
    bins.append(("finger <= 0.05 and face <= 0.02", lambda r: r["unseen"] <= MAX_UNSEEN and r["face_unseen"] <= MAX_FACE_UNSEEN))
    bins.append(("finger <= 0.05 and face > 0.02", lambda r: r["unseen"] <= MAX_UNSEEN and r["face_unseen"] > MAX_FACE_UNSEEN))
    for lo, hi in ((0.0, 0.003), (0.003, 0.005), (0.005, 0.01), (0.01, 1.0)):
        bins.append((f"contact depth {1000 * lo:.0f}-{1000 * hi:.0f} mm", lambda r, lo=lo, hi=hi: lo <= r["contact_depth"] < hi))
    def seen(r):  # the first tier's unseen conditions
        return r["unseen"] <= MAX_UNSEEN and r["face_unseen"] <= MAX_FACE_UNSEEN

    def first_tier(r):  # and its contact depth
        return seen(r) and r["contact_depth"] >= MIN_CONTACT_DEPTH

    bins.append(("seen, depth < 3 mm", lambda r: seen(r) and r["contact_depth"] < MIN_CONTACT_DEPTH))
    bins.append(("seen, depth >= 3 mm", first_tier))
    for lo, hi in ((0.0, 0.02), (0.02, 0.2), (0.2, 1.01)):
        bins.append((f"seen, closing gap unseen {lo:.2f}-{hi:.2f}",
                     lambda r, lo=lo, hi=hi: first_tier(r) and "gap_unseen" in r and lo <= r["gap_unseen"] < hi))
    for lo, hi in ((-1.0, 0.005), (0.005, 0.01), (0.01, 1.0)):
        bins.append((f"span - width {1000 * lo:.0f}-{1000 * hi:.0f} mm", lambda r, lo=lo, hi=hi: lo <= r["span"] - r["width"] < hi))
    bins.append(("seen, seen with 0.3 m shadows too", lambda r: seen(r) and r["unseen_long"] <= MAX_UNSEEN
                 and r["face_unseen_long"] <= MAX_FACE_UNSEEN))
    bins.append(("seen, unseen with 0.3 m shadows", lambda r: seen(r) and not (
        r["unseen_long"] <= MAX_UNSEEN and r["face_unseen_long"] <= MAX_FACE_UNSEEN)))
    for lo, hi in ((0, 0.3), (0.3, 0.6), (0.6, 0.85), (0.85, 1.01)):
        bins.append((f"|closing . view| {lo:.2f}-{hi:.2f}", lambda r, lo=lo, hi=hi: lo <= r["view_cos"] < hi))
    for name, keep in bins:
        rows = [r for r in rand if keep(r)]
        short = sum(r["shortfall"] > 0.005 for r in rows)
        print(f"  {name:34s} {rate(rows)}  stopped > 5 mm short {short}/{len(rows)}")
    print(f"\nthe first tier's hands (contact depth from {1000 * MIN_CONTACT_DEPTH:g} mm) by width and depth:")
    admitted = [r for r in rand if first_tier(r)]
    for name, narrow in ((f"under {1000 * WIDE:g} mm", True), (f"{1000 * WIDE:g} mm or more", False)):
        cells = []
        for lo, hi in DEPTH_BANDS:
            rows = [r for r in admitted if (r["width"] < WIDE) == narrow and lo <= r["contact_depth"] < hi]
            cells.append(f"{1000 * lo:g}-{1000 * hi:g} mm {rate(rows)}" if hi < 1 else f"{1000 * lo:g} mm+ {rate(rows)}")
        failed = Counter((r["target"], r["scene"]) for r in admitted if (r["width"] < WIDE) == narrow and not r["success"])
        most = "" if not failed else ("; most failures on one object in one scene: {} in scene {}, {} of {}".format(
            *failed.most_common(1)[0][0], failed.most_common(1)[0][1], failed.total()))
        print(f"  {name:16s} " + " | ".join(cells) + most)
    print("\nfirst grasp of each rule:")
    for name in rules:
        rows = [t for t in trials if name in t["picked_by"]]
        print(f"  {name:62s} {rate(rows)}  true-positive {sum(r['true'] for r in rows)}/{len(rows)}  "
              f"failures {failure_counts(rows)}")
    base = next(iter(PLANNER_RULES))
    print(f"\npaired against {base!r}, on the scenes where the two pick different grasps:")
    by_scene: dict[int, dict[str, dict]] = {}
    for t in trials:
        for name in t["picked_by"]:
            by_scene.setdefault(t["scene"], {})[name] = t
    for name in PLANNER_RULES:
        if name == base or name not in rules:
            continue
        pairs = [(p[base], p[name]) for p in by_scene.values() if base in p and name in p and p[base] is not p[name]]
        print(f"  {name:40s} {len(pairs)} scenes: {base} {sum(a['success'] for a, _ in pairs)}, "
              f"this rule {sum(b['success'] for _, b in pairs)}")


def main() -> None:
    from gpd.bench.clutter import object_pool
    from gpd.dataset.meshes import mesh_list
    from gpd.sim.clutter import draw_objects, scene_view, vgn_protocol
    from gpd.sim.execute import execute_grasp
    from gpd.sim.hand import PandaHand
    from gpd.sim.planners import planner_from_name
    from gpd.sim.world import SimWorld

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("objects", nargs="?", help="meshes: a folder or a list file (not with --summary)")
    ap.add_argument("--scenes", type=int, default=10)
    ap.add_argument("--scene", choices=("pile", "packed"), default="pile")
    ap.add_argument("--random", type=int, default=12, help="uniformly drawn candidates executed per scene")
    ap.add_argument("--model", default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--max-advance", type=float, default=0.04,
                    help="metres the planner may push the Panda forward (GpdPlanner.max_advance; 0: off)")
    ap.add_argument("--no-centre", action="store_true", help="no centring of the hands (GpdPlanner.centre)")
    ap.add_argument("--min-overlap", type=float, default=0.02, help="metres (GpdPlanner.min_overlap; 0: off)")
    ap.add_argument("--rules", choices=("all", "planner"), default="all",
                    help="all: every rule (RULES and PLANNER_RULES); planner: the planner's rule and its variants")
    ap.add_argument("--json")
    ap.add_argument("--summary", metavar="JSON",
                    help="print the tables of an earlier run's --json file instead of running (no objects)")
    ap.add_argument("--object-scale", type=float, nargs=2, metavar=("LOW", "HIGH"),
                    help="scale range of the objects (default the VGN protocol's, gpd.sim.clutter.VGN_OBJECT_SCALE; 1 1: full size)")
    args = ap.parse_args()
    rules = PLANNER_RULES if args.rules == "planner" else {**RULES, **PLANNER_RULES}
    if args.summary:
        if args.objects:
            ap.error("--summary prints an earlier run: no objects")
        with open(args.summary) as fh:
            report(json.load(fh)["trials"], rules)
        return
    if not args.objects:
        ap.error("the objects are needed (or --summary JSON)")

    pool = object_pool(mesh_list(args.objects))
    protocol = vgn_protocol(args.scene, object_scale=args.object_scale)
    trials, t0 = [], time.perf_counter()
    for s, rng in enumerate(np.random.default_rng(args.seed).spawn(args.scenes)):
        planner = planner_from_name("gpd", rng, model=args.model, max_advance=args.max_advance,
                                    centre=not args.no_centre, min_overlap=args.min_overlap)
        chosen = draw_objects(pool, protocol.objects, rng)
        with SimWorld() as world:
            hand = PandaHand(world)
            hand.park()
            obs = scene_view(world, chosen, protocol, rng)
            if obs is None:
                continue
            g, f = candidate_features(planner, obs, world, rng)
            if not len(g):
                print(f"scene {s}: no candidate", flush=True)
                continue
            picks: dict[int, list[str]] = {}
            for name, rule in rules.items():
                p = rule(f)
                if np.isfinite(p).any():
                    picks.setdefault(int(np.argmax(p)), []).append(name)
            for i in rng.permutation(len(g))[:args.random]:
                picks.setdefault(int(i), []).append("random")
            state = world.save()
            for i, why in picks.items():
                world.restore(state)
                hand.park()
                res = execute_grasp(world, hand, g.T_cloud_hand[i], remove=False)
                trials.append({"scene": s, "picked_by": why, "success": res.success, "failure": res.failure,
                               "target": res.target, "shortfall": res.shortfall, "opening": res.opening,
                               "touched": res.touched_on_approach, **{k: float(v[i]) for k, v in f.items()}})
        print(f"scene {s}: {len(g)} candidates, {len(picks)} executed, {time.perf_counter() - t0:.0f} s", flush=True)

    report(trials, rules)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"args": vars(args), "trials": trials}, fh, indent=1)


if __name__ == "__main__":
    main()
