"""Benchmark of `gpd detect` (Algorithm 1, steps 1-6) on the original's two tutorial clouds.

For table_mug with 100, 500 and 1000 samples and krylon with 500, it runs the real command line,
``gpd detect CLOUD --model M --samples N``, in a fresh process (median of --repeats runs) and
prints the seconds of each stage (from the grasp JSON), images and classifications per second,
the whole process's wall time and its peak resident memory, next to the C++ original's figures
measured on this kind of machine (../shared/docs/gpd-reference.md, 2 threads). In the same run it
also times a bare forward loop of the same LeNet over random tensors (batch 64), the ceiling for
the classifier.

The model's weights do not change its speed: the benchmark uses the shipped model when there is
one and otherwise writes a freshly initialised 15-channel checkpoint (seed 0) to a temporary file.

    .venv/bin/python experiments/bench_detect.py [--repeats 3]
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "data" / "clouds"
CLOUDS = {"table_mug": SHARED / "gpd" / "table_mug.pcd", "krylon": SHARED / "gpd" / "krylon.pcd"}
# The C++ original (gpd-reference.md): candidates classified, images s, LeNet s, wall s, peak MB.
ORIGINAL = {("table_mug", 100): (134, 0.51, 0.50, 2.5, 180), ("table_mug", 500): (754, 2.47, 3.14, 8.1, 278),
            ("table_mug", 1000): (1525, 5.26, 5.49, 13.7, 406), ("krylon", 500): (1556, 2.16, 6.15, 8.8, 284)}
STAGES = ("load", "preprocess", "roi", "search", "images", "score", "select")


def model_path(tmp: str) -> str:
    sys.path.insert(0, str(ROOT))
    from gpd.shipped import shipped_model_path

    shipped = shipped_model_path()
    if os.path.isfile(shipped):
        return shipped
    import torch

    from gpd.config import ImageConfig
    from gpd.scoring.checkpoint import save_checkpoint
    from gpd.scoring.lenet import LeNet
    from gpd.types import HandGeometry

    torch.manual_seed(0)
    path = os.path.join(tmp, "random15.pt")
    save_checkpoint(path, LeNet(15), ImageConfig(), HandGeometry(), training={"note": "random weights, speed only"})
    return path


def run_detect_rss(cloud: str, samples: int, model: str, out: str) -> tuple[float, float, dict]:
    """Wall seconds, peak RSS (MB, of this very process, from os.wait4) and the grasp JSON of one
    `gpd detect` process."""
    t = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "gpd.cli", "detect", cloud, "--model", model,
                             "--samples", str(samples), "-o", out], cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        raise SystemExit(f"gpd detect {cloud} failed with status {proc.returncode}")
    with open(out) as f:
        data = json.load(f)
    return wall, usage.ru_maxrss / 1024.0, data


def bare_lenet_rate(n: int = 1024, batch: int = 64) -> float:
    """Images per second of a bare forward loop of the 15-channel LeNet over random tensors."""
    import torch

    from gpd.scoring.lenet import LeNet

    torch.manual_seed(0)
    model = LeNet(15).eval()
    x = torch.rand(n, 15, 60, 60)
    with torch.inference_mode():
        model(x[:batch])
        t = time.perf_counter()
        for i in range(0, n, batch):
            model(x[i:i + batch])
    return n / (time.perf_counter() - t)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        model = model_path(tmp)
        print(f"model: {model}")
        print(f"{'cloud':<10} {'samples':>7} {'cands':>6} " + " ".join(f"{s:>7}" for s in STAGES)
              + f" {'img/s':>7} {'cls/s':>7} {'wall s':>7} {'peak MB':>8} | original: cands, wall s, MB; speed-up")
        for (name, samples), orig in ORIGINAL.items():
            runs = [run_detect_rss(str(CLOUDS[name]), samples, model, os.path.join(tmp, "g.json"))
                    for _ in range(args.repeats)]
            walls = [r[0] for r in runs]
            k = walls.index(statistics.median(walls)) if len(walls) % 2 else int(min(range(len(walls)), key=lambda i: walls[i]))
            wall, peak, data = runs[k]
            timing = data["timing_s"]
            m = len(data["grasps"]) and data["selection_counts"]["scored"]
            img_rate = m / timing["images"] if timing.get("images") else float("nan")
            cls_rate = m / timing["score"] if timing.get("score") else float("nan")
            print(f"{name:<10} {samples:>7} {m:>6} " + " ".join(f"{timing.get(s, 0.0):7.3f}" for s in STAGES)
                  + f" {img_rate:7.0f} {cls_rate:7.0f} {wall:7.2f} {max(r[1] for r in runs):8.0f} | "
                  f"{orig[0]:5d}, {orig[3]:4.1f}, {orig[4]:3d}; x{orig[3] / wall:.1f}")
        print(f"bare LeNet forward, batch 64, random tensors: {bare_lenet_rate():.0f} images/s (this process)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
