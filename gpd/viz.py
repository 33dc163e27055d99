"""Pictures of a cloud and its grasps: a self-contained interactive HTML viewer and a static PNG.

Nothing in the pipeline imports this module, and importing it does no work. It needs numpy and
the standard library only: the HTML file carries its own small canvas-2-D renderer (no network
reference of any kind), and the PNG is rasterised in numpy and encoded by :func:`encode_png`.

Both pictures share one scene description (:func:`_prepare_scene`): the same point subsample, the
same colours and the same initial :class:`View`, so a screenshot of the HTML page right after load
and the PNG of the same size show the same picture (up to anti-aliasing and text).

Conventions
-----------
* Points and hand poses are in the cloud frame, metres; the frame's z axis is taken as "up" (for
  the height colouring and the initial viewpoint).
* Grasps are drawn as the wireframes of the boxes of :meth:`gpd.types.HandGeometry.boxes` (two
  fingers and the palm) mapped by ``T_cloud_hand``, coloured by score: red for the lowest score of
  the batch, yellow in the middle, green for the highest, grey for unscored (NaN) hands. The top
  :data:`RANK_LABELS` scored hands carry their rank number (1 = best).
* Camera: orthographic, looking at the points and the hands from azimuth
  :data:`INITIAL_AZIMUTH_DEG` and elevation :data:`INITIAL_ELEVATION_DEG`, centred and scaled so
  their projected bounding rectangle fills :data:`FILL` of the picture (:func:`initial_view`).
"""
from __future__ import annotations

import base64
import html
import json
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .errors import GpdInputError
from .io.atomic import check_destination, write_atomic
from .io.png import decode_png, encode_png, read_png  # noqa: F401  (read_png, decode_png re-exported)

if TYPE_CHECKING:  # pragma: no cover
    from .types import Grasps, HandGeometry

INITIAL_AZIMUTH_DEG = -60.0
INITIAL_ELEVATION_DEG = 35.0
FILL = 0.85
RANK_LABELS = 10
BACKGROUND = (22, 24, 29)
NAN_COLOR = (150, 150, 150)
# Score colormap stops (t in [0, 1] over the batch's score range): red, yellow, green.
SCORE_STOPS = ((0.0, (220, 40, 40)), (0.5, (240, 210, 40)), (1.0, (40, 200, 70)))
# Height colormap stops (t in [0, 1] over the 2nd..98th percentile of z): deep blue to pale cyan,
# kept well away from the score colours so the hands stand out.
HEIGHT_STOPS = ((0.0, (30, 60, 150)), (0.5, (70, 150, 210)), (1.0, (190, 230, 250)))
_UNIT = 1e-4  # metres per integer in the HTML's JSON: coordinates are rounded to 0.1 mm

# Legend layout, in pixels from the bottom-left corner (shared by the HTML and the PNG).
_LEGEND_X, _LEGEND_BOTTOM, _LEGEND_W, _LEGEND_H = 16, 36, 14, 120


# ---------------------------------------------------------------------------------------------
# Colour maps
# ---------------------------------------------------------------------------------------------

def _ramp(t: np.ndarray, stops) -> np.ndarray:
    """Piecewise-linear colormap: t (K,) in [0, 1] -> (K, 3) uint8 RGB."""
    t = np.clip(np.asarray(t, dtype=np.float64), 0.0, 1.0)
    xs = np.array([s[0] for s in stops])
    cs = np.array([s[1] for s in stops], dtype=np.float64)
    out = np.stack([np.interp(t, xs, cs[:, k]) for k in range(3)], axis=-1)
    return np.rint(out).astype(np.uint8)


def score_range(score: np.ndarray) -> tuple[float, float] | None:
    """(min, max) of the finite scores (M,), or None when none is finite."""
    s = np.asarray(score, dtype=np.float64)
    s = s[np.isfinite(s)]
    if s.size == 0:
        return None
    return float(s.min()), float(s.max())


def score_colors(score: np.ndarray) -> np.ndarray:
    """Colours (M, 3) uint8 for scores (M,): red (lowest) -> yellow -> green (highest) over the
    batch's finite score range; grey :data:`NAN_COLOR` for NaN. A single distinct score is green."""
    s = np.asarray(score, dtype=np.float64).reshape(-1)
    out = np.tile(np.array(NAN_COLOR, np.uint8), (s.size, 1))
    rng = score_range(s)
    if rng is None:
        return out
    lo, hi = rng
    ok = np.isfinite(s)
    t = (s[ok] - lo) / (hi - lo) if hi > lo else np.ones(int(ok.sum()))
    out[ok] = _ramp(t, SCORE_STOPS)
    return out


def height_colors(points: np.ndarray) -> np.ndarray:
    """Colours (N, 3) uint8 for points (N, 3) by their z (the frame's up axis)."""
    z = np.asarray(points, dtype=np.float64).reshape(-1, 3)[:, 2]
    if z.size == 0:
        return np.zeros((0, 3), np.uint8)
    lo, hi = np.percentile(z, [2.0, 98.0])
    t = (z - lo) / (hi - lo) if hi > lo else np.full(z.shape, 0.5)
    return _ramp(t, HEIGHT_STOPS)


def _hex(rgb) -> str:
    return "#%02x%02x%02x" % tuple(int(v) for v in rgb)


