"""``gpd bench recall``: the paper's classifier yardstick (section IV.D) on a labelled dataset made
by ``gpd dataset build``: the precision-recall curve, recall at 99% precision (0 when that
precision is never reached), accuracy, average precision, and the same per object."""
from __future__ import annotations

import numpy as np

from .metrics import classification_metrics, pr_curve


def _thin(curve, max_points: int) -> dict:
    """The PR curve as lists, at most ``max_points`` points (evenly spaced in rank, ends kept)."""
    n = len(curve.thresholds)
    keep = np.unique(np.r_[np.linspace(0, n - 1, min(n, max_points)).round().astype(int)]) if n else np.zeros(0, int)
    return {"threshold": curve.thresholds[keep].tolist(), "precision": curve.precision[keep].tolist(),
            "recall": curve.recall[keep].tolist()}


def recall_report(scores: np.ndarray, labels: np.ndarray, objects: np.ndarray, *, precision: float = 0.99,
                  max_curve_points: int = 400) -> dict:
    """Overall and per-object metrics (:func:`gpd.bench.metrics.classification_metrics`) and the
    thinned PR curve. scores (N,) float, labels (N,) 0/1, objects (N,) names."""
    out = classification_metrics(scores, labels, precision=precision)
    out["pr_curve"] = _thin(pr_curve(scores, labels), max_curve_points)
    per = {}
    for name in np.unique(objects):
        m = objects == name
        per[str(name)] = classification_metrics(scores[m], labels[m], precision=precision)
    out["per_object"] = per
    return out


def bench_recall(model_path: str, dataset_dir: str, *, precision: float = 0.99, part: str = "all",
                 by: str = "view", threads: int | None = None) -> dict:
    """:func:`recall_report` of a LeNet checkpoint on ``part`` of a dataset."""
    from ..train import predict_dataset

    p, y, objects, info = predict_dataset(model_path, dataset_dir, part, by, threads)
    return {"model": model_path, "dataset": info["dataset"], "part": part, "by": by, "channels": info["channels"],
            **recall_report(p, y, objects, precision=precision)}
