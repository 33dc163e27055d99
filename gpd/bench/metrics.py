"""Classifier metrics of the dense-clutter paper's section IV.D: the precision-recall curve,
recall at a given precision (RA99P), average precision, accuracy.

Every function takes ``scores`` (N,) float (higher = more likely a good grasp; NaN refused) and
``labels`` (N,) of 0/1. A threshold ``t`` predicts positive for ``scores >= t``; only the scores
themselves are tried as thresholds, so tied scores are always predicted together and nothing is
interpolated.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def _check(scores, labels) -> tuple[np.ndarray, np.ndarray]:
    s = np.asarray(scores, dtype=np.float64).reshape(-1)
    y = np.asarray(labels).reshape(-1)
    if s.shape != y.shape:
        raise ValueError(f"{s.shape[0]} scores for {y.shape[0]} labels")
    if np.isnan(s).any():
        raise ValueError("scores contain NaN")
    if not np.isin(y, (0, 1)).all():
        raise ValueError("labels must be 0 or 1")
    return s, y.astype(np.int64)


@dataclass(frozen=True)
class PRCurve:
    """One point per distinct score, highest threshold first: ``thresholds`` (T,), ``precision``
    (T,) and ``recall`` (T,) of predicting ``scores >= threshold``; ``positives`` and
    ``negatives`` are the class counts. Recall never decreases along the arrays."""

    thresholds: np.ndarray
    precision: np.ndarray
    recall: np.ndarray
    positives: int
    negatives: int


def pr_curve(scores, labels) -> PRCurve:
    """The precision-recall curve. With no positives, recall is 0 everywhere."""
    s, y = _check(scores, labels)
    order = np.argsort(-s, kind="stable")
    s, y = s[order], y[order]
    tp = np.cumsum(y)
    fp = np.cumsum(1 - y)
    last_of_tie = np.r_[s[1:] != s[:-1], True] if len(s) else np.zeros(0, bool)
    tp, fp, thr = tp[last_of_tie], fp[last_of_tie], s[last_of_tie]
    pos = int(y.sum())
    precision = tp / np.maximum(tp + fp, 1)
    recall = tp / pos if pos else np.zeros(len(tp))
    return PRCurve(thr, precision, recall, pos, int(len(y) - pos))


def recall_at_precision(scores, labels, precision: float = 0.99) -> float:
    """The recall of the best threshold whose precision is at least ``precision``; 0.0 when no
    threshold reaches it or there are no positives."""
    c = pr_curve(scores, labels)
    ok = c.precision >= precision
    if c.positives == 0 or not ok.any():
        return 0.0
    return float(c.recall[ok].max())


def average_precision(scores, labels) -> float:
    """Average precision, the step-wise area under the PR curve:
    ``sum_k (R_k - R_{k-1}) P_k`` over the thresholds (no interpolation); 0.0 without positives."""
    c = pr_curve(scores, labels)
    if c.positives == 0:
        return 0.0
    return float(np.sum(np.diff(np.r_[0.0, c.recall]) * c.precision))


def classification_metrics(scores, labels, *, threshold: float = 0.5, precision: float = 0.99) -> dict:
    """Accuracy and recall of ``scores > threshold`` (the argmax of two softmax outputs: ties go
    to the negative class), recall at ``precision``, average precision and the counts."""
    s, y = _check(scores, labels)
    pred = s > threshold
    pos = y == 1
    return {"n": int(len(y)), "positives": int(pos.sum()), "negatives": int((~pos).sum()),
            "accuracy": float(np.mean(pred == pos)) if len(y) else 0.0,
            "recall": float(np.mean(pred[pos])) if pos.any() else 0.0,
            "precision_at_threshold": float(np.mean(pos[pred])) if pred.any() else 0.0,
            "recall_at_precision": recall_at_precision(s, y, precision), "target_precision": precision,
            "average_precision": average_precision(s, y)}
