"""Does scoring a hand also under its frame's reflections rank executed grasps better?

A parallel-jaw hand is symmetric about its closing plane and about its fingers' middle plane, so
a hand and its reflected frames (:data:`gpd.encoding.images.REFLECTIONS`) are one physical grasp.
This study scores every planner-feasible hand of VGN piles (single side view) with the clutter
planner's LeNet on its own image and on the images of its three reflections, executes up to 12
hands per state drawn uniformly among those that selection could choose and that score 0.5 or
more, plus the highest of each averaged score, and reports per score: the ROC AUC against
success, the hands at 0.9 or more that succeeded, the success of each state's top hand, and a
bootstrap over states of the AUC difference from the plain score. Each executed hand's score on
its image at the fitted pose the Panda takes (:class:`gpd.sim.planners.GpdPlanner`
``score_fitted``) is recorded and reported too.

The planner plans with the plain score (:class:`MirrorRecorder` returns it for the reflections
too, and records what the network gives them), so the hands and states are those of
``--reflect none``. Up to 3 states a scene: after each, one object drawn at random is removed.
Everything random comes from ``numpy.random.default_rng([seed, scene])``.

    .venv/bin/python experiments/mesh_split.py train > train_meshes.txt
    .venv/bin/python experiments/sim_reflection_study.py run train_meshes.txt --first 0 --scenes 16 --json A.json
    .venv/bin/python experiments/sim_reflection_study.py run train_meshes.txt --first 16 --scenes 15 --json B.json
    .venv/bin/python experiments/sim_reflection_study.py report A.json B.json
"""
from __future__ import annotations

import argparse
import collections
import hashlib
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from gpd.scoring.scorers import Scorer  # noqa: E402

#: the scores compared: name -> the variants averaged ("p": the hand's own image; the others
#: name :data:`gpd.encoding.images.REFLECTIONS`)
SCORES = {"p": ("p",), "closing": ("closing",), "axis": ("axis",), "closing+axis": ("closing+axis",),
          "p & closing": ("p", "closing"), "p & axis": ("p", "axis"), "p & closing+axis": ("p", "closing+axis"),
          "all four": ("p", "closing", "axis", "closing+axis")}
#: the averaged scores whose top hand in each state is executed too
TOPS = ("p", "p & closing", "p & axis", "all four")


class MirrorRecorder(Scorer):
    """Wraps a LeNet scorer for :func:`gpd.pipeline.score_candidates`: it asks for all three
    reflections, records the network's probabilities for each (``recorded``: sha1 of a hand's own
    image -> {variant: probability}), and returns the hand's own probability every time, so the
    average score_candidates takes is the plain score."""

    needs_images = True
    reflections = ("closing", "axis", "closing+axis")

    def __init__(self, inner):
        self.inner, self.image_config = inner, inner.image_config
        self.reset()

    def check_compatible(self, image_config, hand) -> None:
        self.inner.check_compatible(image_config, hand)

    def probabilities(self, grasps, images):
        # score_candidates scores each chunk's own images, then each reflection's, in that order
        p = self.inner.probabilities(grasps, images)
        step, self._calls = self._calls % (1 + len(self.reflections)), self._calls + 1
        if step == 0:
            self._own = ([hashlib.sha1(im.tobytes()).hexdigest() for im in images], p)
            for k, v in zip(self._own[0], p):
                self.recorded.setdefault(k, {}).setdefault("p", float(v))
            return p
        for k, v in zip(self._own[0], p):
            self.recorded[k].setdefault(self.reflections[step - 1], float(v))
        return self._own[1]

    def reset(self) -> None:
        self.recorded: dict[str, dict[str, float]] = {}
        self._own, self._calls = None, 0


