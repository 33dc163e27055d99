"""Benchmark of steps 1-3 (preprocess, region of interest, candidate search) on real clouds.

Prints, per cloud and sample count, the seconds of each stage (median of --repeats runs after one
warm-up run in the same process), candidates per second of the search, and the peak resident
memory of a fresh process that ran it. Each configuration runs in its own subprocess so that peak
memory is its own.

    .venv/bin/python experiments/bench_candidates.py            # table_mug and krylon, 100/500/1000
    .venv/bin/python experiments/bench_candidates.py --memory   # also the 307k-point organised cloud

Reference (../shared/docs/gpd-reference.md, the C++ original on this kind of machine, 2 threads):
table_mug, 500 samples: candidate search 0.78 s, normals about 1.0 s, 754 candidates.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data" / "clouds"
CLOUDS = {"table_mug": SHARED / "gpd" / "table_mug.pcd", "krylon": SHARED / "gpd" / "krylon.pcd",
          "pcl_organised_307k": SHARED / "pcl" / "table_scene_mug_stereo_textured.pcd"}


def run_one(cloud_name: str, samples: int, repeats: int) -> dict:
    import numpy as np

    from gpd.config import Config, SearchConfig
    from gpd.io.clouds import load_cloud
    from gpd.preprocess import crop_workspace, estimate_normals, remove_statistical_outliers, subsample, voxelize
    from gpd.sampling.search import search_hands
    from scipy.spatial import cKDTree

    cfg = Config(search=SearchConfig(num_samples=samples))
    t = time.perf_counter()
    raw = load_cloud(str(CLOUDS[cloud_name]))
    load_s = time.perf_counter() - t
    runs = []
    for _ in range(repeats + 1):  # the first run warms up imports and caches
        times = {}
        t0 = time.perf_counter()
        c = crop_workspace(raw, cfg.preprocess.workspace)
        times["crop"] = time.perf_counter() - t0
        t = time.perf_counter()
        c = voxelize(c, cfg.preprocess.voxel_size)
        times["voxel"] = time.perf_counter() - t
        t = time.perf_counter()
        c = remove_statistical_outliers(c, cfg.preprocess.outlier_neighbors, cfg.preprocess.outlier_std_ratio)
        times["outliers"] = time.perf_counter() - t
        t = time.perf_counter()
        c = estimate_normals(c, cfg.preprocess.normals_radius)
        times["normals"] = time.perf_counter() - t
        t = time.perf_counter()
        idx = subsample(np.arange(len(c)), samples, np.random.default_rng(0))
        tree = cKDTree(c.points)
        times["roi_tree"] = time.perf_counter() - t
        t = time.perf_counter()
        grasps, _ = search_hands(c, idx, cfg.hand, cfg.search, tree=tree)
        times["search"] = time.perf_counter() - t
        times["total_steps_1_3"] = time.perf_counter() - t0
        runs.append((times, len(grasps), len(c)))
    runs = runs[1:]
    med = {k: statistics.median(r[0][k] for r in runs) for k in runs[0][0]}
    n_cand = runs[0][1]
    return {"cloud": cloud_name, "samples": samples, "points": len(raw), "points_after_voxel": runs[0][2],
            "candidates": n_cand, "load_s": load_s, **{f"{k}_s": v for k, v in med.items()},
            "candidates_per_s": n_cand / med["search"] if med["search"] > 0 else float("inf"),
            "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--one", nargs=2, metavar=("CLOUD", "SAMPLES"), help=argparse.SUPPRESS)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--memory", action="store_true", help="also run the 307k-point organised PCL cloud")
    ap.add_argument("--json", help="write all rows here")
    args = ap.parse_args()
    if args.one:
        print(json.dumps(run_one(args.one[0], int(args.one[1]), args.repeats)))
        return 0
    missing = [str(p) for p in CLOUDS.values() if not p.exists()]
    if missing:
        print(f"bench_candidates: missing data {missing}", file=sys.stderr)
        return 2
    configs = [(c, n) for c in ("table_mug", "krylon") for n in (100, 500, 1000)]
    if args.memory:
        configs += [("pcl_organised_307k", 500), ("pcl_organised_307k", 1000)]
    rows = []
    cols = ["crop", "voxel", "outliers", "normals", "roi_tree", "search", "total_steps_1_3"]
    print(f"threads: {os.cpu_count()} cores; median of {args.repeats} runs after a warm-up")
    print(f"{'cloud':20s} {'samples':>7s} {'points':>7s} {'voxels':>7s} {'cands':>6s} "
          + " ".join(f"{c[:8]:>8s}" for c in cols) + f" {'cand/s':>8s} {'peakMB':>7s}")
    for cloud, n in configs:
        out = subprocess.run([sys.executable, __file__, "--one", cloud, str(n), "--repeats", str(args.repeats)],
                             capture_output=True, text=True, check=True)
        row = json.loads(out.stdout.strip().splitlines()[-1])
        rows.append(row)
        print(f"{cloud:20s} {n:7d} {row['points']:7d} {row['points_after_voxel']:7d} {row['candidates']:6d} "
              + " ".join(f"{row[c + '_s']:8.3f}" for c in cols)
              + f" {row['candidates_per_s']:8.0f} {row['peak_rss_mb']:7.0f}")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
