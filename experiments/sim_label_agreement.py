"""Does a grasp the dataset labeller calls positive succeed in the simulator, and a negative fail?

For each scene (a VGN pile or packed scene of ``--objects`` test meshes, settled in pybullet), one
side view is captured, ``gpd detect``'s candidate search runs on it (steps 1-3), the candidates are
labelled on the true meshes and the table (:func:`gpd.bench.detect.label_detections`: FULL antipodal
on the true surfaces, no collision), and up to ``--per-class`` positives and negatives are executed
in the simulator, each from the same saved state. Prints P(success | label) per class and the
failure classes; ``--json`` keeps every trial.

    .venv/bin/python experiments/sim_label_agreement.py /tmp/test_meshes.txt --scenes 6 --json out.json
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np


def main() -> None:
    from gpd.bench.clutter import object_pool
    from gpd.bench.detect import label_detections
    from gpd.dataset.meshes import mesh_list
    from gpd.pipeline import find_candidates
    from gpd.sim import cameras
    from gpd.sim.clutter import camera_poses, draw_objects, failure_counts
    from gpd.sim.execute import execute_grasp
    from gpd.sim.hand import PandaHand, PandaParams
    from gpd.sim.planner_defaults import PANDA_MAX_WIDTH
    from gpd.sim.planners import sim_config
    from gpd.sim.scenes import SCENES
    from gpd.sim.world import ObjectPhysics, SimWorld
    import dataclasses

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("objects", help="meshes: a folder or a list file")
    ap.add_argument("--scenes", type=int, default=6)
    ap.add_argument("--scene", choices=("pile", "packed"), default="pile")
    ap.add_argument("--objects-per-scene", type=int, default=5)
    ap.add_argument("--per-class", type=int, default=10, help="trials per label and scene")
    ap.add_argument("--samples", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--finger-force", type=float, default=None, help="N per finger (default: PandaParams')")
    ap.add_argument("--friction", type=float, default=None, help="objects' lateral friction (default: ObjectPhysics')")
    ap.add_argument("--json")
    args = ap.parse_args()

    pool = object_pool(mesh_list(args.objects))
    physics = ObjectPhysics() if args.friction is None else ObjectPhysics(lateral_friction=args.friction)
    panda = PandaParams() if args.finger_force is None else PandaParams(finger_force=args.finger_force)
    cfg = sim_config()
    cfg = cfg.replace(search=dataclasses.replace(cfg.search, num_samples=args.samples))
    cfg = cfg.replace(preprocess=dataclasses.replace(cfg.preprocess, workspace=(-0.17, 0.17, -0.17, 0.17, -0.02, 0.32)))
    trials = []
    t0 = time.perf_counter()
    for s, rng in enumerate(np.random.default_rng(args.seed).spawn(args.scenes)):
        chosen = draw_objects(pool, args.objects_per_scene, rng)
        with SimWorld(physics=physics) as world:
            hand = PandaHand(world, panda)
            hand.park()
            SCENES[args.scene](world, [m for _, m in chosen], [n for n, _ in chosen], rng)
            if not world.objects:
                continue
            cams = camera_poses("side", [0.0, 0.0, 0.05])
            cloud = cameras.capture_world(world, cams, rng)
            cand = find_candidates(cloud, cfg, rng)
            g = cand.grasps
            g = g[g.width <= PANDA_MAX_WIDTH]
            if not len(g):
                continue
            labels, _ = label_detections(g, world.meshes_in_world(), world.wall_meshes()[0], rng, cfg.hand, cfg.antipodal)
            state = world.save()
            for lab in (1, 0):
                idx = np.flatnonzero(labels == lab)
                for i in rng.permutation(idx)[:args.per_class]:
                    world.restore(state)
                    hand.park()
                    res = execute_grasp(world, hand, g.T_cloud_hand[i], remove=False)
                    trials.append({"scene": s, "label": int(lab), "success": res.success, "failure": res.failure,
                                   "width": float(g.width[i])})
            print(f"scene {s}: {len(world.objects)} objects, {len(g)} candidates, {int(labels.sum())} positive, "
                  f"{time.perf_counter() - t0:.0f} s", flush=True)
    for lab, name in ((1, "labelled positive"), (0, "labelled negative")):
        t = [x for x in trials if x["label"] == lab]
        if not t:
            continue
        ok = sum(x["success"] for x in t)
        print(f"{name}: {ok}/{len(t)} succeed in simulation ({100 * ok / len(t):.1f}%); failures {failure_counts(t)}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"args": vars(args), "trials": trials}, f, indent=1)


if __name__ == "__main__":
    main()
