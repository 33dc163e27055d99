"""``gpd bench ...``: the command-line face of :mod:`gpd.bench`."""
from __future__ import annotations

import os

from ..errors import GpdInputError
from ..io.atomic import check_output


# The Cornell folder's default, for --help (gpd.bench.circles.DEFAULT_CORNELL is the path itself;
# importing that module here would load torch for every `gpd` command).
DEFAULT_HELP = os.path.join("..", "shared", "data", "cornell")


def cmd_bench_circles(args) -> int:
    import torch

    from ..graspcnn.checkpoint import load_circle_model, shipped_circle_model_path
    from .circles import DEFAULT_CORNELL, bench_circles

    check_output("--json", args.json)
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


def cmd_bench_recall(args) -> int:
    from .recall import bench_recall

    for flag, path in (("--json", args.json), ("--plot", args.plot)):
        check_output(flag, path)
    if not 0 < args.precision <= 1:
        raise GpdInputError(f"--precision: must be in (0, 1], got {args.precision}")
    if args.threads is not None and args.threads < 1:
        raise GpdInputError(f"--threads: must be >= 1, got {args.threads}")
    res = bench_recall(args.model, args.dataset, precision=args.precision, part=args.part, by=args.split,
                       threads=args.threads)
    pct = f"{100 * args.precision:g}%"
    print(f"{args.model} on {args.dataset} ({args.part}, {res['n']} exemplars, {res['positives']} positive, "
          f"{res['channels']} channels)")
    print(f"  accuracy {res['accuracy']:.3f}  recall {res['recall']:.3f}  recall at {pct} precision "
          f"{res['recall_at_precision']:.3f}  average precision {res['average_precision']:.3f}")
    worst = sorted(res["per_object"].items(), key=lambda kv: kv[1]["accuracy"])
    print(f"  per object ({len(worst)}): accuracy from {worst[0][1]['accuracy']:.3f} ({worst[0][0]}) "
          f"to {worst[-1][1]['accuracy']:.3f} ({worst[-1][0]})")
    if args.plot:
        from .. import viz

        c = res["pr_curve"]
        ra = res["recall_at_precision"]
        viz.write_pr_png(args.plot, {os.path.basename(args.model): (c["recall"], c["precision"])},
                         title=f"RA{pct.rstrip('%')}P {ra:.3f}",
                         marks={os.path.basename(args.model): (ra, args.precision)} if ra > 0 else None)
        print(f"wrote {args.plot}")
    if args.json:
        from ..io.grasps import write_json_atomic
        write_json_atomic(args.json, res)
        print(f"wrote {args.json}")
    return 0


def add_bench_parser(sub) -> None:
    p = sub.add_parser("bench", help="benchmarks: recall (classifier PR), detect (precision on rendered scenes), clutter (simulated clutter removal), circles (GraspCNN)")
    bsub = p.add_subparsers(dest="bench_command", required=True)
    r = bsub.add_parser("recall", help="precision-recall of a LeNet model on a labelled dataset (RA99P)")
    r.add_argument("--dataset", required=True, metavar="DIR", help="a dataset made by `gpd dataset build`")
    r.add_argument("--model", required=True, metavar="PATH", help="LeNet checkpoint")
    r.add_argument("--precision", type=float, default=0.99, help="target precision (default 0.99)")
    r.add_argument("--part", choices=("all", "train", "val"), default="all",
                   help="which exemplars of the dataset (default all: a test set)")
    r.add_argument("--split", choices=("view", "object"), default="view", help="split that --part refers to")
    r.add_argument("--plot", metavar="PNG", help="write the PR curve here")
    r.add_argument("--json", metavar="FILE", help="write the results (curve and per object) here")
    r.add_argument("--threads", type=int, help="CPU threads for torch (default: all)")
    r.set_defaults(func=cmd_bench_recall)
    from .detect import add_bench_detect_parser

    add_bench_detect_parser(bsub)
    from .clutter import add_bench_clutter_parser

    add_bench_clutter_parser(bsub)
    c = bsub.add_parser("circles", help="GraspCNN accuracy (circle and rectangle metrics) and fps on Cornell")
    c.add_argument("--model", metavar="PATH", help="circle model (default: models/graspcnn_cornell.pt)")
    c.add_argument("--cornell", metavar="DIR", help=f"Cornell images (default {os.path.normpath(DEFAULT_HELP)})")
    c.add_argument("--images", choices=("held-out", "all"), default="held-out",
                   help="the model's held-out 15%% (default) or every image")
    c.add_argument("--repeats", type=int, default=50, help="timed runs for the fps figure (default 50)")
    c.add_argument("--threads", type=int, help="CPU threads for torch (default: all)")
    c.add_argument("--json", metavar="FILE", help="write the results here")
    c.set_defaults(func=cmd_bench_circles)
