"""Where does the Panda touch when it stops short of its grasp on the way in?

Runs the VGN benchmark (``gpd bench clutter --protocol vgn``) with the shipped planner and, for
each attempt whose hand stopped more than ``--short`` metres before its pose, looks at its first
contact (``stop_contact`` of :class:`gpd.sim.execute.AttemptResult`): the hand's part (palm, the
+y or the -y finger), where on it (hand frame), what it touched (the target, another object, the
table), how far that point is from the nearest point of the cloud the planner saw, and whether it
lies in the unobserved volume (:func:`gpd.sim.feasible.workspace_unobserved`), and how far behind
the first surface the camera saw along its ray it lies (``behind_surface``: the contact's range
from the first camera less the nearest range of the observed points within ``RAY_CONE_DEG`` of
that ray). A contact far from every observed point and in unobserved space is an object the
camera did not see; one next to observed points is the planner's own geometry (its boxes, its
margins) being wrong; one more than the shadow length (:data:`gpd.sim.planner_defaults.SHADOW_LENGTH`)
behind the surface is in space the planner counted as seen.

    .venv/bin/python experiments/sim_contact_study.py /tmp/test_meshes.txt --scene pile --rounds 10 --seed 0 --json out.json
"""
from __future__ import annotations

import argparse
import json
import os
from collections import Counter

import numpy as np

#: Degrees: the observed points within this angle of the camera's ray through a contact are the
#: ray's (0.4 degrees is about 4 mm at 0.6 m, a little more than the cloud's spacing).
RAY_CONE_DEG = 0.4


def behind_surface(point: np.ndarray, cloud) -> float | None:
    """Metres by which ``point`` (3,) lies behind the nearest observed point on its ray from the
    cloud's first camera (within :data:`RAY_CONE_DEG`; negative: in front of it, in space the
    camera saw through); None when no observed point is on it."""
    cam = np.asarray(cloud.camera_positions[0], dtype=np.float64)
    ray = point - cam
    dist = float(np.linalg.norm(ray))
    v = cloud.points - cam
    r = np.linalg.norm(v, axis=1)
    on_ray = (v @ (ray / dist)) > np.cos(np.radians(RAY_CONE_DEG)) * r
    return None if not on_ray.any() else dist - float(r[on_ray].min())


def contact_row(entry: dict, obs, short: float) -> dict | None:
    """The study's record of one attempt (``entry``, a round log's attempt dict) whose hand stopped
    more than ``short`` metres short and touched something; None for the others."""
    from scipy.spatial import cKDTree

    from gpd.sim.feasible import workspace_unobserved

    stop = entry.get("stop_contact")
    if not entry.get("planned") or entry["shortfall"] <= short or not stop:
        return None
    point = np.asarray(stop["point"], dtype=np.float64)
    distance = float(cKDTree(obs.cloud.points).query(point)[0]) if len(obs.cloud.points) else float("inf")
    unseen = bool(workspace_unobserved(obs.cloud, obs.workspace).contains(point[None])[0])
    planner = entry.get("planner") or {}
    first = planner.get("first") or {}
    return {"success": entry["success"], "target": entry["target"], "touched": stop["body"], "part": stop["part"],
            "in_hand": stop["in_hand"], "shortfall": entry["shortfall"], "width": entry["width"],
            "cloud_distance": distance, "in_unobserved": unseen, "behind_surface": behind_surface(point, obs.cloud),
            "planner_unseen": first.get("unseen"), "planner_face_unseen": first.get("face_unseen"),
            "tier": planner.get("tier")}


def summary(rows: list[dict], attempts: list[dict], short: float) -> str:
    """Text summary of the stopped-short ``rows`` among ``attempts`` (every planned attempt)."""
    if not attempts:
        return "no attempt"
    lines = [f"attempts {len(attempts)}, successes {sum(a['success'] for a in attempts)}; "
             f"stopped more than {1000 * short:.0f} mm short with a contact: {len(rows)} "
             f"({sum(r['success'] for r in rows)} of them succeeded)"]
    if not rows:
        return lines[0]
    tip = [r for r in rows if r["part"] != "palm" and abs(abs(r["in_hand"][1]) - 0.04) < 0.004]
    lines.append(f"  by part: {dict(Counter(r['part'] for r in rows))}; a finger's inner face: {len(tip)}")
    lines.append(f"  touched the target: {sum(r['touched'] == r['target'] for r in rows)}, the table: "
                 f"{sum(r['touched'] == 'table' for r in rows)}, another body: "
                 f"{sum(r['touched'] not in (r['target'], 'table') for r in rows)}")
    d = np.array([r["cloud_distance"] for r in rows]) * 1000
    lines.append(f"  contact to the nearest observed point: median {np.median(d):.1f} mm, range {d.min():.1f}-{d.max():.1f} mm; "
                 f"in the unobserved volume: {sum(r['in_unobserved'] for r in rows)}")
    behind = np.array([r["behind_surface"] for r in rows if r["behind_surface"] is not None])
    if len(behind):
        from gpd.sim.planner_defaults import SHADOW_LENGTH

        lines.append(f"  behind the first observed surface on the camera ray: median {1000 * np.median(behind):.0f} mm, "
                     f"range {1000 * behind.min():.0f}-{1000 * behind.max():.0f} mm; beyond the planner's "
                     f"{1000 * SHADOW_LENGTH:.0f} mm shadow: {int((behind > SHADOW_LENGTH).sum())} of {len(behind)}")
    lines.append(f"  targets: {dict(Counter(r['target'] for r in rows).most_common(8))}")
    return "\n".join(lines)


def main() -> None:
    from gpd.bench.clutter import object_pool
    from gpd.dataset.meshes import mesh_list
    from gpd.sim.clutter import run_benchmark, vgn_protocol
    from gpd.sim.planners import planner_from_name

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("objects", help="meshes: a folder or a list file")
    ap.add_argument("--scene", choices=("pile", "packed"), default="pile")
    ap.add_argument("--rounds", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--short", type=float, default=0.005, help="metres; shorter stops are not counted")
    ap.add_argument("--json")
    ap.add_argument("--object-scale", type=float, nargs=2, metavar=("LOW", "HIGH"),
                    help="scale range of the objects (default the VGN protocol's, gpd.sim.clutter.VGN_OBJECT_SCALE; 1 1: full size)")
    args = ap.parse_args()

    rows: list[dict] = []

    def on_attempt(log, entry, obs, grasps):
        row = contact_row(entry, obs, args.short)
        if row is not None:
            rows.append({"seed": log.seed, "round": log.index, "attempt": entry["attempt"], **row})

    res = run_benchmark(lambda rng: planner_from_name("gpd", rng), object_pool(mesh_list(args.objects)),
                        vgn_protocol(args.scene, object_scale=args.object_scale), args.rounds, list(range(args.seed, args.seed + args.seeds)),
                        on_attempt=on_attempt)
    attempts = [a for s in res["per_seed"] for r in s["rounds"] for a in r["attempts"] if a["planned"]]
    print(summary(rows, attempts, args.short))
    if args.json:
        with open(args.json + ".tmp", "w") as fh:
            json.dump({"args": vars(args), "rows": rows, "benchmark": res}, fh, indent=1)
        os.replace(args.json + ".tmp", args.json)


if __name__ == "__main__":
    main()
