"""The classifier metrics of gpd.bench.metrics on hand-built score/label sets with known answers."""
from __future__ import annotations

import numpy as np
import pytest

from gpd.bench.metrics import average_precision, classification_metrics, pr_curve, recall_at_precision
from gpd.bench.recall import recall_report


def test_perfectly_separable_set():
    s, y = [0.9, 0.8, 0.7, 0.2, 0.1], [1, 1, 1, 0, 0]
    assert recall_at_precision(s, y) == 1.0
    assert average_precision(s, y) == 1.0
    m = classification_metrics(s, y)
    assert m["accuracy"] == 1.0 and m["recall"] == 1.0


def test_99_percent_precision_never_reached():
    # the most confident exemplar is a negative: precision at every threshold is below 0.99
    s, y = [0.99, 0.9, 0.8, 0.7], [0, 1, 1, 1]
    assert recall_at_precision(s, y) == 0.0
    assert recall_at_precision(s, y, precision=0.75) == 1.0  # 3/4 at the lowest threshold
    c = pr_curve(s, y)
    assert np.allclose(c.precision, [0, 0.5, 2 / 3, 0.75])


def test_ties_are_predicted_together():
    s, y = [0.9, 0.5, 0.5], [1, 1, 0]
    c = pr_curve(s, y)
    assert np.allclose(c.thresholds, [0.9, 0.5]) and np.allclose(c.recall, [0.5, 1.0])
    assert np.allclose(c.precision, [1.0, 2 / 3])
    assert recall_at_precision(s, y) == 0.5
    assert average_precision(s, y) == pytest.approx(0.5 * 1 + 0.5 * 2 / 3)
    # a tie between a positive and a negative at the top: never 99% precise
    assert recall_at_precision([0.9, 0.9, 0.1], [1, 0, 1]) == 0.0


def test_all_negative_and_all_positive_sets():
    assert recall_at_precision([0.3, 0.2], [0, 0]) == 0.0
    assert average_precision([0.3, 0.2], [0, 0]) == 0.0
    assert classification_metrics([0.3, 0.7], [0, 0])["accuracy"] == 0.5
    assert recall_at_precision([0.3, 0.2, 0.9], [1, 1, 1]) == 1.0
    assert average_precision([0.3, 0.2, 0.9], [1, 1, 1]) == 1.0
    assert np.all(pr_curve([0.3, 0.2, 0.9], [1, 1, 1]).precision == 1.0)


def test_recall_never_decreases_as_the_threshold_falls():
    rng = np.random.default_rng(0)
    for _ in range(20):
        y = rng.integers(0, 2, 300)
        s = np.round(rng.normal(y, 1.0), 1)  # rounded: many ties
        c = pr_curve(s, y)
        assert np.all(np.diff(c.thresholds) < 0)
        assert np.all(np.diff(c.recall) >= 0) and c.recall[-1] == (1.0 if y.any() else 0.0)
        # brute force at each threshold
        for t, p, r in zip(c.thresholds[::17], c.precision[::17], c.recall[::17]):
            pred = s >= t
            assert p == pytest.approx((y[pred] == 1).mean()) and r == pytest.approx(pred[y == 1].mean())


def test_average_precision_without_ties_is_the_mean_precision_at_each_positive():
    rng = np.random.default_rng(1)
    y = rng.integers(0, 2, 200)
    s = rng.normal(y, 1.0)
    order = np.argsort(-s)
    ranks = np.flatnonzero(y[order] == 1)
    want = np.mean([(y[order][:k + 1] == 1).mean() for k in ranks])
    assert average_precision(s, y) == pytest.approx(want)


def test_bad_input():
    with pytest.raises(ValueError, match="NaN"):
        pr_curve([0.1, np.nan], [0, 1])
    with pytest.raises(ValueError, match="0 or 1"):
        pr_curve([0.1, 0.2], [0, 2])
    with pytest.raises(ValueError, match="scores for"):
        pr_curve([0.1], [0, 1])


def test_report_breaks_down_per_object():
    s = np.array([0.9, 0.8, 0.1, 0.6, 0.4, 0.3])
    y = np.array([1, 1, 0, 0, 1, 0])
    obj = np.array(["a", "a", "a", "b", "b", "b"])
    rep = recall_report(s, y, obj)
    assert rep["per_object"]["a"]["recall_at_precision"] == 1.0
    assert rep["per_object"]["b"]["recall_at_precision"] == 0.0  # b's best score is a negative
    assert rep["per_object"]["a"]["n"] + rep["per_object"]["b"]["n"] == 6
    assert rep["recall_at_precision"] == recall_at_precision(s, y)
    assert rep["pr_curve"]["recall"][-1] == 1.0
