"""gpd.viz: the self-contained HTML viewer (screenshotted with headless Chromium), the numpy PNG
renderer and the PNG codec."""
import json
import os
import re
import shutil
import struct
import subprocess
import sys
import time
import zlib
from pathlib import Path

import numpy as np
import pytest

from gpd import viz
from gpd.errors import GpdInputError
from gpd.synthetic import demo_scene
from gpd.types import Grasps, HandGeometry

SCORES = [0.1, 0.5, 0.9, np.nan]
# Hands approaching straight down (approach -z, closing along x) above the box, the sphere, the
# cylinder, and one unscored hand in front of the objects.
POSITIONS = [(-0.12, 0.02, 0.20), (0.12, -0.02, 0.16), (0.0, 0.06, 0.22), (-0.06, -0.15, 0.12)]
TOP, LOW, UNSCORED = 2, 0, 3
GREEN = np.array(viz.SCORE_STOPS[-1][1])
RED = np.array(viz.SCORE_STOPS[0][1])
GREY = np.array(viz.NAN_COLOR)
BG = np.array(viz.BACKGROUND)
HAND = HandGeometry()


@pytest.fixture(scope="module")
def scene():
    cloud, _ = demo_scene(np.random.default_rng(0))
    T = np.tile(np.eye(4), (len(SCORES), 1, 1))
    T[:, :3, :3] = np.stack([[0, 0, -1], [1, 0, 0], [0, -1, 0]], axis=1)  # columns approach, binormal, axis
    T[:, :3, 3] = POSITIONS
    grasps = Grasps(T, np.full(len(SCORES), 0.05), SCORES, np.array(POSITIONS), np.full(len(SCORES), -1))
    return cloud.points, grasps


def near(img, color, tol=40):
    """(H, W) bool: pixels within ``tol`` of ``color`` in every channel."""
    return np.all(np.abs(img.astype(int) - np.asarray(color, int)) <= tol, axis=-1)


def hand_box(view, grasps, m, width, height, margin=4):
    """Pixel bounding rectangle (x0, x1, y0, y1) of hand m's projected wireframe."""
    c = view.project(viz.gripper_corners(grasps.T_cloud_hand[m:m + 1], HAND)[0], width, height)
    return (int(c[:, 0].min()) - margin, int(c[:, 0].max()) + margin + 2,
            int(c[:, 1].min()) - margin, int(c[:, 1].max()) + margin + 2)


def mask_of(box, shape):
    x0, x1, y0, y1 = box
    out = np.zeros(shape[:2], bool)
    out[max(y0, 0):y1, max(x0, 0):x1] = True
    return out


def full_view(points, grasps):
    """The initial view when nothing is subsampled (max_points >= N)."""
    corners = viz.gripper_corners(grasps.T_cloud_hand, HAND).reshape(-1, 3)
    return viz.initial_view(np.concatenate([points, corners]))


def embedded_data(html_text):
    m = re.search(r'<script id="gpd-data" type="application/json">(.*?)</script>', html_text, re.S)
    assert m, "no embedded data block"
    return json.loads(m.group(1))


def check_picture(img, view, grasps, width, height):
    """Properties both pictures must have; returns (non-background fraction, green centroid)."""
    assert img.shape == (height, width, 3)
    non_bg = ~near(img, BG, tol=12)
    frac = float(non_bg.mean())
    assert frac > 0.15, f"only {frac:.3f} of the pixels differ from the background"
    top = mask_of(hand_box(view, grasps, TOP, width, height), img.shape)
    low = mask_of(hand_box(view, grasps, LOW, width, height), img.shape)
    unscored = mask_of(hand_box(view, grasps, UNSCORED, width, height), img.shape)
    green = near(img, GREEN)
    assert green[top].sum() > 150, f"{green[top].sum()} top-score pixels where the best hand projects"
    assert near(img, RED)[low].sum() > 150
    assert near(img, GREY, tol=20)[unscored].sum() > 100
    # Green only where the best hand (or the legend's high end, bottom-left) is: points are not green.
    legend = np.zeros(img.shape[:2], bool)
    legend[height - viz._LEGEND_BOTTOM - viz._LEGEND_H - 20:, :120] = True
    stray = int(green[~top & ~legend].sum())
    assert stray < 20, f"{stray} top-score-coloured pixels away from the best hand"
    ys, xs = np.nonzero(green & top)
    return frac, (xs.mean(), ys.mean())


