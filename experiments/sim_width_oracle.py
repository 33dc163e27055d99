"""How far knowing the objects' true widths would take the planner: the clutter benchmark with an
oracle that drops every fitted hand whose target really reaches an open pad.

The default planner (``planner_from_name("gpd")``) runs as in ``gpd bench clutter``, except that
after :meth:`gpd.sim.planners.GpdPlanner.feasible` each hand's target (the object nearest to the
middle of its closing region, as :func:`gpd.sim.execute.target_object` finds it) is looked up in
the simulation as it stands when the cameras capture it, and the hand is dropped when that
object's section between the open fingers (:func:`gpd.sim.hand.panda_target_extent`) reaches
``--reach-mm`` or more from the hand's axis (default 38.5: the open pad's inner edge at the tip,
where the recorded stops touched). No robot knows this; the run measures how much of the gap to
a target better width estimates could close, replacements included, which sorting the default's
own attempts by their recorded ``target_extent`` cannot tell.

    GPD_CACHE_DIR=cache .venv/bin/python experiments/sim_width_oracle.py test_meshes.txt --scene pile --rounds 10 --seeds 5 --workers 2 --json oracle.json

Each attempt's ``planner`` record gains ``oracle_dropped``: how many fitted hands the oracle
dropped in that call (over all its searches).
"""
from __future__ import annotations

import argparse
import functools
import sys

import numpy as np

#: What the cameras last captured in this process: the objects' meshes where the simulation had
#: them (world frame). Set by the patched capture (:func:`remember_world`).
_TRUTH: dict = {}


def remember_world(threads: int = 1) -> None:
    """In this process: torch's threads, and every capture of a simulated world also keeps its
    objects' meshes (``_TRUTH["meshes"]``) for the oracle. Idempotent."""
    import torch

    import gpd.sim.cameras as cameras

    torch.set_num_threads(int(threads))
    if getattr(cameras.capture_world, "remembers", False):
        return
    original = cameras.capture_world

    def capture_world(world, *args, **kwargs):
        _TRUTH["meshes"] = world.meshes_in_world()
        return original(world, *args, **kwargs)

    capture_world.remembers = True
    cameras.capture_world = capture_world


def oracle_planner(rng: np.random.Generator, reach: float, **options):
    """The default planner (``planner_from_name("gpd", rng, **options)``) whose feasible hands
    lose those :func:`gpd.sim.execute.target_reaches_pad` finds, in the simulation :func:`remember_world` saw."""
    from gpd.sim.execute import target_reaches_pad
    from gpd.sim.planners import planner_from_name

    planner = planner_from_name("gpd", rng, **options)
    feasible, call = planner.feasible, planner.__call__
    dropped = [0]

    def oracle_feasible(obs, prune=False, keep_images=False, slide=None):
        f = feasible(obs, prune=prune, keep_images=keep_images, slide=slide)
        bad = target_reaches_pad(f.grasps.T_cloud_hand, _TRUTH.get("meshes", []), reach)
        dropped[0] += int(bad.sum())
        return f.subset(~bad)

    class Oracle:
        """Calls the planner with the oracle's feasible hands; says what it did in ``last``."""

        def __getattr__(self, name):
            return getattr(planner, name)

        def __call__(self, obs):
            dropped[0] = 0
            grasps = call(obs)
            planner.last["oracle_dropped"] = dropped[0]
            return grasps

    planner.feasible = oracle_feasible
    return Oracle()


def main() -> int:
    from gpd.bench.clutter import object_pool
    from gpd.dataset.meshes import mesh_list
    from gpd.io.grasps import write_json_atomic
    from gpd.sim.clutter import format_table, run_benchmark, vgn_protocol
    from gpd.sim.execute import PAD_REACH

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("objects", help="meshes: a folder or a list file")
    ap.add_argument("--scene", choices=("pile", "packed"), default="pile")
    ap.add_argument("--rounds", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--reach-mm", type=float, default=PAD_REACH * 1000, help="drop hands whose target reaches this far from the axis")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--threads", type=int, default=1, help="torch threads per worker")
    ap.add_argument("--json", help="write the results here")
    args = ap.parse_args()
    if not 0 < args.reach_mm <= 60:
        ap.error(f"--reach-mm: must be within (0, 60], got {args.reach_mm:g}")

    from gpd.sim.hand import PANDA_MAX_OPENING

    pool = object_pool(mesh_list(args.objects), PANDA_MAX_OPENING)  # the VGN protocol's pool, as gpd bench clutter draws it
    if not pool:
        ap.error(f"{args.objects}: no usable mesh")
    protocol = vgn_protocol(args.scene)
    factory = functools.partial(oracle_planner, reach=args.reach_mm / 1000.0, threads=args.threads)
    seeds = list(range(args.seed, args.seed + args.seeds))

    def on_round(d):
        ok = sum(1 for a in d["attempts"] if a["success"])
        n = sum(1 for a in d["attempts"] if a["planned"])
        print(f"seed {d['seed']} round {d['index']}: {ok} of {n} lifted, end {d['end']}", file=sys.stderr, flush=True)

    res = run_benchmark(factory, pool, protocol, args.rounds, seeds, on_round=on_round, workers=args.workers,
                        worker_setup=functools.partial(remember_world, args.threads))
    res.update(planner="gpd + width oracle", reach=args.reach_mm / 1000.0, objects=args.objects)
    print(format_table(res, f"vgn {args.scene}, width oracle at {args.reach_mm:g} mm"))
    if args.json:
        write_json_atomic(args.json, res)
    return 0


if __name__ == "__main__":
    sys.exit(main())
