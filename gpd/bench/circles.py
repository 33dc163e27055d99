"""``gpd bench circles``: GraspCNN's top-1 accuracy on the held-out Cornell images (circle and
rectangle metrics) and its frames per second on this CPU at 416 x 416."""
from __future__ import annotations

import os
import statistics
import time

import numpy as np

from ..errors import GpdInputError
from ..graspcnn.cornell import CROP, centre_crop, load_cornell
from ..graspcnn.evaluate import evaluate_circles
from ..graspcnn.network import CircleDetector

DEFAULT_CORNELL = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))),
                               "..", "shared", "data", "cornell")


def frames_per_second(detector: CircleDetector, rgb: np.ndarray, *, repeats: int = 50, warmup: int = 5) -> dict:
    """Frames per second of the whole detection (input scaling, network, peak extraction) on
    one (H, W, 3) image, batch 1: median and best over ``repeats`` timed runs."""
    for _ in range(warmup):
        detector.detect(rgb)
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        detector.detect(rgb)
        times.append(time.perf_counter() - t)
    return {"median_fps": 1.0 / statistics.median(times), "best_fps": 1.0 / min(times), "repeats": repeats,
            "image": list(rgb.shape[:2])}


def bench_circles(detector: CircleDetector, cornell_dir: str, *, images: str = "held-out", repeats: int = 50) -> dict:
    """Accuracy on the detector's held-out images (the names its checkpoint records; ``images``
    "all" uses every image, training ones included) and its speed."""
    import torch

    summary = detector.summary or {}
    if images == "held-out":
        names = summary.get("test_images")
        if not names:
            raise GpdInputError("the circle model records no held-out images; use --images all")
        data = load_cornell(cornell_dir, names)
    elif images == "all":
        data = load_cornell(cornell_dir)
    else:
        raise GpdInputError(f"--images must be held-out or all, got {images!r}")
    ev = evaluate_circles(detector, data)
    speed = frames_per_second(detector, centre_crop(data[0], CROP)[0], repeats=repeats)
    cfg = summary.get("config", {})
    return {"images": images, "n_images": ev["images"], "circle_accuracy": ev["circle_accuracy"],
            "rectangle_accuracy": ev["rectangle_accuracy"], "above_threshold": ev["above_threshold"],
            "fps": speed, "threads": torch.get_num_threads(), "split_seed": cfg.get("split_seed"),
            "train_images": len(summary.get("train_images", [])), "per_image": ev["per_image"]}
