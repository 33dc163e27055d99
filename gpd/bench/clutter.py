"""``gpd bench clutter``: clutter removal in a pybullet simulation (:mod:`gpd.sim`).

Protocols (benchmarks.md sections 2-3): ``--protocol vgn`` (5 objects, pile or packed, GIGA's
single side view or VGN's six views; GSR and DR over rounds and seeds) and ``--protocol paper``
(10 objects poured into a tray; the paper's four contingencies: ``active`` wrist-camera sweep,
``passive`` two fixed cameras, ``no-selection`` (random accepted grasp) and ``no-classification``
(the antipodal scorer with the selection heuristics)).
"""
from __future__ import annotations

import os
import sys

from ..errors import GpdInputError
from ..io.atomic import check_output

#: the paper's contingencies: (planner, cameras)
CONTINGENCIES = {"active": ("gpd", "active"), "passive": ("gpd", "passive"),
                 "no-selection": ("random", "active"), "no-classification": ("antipodal", "active")}


def object_pool(paths, max_width: float = 0.08, report=None) -> list:
    """(name, mesh) of each loadable mesh that a hand opening ``max_width`` metres can span (the
    smallest extent of its oriented bounding box); the others are reported through
    ``report(path, why)``."""
    from ..dataset.meshes import MeshSkipped, load_mesh

    pool = []
    for p in paths:
        try:
            m = load_mesh(p)
        except MeshSkipped as e:
            if report:
                report(p, str(e))
            continue
        try:
            smallest = float(min(m.mesh.bounding_box_oriented.primitive.extents))
        except Exception:
            smallest = float(min(m.mesh.extents))
        if smallest > max_width:
            if report:
                report(p, f"{smallest:.3f} m across at its narrowest: wider than the hand's {max_width} m opening")
            continue
        pool.append((m.name, m.mesh))
    return pool


def _snapshot_writer(folder: str, hand):
    from .. import viz

    os.makedirs(folder, exist_ok=True)

    def write(log, entry, obs, grasps):
        tag = "success" if entry["success"] else entry["failure"]
        path = os.path.join(folder, f"seed{log.seed}_round{log.index:03d}_"
                                    f"attempt{entry['attempt']:02d}_{tag}.png")
        pts = obs.cloud.points
        x0, x1, y0, y1, z0, z1 = obs.workspace
        pts = pts[(pts[:, 0] > x0 - 0.05) & (pts[:, 0] < x1 + 0.05) & (pts[:, 1] > y0 - 0.05) &
                  (pts[:, 1] < y1 + 0.05) & (pts[:, 2] > z0 - 0.02) & (pts[:, 2] < z1)]
        viz.write_png(path, pts, grasps[:1] if len(grasps) else grasps, hand,
                      point_colors=viz.height_colors(pts))
    return write


