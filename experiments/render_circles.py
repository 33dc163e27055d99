"""Render synthetic Cornell-format GraspCNN training images from meshes
(:func:`gpd.graspcnn.render.write_cornell_dir`), readable by ``gpd.graspcnn.cornell.load_cornell``:

    .venv/bin/python experiments/render_circles.py --out /tmp/render_test --limit 10 --images-per-mesh 2

``--meshes`` is a mesh folder or list file (``gpd.dataset.meshes.mesh_list``); without it, the
train split of ../shared/data/meshes/MANIFEST.csv (``experiments/mesh_split.py``).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--meshes", help="a folder of meshes or a list file (default: the MANIFEST train split)")
    p.add_argument("--out", required=True, help="output folder (created)")
    p.add_argument("--images-per-mesh", type=int, default=4)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--limit", type=int, default=None, help="use only the first K meshes")
    p.add_argument("--start-index", type=int, default=1000, help="number of the first image (pcdNNNN)")
    p.add_argument("--scale", type=float, default=1.0, help="multiply mesh coordinates (0.001 for mm)")
    p.add_argument("--distance", type=float, nargs=2, metavar=("MIN", "MAX"),
                   help="camera distance range, metres (default: CircleRenderConfig's)")
    args = p.parse_args(argv)

    from gpd.dataset.meshes import mesh_list
    from gpd.graspcnn.render import CircleRenderConfig, write_cornell_dir

    if args.meshes:
        meshes = mesh_list(args.meshes)
    else:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from mesh_split import split_paths

        meshes = split_paths("train")
    meshes = meshes[:args.limit] if args.limit else meshes
    t0 = time.perf_counter()
    res = write_cornell_dir(meshes, args.out, np.random.default_rng(args.seed), images_per_mesh=args.images_per_mesh,
                            start_index=args.start_index, scale=args.scale,
                            config=CircleRenderConfig(distance=tuple(args.distance)) if args.distance
                            else CircleRenderConfig())
    dt = time.perf_counter() - t0
    for e in res["per_image"]:
        print(f"{e['name']}  {Path(e['mesh']).stem:<28} positives {e['positives']:4d}  negatives {e['negatives']:4d}")
    for path, reason in res["skipped"]:
        print(f"skipped {path}: {reason}")
    rendered = res["images"] + res["empty"]
    n = max(res["images"], 1)
    print(f"{res['images']} images written to {args.out} ({res['empty']} rendered without a positive, not written; "
          f"{len(res['skipped'])} meshes skipped); {res['positives'] / n:.1f} positives and "
          f"{res['negatives'] / n:.1f} negatives per image; {dt:.1f} s, {dt / max(rendered, 1):.2f} s per rendered image")
    return 0


if __name__ == "__main__":
    sys.exit(main())
