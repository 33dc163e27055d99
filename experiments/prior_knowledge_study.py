"""The prior-knowledge study (the dense-clutter paper's Fig. 7) on our data: how well a LeNet
classifies the grasps of a test object when trained on (a) other views of that object
(instance knowledge), (b) other objects of its category (category knowledge, leave one object
out), or (c) other objects only (no prior knowledge).

Categories. The meshes carry no category labels: ``../shared/data/meshes/MANIFEST.csv`` has none
and neither has a dataset manifest. The only grouping the names give is YCB's: several items share
one YCB id and differ by a letter (``065-a_cups`` ... ``065-j_cups``). Those groups are taken as
the categories, and only groups with at least ``--min-members`` objects done in TEST count (with
the YCB test set: cups 10, lego_duplo 7, toy_airplane 4; marbles has 2). Of these, toy_airplane
is the parts of one toy rather than a category, and the cups are one nested set of ten sizes,
so "category" here is narrower than the paper's "cylindrical" and "box-like" classes of 16 and
29 BigBird objects. The script prints the groups it found and says so when there are none.

Protocol (one seed), for ``--per-category`` test objects drawn from each category:
* test exemplars: the object's views in TEST's ``val_views`` (views 8 and 9 of 10);
* (a) instance: the object's other views of TEST;
* (b) category: every view of the category's other members in TEST;
* (c) other objects: views of TRAIN (the KIT and OCRTOC collections: no YCB object; one network
  serves every test object). TRAIN is not filtered by category: it holds some cups (KIT's RedCup,
  GreenCup, FlowerCup; OCRTOC's blue_cup).
Each training set is subsampled to at most ``--train-size`` exemplars and every network is trained
for the same ``--exemplars`` exemplars presented (a small set is passed over several times), from
the same initial weights, evaluating every ``--eval-every`` on the test object.

Writes into --out: ``results.json``, ``table.md`` (per category and overall: accuracy, RA99P and
AP of the final networks over the pooled test exemplars of the category's test objects, and the
per-object accuracies), ``curves_<category>.png`` (mean test accuracy vs evaluation point).

    .venv/bin/python experiments/prior_knowledge_study.py TRAIN TEST --out DIR [--per-category 3]
        [--exemplars 2500] [--train-size 3000] [--eval-every 500] [--seed 0] [--threads 1]
"""
from __future__ import annotations

import argparse
import json
import os
import re
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from study_common import (CurveConfig, layout_or_exit, load_exemplars, markdown_table, mean_curve,  # noqa: E402
                          new_lenet, objects_by_collection, predict, train_curve, view_split)

_YCB = re.compile(r"^(\d{3})-([a-z])_(.+)$")
CONDITIONS = ("instance", "category", "other")


