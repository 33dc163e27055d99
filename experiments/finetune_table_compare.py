"""Side by side: `gpd bench detect` results (the --json files) of two LeNet models on the same
scenes, one row per (scene kind, table plane, model), as in the model card of models/README.md.

    .venv/bin/python experiments/finetune_table_compare.py OLD_PREFIX NEW_PREFIX

reads ``<PREFIX>.k1.json``, ``<PREFIX>.k4.json``, ``<PREFIX>.k1.tp.json`` and ``<PREFIX>.k4.tp.json``
(single and pile-of-4 scenes, without and with ``--table-plane``), written by

    gpd bench detect --meshes test_meshes.txt --scenes 10 --objects-per-scene {1,4} [--table-plane] \\
        --seed 0 --model MODEL --scorers lenet --threads 1 --json PREFIX.k{1,4}[.tp].json

and prints a Markdown table (missing files are skipped), warning when the two models' files do not
hold the same scenes (the same seed renders the same scenes).
"""
from __future__ import annotations

import argparse
import json
import os
import sys

SETTINGS = (("k1", "single", "no"), ("k4", "pile of 4", "no"), ("k1.tp", "single", "yes"),
            ("k4.tp", "pile of 4", "yes"))


def _fmt(v, spec=".2f"):
    return "-" if v is None else format(v, spec)


def rows(prefixes: dict[str, str]) -> list[str]:
    """Markdown rows for the models ``name -> json prefix``."""
    out = ["| scene | `--table-plane` | model | P@1 | P@5 | P@10 | objects with a positive | off object | "
           "touching the table | detect s / scene |", "|" + "---|" * 10]
    for suffix, scene, tp in SETTINGS:
        objects = {}
        for name, prefix in prefixes.items():
            path = f"{prefix}.{suffix}.json"
            if not os.path.isfile(path):
                continue
            with open(path) as f:
                res = json.load(f)
            objects[name] = [e.get("objects") for e in res["scenes"]]
            r = res["overall"]["scorers"]["lenet"]
            out.append(f"| {scene} | {tp} | {name} | {_fmt(r['precision@1'])} | {_fmt(r['precision@5'])} | "
                       f"{_fmt(r['precision@10'])} | {_fmt(r['objects_with_positive'])} | "
                       f"{_fmt(r['on_no_object'])} | {_fmt(r['hits_table'])} | {_fmt(r['detect_s_per_scene'], '.1f')} |")
        if len({json.dumps(v) for v in objects.values()}) > 1:
            print(f"warning: {suffix}: the models saw different scenes", file=sys.stderr)
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("old", help="json prefix of the old model's runs")
    p.add_argument("new", help="json prefix of the new model's runs")
    a = p.parse_args(argv)
    print("\n".join(rows({"old": a.old, "new": a.new})))
    return 0


if __name__ == "__main__":
    sys.exit(main())
