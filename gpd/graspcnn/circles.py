"""GraspCNN's oriented diameter circle ``G = {x, y, d, theta}`` (the paper's equation 1), its
conversion to and from Cornell grasp rectangles, and the two top-1 metrics.

Conventions (every function here and in :mod:`gpd.graspcnn` uses them)
-----------------------------------------------------------------------
* A batch of circles is an (N, 4) float64 array of ``[x, y, d, theta]``: ``x`` the column and
  ``y`` the row of the centre in pixels (image origin top left, y down, the Cornell files'
  continuous pixel coordinates), ``d`` the diameter in pixels (the gripper opening), ``theta`` the
  angle of the oriented diameter (the closing direction) in radians, measured counter-clockwise as
  the image is displayed, from the image's horizontal, wrapped to ``[-pi/2, pi/2)``.
  The closing direction in pixel coordinates is therefore ``(cos theta, -sin theta)``.
* A batch of rectangles is (N, 4, 2) float64, corners ``[x, y]`` in pixels, in Cornell's order:
  ``p0 -> p1`` runs along the gripper opening (one jaw edge to the other), ``p1 -> p2`` along a
  jaw plate.
"""
from __future__ import annotations

import math

import numpy as np

CIRCLE_MAX_ANGLE = math.radians(30.0)
CIRCLE_MIN_IOU = 0.5
RECTANGLE_MIN_IOU = 0.25


def wrap_angle(theta) -> np.ndarray:
    """Angles (any shape, radians) folded into ``[-pi/2, pi/2)``: a closing direction and its
    opposite are the same grasp."""
    t = np.asarray(theta, dtype=np.float64)
    return (t + np.pi / 2) % np.pi - np.pi / 2


def _as_rectangles(rects) -> np.ndarray:
    r = np.asarray(rects, dtype=np.float64)
    if r.ndim == 2 and r.shape == (4, 2):
        r = r[None]
    if r.ndim != 3 or r.shape[1:] != (4, 2):
        raise ValueError(f"rectangles must be (N, 4, 2) pixel corners, got shape {r.shape}")
    return r


def as_circles(circles) -> np.ndarray:
    """``circles`` as an (N, 4) float64 array; a single (4,) circle becomes (1, 4)."""
    c = np.asarray(circles, dtype=np.float64)
    if c.ndim == 1 and c.shape == (4,):
        c = c[None]
    if c.ndim != 2 or c.shape[1] != 4:
        raise ValueError(f"circles must be (N, 4) [x, y, d, theta], got shape {c.shape}")
    return c


def rectangles_to_circles(rects) -> np.ndarray:
    """Cornell rectangles (N, 4, 2) -> circles (N, 4).

    Centre = the mean of the corners; ``d`` = the mean length of the two opening edges
    (``p0 -> p1`` and ``p3 -> p2``); ``theta`` = the direction of their sum, so a slightly skewed
    hand-labelled rectangle gets its average opening direction.
    """
    r = _as_rectangles(rects)
    centre = r.mean(axis=1)
    e1, e2 = r[:, 1] - r[:, 0], r[:, 2] - r[:, 3]
    d = 0.5 * (np.linalg.norm(e1, axis=1) + np.linalg.norm(e2, axis=1))
    s = e1 + e2
    theta = wrap_angle(np.arctan2(-s[:, 1], s[:, 0]))
    return np.column_stack([centre, d, theta])


def rectangle_jaw(rects) -> np.ndarray:
    """(N,) pixels: the mean length of a rectangle's jaw edges (``p1 -> p2`` and ``p0 -> p3``),
    the part of a rectangle a circle does not keep."""
    r = _as_rectangles(rects)
    return 0.5 * (np.linalg.norm(r[:, 2] - r[:, 1], axis=1) + np.linalg.norm(r[:, 3] - r[:, 0], axis=1))


