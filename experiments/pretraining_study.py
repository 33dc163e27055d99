"""The pretraining study (the dense-clutter paper's Fig. 6) on our data: pretrain a LeNet on one
mesh collection, fine-tune it on another, and compare its learning curve with training from
scratch on the second collection alone.

The paper pretrained on simulated views of 3DNET CAD models and fine-tuned on real BigBird views;
all our views are simulated, so the difference here is the object collection only (by default
KIT, about 125 objects, as the prior; OCRTOC, about 35, as the target). Collections are the mesh
folders of TRAIN's manifest (``../shared/data/meshes/<collection>/``).

Protocol (one seed):
1. pretrain: ``--pretrain-exemplars`` exemplars presented, drawn from the training views of the
   PRETRAIN collection (at most ``--pretrain-per-object`` per object);
2. target training set: the training views of the FINETUNE collection, at most
   ``--per-object`` exemplars per object, subsampled to ``--target-train``;
3. from the pretrained weights and from fresh weights (the same initialisation seed as step 1),
   train on it for ``--exemplars`` exemplars, evaluating every ``--eval-every`` on
   (a) the FINETUNE collection's validation views (TRAIN's ``val_views``: other views of the same
   objects, the paper's test set) and (b) ``--test-exemplars`` exemplars of TEST (YCB objects:
   unseen objects).

Writes into --out: ``results.json`` (settings, counts, both curves), ``table.md`` (accuracy and
RA99P at every evaluation point, and the exemplars the scratch run needs to match the pretrained
run's first points), ``curves_val.png`` and ``curves_test.png`` (accuracy vs evaluation point).

    .venv/bin/python experiments/pretraining_study.py TRAIN TEST --out DIR [--pretrain kit]
        [--finetune ocrtoc] [--exemplars 6000] [--eval-every 1000] [--seed 0] [--threads 1]
"""
from __future__ import annotations

import argparse
import copy
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from study_common import (CurveConfig, layout_or_exit, load_exemplars, markdown_table, new_lenet,  # noqa: E402
                          objects_by_collection, train_curve, view_split)