def ycb_groups(names) -> dict[str, list[str]]:
    """{"<id>_<name>": [members]} of YCB names of the form ``<id>-<letter>_<name>``."""
    out: dict[str, list[str]] = {}
    for n in names:
        m = _YCB.match(n)
        if m:
            out.setdefault(f"{m.group(1)}_{m.group(3)}", []).append(n)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("train", help="dataset of other objects (KIT + OCRTOC)")
    ap.add_argument("test", help="dataset of the test objects and their categories (YCB)")
    ap.add_argument("--out", required=True)
    ap.add_argument("--channels", default="15")
    ap.add_argument("--min-members", type=int, default=3)
    ap.add_argument("--per-category", type=int, default=3, help="test objects drawn from each category")
    ap.add_argument("--train-size", type=int, default=3000)
    ap.add_argument("--other-per-object", type=int, default=40, help="exemplars per TRAIN object read for (c)")
    ap.add_argument("--exemplars", type=int, default=2500)
    ap.add_argument("--eval-every", type=int, default=500)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)
    from gpd import viz
    from gpd.bench.metrics import classification_metrics
    from gpd.dataset.manifest import read_manifest
    from gpd.encoding.layout import num_channels

    layout = layout_or_exit(ap, args.channels)
    rng = np.random.default_rng(args.seed)
    manifest = read_manifest(args.test)
    val_views, train_views = view_split(manifest)
    size = int(manifest["config"]["image"]["size"])
    test_names = [o for objs in objects_by_collection(args.test).values() for o in objs]
    groups = {k: v for k, v in ycb_groups(test_names).items() if len(v) >= args.min_members}
    note = ("The data has no category labels (MANIFEST.csv and the dataset manifests have none). Categories here "
            "are YCB's item groups (one id, several lettered variants) with at least "
            f"{args.min_members} objects in {os.path.basename(os.path.normpath(args.test))}: "
            + (", ".join(f"{k} ({len(v)})" for k, v in groups.items()) if groups else "none"))
    print(note, flush=True)
    os.makedirs(args.out, exist_ok=True)
    if not groups:
        Path(args.out, "table.md").write_text(note + "\n\nNo category can be formed: only the instance and "
                                              "other-object conditions would be possible; nothing was run.\n")
        return 1
    t0 = time.perf_counter()

    def log(line):
        print(f"[{time.perf_counter() - t0:7.1f} s] {line}", flush=True)

    members = sorted({o for v in groups.values() for o in v})
    ycb = load_exemplars(args.test, members, layout)
    train_names = [o for objs in objects_by_collection(args.train).values() for o in objs]
    other = load_exemplars(args.train, train_names, layout, None, args.other_per_object, rng)
    other = other.subsample(args.train_size, rng)
    log(f"data: {len(ycb)} exemplars of {len(members)} category members; {len(other)} of "
        f"{other.counts()['objects']} other objects")
    c = num_channels(layout)
    init_seed = int(rng.integers(0, 2**63 - 1))
    cfg = CurveConfig(exemplars=args.exemplars, eval_every=args.eval_every, threads=args.threads)
    chosen = {k: sorted(rng.choice(v, size=min(args.per_category, len(v)), replace=False).tolist())
              for k, v in groups.items()}
    tests = {o: ycb.take((ycb.objects == o) & np.isin(ycb.views, val_views)) for v in chosen.values() for o in v}

    def fit(train, evals, tag):
        log(f"{tag}: {len(train)} training exemplars ({int(train.labels.sum())} positive)")
        return train_curve(new_lenet(c, size, np.random.default_rng(init_seed)), train, evals, cfg,
                           np.random.default_rng([args.seed, 7]), log)

    runs = {cond: {} for cond in CONDITIONS}  # condition -> object -> {"curve", "scores", "labels", "n_train"}
    other_model, other_curve = fit(other, {o: d for o, d in tests.items()}, "other objects (one network)")
    for o, d in tests.items():
        runs["other"][o] = {"curve": [{"exemplars": r["exemplars"], "test": r[o]} for r in other_curve],
                            "scores": predict(other_model, d.images), "labels": d.labels, "n_train": len(other)}
    for cat, objs in chosen.items():
        for o in objs:
            inst = ycb.take((ycb.objects == o) & np.isin(ycb.views, train_views)).subsample(args.train_size, rng)
            same = ycb.take(np.isin(ycb.objects, [m for m in groups[cat] if m != o])).subsample(args.train_size, rng)
            for cond, train in (("instance", inst), ("category", same)):
                model, curve = fit(train, {"test": tests[o]}, f"{cat} / {o} / {cond}")
                runs[cond][o] = {"curve": [{"exemplars": r["exemplars"], "test": r["test"]} for r in curve],
                                 "scores": predict(model, tests[o].images), "labels": tests[o].labels,
                                 "n_train": len(train)}

    rows, per_object = [], []
    summary = {}
    for cat, objs in list(chosen.items()) + [("all", [o for v in chosen.values() for o in v])]:
        for cond in CONDITIONS:
            s = np.concatenate([runs[cond][o]["scores"] for o in objs])
            y = np.concatenate([runs[cond][o]["labels"] for o in objs])
            m = classification_metrics(s, y)
            accs = [float(np.mean((runs[cond][o]["scores"] > 0.5) == (runs[cond][o]["labels"] == 1))) for o in objs]
            summary.setdefault(cat, {})[cond] = {"pooled": {k: m[k] for k in ("n", "positives", "accuracy", "recall_at_precision", "average_precision")},
                                                 "per_object_accuracy": dict(zip(objs, accs)),
                                                 "train_exemplars": {o: runs[cond][o]["n_train"] for o in objs}}
            rows.append([cat, cond, len(objs), m["n"], m["accuracy"], float(np.mean(accs)), m["recall_at_precision"],
                         m["average_precision"]])
    for cat, objs in chosen.items():
        for o in objs:
            per_object.append([cat, o, len(tests[o])] + [float(np.mean((runs[c_][o]["scores"] > 0.5)
                                                                  == (runs[c_][o]["labels"] == 1))) for c_ in CONDITIONS]
                              + [runs["instance"][o]["n_train"], runs["category"][o]["n_train"]])
    results = {"settings": vars(args), "layout": layout, "note": note, "categories": groups, "test_objects": chosen,
               "val_views": val_views, "train_views": train_views, "summary": summary,
               "curves": {cond: {o: r["curve"] for o, r in runs[cond].items()} for cond in CONDITIONS},
               "seconds": time.perf_counter() - t0}
    with open(os.path.join(args.out, "results.json"), "w") as f:
        json.dump(results, f, indent=1, default=float)
    table = (note + f".\n\nTest exemplars: views {val_views} of each test object; every network trained for "
             f"{args.exemplars} exemplars presented (training sets of at most {args.train_size}), layout {layout}, "
             f"seed {args.seed}. Pooled = over the test exemplars of the category's test objects.\n\n")
    table += markdown_table(["category", "trained on", "test objects", "test exemplars", "pooled accuracy",
                             "mean per-object accuracy", "pooled RA99P", "pooled AP"], rows)
    table += "\n" + markdown_table(["category", "test object", "test exemplars", "acc instance", "acc category",
                                    "acc other", "instance train set", "category train set"], per_object)
    Path(args.out, "table.md").write_text(table)
    print(table)
    for cat, objs in chosen.items():
        viz.write_curves_png(os.path.join(args.out, f"curves_{cat}.png"),
                             {cond: mean_curve([runs[cond][o]["curve"] for o in objs], "test") for cond in CONDITIONS},
                             title=f"{cat}: mean test accuracy over {len(objs)} objects",
                             x_label=f"evaluation (1 = before training, then every {args.eval_every} exemplars)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