# ---------------------------------------------------------------------------------------------
# Camera
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class View:
    """An orthographic view of the cloud frame.

    Attributes:
        center: (3,) metres, cloud frame: the point shown at the picture's centre.
        azimuth: radians, about the cloud frame's z axis; the viewer sits in direction
            ``(cos el cos az, cos el sin az, sin el)`` from ``center``.
        elevation: radians above the xy plane.
        half_width, half_height: metres: half extents, along the camera's right and up axes, of
            what must fit in the picture (the projected bounding rectangle).
        fill: fraction of the picture the fitted extents take.

    The HTML viewer's JavaScript implements the same projection with these same numbers.
    """

    center: tuple
    azimuth: float
    elevation: float
    half_width: float
    half_height: float
    fill: float = FILL

    def basis(self) -> np.ndarray:
        """(3, 3) rows: camera right, up and back (towards the viewer), in the cloud frame."""
        ca, sa = math.cos(self.azimuth), math.sin(self.azimuth)
        ce, se = math.cos(self.elevation), math.sin(self.elevation)
        return np.array([[-sa, ca, 0.0], [-se * ca, -se * sa, ce], [ce * ca, ce * sa, se]])

    def pixel_scale(self, width: int, height: int) -> float:
        """Pixels per metre for a ``width`` x ``height`` picture."""
        return self.fill * min(width / (2 * self.half_width), height / (2 * self.half_height))

    def project(self, xyz: np.ndarray, width: int, height: int) -> np.ndarray:
        """Cloud-frame points (..., 3), metres -> (..., 3): pixel column, pixel row (origin at the
        top-left corner, continuous: pixel (i, j) covers [i, i+1) x [j, j+1)) and depth in metres
        (larger is nearer the viewer)."""
        xyz = np.asarray(xyz, dtype=np.float64)
        cam = (xyz - np.asarray(self.center)) @ self.basis().T
        s = self.pixel_scale(width, height)
        return np.stack([width / 2 + s * cam[..., 0], height / 2 - s * cam[..., 1], cam[..., 2]], axis=-1)

    def to_json(self) -> dict:
        return {"center": [round(float(c), 6) for c in self.center], "az": self.azimuth,
                "el": self.elevation, "hx": self.half_width, "hy": self.half_height, "fill": self.fill}


def initial_view(xyz: np.ndarray) -> View:
    """The view both pictures start from, framing ``xyz`` (K, 3), metres, cloud frame (the points
    and the hands' box corners; non-finite rows are ignored).

    The viewing direction is fixed (:data:`INITIAL_AZIMUTH_DEG`, :data:`INITIAL_ELEVATION_DEG`);
    the centre is the point of the bounding box's central depth whose projection is the centre of
    the projected bounding rectangle of ``xyz``, and the half extents are that rectangle's.
    """
    xyz = np.asarray(xyz, dtype=np.float64).reshape(-1, 3)
    xyz = xyz[np.all(np.isfinite(xyz), axis=1)]
    if xyz.shape[0] == 0:
        xyz = np.array([[-0.05, -0.05, -0.05], [0.05, 0.05, 0.05]])
    box_center = (xyz.min(axis=0) + xyz.max(axis=0)) / 2
    basis = View((0.0, 0.0, 0.0), math.radians(INITIAL_AZIMUTH_DEG),
                 math.radians(INITIAL_ELEVATION_DEG), 1.0, 1.0).basis()
    cam = (xyz - box_center) @ basis.T
    lo, hi = cam.min(axis=0), cam.max(axis=0)
    mid = (lo + hi) / 2
    center = box_center + mid[0] * basis[0] + mid[1] * basis[1]
    hx = max(float(hi[0] - lo[0]) / 2, 1e-3)
    hy = max(float(hi[1] - lo[1]) / 2, 1e-3)
    return View(tuple(float(c) for c in center), math.radians(INITIAL_AZIMUTH_DEG),
                math.radians(INITIAL_ELEVATION_DEG), hx, hy)


# ---------------------------------------------------------------------------------------------
# The scene both writers draw
# ---------------------------------------------------------------------------------------------

# The 12 edges of a box whose 8 corners are indexed by bits (1: x max, 2: y max, 4: z max).
_EDGES_ONE_BOX = [(i, i | b) for i in range(8) for b in (1, 2, 4) if not i & b]
_BOX_NAMES = ("left_finger", "right_finger", "palm")
GRIPPER_EDGES = np.array([(i + 8 * k, j + 8 * k) for k in range(3) for i, j in _EDGES_ONE_BOX])
"""(36, 2) indices into the 24 corners of :func:`gripper_corners`: the wireframe's edges."""


def gripper_corners(T_cloud_hand: np.ndarray, hand: "HandGeometry") -> np.ndarray:
    """The corners of the left finger, right finger and palm boxes of each hand: (M, 24, 3),
    metres, cloud frame, for poses ``T_cloud_hand`` (M, 4, 4) (8 corners per box, box order
    left finger, right finger, palm)."""
    T = np.asarray(T_cloud_hand, dtype=np.float64).reshape(-1, 4, 4)
    boxes = hand.boxes()
    local = []
    for name in _BOX_NAMES:
        lo, hi = boxes[name]
        for i in range(8):
            local.append([(hi if i & 1 else lo)[0], (hi if i & 2 else lo)[1], (hi if i & 4 else lo)[2]])
    local = np.array(local)  # (24, 3) hand frame
    return np.einsum("mij,kj->mki", T[:, :3, :3], local) + T[:, None, :3, 3]


@dataclass(frozen=True)
class _Scene:
    points: np.ndarray        # (N, 3) float64 metres, finite, subsampled
    point_colors: np.ndarray  # (N, 3) uint8
    corners: np.ndarray       # (M, 24, 3) float64 metres
    grasp_colors: np.ndarray  # (M, 3) uint8
    score: np.ndarray         # (M,) float64
    rank: np.ndarray          # (M,) int: 1..RANK_LABELS for the top scored hands, else 0
    draw_order: np.ndarray    # (M,) hand indices, worst first (so the best is drawn last on ties)
    view: View


