"""Top-1 accuracy of a circle detector on Cornell images, under the circle and the rectangle
metrics (:mod:`gpd.graspcnn.circles`), on the paper's evaluation input: the centre 416 x 416."""
from __future__ import annotations

import numpy as np

from .circles import top1_correct
from .cornell import CROP, CornellImage, crop_affine, warp_image
from .network import CircleDetector, best_circle


def evaluate_circles(detector: CircleDetector, images: list[CornellImage], *, threshold: float = 0.4,
                     crop: int = CROP) -> dict:
    """Per image the top-1 circle (the most probable cell, no threshold) against the image's
    positive rectangles moved into crop pixels (:func:`gpd.graspcnn.circles.top1_correct`). Returns ``{"images", "circle_accuracy",
    "rectangle_accuracy", "above_threshold", "per_image": [{name, circle, rectangle, p,
    prediction}]}``; ``above_threshold`` is the share of images whose top-1 probability reaches
    ``threshold`` (the paper's detection threshold)."""
    rows = []
    for im in images:
        A = crop_affine(im.rgb.shape, crop)
        rects = im.positive @ A[:, :2].T + A[:, 2] if len(im.positive) else np.zeros((0, 4, 2))
        pred, p = best_circle(detector.outputs(warp_image(im.rgb, A, crop)))
        rows.append({
            "name": im.name,
            "circle": top1_correct(pred, rects, "circle"),
            "rectangle": top1_correct(pred, rects, "rectangle"),
            "p": p,
            "prediction": [float(v) for v in pred],
        })
    n = len(rows)
    mean = (lambda k: float(np.mean([r[k] for r in rows]))) if n else (lambda k: float("nan"))
    return {"images": n, "circle_accuracy": mean("circle"), "rectangle_accuracy": mean("rectangle"),
            "above_threshold": float(np.mean([r["p"] >= threshold for r in rows])) if n else float("nan"),
            "per_image": rows}
