"""Detection with and without GraspCNN seeding on the 6-DOF GraspNet RGB-D captures.

For each capture in ../shared/data/clouds/6dof_graspnet/ (RGB, depth, intrinsics and the
segmented object cloud), it runs Algorithm 1 on the whole depth cloud, once searching everywhere
and once only near the circles the GraspCNN model finds in the RGB image (the same path as
``gpd detect CAPTURE.npz --seed-image CAPTURE.npz``), and prints per capture: circles and seeds,
candidates, seconds of the candidate search and of the whole detection, and how many of the
selected grasps lie on the object. That last figure is the labelled check these captures allow:
a grasp counts as on the object when its sample point is within --on-object metres of the
capture's segmented object cloud (there is no mesh to label grasps against).

    .venv/bin/python experiments/seeded_detect.py [--circle-model M] [--model M] [--json out.json]
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CAPTURES = ROOT.parent / "shared" / "data" / "clouds" / "6dof_graspnet"


def on_object(points: np.ndarray, object_cloud: np.ndarray, tol: float) -> np.ndarray:
    from scipy.spatial import cKDTree

    if len(points) == 0:
        return np.zeros(0, bool)
    d, _ = cKDTree(object_cloud).query(points)
    return d <= tol


def run_one(path: Path, cfg, scorer, circles, seed_threshold: float, tol: float, seed: int) -> dict:
    from gpd.graspcnn.seeding import load_seed_image, seed_from_image
    from gpd.io.clouds import load_cloud, load_depth_image
    from gpd.pipeline import run_detection

    cloud = load_cloud(str(path))
    depth, intr = load_depth_image(str(path))
    with np.load(path) as data:
        obj = np.asarray(data["smoothed_object_pc"], dtype=np.float64)
    rows = {}
    for mode in ("whole", "seeded"):
        t = time.perf_counter()
        roi, info = None, {}
        if mode == "seeded":
            roi, c, p = seed_from_image(circles, load_seed_image(str(path)), depth, intr, threshold=seed_threshold)
            info = {"circles": len(c), "seeds": 0 if roi is None else len(roi.seeds),
                    "radius": None if roi is None else roi.radius}
        seed_s = time.perf_counter() - t
        det = run_detection(cloud, cfg, scorer, np.random.default_rng(seed), roi=roi)
        total = time.perf_counter() - t
        g = det.grasps
        on = on_object(g.sample, obj, tol)
        rows[mode] = {**info, "candidates": len(det.candidates.grasps), "selected": len(g),
                      "on_object": int(on.sum()), "top1_on_object": bool(on[0]) if len(on) else None,
                      "mean_score": float(np.mean(g.score)) if len(g) else None,
                      "seed_s": seed_s, "search_s": det.timing_s.get("search", float("nan")),
                      "total_s": total}
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--circle-model", help="GraspCNN model (default: the shipped one)")
    ap.add_argument("--model", help="LeNet model (default: the shipped one)")
    ap.add_argument("--seed-threshold", type=float, default=0.4)
    ap.add_argument("--on-object", type=float, default=0.01, help="metres from the object cloud (default 0.01)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    from gpd.shipped import shipped_model_path
    from gpd.config import Config
    from gpd.graspcnn.checkpoint import load_circle_model
    from gpd.shipped import shipped_circle_model_path
    from gpd.scoring.scorers import LeNetScorer

    scorer = LeNetScorer.from_path(args.model or shipped_model_path())
    cfg = Config().replace(image=scorer.image_config)  # as `gpd detect` does: the model's own image settings
    circles = load_circle_model(args.circle_model or shipped_circle_model_path())
    results = {}
    print(f"{'capture':12s} {'mode':7s} {'circles':>7s} {'seeds':>5s} {'cands':>6s} {'search s':>8s} "
          f"{'total s':>7s} {'on obj':>7s} {'top1':>5s}")
    for path in sorted(CAPTURES.glob("*.npz")):
        rows = run_one(path, cfg, scorer, circles, args.seed_threshold, args.on_object, args.seed)
        results[path.stem] = rows
        for mode, r in rows.items():
            print(f"{path.stem:12s} {mode:7s} {r.get('circles', ''):>7} {r.get('seeds', ''):>5} {r['candidates']:6d} "
                  f"{r['search_s']:8.2f} {r['total_s']:7.2f} {r['on_object']:3d}/{r['selected']:<3d} "
                  f"{str(r['top1_on_object']):>5s}")
    for mode in ("whole", "seeded"):
        rs = [r[mode] for r in results.values()]
        sel = sum(r["selected"] for r in rs)
        print(f"{'all':12s} {mode:7s} candidates {sum(r['candidates'] for r in rs):6d}  "
              f"total {sum(r['total_s'] for r in rs):6.1f} s  on object {sum(r['on_object'] for r in rs)}/{sel}  "
              f"top-1 on object {sum(bool(r['top1_on_object']) for r in rs)}/{len(rs)}")
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
