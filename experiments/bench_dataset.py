"""Benchmark of `gpd dataset build`: labelled, encoded exemplars per second, and how that scales
with --workers (local processes; each worker runs single-threaded).

It builds the same small set (the first --meshes train meshes of ../shared/data/meshes, KIT scans
of about 800 triangles) with 1 and 2 workers into temporary directories, through the real command
line, and prints exemplars, seconds, exemplars per second and per second per worker. The two
builds must give the same shards (the build is independent of the number of workers); the script
checks it.

    .venv/bin/python experiments/bench_dataset.py [--meshes 8] [--views 10] [--samples 80] [--max-per-class 40]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from mesh_split import split_paths  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--meshes", type=int, default=8)
    ap.add_argument("--views", type=int, default=10)
    ap.add_argument("--samples", type=int, default=80)
    ap.add_argument("--max-per-class", type=int, default=40)
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    args = ap.parse_args(argv)
    meshes = split_paths("train")[: args.meshes]
    with tempfile.TemporaryDirectory() as tmp:
        lst = os.path.join(tmp, "meshes.txt")
        with open(lst, "w") as f:
            f.write("\n".join(meshes) + "\n")
        sums = {}
        print(f"{len(meshes)} meshes x {args.views} views, {args.samples} samples per view, "
              f"at most {args.max_per_class} per class per view")
        print(f"{'workers':>7} {'exemplars':>9} {'seconds':>8} {'ex/s':>7} {'ex/s/worker':>11}")
        for w in args.workers:
            out = os.path.join(tmp, f"w{w}")
            t = time.perf_counter()
            r = subprocess.run([sys.executable, "-m", "gpd.cli", "dataset", "build", lst, out,
                                "--views-per-object", str(args.views), "--samples-per-view", str(args.samples),
                                "--max-per-class", str(args.max_per_class), "--workers", str(w), "--no-progress"],
                               cwd=ROOT, capture_output=True, text=True)
            dt = time.perf_counter() - t
            if r.returncode != 0:
                raise SystemExit(r.stderr.strip().splitlines()[-1])
            m = json.load(open(os.path.join(out, "manifest.json")))
            n = m["counts"]["exemplars"]
            sums[w] = {e["object"]: e["shard_sha256"] for e in m["objects"] if e["status"] == "done"}
            print(f"{w:>7} {n:>9} {dt:8.1f} {n / dt:7.0f} {n / dt / w:11.0f}")
        same = len({json.dumps(s, sort_keys=True) for s in sums.values()}) == 1
        print("shards identical across worker counts:", same)
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
