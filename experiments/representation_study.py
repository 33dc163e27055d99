"""The representation study (the dense-clutter paper's Fig. 5) on our data: one LeNet per channel
layout, trained on the same training set with the same budget, tested on the same test set.

For each ``--channels`` layout (names of :data:`gpd.encoding.layout.CHANNEL_LAYOUTS`; default
15 12 3 approach3) it trains with ``gpd train``'s trainer on TRAIN (a 15-channel dataset from
``gpd dataset build``; a smaller layout takes its channels by name, and approach3 derives its
union channel from p1_occupied and p1_unobserved), keeping the best epoch on TRAIN's validation
views, then runs ``gpd bench recall``'s report on TEST. It writes, into --out:

* ``lenet_<layout>.pt`` (+ ``.last.pt``, ``.curves.png``): each model and its learning curves;
* ``results.json``: per layout the training summary (history) and the test report;
* ``table.md``: accuracy, recall, RA99P and average precision on TEST, validation accuracy and
  RA99P, training seconds;
* ``pr.png``: the test PR curves of every layout on one plot; ``curves.png``: validation accuracy
  per epoch of every layout.

``--reuse RESULTS.json`` takes the layouts a previous run of this script already trained (its
``results.json``) instead of training them again, when that run used the same TRAIN and TEST
directories, epochs, batch, learning rate and seed (else it stops with one line saying what
differs); the table marks reused rows.

    .venv/bin/python experiments/representation_study.py TRAIN TEST --out study/ [--epochs 2]
        [--channels 15 12 3 approach3] [--seed 0] [--threads 2] [--reuse old/results.json]
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LABELS = {"15": "15 channels", "12": "12 (no unobserved)", "3": "3 (normals along the hand axis)",
          "1": "1 (occupied along the hand axis)",
          "approach3": "approach3 (occupied, unobserved, union along the approach)"}


def _reusable(old: dict, args, layout: str) -> str | None:
    """Why the earlier result of ``layout`` cannot stand beside this run's (None when it can)."""
    s, t = old["summary"], old["test"]
    cfg = s.get("config") or {}
    checks = [("training set", os.path.abspath(s["dataset"]["path"]), os.path.abspath(args.train)),
              ("test set", os.path.abspath(t["dataset"]["path"]), os.path.abspath(args.test)),
              ("epochs", cfg.get("epochs"), args.epochs), ("batch", cfg.get("batch_size"), args.batch),
              ("lr", cfg.get("lr"), args.lr), ("seed", cfg.get("seed"), args.seed)]
    bad = [f"{what} {a!r} there, {b!r} here" for what, a, b in checks if a != b]
    return f"layout {layout}: " + "; ".join(bad) if bad else None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("train", help="15-channel training dataset (gpd dataset build)")
    ap.add_argument("test", help="test dataset (e.g. YCB views)")
    ap.add_argument("--out", required=True)
    ap.add_argument("--channels", nargs="+", default=["15", "12", "3", "approach3"], metavar="LAYOUT")
    ap.add_argument("--epochs", type=int, default=2)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int)
    ap.add_argument("--reuse", metavar="RESULTS.json", help="results.json of an earlier run with the same settings")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    from gpd import viz
    from gpd.bench.recall import bench_recall
    from gpd.encoding.layout import layout_name
    from gpd.train import TrainConfig, train_on_dataset

    try:
        layouts = [layout_name(c) for c in args.channels]
    except ValueError as e:
        ap.error(str(e))
    old = {}
    if args.reuse:
        with open(args.reuse) as f:
            old = json.load(f)
    os.makedirs(args.out, exist_ok=True)
    results = {}
    for c in layouts:
        if c in old:
            why = _reusable(old[c], args, c)
            if why:
                print(f"--reuse {args.reuse}: {why}", file=sys.stderr)
                return 2
            results[c] = {**old[c], "reused_from": os.path.abspath(args.reuse)}
            t = old[c]["test"]
            print(f"[{c}] reused: test accuracy {t['accuracy']:.3f}  RA99P {t['recall_at_precision']:.3f}  "
                  f"AP {t['average_precision']:.3f}", flush=True)
            continue
        path = os.path.join(args.out, f"lenet_{c}.pt")
        t = time.perf_counter()
        _, summary = train_on_dataset(args.train, c, TrainConfig(epochs=args.epochs, batch_size=args.batch, lr=args.lr,
                                                                 seed=args.seed), path,
                                      log=lambda line, c=c: print(f"[{c}] {line}", flush=True), progress=False,
                                      threads=args.threads)
        train_s = time.perf_counter() - t
        test = bench_recall(path, args.test, threads=args.threads)
        results[c] = {"train_seconds": train_s, "summary": summary,
                      "test": {k: v for k, v in test.items() if k != "pr_curve"}, "pr_curve": test["pr_curve"]}
        print(f"[{c}] test accuracy {test['accuracy']:.3f}  RA99P {test['recall_at_precision']:.3f}  "
              f"AP {test['average_precision']:.3f}  ({train_s:.0f} s training)", flush=True)
        with open(os.path.join(args.out, "results.json"), "w") as f:
            json.dump(results, f, indent=1, default=float)
    with open(os.path.join(args.out, "results.json"), "w") as f:
        json.dump(results, f, indent=1, default=float)

    rows = ["| layout | test accuracy | test recall | test RA99P | test AP | val accuracy | val RA99P | best epoch | train s | run |",
            "|---|---|---|---|---|---|---|---|---|---|"]
    for c, r in results.items():
        t, s = r["test"], r["summary"]
        rows.append(f"| {LABELS.get(c, c)} | {t['accuracy']:.3f} | {t['recall']:.3f} | {t['recall_at_precision']:.3f} | "
                    f"{t['average_precision']:.3f} | {s['val_accuracy']:.3f} | {s['val_recall_at_99_precision']:.3f} | "
                    f"{s['best_epoch']} | {r['train_seconds']:.0f} | {'reused' if 'reused_from' in r else 'this run'} |")
    table = "\n".join(rows) + "\n"
    Path(args.out, "table.md").write_text(table)
    print(table)
    viz.write_pr_png(os.path.join(args.out, "pr.png"),
                     {LABELS.get(c, c): (r["pr_curve"]["recall"], r["pr_curve"]["precision"]) for c, r in results.items()},
                     title="test PR")
    viz.write_curves_png(os.path.join(args.out, "curves.png"),
                         {f"{c} val acc": [h.get("val_accuracy") for h in r["summary"]["history"]]
                          for c, r in results.items()}, title="validation accuracy")
    return 0


if __name__ == "__main__":
    sys.exit(main())