def test_html_is_self_contained_and_embeds_compact_data(scene, tmp_path):
    points, grasps = scene
    path = tmp_path / "g.html"
    viz.write_html(path, points, grasps, HAND, max_points=5000, title="demo </script> & co")
    text = path.read_text(encoding="utf-8")
    for bad in ("http://", "https://", "<script src", "<link", "src=", "@import", "url("):
        assert bad not in text, f"HTML refers to something outside itself: {bad!r}"
    assert "<canvas" in text and "reset view" in text
    data = embedded_data(text)
    assert data["title"] == "demo </script> & co"
    pts = np.array(data["points"]).reshape(-1, 3)
    assert pts.shape == (5000, 3) and all(isinstance(v, int) for v in data["points"][:30])
    # Each embedded point is a cloud point rounded to 0.1 mm, and the subsample has no repeats.
    assert len({tuple(p) for p in pts}) == 5000
    lookup = {tuple(p) for p in np.rint(points / 1e-4).astype(int)}
    assert all(tuple(p) in lookup for p in pts)
    ranks = dict(zip(data["grasps"]["score"], data["grasps"]["rank"]))
    assert ranks == {0.1: 3, 0.5: 2, 0.9: 1, None: 0}
    assert (data["legend"]["min"], data["legend"]["max"], data["legend"]["nan"]) == ("0.1", "0.9", True)
    # Deterministic: the same input gives the same bytes; another generator another subsample.
    viz.write_html(tmp_path / "again.html", points, grasps, HAND, max_points=5000, title="demo </script> & co")
    assert (tmp_path / "again.html").read_bytes() == path.read_bytes()
    viz.write_html(tmp_path / "other.html", points, grasps, HAND, max_points=5000,
                   rng=np.random.default_rng(7), title="demo </script> & co")
    assert embedded_data((tmp_path / "other.html").read_text())["points"] != data["points"]


def test_html_screenshot_shows_points_and_grasps(scene, tmp_path):
    chromium = shutil.which("chromium")
    if chromium is None:
        pytest.fail("chromium is not installed: run .ci/setup (it installs the Debian package chromium)")
    points, grasps = scene
    page, shot = tmp_path / "scene.html", tmp_path / "shot.png"
    viz.write_html(page, points, grasps, HAND, max_points=len(points))
    start = time.monotonic()
    proc = subprocess.run(
        [chromium, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
         "--window-size=900,700", "--virtual-time-budget=3000", f"--user-data-dir={tmp_path / 'profile'}",
         f"--screenshot={shot}", page.resolve().as_uri()],
        capture_output=True, text=True, timeout=60)
    seconds = time.monotonic() - start
    assert proc.returncode == 0 and shot.exists(), f"chromium failed ({proc.returncode}): {proc.stderr[-2000:]}"
    img = viz.read_png(shot)
    view = full_view(points, grasps)
    frac, green_at = check_picture(img, view, grasps, 900, 700)
    # The static picture of the same size shows the best hand at the same place.
    ref = viz.render_image(points, grasps, HAND, width=900, height=700, max_points=len(points))
    ref_frac, ref_green_at = check_picture(ref, view, grasps, 900, 700)
    assert np.hypot(*np.subtract(green_at, ref_green_at)) < 4
    assert 0.6 < frac / ref_frac < 1.6
    print(f"chromium {seconds:.1f} s; screenshot non-background {frac:.3f} (PNG {ref_frac:.3f}); "
          f"best-hand centroid {green_at} vs {ref_green_at}")


def test_png_picture(scene, tmp_path):
    points, grasps = scene
    path = tmp_path / "scene.png"
    viz.write_png(path, points, grasps, HAND, max_points=len(points))
    img = viz.read_png(path)
    assert img.shape == (720, 960, 3)
    view = full_view(points, grasps)
    check_picture(img, view, grasps, 960, 720)
    # Every box corner of the hands lies on its wireframe: its pixel has the hand's exact colour.
    for m, color in [(TOP, GREEN), (LOW, RED), (UNSCORED, GREY)]:
        c = view.project(viz.gripper_corners(grasps.T_cloud_hand[m:m + 1], HAND)[0], 960, 720)
        px = img[np.floor(c[:, 1]).astype(int), np.floor(c[:, 0]).astype(int)]
        assert np.all(px == color), (m, px)
    # Given colours replace the height colouring.
    magenta = viz.render_image(points, grasps, HAND, width=320, height=240,
                               point_colors=np.tile([1.0, 0.0, 1.0], (len(points), 1)))
    assert near(magenta, (255, 0, 255), tol=0).mean() > 0.1
    assert near(img, (255, 0, 255), tol=30).sum() == 0