def _prepare_scene(points, grasps, hand, point_colors, max_points, rng) -> _Scene:
    pts = np.asarray(getattr(points, "points", points), dtype=np.float64).reshape(-1, 3)
    if point_colors is not None:
        cols = np.asarray(point_colors)
        if cols.shape != pts.shape:
            raise GpdInputError(f"point_colors has shape {cols.shape}, expected {pts.shape}")
        if cols.dtype.kind == "f":
            cols = np.clip(cols * 255.0 if cols.size and cols.max() <= 1.0 else cols, 0, 255)
            cols = np.rint(cols)
        cols = cols.astype(np.uint8)
    ok = np.all(np.isfinite(pts), axis=1)
    pts = pts[ok]
    if point_colors is not None:
        cols = cols[ok]
    max_points = int(max_points)
    if max_points >= 0 and pts.shape[0] > max_points:
        rng = np.random.default_rng(0) if rng is None else rng
        keep = np.sort(rng.choice(pts.shape[0], size=max_points, replace=False))
        pts = pts[keep]
        if point_colors is not None:
            cols = cols[keep]
    if point_colors is None:
        cols = height_colors(pts)

    if grasps is None or len(grasps) == 0:
        corners = np.zeros((0, 24, 3))
        score = np.zeros(0)
    else:
        if hand is None:
            raise GpdInputError("drawing grasps needs the hand geometry")
        corners = gripper_corners(grasps.T_cloud_hand, hand)
        score = np.asarray(grasps.score, dtype=np.float64)
        good = np.all(np.isfinite(corners.reshape(len(score), -1)), axis=1)
        corners, score = corners[good], score[good]
    m = score.size
    key = np.where(np.isnan(score), -np.inf, score)
    best_first = np.argsort(-key, kind="stable")
    rank = np.zeros(m, np.int64)
    scored = [i for i in best_first if np.isfinite(score[i])][:RANK_LABELS]
    rank[scored] = np.arange(1, len(scored) + 1)
    view = initial_view(np.concatenate([pts, corners.reshape(-1, 3)]))
    return _Scene(pts, cols, corners, score_colors(score), score, rank, best_first[::-1].copy(), view)


def _format_score(v: float) -> str:
    return f"{v:.3g}"


# ---------------------------------------------------------------------------------------------
# Atomic writes
# ---------------------------------------------------------------------------------------------

def _write_bytes_atomic(path, data: bytes, suffix: str = "") -> None:
    """Write ``data`` to ``path``, complete or not at all (:func:`gpd.io.atomic.write_atomic`)."""
    write_atomic(path, lambda f: f.write(data))


# ---------------------------------------------------------------------------------------------
# HTML
# ---------------------------------------------------------------------------------------------

def write_html(path, points, grasps, hand, *, point_colors=None, title: str = "gpd grasps",
               max_points: int = 40000, rng: np.random.Generator | None = None) -> None:
    """Write one self-contained HTML file with an interactive 3-D view of a cloud and grasps.

    Args:
        path: the .html file to write (atomically: temporary file beside it, then rename).
        points: (N, 3) metres, cloud frame (or a :class:`gpd.types.Cloud`); non-finite rows dropped.
        grasps: :class:`gpd.types.Grasps` in the same frame (or None): drawn as gripper wireframes
            coloured by score, the top :data:`RANK_LABELS` labelled with their rank.
        hand: :class:`gpd.types.HandGeometry` giving the boxes drawn for each hand.
        point_colors: (N, 3) RGB, uint8 or floats in [0, 1]; None colours by height (z).
        title: shown in the page title and the top-left corner.
        max_points: above this many points, draw a subsample of this size, chosen with ``rng``
            (default ``np.random.default_rng(0)``, so the same input gives the same file).

    The page draws synchronously on load (a headless screenshot right after load shows the
    scene); drag rotates, shift-drag or right-drag pans, the wheel zooms, and the "reset view"
    button, a double click or the R key return to the initial view. Coordinates are embedded as
    JSON integers of 0.1 mm. The file refers to nothing outside itself.

    Raises:
        GpdInputError: the directory does not exist or the file cannot be written.
    """
    path = check_destination(path)
    sc = _prepare_scene(points, grasps, hand, point_colors, max_points, rng)
    rs = score_range(sc.score)
    data = {
        "title": str(title),
        "unit": _UNIT,
        "background": _hex(BACKGROUND),
        "view": sc.view.to_json(),
        "points": np.rint(sc.points / _UNIT).astype(np.int64).ravel().tolist(),
        "colors": base64.b64encode(np.ascontiguousarray(sc.point_colors).tobytes()).decode("ascii"),
        "grasps": {
            "corners": np.rint(sc.corners[sc.draw_order] / _UNIT).astype(np.int64).ravel().tolist(),
            "edges": GRIPPER_EDGES.ravel().tolist(),
            "colors": [_hex(c) for c in sc.grasp_colors[sc.draw_order]],
            "score": [None if not np.isfinite(s) else round(float(s), 4) for s in sc.score[sc.draw_order]],
            "rank": sc.rank[sc.draw_order].tolist(),
        },
        "legend": {
            "min": None if rs is None else _format_score(rs[0]),
            "max": None if rs is None else _format_score(rs[1]),
            "stops": [[t, _hex(c)] for t, c in SCORE_STOPS],
            "nan": bool(np.isnan(sc.score).any()),
            "nan_color": _hex(NAN_COLOR),
            "x": _LEGEND_X, "bottom": _LEGEND_BOTTOM, "w": _LEGEND_W, "h": _LEGEND_H,
        },
    }
    blob = json.dumps(data, separators=(",", ":")).replace("</", "<\\/")
    page = (_HTML_TEMPLATE.replace("@TITLE@", html.escape(str(title)))
            .replace("@BG@", _hex(BACKGROUND)).replace("@DATA@", blob).replace("@JS@", _VIEWER_JS))
    _write_bytes_atomic(path, page.encode("utf-8"), ".html")


_HTML_TEMPLATE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>@TITLE@</title>
<style>
html, body { margin: 0; height: 100%; overflow: hidden; background: @BG@; color: #e6e6e6;
  font: 12px sans-serif; }
canvas { display: block; width: 100vw; height: 100vh; cursor: grab; touch-action: none; }
#ui { position: fixed; top: 8px; right: 8px; text-align: right; }
#ui button { font: 12px sans-serif; background: #2c3038; color: #e6e6e6; border: 1px solid #555;
  border-radius: 3px; padding: 3px 8px; cursor: pointer; }
