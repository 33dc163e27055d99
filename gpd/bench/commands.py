"""``gpd bench ...``: the command-line face of :mod:`gpd.bench`."""
from __future__ import annotations

import os

from ..errors import GpdInputError


def cmd_bench_circles(args) -> int:
    import torch

    from ..graspcnn.checkpoint import load_circle_model, shipped_circle_model_path
    from .circles import DEFAULT_CORNELL, bench_circles

    if args.json:
        from ..io.atomic import check_destination
        check_destination(args.json)
    if args.threads is not None:
        if args.threads < 1:
            raise GpdInputError(f"--threads: must be >= 1, got {args.threads}")
        torch.set_num_threads(args.threads)
    if args.repeats < 1:
        raise GpdInputError(f"--repeats: must be >= 1, got {args.repeats}")
    model = args.model or shipped_circle_model_path()
    det = load_circle_model(model)
    res = bench_circles(det, args.cornell or DEFAULT_CORNELL, images=args.images, repeats=args.repeats)
    res["model"] = model
    print(f"{model}: {res['n_images']} {res['images']} Cornell images (split seed {res['split_seed']}, "
          f"{res['train_images']} used for training)")
    print(f"  circle metric    {100 * res['circle_accuracy']:5.1f} %   (angle < 30 deg, circle IoU > 0.5; paper 96.5 %)")
    print(f"  rectangle metric {100 * res['rectangle_accuracy']:5.1f} %   (angle < 30 deg, IoU > 0.25)")
    print(f"  speed            {res['fps']['median_fps']:5.1f} fps at {res['fps']['image'][1]}x{res['fps']['image'][0]}, "
          f"{res['threads']} threads (best {res['fps']['best_fps']:.1f})")
    if args.json:
        from ..io.grasps import write_json_atomic
        write_json_atomic(args.json, res)
        print(f"wrote {args.json}")
    return 0


def add_bench_parser(sub) -> None:
    p = sub.add_parser("bench", help="benchmarks: circles (GraspCNN on Cornell)")
    bsub = p.add_subparsers(dest="bench_command", required=True)
    c = bsub.add_parser("circles", help="GraspCNN accuracy (circle and rectangle metrics) and fps on Cornell")
    c.add_argument("--model", metavar="PATH", help="circle model (default: models/graspcnn_cornell.pt)")
    c.add_argument("--cornell", metavar="DIR", help=f"Cornell images (default {os.path.normpath(DEFAULT_HELP)})")
    c.add_argument("--images", choices=("held-out", "all"), default="held-out",
                   help="the model's held-out 15%% (default) or every image")
    c.add_argument("--repeats", type=int, default=50, help="timed runs for the fps figure (default 50)")
    c.add_argument("--threads", type=int, help="CPU threads for torch (default: all)")
    c.add_argument("--json", metavar="FILE", help="write the results here")
    c.set_defaults(func=cmd_bench_circles)


DEFAULT_HELP = os.path.join("..", "shared", "data", "cornell")