def circles_to_rectangles(circles, jaw=None) -> np.ndarray:
    """Circles (N, 4) -> rectangles (N, 4, 2) with opening ``d`` along ``theta`` and jaw edges
    ``jaw`` pixels long ((N,) or a scalar; default ``d / 2``, the usual convention for Cornell
    predictions). ``p0`` is at the ``-closing, -jaw`` corner, so ``p0 -> p1`` points along
    ``theta``."""
    c = as_circles(circles)
    h = c[:, 2] / 2 if jaw is None else np.broadcast_to(np.asarray(jaw, dtype=np.float64), (len(c),))
    u = np.column_stack([np.cos(c[:, 3]), -np.sin(c[:, 3])])  # closing direction, pixels
    v = np.column_stack([-u[:, 1], u[:, 0]])                   # along the jaws
    a, b = (c[:, 2] / 2)[:, None] * u, (h / 2)[:, None] * v
    ctr = c[:, :2]
    return np.stack([ctr - a - b, ctr + a - b, ctr + a + b, ctr - a + b], axis=1)


def angle_difference(a, b) -> np.ndarray:
    """Pairwise difference of grasp angles, (N,) x (M,) -> (N, M) radians in ``[0, pi/2]``,
    modulo pi (a grasp and its flip are the same)."""
    d = np.abs(wrap_angle(np.asarray(a, np.float64).reshape(-1, 1) - np.asarray(b, np.float64).reshape(1, -1)))
    return np.minimum(d, np.pi - d)


def circle_iou(a, b) -> np.ndarray:
    """Pairwise intersection over union of the discs of circles ``a`` (N, 4) and ``b`` (M, 4):
    (N, M) in [0, 1]. Disjoint discs give 0, one inside the other the ratio of their areas, a
    partial overlap the closed-form lens area."""
    a, b = as_circles(a), as_circles(b)
    r1 = (a[:, 2] / 2)[:, None]
    r2 = (b[:, 2] / 2)[None, :]
    c = np.linalg.norm(a[:, None, :2] - b[None, :, :2], axis=2)
    area1, area2 = np.pi * r1 ** 2, np.pi * r2 ** 2
    inter = np.zeros(c.shape)
    inside = c <= np.abs(r1 - r2)
    inter = np.where(inside, np.minimum(area1, area2), inter)
    lens = (c < r1 + r2) & ~inside
    if np.any(lens):
        cc = np.where(lens, c, 1.0)
        r1b, r2b = np.broadcast_to(r1, c.shape), np.broadcast_to(r2, c.shape)
        al = np.clip((cc ** 2 + r1b ** 2 - r2b ** 2) / (2 * cc * np.maximum(r1b, 1e-300)), -1, 1)
        be = np.clip((cc ** 2 + r2b ** 2 - r1b ** 2) / (2 * cc * np.maximum(r2b, 1e-300)), -1, 1)
        k = (-cc + r1b + r2b) * (cc + r1b - r2b) * (cc - r1b + r2b) * (cc + r1b + r2b)
        area = r1b ** 2 * np.arccos(al) + r2b ** 2 * np.arccos(be) - 0.5 * np.sqrt(np.maximum(k, 0))
        inter = np.where(lens, area, inter)
    union = area1 + area2 - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)


