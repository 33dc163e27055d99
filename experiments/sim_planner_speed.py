"""How long the simulated benchmark's planner takes per view, with and without pruning first.

For each scene (a VGN pile or packed scene of the given meshes, settled in pybullet, the single
side view), :meth:`gpd.sim.planners.GpdPlanner.feasible` runs twice from the same random state:
on every scored hand (``prune=False``, as the planner ran before) and on only the hands selection
could keep wherever they are pushed (``prune=True``, :func:`gpd.selection.kept_wherever`, what
the planner runs now). The two must give the same selection; the script says so per scene and
prints both times, the hands fitted and the ratio of the totals. Then it times a whole planner
call with ``--max-searches`` (the extra searches run only while the first selection pass is
empty), with the default score preference and without it (``prefer_score=None``), from the same
random state: the preference's first pass asks for a first-tier hand scoring 0.9 or more, so it
may search more often.

    .venv/bin/python experiments/sim_planner_speed.py test_meshes.txt --scenes 6 [--scene packed]

Times are wall-clock seconds on this machine, one process; run nothing else beside it.
"""
from __future__ import annotations

import argparse
import time

import numpy as np


def main() -> None:
    from gpd.bench.clutter import object_pool
    from gpd.dataset.meshes import mesh_list
    from gpd.sim.clutter import draw_objects, scene_view, vgn_protocol
    from gpd.sim.planners import planner_from_name
    from gpd.sim.world import SimWorld

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("objects", help="meshes: a folder or a list file")
    ap.add_argument("--scenes", type=int, default=6)
    ap.add_argument("--scene", choices=("pile", "packed"), default="pile")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--max-searches", type=int, default=3)
    ap.add_argument("--object-scale", type=float, nargs=2, metavar=("LOW", "HIGH"),
                    help="scale range of the objects (default the VGN protocol's, gpd.sim.clutter.VGN_OBJECT_SCALE; 1 1: full size)")
    args = ap.parse_args()

    pool = object_pool(mesh_list(args.objects))
    protocol = vgn_protocol(args.scene, object_scale=args.object_scale)
    totals = {"full": 0.0, "pruned": 0.0, "call": 0.0, "call_plain": 0.0}
    same_all = True
    print("scene  hands fitted (all / pruned)  feasible s (all / pruned)  same selection  "
          f"planner call s (max {args.max_searches} searches; preference / none)  searches (preference / none)")
    for s, rng in enumerate(np.random.default_rng(args.seed).spawn(args.scenes)):
        chosen = draw_objects(pool, protocol.objects, rng)
        with SimWorld() as world:
            obs = scene_view(world, chosen, protocol, rng)
            if obs is None:
                continue
        state = rng.bit_generator.state
        runs = {}
        for prune in (False, True):
            planner = planner_from_name("gpd", np.random.Generator(type(rng.bit_generator)()))
            planner.rng.bit_generator.state = state
            t = time.perf_counter()
            f = planner.feasible(obs, prune=prune)
            runs[prune] = (time.perf_counter() - t, f, planner._select(f, obs))
        (t_full, f_full, sel_full), (t_pruned, f_pruned, sel_pruned) = runs[False], runs[True]
        same = (sel_full[1] == sel_pruned[1]
                and np.array_equal(sel_full[3].grasps.T_cloud_hand, sel_pruned[3].grasps.T_cloud_hand))
        same_all &= same
        calls = {}
        for key, options in (("call", {}), ("call_plain", {"prefer_score": None})):
            planner = planner_from_name("gpd", np.random.Generator(type(rng.bit_generator)()),
                                        max_searches=args.max_searches, **options)
            planner.rng.bit_generator.state = state
            t = time.perf_counter()
            planner(obs)
            calls[key] = (time.perf_counter() - t, planner.last["searches"])
            totals[key] += calls[key][0]
        totals["full"] += t_full
        totals["pruned"] += t_pruned
        print(f"{s:5d}  {len(f_full.grasps):12d} / {len(f_pruned.grasps):<6d}  {t_full:14.2f} / {t_pruned:<8.2f}"
              f"  {str(same):14s}  {calls['call'][0]:10.2f} / {calls['call_plain'][0]:<6.2f}"
              f"  {calls['call'][1]} / {calls['call_plain'][1]}", flush=True)
    print(f"total feasible: {totals['full']:.1f} s on every hand, {totals['pruned']:.1f} s pruned first "
          f"({totals['full'] / max(totals['pruned'], 1e-9):.2f}x); planner calls {totals['call']:.1f} s with the "
          f"score preference, {totals['call_plain']:.1f} s without "
          f"({totals['call'] / max(totals['call_plain'], 1e-9):.2f}x); same selection in every scene: {same_all}")


if __name__ == "__main__":
    main()
