"""``gpd circles`` and ``gpd train-circles``: GraspCNN on the command line (thin: parse, call,
print)."""
from __future__ import annotations

import math
import os

import numpy as np

from ..errors import GpdInputError
from ..io.atomic import check_output


def _detector(path):
    from ..shipped import shipped_circle_model_path
    from .checkpoint import load_circle_model

    path = path or shipped_circle_model_path()
    if not os.path.exists(path):
        raise GpdInputError(f"{path}: no such circle model (train one with `gpd train-circles`)")
    return path, load_circle_model(path)


def circles_to_json(circles: np.ndarray, scores: np.ndarray) -> list[dict]:
    from .circles import circles_to_rectangles

    rects = circles_to_rectangles(circles) if len(circles) else np.zeros((0, 4, 2))
    return [{"x": float(c[0]), "y": float(c[1]), "d": float(c[2]), "theta": float(c[3]), "score": float(s),
             "rectangle": r.round(3).tolist()} for c, s, r in zip(circles, scores, rects)]


def cmd_circles(args) -> int:
    from .seeding import load_seed_image

    check_output("-o", args.output)
    check_output("--png", args.png)
    if not 0 <= args.threshold <= 1 or args.top < 1:
        raise GpdInputError(f"--threshold must be in [0, 1] and --top >= 1, got {args.threshold}, {args.top}")
    model_path, det = _detector(args.model)
    rgb = load_seed_image(args.image)
    circles, scores = det.detect(rgb, threshold=args.threshold, top_k=args.top)
    print(f"{args.image}: {len(circles)} circles at p >= {args.threshold:g} ({rgb.shape[1]}x{rgb.shape[0]} px)")
    for i, (c, s) in enumerate(zip(circles, scores)):
        print(f"  {i + 1:2d}  x {c[0]:6.1f}  y {c[1]:6.1f}  d {c[2]:5.1f} px  theta {math.degrees(c[3]):6.1f} deg  p {s:.3f}")
    if args.output:
        from ..io.grasps import write_json_atomic

        write_json_atomic(args.output, {"image": args.image, "model": model_path, "threshold": args.threshold,
                                        "convention": "x column, y row, d diameter in pixels; theta radians, "
                                                      "counter-clockwise as displayed, in [-pi/2, pi/2)",
                                        "circles": circles_to_json(circles, scores)})
        print(f"wrote {args.output}")
    if args.png:
        from .. import viz

        viz.write_image_png(args.png, viz.draw_circles(rgb, circles, scores))
        print(f"wrote {args.png}")
    return 0


def cmd_train_circles(args) -> int:
    import torch

    from .checkpoint import save_circle_model
    from .cornell import load_cornell
    from .network import GraspCNNArgs
    from .train import CircleTrainConfig, train_circles

    check_output("-o", args.output)
    if args.threads is not None:
        if args.threads < 1:
            raise GpdInputError(f"--threads: must be >= 1, got {args.threads}")
        torch.set_num_threads(args.threads)
    try:
        cfg = CircleTrainConfig(epochs=args.epochs, batch=args.batch, optimizer=args.optimizer, lr=args.lr,
                                weight_decay=args.weight_decay, no_object_weight=args.no_object_weight,
                                coord_weight=args.coord_weight,
                                split_seed=args.split_seed, seed=args.seed, eval_every=args.eval_every,
                                schedule=args.schedule, eval_train=args.eval_train,
                                max_rotation=math.radians(args.max_rotation_deg), max_shift_px=args.max_shift_px,
                                model=GraspCNNArgs(widths=tuple(args.widths)))
    except ValueError as e:
        raise GpdInputError(f"train-circles: {e}") from None
    images = load_cornell(args.cornell)
    extra = [im for d in args.extra or () for im in load_cornell(d)]

    def progress(epoch, rec):
        extra = "".join(f"  {k.replace('_accuracy', '')} {rec[k]:.3f}" for k in (
            "test_circle_accuracy", "test_rectangle_accuracy", "train_circle_accuracy") if k in rec)
        print(f"epoch {epoch:4d}/{cfg.epochs}  loss {rec['loss']:.4f}{extra}  {rec['seconds']:.0f} s", flush=True)

    result = train_circles(images, cfg, progress, extra=extra)
    summary = result.summary(cfg)
    summary["cornell_dir"] = os.path.abspath(args.cornell)
    summary["extra_dirs"] = [os.path.abspath(d) for d in args.extra or ()]
    save_circle_model(args.output, result.detector.model, result.detector.scaling, summary)
    evals = [h for h in result.history if "test_circle_accuracy" in h]
    if evals:
        from .. import viz

        curves_path = os.path.splitext(args.output)[0] + ".curves.png"
        curves = {"held-out circle": [h["test_circle_accuracy"] for h in evals],
                  "held-out rectangle": [h["test_rectangle_accuracy"] for h in evals]}
        if "train_circle_accuracy" in evals[0]:
            curves["train circle"] = [h["train_circle_accuracy"] for h in evals]
        viz.write_curves_png(curves_path, curves, title=os.path.basename(args.output),
                             x_label=f"evaluation (every {cfg.eval_every} epochs)")
        print(f"wrote {curves_path}")
    if args.history:
        from ..io.grasps import write_json_atomic

        write_json_atomic(args.history, {"history": result.history, "config": summary["config"]})
    final = summary["final"]
    print(f"wrote {args.output}: {len(result.train_names)} train (+{len(extra)} extra) / "
          f"{len(result.test_names)} held-out images, "
          f"held-out circle accuracy {final.get('test_circle_accuracy', float('nan')):.3f}, "
          f"rectangle {final.get('test_rectangle_accuracy', float('nan')):.3f}, {result.seconds:.0f} s")
    return 0


