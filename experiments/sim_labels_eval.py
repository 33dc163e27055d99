"""How well LeNet checkpoints predict execution in the simulator, on the held-out scenes of a
``gpd dataset sim`` dataset (scenes held out whole: the object split's validation part).

For each model: the ROC AUC of its score against success, the accuracy at 0.5, and, per state
(one view of one scene), the success of the executed hand it scores highest ("top-1"): what
ranking by score alone would have sent; and how many hands it scores at least the clutter
planner's preferred score (:data:`gpd.sim.planner_defaults.PREFER_SCORE`, 0.9) and how many of those
succeeded. The rows are split by scene kind (pile, packed; "all" only when both are there).

    .venv/bin/python experiments/sim_labels_eval.py SIMDATA models/gpd_lenet_15.pt models/gpd_lenet_15_sim.pt
"""
from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def auc(score: np.ndarray, label: np.ndarray) -> float:
    """ROC AUC (ties counted half; nan when one class is absent)."""
    from scipy.stats import rankdata

    y = np.asarray(label).astype(bool)
    if y.all() or not y.any():
        return float("nan")
    r = rankdata(score)
    return float((r[y].sum() - y.sum() * (y.sum() + 1) / 2) / (y.sum() * (~y).sum()))


def held_out(dataset: str, part: str):
    """(images (N, C, S, S) uint8, labels (N,), kind (N,) str, state key (N,) str) of ``part``."""
    from gpd.dataset.manifest import read_manifest
    from gpd.dataset.shards import read_shard

    manifest = read_manifest(dataset)
    val = set(manifest["split"]["val_objects"])
    images, labels, kinds, keys = [], [], [], []
    for e in manifest["objects"]:
        if e.get("status") != "done" or ((e["object"] in val) != (part == "val")):
            continue
        shard = read_shard(os.path.join(dataset, e["shard"]))
        if not len(shard):
            continue
        images.append(shard.images)
        labels.append(shard.labels.astype(int))
        kinds += [shard.attrs["scene_kind"]] * len(shard)
        keys += [f"{e['object']}/{v}" for v in shard.view]  # the manifest's name: unique in a merged dataset
    return np.concatenate(images), np.concatenate(labels), np.array(kinds), np.array(keys)


def main() -> None:
    from gpd.scoring.scorers import LeNetScorer
    from gpd.sim.planner_defaults import PREFER_SCORE

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dataset")
    ap.add_argument("models", nargs="+")
    ap.add_argument("--part", choices=("val", "train"), default="val")
    ap.add_argument("--json")
    args = ap.parse_args()
    images, labels, kinds, keys = held_out(args.dataset, args.part)
    print(f"{args.dataset} ({args.part}): {len(labels)} executed hands, {labels.sum()} succeeded, "
          f"{len(set(keys))} states")
    out = {}
    present = [k for k in ("pile", "packed") if (kinds == k).any()]
    print(f"| model | scenes | hands | succeeded | AUC | accuracy at 0.5 | top-1 per state | scored >= {PREFER_SCORE}: "
          "succeeded | any success per state |")
    print("|---|---|---|---|---|---|---|---|---|")
    for path in args.models:
        s = LeNetScorer.from_path(path, threads=1).score_images(images)
        high = s >= PREFER_SCORE
        for kind in present + (["all"] if len(present) > 1 else []):
            m = np.ones(len(labels), bool) if kind == "all" else kinds == kind
            states = sorted(set(keys[m]))
            top = [labels[m][keys[m] == k][np.argmax(s[m][keys[m] == k])] for k in states]
            anyok = [labels[m][keys[m] == k].max() for k in states]
            row = {"hands": int(m.sum()), "succeeded": int(labels[m].sum()), "auc": auc(s[m], labels[m]),
                   "accuracy": float(np.mean((s[m] >= 0.5) == labels[m].astype(bool))),
                   "top1": float(np.mean(top)), "any": float(np.mean(anyok)), "states": len(states),
                   "high": int(high[m].sum()), "high_succeeded": int(labels[m][high[m]].sum())}
            out.setdefault(path, {})[kind] = row
            print(f"| {os.path.basename(path)} | {kind} | {row['hands']} | {row['succeeded']} | {row['auc']:.3f} | "
                  f"{100 * row['accuracy']:.1f}% | {100 * row['top1']:.1f}% ({sum(top)}/{len(states)}) | "
                  f"{row['high_succeeded']}/{row['high']} | {100 * row['any']:.1f}% |")
    if args.json:
        tmp = args.json + ".tmp"
        with open(tmp, "w") as fh:
            json.dump(out, fh, indent=1)
        os.replace(tmp, args.json)


if __name__ == "__main__":
    main()