def test_png_codec_round_trip(tmp_path):
    rng = np.random.default_rng(3)
    img = rng.integers(0, 256, size=(37, 53, 3), dtype=np.uint8)
    img[:10] = img[0]  # some smooth rows too, so the adaptive choice varies
    for filter_type in (None, 0, 1, 2, 3, 4):
        out = viz.decode_png(viz.encode_png(img, filter_type))
        assert out.dtype == np.uint8 and np.array_equal(out, img), filter_type
    path = tmp_path / "r.png"
    path.write_bytes(viz.encode_png(img))
    assert np.array_equal(viz.read_png(path), img)
    # An RGBA file written independently (filter 0 rows): alpha is dropped.
    rgba = rng.integers(0, 256, size=(5, 7, 4), dtype=np.uint8)
    raw = b"".join(b"\x00" + row.tobytes() for row in rgba)

    def chunk(kind, payload):
        return struct.pack(">I", len(payload)) + kind + payload + struct.pack(">I", zlib.crc32(kind + payload))

    data = (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", 7, 5, 8, 6, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))
    assert np.array_equal(viz.decode_png(data), rgba[:, :, :3])
    with pytest.raises(GpdInputError, match="corrupt"):
        viz.decode_png(data[:40] + bytes([data[40] ^ 1]) + data[41:])
    with pytest.raises(GpdInputError, match="not a PNG"):
        viz.decode_png(b"GIF89a" + data[6:])


def test_unwritable_paths_raise_and_leave_nothing(scene, tmp_path):
    points, grasps = scene
    missing = tmp_path / "missing"
    for write, name in ((viz.write_html, "a.html"), (viz.write_png, "a.png")):
        with pytest.raises(GpdInputError, match="missing.*does not exist") as info:
            write(missing / name, points, grasps, HAND)
        assert "\n" not in str(info.value) and name in str(info.value)
        assert not missing.exists()
        with pytest.raises(GpdInputError, match="is a directory"):
            write(tmp_path, points, grasps, HAND)
    assert os.listdir(tmp_path) == []
    with pytest.raises(GpdInputError, match="nothing.png"):
        viz.read_png(tmp_path / "nothing.png")


def test_import_does_no_work_and_no_compute_module_imports_viz():
    code = ("import sys, gpd.viz; "
            "print([m for m in ('matplotlib', 'PIL', 'open3d', 'torch', 'trimesh') if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and out.stdout.strip() == "[]", out.stdout + out.stderr
    # Only the command line (cli.py, the subcommand modules commands.py, and train.py for `gpd
    # train`'s learning curves) may import the viewer, and only lazily (inside a function).
    package = Path(viz.__file__).parent
    pattern = r"^([ \t]*)(from\s+\S*viz\b|import\s+\S*viz\b|from\s+[.\w]+\s+import\s+.*\bviz\b)"
    for source in package.rglob("*.py"):
        if source.name == "viz.py":
            continue
        imports = re.findall(pattern, source.read_text(encoding="utf-8"), re.M)
        if source.name in ("cli.py", "__main__.py", "train.py", "commands.py"):
            assert all(indent for indent, _ in imports), f"{source} imports gpd.viz at import time"
        else:
            assert imports == [], f"compute module {source} imports gpd.viz"


def test_unscored_and_empty_inputs(tmp_path):
    pts = np.random.default_rng(0).normal(size=(200, 3)) * 0.1
    one = Grasps(np.eye(4)[None], [0.05], [np.nan], [[0.0, 0.0, 0.0]], [-1])
    img = viz.render_image(pts, one, HAND, width=200, height=150)
    assert near(img, GREY, tol=0).sum() > 50 and near(img, GREEN).sum() == 0
    viz.write_html(tmp_path / "nan.html", pts, one, HAND)
    legend = embedded_data((tmp_path / "nan.html").read_text())["legend"]
    assert legend["min"] is None and legend["nan"] is True
    blank = viz.render_image(np.zeros((0, 3)), None, HAND, width=64, height=48)
    assert np.all(blank == BG)
    viz.write_png(tmp_path / "blank.png", np.zeros((0, 3)), None, HAND, width=64, height=48)
    assert np.array_equal(viz.read_png(tmp_path / "blank.png"), blank)