def _first_reaching(curve, name, value):
    """Exemplars at which ``curve`` first reaches accuracy ``value`` on ``name`` (None: never)."""
    for row in curve:
        if row[name]["accuracy"] >= value:
            return row["exemplars"]
    return None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("train", help="15-channel dataset holding both collections (gpd dataset build)")
    ap.add_argument("test", help="test dataset of unseen objects (YCB)")
    ap.add_argument("--out", required=True)
    ap.add_argument("--pretrain", default="kit", help="collection to pretrain on (default kit)")
    ap.add_argument("--finetune", default="ocrtoc", help="collection to fine-tune on (default ocrtoc)")
    ap.add_argument("--channels", default="15", help="channel layout (default 15)")
    ap.add_argument("--pretrain-exemplars", type=int, default=8000)
    ap.add_argument("--pretrain-per-object", type=int, default=80)
    ap.add_argument("--per-object", type=int, default=200, help="target exemplars kept per object")
    ap.add_argument("--target-train", type=int, default=3000, help="target training exemplars")
    ap.add_argument("--exemplars", type=int, default=6000, help="exemplars presented when fine-tuning")
    ap.add_argument("--eval-every", type=int, default=1000)
    ap.add_argument("--val-exemplars", type=int, default=1500)
    ap.add_argument("--test-exemplars", type=int, default=2000)
    ap.add_argument("--test-per-object", type=int, default=60)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)
    from gpd import viz
    from gpd.dataset.manifest import read_manifest
    from gpd.encoding.layout import num_channels

    layout = layout_or_exit(ap, args.channels)
    rng = np.random.default_rng(args.seed)
    groups = objects_by_collection(args.train)
    for c in (args.pretrain, args.finetune):
        if c not in groups:
            ap.error(f"no collection {c!r} in {args.train} (it has {', '.join(sorted(groups))})")
    if args.pretrain == args.finetune:
        ap.error("--pretrain and --finetune must be different collections")
    manifest = read_manifest(args.train)
    val_views, train_views = view_split(manifest)
    size = int(manifest["config"]["image"]["size"])
    os.makedirs(args.out, exist_ok=True)
    t0 = time.perf_counter()

    def log(line):
        print(f"[{time.perf_counter() - t0:7.1f} s] {line}", flush=True)

    pre = load_exemplars(args.train, groups[args.pretrain], layout, train_views, args.pretrain_per_object, rng)
    tgt = load_exemplars(args.train, groups[args.finetune], layout, train_views, args.per_object, rng)
    tgt = tgt.subsample(args.target_train, rng)
    val = load_exemplars(args.train, groups[args.finetune], layout, val_views).subsample(args.val_exemplars, rng)
    test_objects = objects_by_collection(args.test)
    test = load_exemplars(args.test, [o for objs in test_objects.values() for o in objs], layout, None,
                          args.test_per_object, rng).subsample(args.test_exemplars, rng)
    counts = {"pretrain": pre.counts(), "target_train": tgt.counts(), "target_val": val.counts(),
              "test": test.counts()}
    log(f"data: {counts}")
    evals = {"val": val, "test": test}
    c = num_channels(layout)
    init_seed = int(rng.integers(0, 2**63 - 1))

    log(f"pretraining on {args.pretrain}: {args.pretrain_exemplars} exemplars")
    pre_cfg = CurveConfig(exemplars=args.pretrain_exemplars, eval_every=args.pretrain_exemplars,
                          threads=args.threads)
    pretrained, pre_curve = train_curve(new_lenet(c, size, np.random.default_rng(init_seed)), pre, evals, pre_cfg,
                                        np.random.default_rng([args.seed, 1]), log)
    cfg = CurveConfig(exemplars=args.exemplars, eval_every=args.eval_every, threads=args.threads)
    log(f"fine-tuning on {args.finetune}")
    _, fine = train_curve(copy.deepcopy(pretrained), tgt, evals, cfg, np.random.default_rng([args.seed, 2]), log)
    log(f"from scratch on {args.finetune}")
    _, scratch = train_curve(new_lenet(c, size, np.random.default_rng(init_seed)), tgt, evals, cfg,
                             np.random.default_rng([args.seed, 2]), log)

    results = {"settings": vars(args), "layout": layout, "counts": counts, "train_views": train_views,
               "val_views": val_views, "pretrain_curve": pre_curve, "finetuned": fine, "scratch": scratch,
               "seconds": time.perf_counter() - t0}
    with open(os.path.join(args.out, "results.json"), "w") as f:
        json.dump(results, f, indent=1, default=float)

    rows = []
    for a, b in zip(fine, scratch):
        rows.append([a["exemplars"], a["val"]["accuracy"], b["val"]["accuracy"], a["val"]["recall_at_precision"],
                     b["val"]["recall_at_precision"], a["test"]["accuracy"], b["test"]["accuracy"],
                     a["test"]["recall_at_precision"], b["test"]["recall_at_precision"]])
    table = (f"Pretrained on {args.pretrain} ({counts['pretrain']['n']} exemplars of {counts['pretrain']['objects']} "
             f"objects, {args.pretrain_exemplars} presented), then trained on {args.finetune} "
             f"({counts['target_train']['n']} exemplars of {counts['target_train']['objects']} objects); "
             f"val = {args.finetune} views {val_views} ({counts['target_val']['n']} exemplars), test = "
             f"{counts['test']['n']} exemplars of {counts['test']['objects']} {os.path.basename(args.test)} objects; "
             f"layout {layout}, seed {args.seed}.\n\n")
    table += markdown_table(["exemplars", "val acc pretrained", "val acc scratch", "val RA99P pretrained",
                             "val RA99P scratch", "test acc pretrained", "test acc scratch",
                             "test RA99P pretrained", "test RA99P scratch"], rows)
    lines = []
    for name in ("val", "test"):
        for a in fine[1:3]:
            n = _first_reaching(scratch, name, a[name]["accuracy"])
            lines.append(f"- {name}: the pretrained run's accuracy after {a['exemplars']} exemplars "
                         f"({a[name]['accuracy']:.3f}) is reached from scratch "
                         + (f"after {n}" if n is not None else f"not within {args.exemplars}") + " exemplars")
    table += "\n" + "\n".join(lines) + "\n"
    Path(args.out, "table.md").write_text(table)
    print(table)
    for name in ("val", "test"):
        viz.write_curves_png(os.path.join(args.out, f"curves_{name}.png"),
                             {f"pretrained on {args.pretrain}": [r[name]["accuracy"] for r in fine],
                              "from scratch": [r[name]["accuracy"] for r in scratch]},
                             title=f"{name} accuracy, training on {args.finetune}",
                             x_label=f"evaluation (1 = before training, then every {args.eval_every} exemplars)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