def cmd_bench_clutter(args) -> int:
    from ..dataset.meshes import mesh_list
    from ..sim.clutter import format_table, paper_protocol, run_benchmark, vgn_protocol
    from ..sim.planners import planner_from_name
    from ..types import HandGeometry

    check_output("--json", args.json)
    if args.rounds < 1 or args.seeds < 1:
        raise GpdInputError("--rounds and --seeds: must be >= 1")
    if args.samples is not None and args.samples < 1:
        raise GpdInputError(f"--samples: must be >= 1, got {args.samples}")
    if args.threads is not None and args.threads < 1:
        raise GpdInputError(f"--threads: must be >= 1, got {args.threads}")
    if args.protocol == "paper":
        if args.scene not in (None, "tray"):
            raise GpdInputError("--scene: the paper's protocol pours the objects into a tray (leave --scene out)")
        planner_name, cameras = CONTINGENCIES[args.contingency or "active"]
        planner_name = args.planner or planner_name
        cameras = args.cameras or cameras
        protocol = paper_protocol(cameras, objects=args.objects_per_round or 10)
        label = f"paper, {args.contingency or 'active'}"
    else:
        if args.contingency:
            raise GpdInputError("--contingency: only for --protocol paper (use --planner and --cameras)")
        planner_name = args.planner or "gpd"
        protocol = vgn_protocol(args.scene or "pile", args.cameras or "side", objects=args.objects_per_round or 5)
        label = f"vgn {protocol.scene}, {protocol.cameras} view(s), planner {planner_name}"
    if planner_name != "gpd" and planner_name != "random" and args.model:
        raise GpdInputError("--model: only for the gpd and random planners")
    paths = mesh_list(args.objects)
    skipped = {}
    pool = object_pool(paths, report=lambda p, why: skipped.__setitem__(p, why))
    if not pool:
        raise GpdInputError(f"{args.objects}: none of the {len(paths)} meshes can be used ({len(skipped)} skipped)")
    if skipped:
        print(f"note: {len(skipped)} of {len(paths)} meshes skipped (see the JSON)", file=sys.stderr)
    import torch

    if args.threads is not None:
        torch.set_num_threads(args.threads)
    if args.model and not os.path.isfile(args.model):
        raise GpdInputError(f"--model {args.model}: no such file")

    def factory(rng):
        return planner_from_name(planner_name, rng, model=args.model, threads=args.threads or 1, samples=args.samples)

    total = args.rounds * args.seeds
    done = [0]

    def on_round(d):
        done[0] += 1
        n_att = sum(1 for a in d["attempts"] if a["planned"])
        ok = sum(1 for a in d["attempts"] if a["success"])
        if not args.no_progress:
            bar = "#" * int(20 * done[0] / total)
            print(f"[{bar:<20}] {done[0]}/{total} seed {d['seed']} round {d['index']}: {len(d['objects'])} objects, "
                  f"{n_att} attempts, {ok} successes, {len(d['removed'])} removed, end {d['end']} "
                  f"({d['seconds']:.0f} s)", file=sys.stderr, flush=True)

    on_attempt = _snapshot_writer(args.video, HandGeometry()) if args.video else None
    seeds = list(range(args.seed, args.seed + args.seeds))
    res = run_benchmark(factory, pool, protocol, args.rounds, seeds, on_round=on_round, on_attempt=on_attempt)
    res.update(planner=planner_name, model=args.model, samples=args.samples, objects=args.objects,
               pool=[n for n, _ in pool], skipped_meshes=skipped, label=label)
    o = res["overall"]
    print(format_table(res, label))
    print(f"failures: {o['failures']}; round endings: {o['ends']}; objects fallen out: {o['fell_out']}; "
          f"wrong object lifted: {o['wrong_object']}; {o['seconds_per_round']:.1f} s per round")
    if args.json:
        from ..io.grasps import write_json_atomic

        write_json_atomic(args.json, res)
        print(f"wrote {args.json}")
    return 0


def add_bench_clutter_parser(bsub) -> None:
    c = bsub.add_parser("clutter", help="clutter removal in pybullet: the paper's tray protocol or VGN/GIGA's "
                                        "pile/packed protocol (needs the sim extra)")
    c.add_argument("--protocol", choices=("vgn", "paper"), default="vgn")
    c.add_argument("--scene", choices=("pile", "packed"), help="vgn: pile (default) or packed")
    c.add_argument("--objects", required=True, metavar="DIR_OR_LIST",
                   help="a folder of meshes or a text file listing them (metres); each round draws from them")
    c.add_argument("--objects-per-round", type=int, help="default 5 (vgn) or 10 (paper)")
    c.add_argument("--rounds", type=int, default=10, help="rounds per seed (default 10)")
    c.add_argument("--seed", type=int, default=0, help="first seed (default 0)")
    c.add_argument("--seeds", type=int, default=1, help="how many seeds from --seed (default 1)")
    c.add_argument("--contingency", choices=tuple(CONTINGENCIES), help="paper: active (default), passive, "
                                                                        "no-selection, no-classification")
    c.add_argument("--planner", choices=("gpd", "random", "antipodal"),
                   help="gpd (LeNet + selection), random (LeNet, random accepted grasp), antipodal (no classification)")
    c.add_argument("--cameras", choices=("side", "six", "passive", "active"),
                   help="side: one view 0.6 m away 60 deg from vertical (vgn default); six: VGN's 6 views; "
                        "passive: two fixed cameras; active: a 5-view wrist sweep (paper default)")
    c.add_argument("--model", metavar="PATH", help="LeNet checkpoint (default: the shipped model)")
    c.add_argument("--samples", type=int, help="points sampled per detection (default: the config's, 500)")
    c.add_argument("--threads", type=int, help="CPU threads for torch (default 1)")
    c.add_argument("--json", metavar="FILE", help="write every attempt and the summaries here")
    c.add_argument("--video", metavar="DIR", help="write a PNG per attempt: the fused cloud and the chosen grasp")
    c.add_argument("--no-progress", action="store_true", help="no progress lines")
    c.set_defaults(func=cmd_bench_clutter)