def run(args) -> None:
    from gpd.bench.clutter import object_pool
    from gpd.encoding.images import encode_images
    from gpd.sim.cameras import capture_world
    from gpd.sim.clutter import camera_poses, draw_objects, scene_view, vgn_protocol
    from gpd.sim.execute import execute_grasp
    from gpd.sim.hand import PandaHand
    from gpd.sim.labels import selectable
    from gpd.sim.planners import GpdPlanner, Observation, planner_from_name
    from gpd.sim.world import SimWorld

    pool = object_pool([line.strip() for line in open(args.meshes) if line.strip()])
    rows = []
    for scene in range(args.first, args.first + args.scenes):
        t0 = time.perf_counter()
        rng = np.random.default_rng([args.seed, scene])
        protocol = vgn_protocol("pile")
        base = planner_from_name("gpd", rng)
        recorder = MirrorRecorder(base.scorer)
        planner = GpdPlanner(recorder, base.config, rng)
        chosen = draw_objects(pool, protocol.objects, rng)
        with SimWorld() as world:
            hand = PandaHand(world)
            hand.park()
            obs = scene_view(world, chosen, protocol, rng)
            cams = camera_poses("side", [0.0, 0.0, 0.05])
            for state in range(args.states):
                if obs is None or not world.objects:
                    break
                recorder.reset()
                f = planner.feasible(obs, keep_images=True)
                idx = np.flatnonzero(selectable(f, 0.01) & (f.grasps.score >= 0.5))
                if len(idx):
                    rec = [recorder.recorded[hashlib.sha1(f.images[i].tobytes()).hexdigest()] for i in idx]
                    var = {v: np.array([r[v] for r in rec]) for v in ("p", *MirrorRecorder.reflections)}
                    # and each hand scored at the pose the Panda takes (GpdPlanner score_fitted)
                    var["fitted"] = base.scorer.score_images(encode_images(f.grasps[idx], f.cloud, f.config.image))
                    tops = {k: int(np.argmax(np.mean([var[v] for v in SCORES[k]], axis=0))) for k in TOPS}
                    picks = {int(j) for j in rng.permutation(len(idx))[:args.random]} | set(tops.values())
                    saved = world.save()
                    for j in sorted(picks):
                        world.restore(saved)
                        hand.park()
                        res = execute_grasp(world, hand, f.grasps.T_cloud_hand[idx[j]], remove=False)
                        rows.append({"scene": scene, "state": state, "j": j, **{v: float(var[v][j]) for v in var},
                                     "success": bool(res.success), "failure": res.failure,
                                     "top_of": [k for k, t in tops.items() if t == j]})
                    world.restore(saved)
                    hand.park()
                gone = world.objects[int(rng.integers(len(world.objects)))]
                world.remove_bodies([gone.body])
                world.settle()
                world.remove_outside(protocol.workspace_half)
                if not world.objects:
                    break
                obs = Observation(capture_world(world, cams, rng), obs.workspace, cams, obs.obstacles)
        print(f"scene {scene}: {len(rows)} hands so far ({time.perf_counter() - t0:.0f} s)", flush=True)
        tmp = args.json + ".tmp"
        with open(tmp, "w") as fh:
            json.dump(rows, fh)
        os.replace(tmp, args.json)


def report(args) -> None:
    from sim_labels_eval import auc

    rows = [r for path in args.results for r in json.load(open(path))]
    y = np.array([r["success"] for r in rows])
    scores = dict(SCORES)
    if all("fitted" in r for r in rows):  # recorded since the score_fitted option
        scores.update({"fitted": ("fitted",), "p & fitted": ("p", "fitted")})
    score = {k: np.mean([[r[v] for r in rows] for v in vs], axis=0) for k, vs in scores.items()}
    states = collections.defaultdict(list)
    for i, r in enumerate(rows):
        states[(r["scene"], r["state"])].append(i)
    keys = sorted(states)
    print(f"{len(rows)} executed hands, {int(y.sum())} succeeded, {len(keys)} states")
    rng = np.random.default_rng(0)
    boots = [np.concatenate([states[keys[j]] for j in rng.integers(len(keys), size=len(keys))]) for _ in range(500)]
    top = collections.Counter(k for r in rows if r["success"] for k in r["top_of"])
    print("| score | AUC | AUC - plain, 90% of 500 bootstraps over states | scored >= 0.9: succeeded | top hand per state succeeded |")
    print("|---|---|---|---|---|")
    for k, s in score.items():
        d = np.array([auc(s[b], y[b]) - auc(score["p"][b], y[b]) for b in boots])
        hi = s >= 0.9
        ci = "" if k == "p" else f"{d.mean():+.3f} [{np.percentile(d, 5):+.3f}, {np.percentile(d, 95):+.3f}]"
        t = f"{top[k]}/{len(keys)}" if k in TOPS else ""
        print(f"| {k} | {auc(s, y):.3f} | {ci} | {int(y[hi].sum())}/{int(hi.sum())} | {t} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("meshes", help="a text file listing meshes (experiments/mesh_split.py)")
    r.add_argument("--first", type=int, default=0)
    r.add_argument("--scenes", type=int, default=16)
    r.add_argument("--states", type=int, default=3)
    r.add_argument("--random", type=int, default=12, help="hands drawn uniformly per state")
    r.add_argument("--seed", type=int, default=7)
    r.add_argument("--json", required=True)
    p = sub.add_parser("report")
    p.add_argument("results", nargs="+")
    args = ap.parse_args()
    run(args) if args.cmd == "run" else report(args)


if __name__ == "__main__":
    main()