def _polygon_area(p: np.ndarray) -> float:
    if len(p) < 3:
        return 0.0
    x, y = p[:, 0], p[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def _ccw(p: np.ndarray) -> np.ndarray:
    x, y = p[:, 0], p[:, 1]
    signed = float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
    return p if signed >= 0 else p[::-1]


def _clip(subject: np.ndarray, clipper: np.ndarray) -> np.ndarray:
    """Sutherland-Hodgman: the part of convex polygon ``subject`` inside convex ``clipper``
    (both counter-clockwise in x-right, y-up terms of their own coordinates)."""
    out = subject
    for i in range(len(clipper)):
        if len(out) == 0:
            break
        a, b = clipper[i], clipper[(i + 1) % len(clipper)]
        edge = b - a
        side = edge[0] * (out[:, 1] - a[1]) - edge[1] * (out[:, 0] - a[0])  # >= 0: inside
        nxt = []
        for j in range(len(out)):
            p, q = out[j], out[(j + 1) % len(out)]
            sp, sq = side[j], side[(j + 1) % len(out)]
            if sp >= 0:
                nxt.append(p)
            if (sp >= 0) != (sq >= 0):
                t = sp / (sp - sq)
                nxt.append(p + t * (q - p))
        out = np.array(nxt).reshape(-1, 2)
    return out


def rectangle_iou(a, b) -> np.ndarray:
    """Pairwise polygon intersection over union of rectangles ``a`` (N, 4, 2) and ``b``
    (M, 4, 2): (N, M) in [0, 1] (any convex quadrilaterals, either vertex order)."""
    a, b = _as_rectangles(a), _as_rectangles(b)
    out = np.zeros((len(a), len(b)))
    pa = [_ccw(p) for p in a]
    pb = [_ccw(p) for p in b]
    for i, p in enumerate(pa):
        ap = _polygon_area(p)
        for j, q in enumerate(pb):
            inter = _polygon_area(_clip(p, q))
            union = ap + _polygon_area(q) - inter
            out[i, j] = inter / union if union > 0 else 0.0
    return out


def circle_correct(pred, truth, *, min_iou: float = CIRCLE_MIN_IOU, max_angle: float = CIRCLE_MAX_ANGLE) -> bool:
    """The circle metric: ``pred`` (4,) is correct when some ground-truth circle in ``truth``
    (M, 4) has an angle within ``max_angle`` radians (strictly) and a circle IoU above
    ``min_iou``."""
    truth = as_circles(truth)
    if len(truth) == 0:
        return False
    p = as_circles(pred)
    ok = (angle_difference(p[:, 3], truth[:, 3]) < max_angle) & (circle_iou(p, truth) > min_iou)
    return bool(ok.any())


def rectangle_correct(pred, truth, *, min_iou: float = RECTANGLE_MIN_IOU,
                      max_angle: float = CIRCLE_MAX_ANGLE) -> bool:
    """The standard Cornell rectangle metric: rectangle ``pred`` (4, 2) is correct when some
    ground-truth rectangle in ``truth`` (M, 4, 2) is within ``max_angle`` radians (strictly) and
    has a polygon IoU above ``min_iou``."""
    truth = _as_rectangles(truth) if len(np.asarray(truth)) else np.zeros((0, 4, 2))
    if len(truth) == 0:
        return False
    p = _as_rectangles(pred)
    ang = angle_difference(rectangles_to_circles(p)[:, 3], rectangles_to_circles(truth)[:, 3])
    ok = (ang < max_angle) & (rectangle_iou(p, truth) > min_iou)
    return bool(ok.any())


def top1_accuracy(predictions, truths, metric: str = "circle") -> float:
    """Share of images whose top-1 prediction is correct.

    predictions: per image, the top-1 circle (4,) or None when the detector gave nothing (a miss);
    truths: per image, the ground-truth rectangles (M, 4, 2). ``metric`` "circle" converts the
    truth to circles and applies :func:`circle_correct`; "rectangle" turns the predicted circle
    into a rectangle with jaw ``d / 2`` and applies :func:`rectangle_correct`.
    """
    if metric not in ("circle", "rectangle"):
        raise ValueError(f"metric must be 'circle' or 'rectangle', got {metric!r}")
    predictions, truths = list(predictions), list(truths)
    if len(predictions) != len(truths):
        raise ValueError(f"{len(predictions)} predictions for {len(truths)} images")
    if not truths:
        return float("nan")
    return sum(pred is not None and top1_correct(pred, rects, metric) for pred, rects in zip(predictions, truths)) \
        / len(truths)


def top1_correct(pred, rects, metric: str = "circle") -> bool:
    """Whether one image's top-1 circle ``pred`` (4,) is correct against its ground-truth
    rectangles ``rects`` (M, 4, 2) under ``metric``: "circle" compares with the rectangles'
    circles (:func:`circle_correct`), "rectangle" turns ``pred`` into a rectangle with jaw
    ``d / 2`` (:func:`rectangle_correct`). No ground truth is never correct."""
    if metric not in ("circle", "rectangle"):
        raise ValueError(f"metric must be 'circle' or 'rectangle', got {metric!r}")
    if len(rects) == 0:
        return False
    if metric == "circle":
        return circle_correct(pred, rectangles_to_circles(rects))
    return rectangle_correct(circles_to_rectangles(pred)[0], rects)
