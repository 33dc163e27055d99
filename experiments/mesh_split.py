"""Print the meshes of one split of ../shared/data/meshes/MANIFEST.csv, one absolute path per line,
for ``gpd dataset build``:

    .venv/bin/python experiments/mesh_split.py train > /tmp/train_meshes.txt
    .venv/bin/python experiments/mesh_split.py test  > /tmp/test_meshes.txt
"""
from __future__ import annotations

import csv
import sys
from pathlib import Path

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"


def split_paths(split: str, manifest: Path = DATA / "meshes" / "MANIFEST.csv") -> list[str]:
    with open(manifest, newline="") as f:
        rows = list(csv.DictReader(f))
    return [str((manifest.parent.parent / r["file"]).resolve()) for r in rows if r["recommended_split"] == split]


if __name__ == "__main__":
    if len(sys.argv) != 2 or sys.argv[1] not in ("train", "test", "exclude"):
        sys.exit("usage: mesh_split.py train|test|exclude")
    print("\n".join(split_paths(sys.argv[1])))