#ui div { margin-top: 4px; opacity: 0.6; }
</style>
</head>
<body>
<canvas id="view"></canvas>
<div id="ui"><button id="reset" type="button">reset view</button>
<div>drag: rotate &middot; shift/right-drag: pan &middot; wheel: zoom &middot; R / double-click: reset</div></div>
<script id="gpd-data" type="application/json">@DATA@</script>
<script>
@JS@
</script>
</body>
</html>
"""

# The projection below is View.project: keep the two in step.
_VIEWER_JS = r"""
(function () {
  "use strict";
  var D = JSON.parse(document.getElementById("gpd-data").textContent);
  var U = D.unit, V0 = D.view, L = D.legend, G = D.grasps;
  var N = D.points.length / 3, pts = new Float64Array(D.points.length);
  for (var i = 0; i < pts.length; i++) pts[i] = D.points[i] * U;
  var raw = atob(D.colors), pstyle = new Array(N);
  for (i = 0; i < N; i++) {
    pstyle[i] = "rgb(" + raw.charCodeAt(3 * i) + "," + raw.charCodeAt(3 * i + 1) + "," +
      raw.charCodeAt(3 * i + 2) + ")";
  }
  var M = G.colors.length, K = 24, E = G.edges, NE = E.length / 2;
  var cor = new Float64Array(G.corners.length);
  for (i = 0; i < cor.length; i++) cor[i] = G.corners[i] * U;
  var canvas = document.getElementById("view"), ctx = canvas.getContext("2d");
  var W = 0, H = 0, st;
  function resetView() { st = {az: V0.az, el: V0.el, zoom: 1, panx: 0, pany: 0}; }
  function resize() {
    var dpr = window.devicePixelRatio || 1;
    W = window.innerWidth; H = window.innerHeight;
    canvas.width = Math.round(W * dpr); canvas.height = Math.round(H * dpr);
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  }
  function camera() {
    var ca = Math.cos(st.az), sa = Math.sin(st.az), ce = Math.cos(st.el), se = Math.sin(st.el);
    var s = V0.fill * Math.min(W / (2 * V0.hx), H / (2 * V0.hy)) * st.zoom;
    return {r: [-sa, ca, 0], u: [-se * ca, -se * sa, ce], b: [ce * ca, ce * sa, se], s: s,
            ox: W / 2 + st.panx, oy: H / 2 + st.pany, c: V0.center};
  }
  function project(cam, a, k, out, o) {
    var x = a[k] - cam.c[0], y = a[k + 1] - cam.c[1], z = a[k + 2] - cam.c[2];
    out[o] = cam.ox + cam.s * (cam.r[0] * x + cam.r[1] * y);
    out[o + 1] = cam.oy - cam.s * (cam.u[0] * x + cam.u[1] * y + cam.u[2] * z);
    out[o + 2] = cam.b[0] * x + cam.b[1] * y + cam.b[2] * z;
  }
  function legend() {
    var x = L.x, y1 = H - L.bottom, y0 = y1 - L.h;
    ctx.font = "12px sans-serif"; ctx.textBaseline = "middle"; ctx.fillStyle = "#e6e6e6";
    if (L.min !== null) {
      var g = ctx.createLinearGradient(0, y1, 0, y0);
      for (var i = 0; i < L.stops.length; i++) g.addColorStop(L.stops[i][0], L.stops[i][1]);
      ctx.fillStyle = g; ctx.fillRect(x, y0, L.w, L.h);
      ctx.fillStyle = "#e6e6e6";
      ctx.fillText("score", x, y0 - 12);
      ctx.fillText(L.max, x + L.w + 6, y0 + 4);
      ctx.fillText(L.min, x + L.w + 6, y1 - 4);
    }
    if (L.nan) {
      ctx.fillStyle = L.nan_color; ctx.fillRect(x, y1 + 8, L.w, 10);
      ctx.fillStyle = "#e6e6e6"; ctx.fillText("unscored", x + L.w + 6, y1 + 13);
    }
  }
  function draw() {
    ctx.fillStyle = D.background; ctx.fillRect(0, 0, W, H);
    var cam = camera(), n, i;
    var P = new Float64Array(3 * N), C = new Float64Array(3 * M * K);
    for (i = 0; i < N; i++) project(cam, pts, 3 * i, P, 3 * i);
    for (i = 0; i < M * K; i++) project(cam, cor, 3 * i, C, 3 * i);
    var total = N + M * NE, depth = new Float64Array(total), order = new Uint32Array(total);
    for (i = 0; i < N; i++) depth[i] = P[3 * i + 2];
    for (var m = 0; m < M; m++) {
      for (var e = 0; e < NE; e++) {
        n = N + m * NE + e;
        depth[n] = 0.5 * (C[3 * (m * K + E[2 * e]) + 2] + C[3 * (m * K + E[2 * e + 1]) + 2]);
      }
    }
    for (i = 0; i < total; i++) order[i] = i;
    order.sort(function (a, b) { return depth[a] - depth[b] || a - b; });
    ctx.lineWidth = 2; ctx.lineCap = "round";
    for (var j = 0; j < total; j++) {
      n = order[j];
      if (n < N) {
        ctx.fillStyle = pstyle[n];
        ctx.fillRect(Math.floor(P[3 * n]), Math.floor(P[3 * n + 1]), 2, 2);
      } else {
        var q = n - N, g = Math.floor(q / NE), ed = q - g * NE;
        var a = 3 * (g * K + E[2 * ed]), b = 3 * (g * K + E[2 * ed + 1]);
        ctx.strokeStyle = G.colors[g];
        ctx.beginPath(); ctx.moveTo(C[a], C[a + 1]); ctx.lineTo(C[b], C[b + 1]); ctx.stroke();
      }
    }
    ctx.font = "bold 13px sans-serif"; ctx.textAlign = "center"; ctx.textBaseline = "bottom";
    for (m = 0; m < M; m++) {
      if (!G.rank[m]) continue;
      var top = 0;
      for (i = 1; i < K; i++) if (C[3 * (m * K + i) + 1] < C[3 * (m * K + top) + 1]) top = i;
      var tx = C[3 * (m * K + top)], ty = C[3 * (m * K + top) + 1] - 4;
      ctx.lineWidth = 3; ctx.strokeStyle = D.background; ctx.strokeText(String(G.rank[m]), tx, ty);
      ctx.fillStyle = "#ffffff"; ctx.fillText(String(G.rank[m]), tx, ty);
    }
    ctx.textAlign = "left";
    legend();
    ctx.font = "13px sans-serif"; ctx.textBaseline = "top"; ctx.fillStyle = "#e6e6e6";
    ctx.fillText(D.title + "  (" + N + " points, " + M + " grasps)", 10, 10);
  }
  var drag = null;
  canvas.addEventListener("contextmenu", function (ev) { ev.preventDefault(); });
  canvas.addEventListener("pointerdown", function (ev) {
    drag = {x: ev.clientX, y: ev.clientY, pan: ev.shiftKey || ev.button === 2};
    canvas.setPointerCapture(ev.pointerId); canvas.style.cursor = "grabbing";
  });
  canvas.addEventListener("pointermove", function (ev) {
    if (!drag) return;
    var dx = ev.clientX - drag.x, dy = ev.clientY - drag.y;
    drag.x = ev.clientX; drag.y = ev.clientY;
    if (drag.pan) { st.panx += dx; st.pany += dy; } else {
      st.az -= dx * 0.01;
      st.el = Math.max(-Math.PI / 2 + 1e-3, Math.min(Math.PI / 2 - 1e-3, st.el + dy * 0.01));
    }
    draw();
  });
  function endDrag() { drag = null; canvas.style.cursor = "grab"; }
  canvas.addEventListener("pointerup", endDrag);
  canvas.addEventListener("pointercancel", endDrag);
  canvas.addEventListener("wheel", function (ev) {
    ev.preventDefault();
    st.zoom = Math.max(0.05, Math.min(200, st.zoom * Math.exp(-ev.deltaY * 0.0015)));
    draw();
  }, {passive: false});
  canvas.addEventListener("dblclick", function () { resetView(); draw(); });
  document.getElementById("reset").addEventListener("click", function () { resetView(); draw(); });
  window.addEventListener("keydown", function (ev) {
    if (ev.key === "r" || ev.key === "R") { resetView(); draw(); }
  });
  window.addEventListener("resize", function () { resize(); draw(); });
  resetView(); resize(); draw();
})();
"""


# ---------------------------------------------------------------------------------------------
# Static image
# ---------------------------------------------------------------------------------------------

# A 3x5 bitmap font for the PNG's numbers (rank labels, legend).
_GLYPHS = {
    "0": ("111", "101", "101", "101", "111"), "1": ("010", "110", "010", "010", "111"),
    "2": ("111", "001", "111", "100", "111"), "3": ("111", "001", "111", "001", "111"),
    "4": ("101", "101", "111", "001", "001"), "5": ("111", "100", "111", "001", "111"),
    "6": ("111", "100", "111", "101", "111"), "7": ("111", "001", "001", "001", "001"),
    "8": ("111", "101", "111", "101", "111"), "9": ("111", "101", "111", "001", "111"),
    ".": ("000", "000", "000", "000", "010"), "-": ("000", "000", "111", "000", "000"),
    "+": ("000", "010", "111", "010", "000"), "e": ("000", "111", "111", "100", "111"),
    " ": ("000", "000", "000", "000", "000"),
}


def _text(img: np.ndarray, s: str, x: int, y: int, color, scale: int = 2) -> None:
    """Draw ``s`` with its top-left corner at pixel (x, y); characters without a glyph are skipped."""
    h, w = img.shape[:2]
    for ch in s:
        rows = _GLYPHS.get(ch)
        if rows is None:
            continue
        for r, bits in enumerate(rows):
            for c, bit in enumerate(bits):
                if bit == "1":
                    y0, x0 = y + r * scale, x + c * scale
                    ys, xs = slice(max(y0, 0), min(y0 + scale, h)), slice(max(x0, 0), min(x0 + scale, w))
                    img[ys, xs] = color
        x += 4 * scale


def _text_width(s: str, scale: int = 2) -> int:
    return max(4 * scale * len(s) - scale, 0)


def _splat(img: np.ndarray, zbuf: np.ndarray, sx: np.ndarray, sy: np.ndarray, depth: np.ndarray,
           colors: np.ndarray) -> None:
    """Z-buffered 2x2 splats at continuous pixel positions; the nearest fragment wins per pixel."""
    h, w = zbuf.shape
    px = np.floor(sx).astype(np.int64)
    py = np.floor(sy).astype(np.int64)
    fx = np.concatenate([px, px + 1, px, px + 1])
    fy = np.concatenate([py, py, py + 1, py + 1])
    fz = np.tile(depth, 4)
    fc = np.tile(colors, (4, 1))
    inside = (fx >= 0) & (fx < w) & (fy >= 0) & (fy < h)
    fx, fy, fz, fc = fx[inside], fy[inside], fz[inside], fc[inside]
    if fx.size == 0:
        return
    pid = fy * w + fx
    order = np.lexsort((fz, pid))  # by pixel, then by depth ascending: the nearest is last
    pid, fz, fc = pid[order], fz[order], fc[order]
    last = np.ones(pid.size, bool)
    last[:-1] = pid[1:] != pid[:-1]
    pid, fz, fc = pid[last], fz[last], fc[last]
    flat_z, flat_img = zbuf.reshape(-1), img.reshape(-1, 3)
    nearer = fz > flat_z[pid]
    flat_z[pid[nearer]] = fz[nearer]
    flat_img[pid[nearer]] = fc[nearer]


def render_image(points, grasps, hand, *, width: int = 960, height: int = 720, point_colors=None,
                 max_points: int = 40000, rng: np.random.Generator | None = None) -> np.ndarray:
    """The static picture of :func:`write_png` as an array (height, width, 3) uint8 RGB.

    Same arguments as :func:`write_html` (points (N, 3) metres, cloud frame) plus the picture size
    in pixels. Points are 2x2 z-buffered splats; each hand's box edges are sampled every pixel and
    splatted 2x2 into the same z-buffer; rank numbers and the score legend are drawn on top.
    """
    width, height = int(width), int(height)
    if width < 1 or height < 1:
        raise GpdInputError(f"picture size {width}x{height} is not positive")
    sc = _prepare_scene(points, grasps, hand, point_colors, max_points, rng)
    img = np.empty((height, width, 3), np.uint8)
    img[:] = BACKGROUND
    zbuf = np.full((height, width), -np.inf)
    view = sc.view
    if sc.points.shape[0]:
        p = view.project(sc.points, width, height)
        _splat(img, zbuf, p[:, 0], p[:, 1], p[:, 2], sc.point_colors)
    m = sc.corners.shape[0]
    if m:
        c = view.project(sc.corners, width, height)             # (M, 24, 3)
        a, b = c[:, GRIPPER_EDGES[:, 0]], c[:, GRIPPER_EDGES[:, 1]]  # (M, 36, 3)
        a, b = a.reshape(-1, 3), b.reshape(-1, 3)
        seg_color = np.repeat(sc.grasp_colors, len(GRIPPER_EDGES), axis=0)
        length = np.hypot(b[:, 0] - a[:, 0], b[:, 1] - a[:, 1])
        n = np.minimum(np.ceil(length).astype(np.int64) + 1, 4 * (width + height))
        seg = np.repeat(np.arange(a.shape[0]), n)
        start = np.cumsum(n) - n
        t = (np.arange(seg.size) - start[seg]) / np.maximum(n[seg] - 1, 1)
        q = a[seg] + t[:, None] * (b[seg] - a[seg])
        # Hands are drawn after the points with a tiny depth bias so their outline wins ties.
        _splat(img, zbuf, q[:, 0], q[:, 1], q[:, 2] + 1e-6, seg_color[seg])
        white, shadow = (255, 255, 255), BACKGROUND
        for g in np.flatnonzero(sc.rank):
            top = int(np.argmin(c[g, :, 1]))
            label = str(int(sc.rank[g]))
            x = int(round(c[g, top, 0])) - _text_width(label) // 2
            y = int(round(c[g, top, 1])) - 4 - 10
            _text(img, label, x + 1, y + 1, shadow)
            _text(img, label, x, y, white)
    _draw_legend(img, sc)
    return img


def _draw_legend(img: np.ndarray, sc: _Scene) -> None:
    h = img.shape[0]
    x, y1 = _LEGEND_X, h - _LEGEND_BOTTOM
    y0 = y1 - _LEGEND_H
    rs = score_range(sc.score)
    if rs is not None and y0 >= 0:
        t = 1.0 - (np.arange(_LEGEND_H) + 0.5) / _LEGEND_H  # top row is the highest score
        img[y0:y1, x:x + _LEGEND_W] = _ramp(t, SCORE_STOPS)[:, None, :]
        _text(img, _format_score(rs[1]), x + _LEGEND_W + 6, y0, (230, 230, 230))
        _text(img, _format_score(rs[0]), x + _LEGEND_W + 6, y1 - 10, (230, 230, 230))
    if np.isnan(sc.score).any() and y1 + 18 <= h:
        img[y1 + 8:y1 + 18, x:x + _LEGEND_W] = NAN_COLOR


def write_png(path, points, grasps, hand, *, width: int = 960, height: int = 720, point_colors=None,
              max_points: int = 40000, rng: np.random.Generator | None = None) -> None:
    """Write a static PNG (``width`` x ``height`` pixels, 8-bit RGB) of the scene seen from the
    HTML viewer's initial viewpoint; see :func:`render_image` for the arguments (points (N, 3),
    metres, cloud frame). Written atomically; GpdInputError when the path cannot be written."""
    path = check_destination(path)
    img = render_image(points, grasps, hand, width=width, height=height, point_colors=point_colors,
                       max_points=max_points, rng=rng)
    _write_bytes_atomic(path, encode_png(img), ".png")


# ---------------------------------------------------------------------------------------------
# PNG codec
# ---------------------------------------------------------------------------------------------

__all__ = ["write_html", "write_png", "render_image", "read_png", "encode_png", "decode_png",
           "View", "initial_view", "gripper_corners", "score_colors", "height_colors", "score_range",
           "GRIPPER_EDGES"]


# Line colours of the plots, in curve order.
_PALETTE = [(90, 170, 255), (255, 170, 60), (80, 210, 120), (235, 80, 110), (190, 130, 255),
            (240, 230, 90), (120, 220, 220), (200, 200, 200)]


# Letters for the legend and axis label (3x5, like the digits of _GLYPHS); other characters
# go to _text, which skips those it lacks.
_LETTERS = {
    "A": ("010", "101", "111", "101", "101"), "B": ("110", "101", "110", "101", "110"),
    "C": ("011", "100", "100", "100", "011"), "D": ("110", "101", "101", "101", "110"),
    "E": ("111", "100", "110", "100", "111"), "F": ("111", "100", "110", "100", "100"),
    "G": ("011", "100", "101", "101", "011"), "H": ("101", "101", "111", "101", "101"),
    "I": ("111", "010", "010", "010", "111"), "J": ("001", "001", "001", "101", "010"),
    "K": ("101", "101", "110", "101", "101"), "L": ("100", "100", "100", "100", "111"),
    "M": ("101", "111", "111", "101", "101"), "N": ("110", "101", "101", "101", "101"),
    "O": ("010", "101", "101", "101", "010"), "P": ("110", "101", "110", "100", "100"),
    "Q": ("010", "101", "101", "110", "011"), "R": ("110", "101", "110", "101", "101"),
    "S": ("011", "100", "010", "001", "110"), "T": ("111", "010", "010", "010", "010"),
    "U": ("101", "101", "101", "101", "111"), "V": ("101", "101", "101", "101", "010"),
    "W": ("101", "101", "111", "111", "101"), "X": ("101", "101", "010", "101", "101"),
    "Y": ("101", "101", "010", "010", "010"), "Z": ("111", "001", "010", "100", "111"),
    "%": ("101", "001", "010", "100", "101"), "/": ("001", "001", "010", "100", "100"),
    "(": ("010", "100", "100", "100", "010"), ")": ("010", "001", "001", "001", "010"),
    ":": ("000", "010", "000", "010", "000"), "_": ("000", "000", "000", "000", "111"),
    "=": ("000", "111", "000", "111", "000"),
}


def _label(img, s, x, y, color, scale=2):
    """Draw ``s`` in capitals (3x5 letters, digits from _GLYPHS) with its top-left at (x, y)."""
    hh, ww = img.shape[:2]
    for ch in s.upper() if any(c.isalpha() for c in s) else s:
        rows = _LETTERS.get(ch)
        if rows is None:
            _text(img, ch, x, y, color, scale)
        else:
            for r, bits in enumerate(rows):
                for c, bit in enumerate(bits):
                    if bit == "1":
                        y0, x0 = y + r * scale, x + c * scale
                        img[max(y0, 0):min(y0 + scale, hh), max(x0, 0):min(x0 + scale, ww)] = color
        x += 4 * scale


def write_curves_png(path, curves, *, width: int = 720, height: int = 400, title: str | None = None,
                     x_label: str = "epoch") -> None:
    """Write a line plot of per-epoch curves as an 8-bit RGB PNG (``width`` x ``height``),
    atomically; GpdInputError when the path cannot be written.

    curves: mapping of name -> sequence of values, the i-th value at x = i + 1 (epoch numbers);
    None or non-finite values are gaps. All curves share one y axis, from min(0, lowest value)
    to max(1, highest value) rounded out to tick steps, so losses and rates in [0, 1] fit. The
    legend below the plot names each curve in its colour (letters are drawn in capitals).
    """
    if not isinstance(width, int) or not isinstance(height, int) or width < 160 or height < 120:
        raise ValueError(f"write_curves_png: needs at least 160 x 120 pixels, got {width} x {height}")
    items = []
    for name, values in dict(curves).items():
        v = np.array([np.nan if x is None else float(x) for x in np.asarray(values, dtype=object).reshape(-1)],
                     dtype=np.float64)
        items.append((str(name), v))
    path = check_destination(path)

    label = _label
    palette = _PALETTE
    fg, grid_color, axis_color = (225, 225, 225), (48, 52, 60), (150, 150, 150)
    img = np.empty((height, width, 3), np.uint8)
    img[:] = BACKGROUND

    # Legend rows at the bottom (wrapped to the width), then the x axis label and ticks above.
    entries, rows_, line, used = [], [], [], 0
    for k, (name, _) in enumerate(items):
        w = 14 + _text_width(name) + 18
        if line and used + w > width - 24:
            rows_.append(line)
            line, used = [], 0
        line.append((k, name))
        used += w
    if line:
        rows_.append(line)
    legend_h = 16 * len(rows_)
    left, right = 56, width - 16
    top = 14 + (16 if title else 0)
    bottom = height - 12 - legend_h - 34
    if bottom - top < 40:
        raise ValueError(f"write_curves_png: {height} px is too low for {len(items)} curves")

    finite = np.concatenate([v[np.isfinite(v)] for _, v in items]) if items else np.zeros(0)
    lo = min(0.0, float(finite.min())) if finite.size else 0.0
    hi = max(1.0, float(finite.max())) if finite.size else 1.0
    raw = (hi - lo) / 5
    mag = 10.0 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1, 2, 2.5, 5, 10) if m * mag >= raw - 1e-12)
    lo, hi = math.floor(lo / step + 1e-9) * step, math.ceil(hi / step - 1e-9) * step
    n_x = max([len(v) for _, v in items] + [1])

    def px(i):  # 0-based epoch index -> column
        return (left + right) / 2 if n_x == 1 else left + 8 + (right - left - 16) * i / (n_x - 1)

    def py(v):
        return bottom - (bottom - top) * (v - lo) / (hi - lo)

    # grid, y ticks and labels
    t = lo
    while t <= hi + step / 2:
        y = int(round(py(t)))
        img[y, left:right + 1] = grid_color
        s = f"{t:.10g}" if abs(t) > 1e-12 else "0"
        s = s if len(s) <= 6 else f"{t:.3g}"
        _text(img, s, left - 6 - _text_width(s), y - 5, fg)
        t += step
    # x ticks: every k-th epoch so that the labels do not touch
    every = 1
    while n_x > 1 and (right - left - 16) / (n_x - 1) * every < _text_width(str(n_x)) + 10:
        every += 1
    for i in range(0, n_x, every):
        x = int(round(px(i)))
        img[bottom:bottom + 5, x] = axis_color
        s = str(i + 1)
        _text(img, s, x - _text_width(s) // 2, bottom + 8, fg)
    img[top:bottom + 1, left] = axis_color
    img[bottom, left:right + 1] = axis_color
    label(img, x_label, (left + right) // 2 - _text_width(x_label) // 2, bottom + 22, fg)
    if title:
        label(img, title, left, 6, fg)

    # curves: 2 px lines between consecutive finite values, 5 px square markers on every value
    for k, (name, v) in enumerate(items):
        color = palette[k % len(palette)]
        pts = [(px(i), py(val)) for i, val in enumerate(v)]
        for i in range(len(v) - 1):
            if not (np.isfinite(v[i]) and np.isfinite(v[i + 1])):
                continue
            (x0, y0), (x1, y1) = pts[i], pts[i + 1]
            n = int(max(abs(x1 - x0), abs(y1 - y0)) * 2) + 2
            xs = np.rint(np.linspace(x0, x1, n)).astype(int)
            ys = np.rint(np.linspace(y0, y1, n)).astype(int)
            for dy in (0, 1):
                for dx in (0, 1):
                    img[np.clip(ys + dy, 0, height - 1), np.clip(xs + dx, 0, width - 1)] = color
        for i, val in enumerate(v):
            if np.isfinite(val):
                x, y = int(round(pts[i][0])), int(round(pts[i][1]))
                img[max(y - 2, 0):min(y + 3, height), max(x - 2, 0):min(x + 3, width)] = color

    # legend
    y = height - 10 - legend_h + 2
    for line in rows_:
        x = 12
        for k, name in line:
            img[y + 1:y + 9, x:x + 10] = palette[k % len(palette)]
            label(img, name, x + 14, y, fg)
            x += 14 + _text_width(name) + 18
        y += 16
    _write_bytes_atomic(path, encode_png(img), ".png")


def _stamp(img: np.ndarray, x: np.ndarray, y: np.ndarray, color, radius: int = 1) -> None:
    """Paint the pixels within ``radius`` (square) of points (x, y) (float pixel coordinates)."""
    h, w = img.shape[:2]
    xi, yi = np.round(x).astype(np.int64), np.round(y).astype(np.int64)
    for dy in range(-radius, radius + 1):
        for dx in range(-radius, radius + 1):
            u, v = xi + dx, yi + dy
            ok = (u >= 0) & (u < w) & (v >= 0) & (v < h)
            img[v[ok], u[ok]] = color


def draw_circles(rgb: np.ndarray, circles: np.ndarray, scores: np.ndarray | None = None) -> np.ndarray:
    """A copy of ``rgb`` (H, W, 3) uint8 with GraspCNN circles (N, 4) ``[x, y, d, theta]``
    (pixels, radians; :mod:`gpd.graspcnn.circles`) drawn on it: each circle's outline and its
    oriented diameter (the closing direction) with the two jaw ends marked; the best (first) in
    green, the rest from yellow to red by rank, its score written beside it when given."""
    img = np.array(rgb, dtype=np.uint8, copy=True)
    circles = np.asarray(circles, dtype=np.float64).reshape(-1, 4)
    for i, (x, y, d, th) in enumerate(circles[::-1]):
        rank = len(circles) - 1 - i
        color = (40, 220, 60) if rank == 0 else tuple(int(c) for c in _ramp(
            np.array([rank / max(len(circles) - 1, 1)]), ((0.0, (255, 230, 40)), (1.0, (230, 40, 40))))[0])
        r = max(d / 2, 1.0)
        t = np.linspace(0, 2 * np.pi, max(int(8 * r), 32), endpoint=False)
        _stamp(img, x + r * np.cos(t), y + r * np.sin(t), color)
        s = np.linspace(-r, r, max(int(4 * r), 8))
        ux, uy = np.cos(th), -np.sin(th)
        _stamp(img, x + s * ux, y + s * uy, color)
        _stamp(img, np.array([x - r * ux, x + r * ux]), np.array([y - r * uy, y + r * uy]), color, radius=3)
        if scores is not None:
            _text(img, f"{float(np.asarray(scores)[rank]):.2f}", int(x + r * 0.75) + 4, int(y - r * 0.75) - 4, color, 1)
    return img


def write_image_png(path, rgb: np.ndarray) -> None:
    """Write an (H, W, 3) uint8 image as PNG, atomically."""
    _write_bytes_atomic(path, encode_png(np.asarray(rgb, dtype=np.uint8)), ".png")


def write_pr_png(path, curves, *, width: int = 560, height: int = 520, title: str | None = None,
                 marks=None) -> None:
    """Write precision-recall curves as an 8-bit RGB PNG, atomically: recall on x and precision
    on y, both [0, 1] with ticks every 0.2, dotted at precision 0.99.

    curves: mapping name -> (recall (T,), precision (T,)) in threshold order; each is drawn as the
    step function it is. marks: optional mapping name -> (recall, precision) of a point to ring
    (e.g. the recall at 99% precision). The legend below names each curve in its colour.
    """
    path = check_destination(path)
    items = [(str(k), np.asarray(v[0], float), np.asarray(v[1], float)) for k, v in dict(curves).items()]
    fg, grid_color, axis_color = (225, 225, 225), (48, 52, 60), (150, 150, 150)
    img = np.empty((height, width, 3), np.uint8)
    img[:] = BACKGROUND
    legend_h = 16 * len(items)
    left, right, top = 56, width - 20, 14 + (16 if title else 0)
    bottom = height - 12 - legend_h - 34
    if bottom - top < 60 or right - left < 60:
        raise ValueError(f"write_pr_png: {width} x {height} px is too small for {len(items)} curves")

    def px(r):
        return left + (right - left) * np.asarray(r, float)

    def py(p):
        return bottom - (bottom - top) * np.asarray(p, float)

    for t in np.linspace(0, 1, 6):
        y, x = int(round(float(py(t)))), int(round(float(px(t))))
        img[y, left:right + 1] = grid_color
        img[top:bottom + 1, x] = grid_color
        s = f"{t:.1f}"
        _text(img, s, left - 6 - _text_width(s), y - 5, fg)
        _text(img, s, x - _text_width(s) // 2, bottom + 8, fg)
    y99 = int(round(float(py(0.99))))
    img[y99, left:right + 1:4] = axis_color
    img[top:bottom + 1, left] = axis_color
    img[bottom, left:right + 1] = axis_color
    _label(img, "recall", (left + right) // 2 - 24, bottom + 22, fg)
    _label(img, "precision", 4, top - 12 if top > 14 else 2, fg)
    if title:
        _label(img, title, left + 80, 6, fg)
    for k, (name, r, p) in enumerate(items):
        color = _PALETTE[k % len(_PALETTE)]
        if len(r) == 0:
            continue
        # steps: from (0, p0) along each threshold's recall, precision
        xs = np.r_[0.0, np.repeat(r, 2)[:-1]] if len(r) > 1 else np.r_[0.0, r]
        ys = np.repeat(p, 2) if len(r) > 1 else np.r_[p, p]
        for (x0, y0), (x1, y1) in zip(zip(px(xs[:-1]), py(ys[:-1])), zip(px(xs[1:]), py(ys[1:]))):
            n = int(max(abs(x1 - x0), abs(y1 - y0)) * 2) + 2
            _stamp(img, np.linspace(x0, x1, n), np.linspace(y0, y1, n), color, radius=1)
        if marks and name in marks:
            mr, mp = marks[name]
            t = np.linspace(0, 2 * np.pi, 40)
            _stamp(img, px(mr) + 6 * np.cos(t), py(mp) + 6 * np.sin(t), color, radius=0)
    y = height - 10 - legend_h + 2
    for k, (name, _, _) in enumerate(items):
        color = _PALETTE[k % len(_PALETTE)]
        img[y + 3:y + 8, left:left + 10] = color
        _label(img, name, left + 16, y + 1, color)
        y += 16
    _write_bytes_atomic(path, encode_png(img), ".png")