def add_graspcnn_parsers(sub) -> None:
    from .config import CircleTrainConfig

    d = CircleTrainConfig()
    p = sub.add_parser("circles", help="detect GraspCNN oriented diameter circles in an RGB image")
    p.add_argument("image", metavar="IMAGE", help="RGB PNG, or an .npz capture with an 'image' array")
    p.add_argument("--model", metavar="PATH", help="circle model (default: models/graspcnn_cornell.pt)")
    p.add_argument("-o", "--output", metavar="FILE", help="write the circles as JSON")
    p.add_argument("--png", metavar="FILE", help="write the image with the circles drawn on it")
    p.add_argument("--threshold", type=float, default=0.4, help="minimum grasp probability (default 0.4)")
    p.add_argument("--top", type=int, default=20, help="at most this many peaks (default 20)")
    p.set_defaults(func=cmd_circles)

    t = sub.add_parser("train-circles", help="train GraspCNN on Cornell images (random 85/15 image split)")
    t.add_argument("cornell", metavar="CORNELL_DIR", help="folder of pcdXXXXr.png + cpos/cneg files")
    t.add_argument("-o", "--output", required=True, metavar="MODEL.pt")
    t.add_argument("--epochs", type=int, default=d.epochs)
    t.add_argument("--batch", type=int, default=d.batch)
    t.add_argument("--optimizer", choices=("sgd", "adam"), default=d.optimizer)
    t.add_argument("--lr", type=float, default=d.lr)
    t.add_argument("--weight-decay", type=float, default=d.weight_decay)
    t.add_argument("--schedule", choices=("constant", "cosine"), default=d.schedule,
                   help="learning rate: constant (paper) or cosine-annealed to 0")
    t.add_argument("--max-rotation-deg", type=float, default=math.degrees(d.max_rotation),
                   help="random rotation range, degrees (default %(default)g)")
    t.add_argument("--max-shift-px", type=float, default=d.max_shift_px,
                   help="random translation range, pixels (default %(default)g)")
    t.add_argument("--eval-train", action="store_true", help="also evaluate on the training images")
    t.add_argument("--no-object-weight", type=float, default=d.no_object_weight,
                   help="weight of the probability error in cells without a grasp (paper: 1)")
    t.add_argument("--coord-weight", type=float, default=d.coord_weight,
                   help="weight of the circle-map errors in responsible cells (paper: 1)")
    t.add_argument("--widths", type=int, nargs=5, default=list(d.model.widths), metavar="W",
                   help="channels of the five stride-2 layers (default %(default)s)")
    t.add_argument("--split-seed", type=int, default=d.split_seed, help="seed of the 85/15 image split")
    t.add_argument("--seed", type=int, default=d.seed, help="seed of the weights and augmentation")
    t.add_argument("--eval-every", type=int, default=d.eval_every, help="epochs between held-out evaluations")
    t.add_argument("--extra", action="append", metavar="DIR",
                   help="more training images in Cornell's format (e.g. rendered ones), never held out; repeatable")
    t.add_argument("--threads", type=int, help="CPU threads for torch (default: all)")
    t.add_argument("--history", metavar="JSON", help="also write the per-epoch history here")
    t.set_defaults(func=cmd_train_circles)


__all__ = ["add_graspcnn_parsers", "circles_to_json"]
