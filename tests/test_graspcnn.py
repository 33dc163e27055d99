"""GraspCNN: circles and rectangles, the metrics, the Cornell loader and augmentation, the network,
target coding, peaks, checkpoints and the commands."""
from __future__ import annotations

import glob
import json
import math
import os

import numpy as np
import pytest
import torch

from gpd.cli import main
from gpd.errors import GpdInputError
from gpd.graspcnn.checkpoint import load_circle_model, save_circle_model
from gpd.graspcnn.circles import (angle_difference, circle_correct, circle_iou, circles_to_rectangles,
                                  rectangle_correct, rectangle_iou, rectangle_jaw, rectangles_to_circles,
                                  top1_accuracy, wrap_angle)
from gpd.graspcnn.cornell import (CornellImage, augment, centre_crop, crop_affine, load_cornell, read_rectangles,
                                  split_images, warp_circles)
from gpd.graspcnn.network import (STRIDE, CircleDetector, GraspCNN, GraspCNNArgs, best_circle, circle_loss,
                                  decode_cells, encode_targets, peaks)
from gpd.io.png import encode_png

CORNELL = os.path.join(os.path.dirname(__file__), "..", "..", "shared", "data", "cornell")
TINY = GraspCNNArgs(widths=(4, 4, 8, 8, 16), fusion=(8, 8, 16), conv8=8)


def _random_circles(rng, n):
    return np.column_stack([rng.uniform(0, 400, n), rng.uniform(0, 400, n), rng.uniform(5, 150, n),
                            wrap_angle(rng.uniform(-4, 4, n))])


# -- circles and rectangles ------------------------------------------------------------------------

def test_circle_rectangle_round_trip():
    rng = np.random.default_rng(0)
    c = _random_circles(rng, 50)
    jaw = rng.uniform(3, 40, 50)
    r = circles_to_rectangles(c, jaw)
    back = rectangles_to_circles(r)
    assert np.allclose(back[:, :3], c[:, :3], atol=1e-9)
    assert np.allclose(angle_difference(back[:, 3], c[:, 3]).diagonal(), 0, atol=1e-9)
    assert np.allclose(rectangle_jaw(r), jaw)
    # rectangles -> circles -> rectangles: the same quadrilaterals (IoU 1), corners possibly relabelled
    r2 = circles_to_rectangles(back, rectangle_jaw(r))
    assert np.allclose(np.diag(rectangle_iou(r, r2)), 1.0)


def test_cornell_rectangle_conventions():
    # p0 -> p1 along the opening: a horizontal opening of 40 px, jaw 10 px, centred at (100, 50)
    r = np.array([[[80, 45], [120, 45], [120, 55], [80, 55]]], float)
    c = rectangles_to_circles(r)[0]
    assert np.allclose(c, [100, 50, 40, 0])
    # opening pointing up-right in the displayed image (y down) is +45 degrees
    r = np.array([[[0, 10], [10, 0], [11, 1], [1, 11]]], float)
    assert math.isclose(rectangles_to_circles(r)[0, 3], math.pi / 4)
    assert wrap_angle(math.pi / 2) == pytest.approx(-math.pi / 2)


def test_circle_iou_analytic():
    a = np.array([[0, 0, 2, 0.3]])
    assert circle_iou(a, a)[0, 0] == pytest.approx(1.0)
    assert circle_iou(a, [[5, 0, 2, 0]])[0, 0] == 0.0
    assert circle_iou(a, [[2, 0, 2, 0]])[0, 0] == 0.0  # tangent
    # one inside another: the ratio of the areas
    assert circle_iou([[0, 0, 10, 0]], [[1, 1, 4, 0]])[0, 0] == pytest.approx(2 ** 2 / 5 ** 2)
    # two unit circles 1 apart: lens = 2 acos(1/2) - (1/2) sqrt(3)
    lens = 2 * math.acos(0.5) - 0.5 * math.sqrt(3)
    assert circle_iou([[0, 0, 2, 0]], [[1, 0, 2, 0]])[0, 0] == pytest.approx(lens / (2 * math.pi - lens))
    # unequal radii (r1 = 2, r2 = 1, c = 2): the closed form
    r1, r2, c = 2.0, 1.0, 2.0
    A = (r1 ** 2 * math.acos((c ** 2 + r1 ** 2 - r2 ** 2) / (2 * c * r1))
         + r2 ** 2 * math.acos((c ** 2 + r2 ** 2 - r1 ** 2) / (2 * c * r2))
         - 0.5 * math.sqrt((-c + r1 + r2) * (c + r1 - r2) * (c - r1 + r2) * (c + r1 + r2)))
    got = circle_iou([[0, 0, 4, 0]], [[0, 2, 2, 0]])[0, 0]
    assert got == pytest.approx(A / (math.pi * (r1 ** 2 + r2 ** 2) - A))
    assert circle_iou(a, np.zeros((0, 4))).shape == (1, 0)


def test_circle_iou_matches_monte_carlo():
    rng = np.random.default_rng(3)
    a, b = np.array([[0.0, 0, 3, 0]]), np.array([[1.2, 0.7, 2.2, 0]])
    p = rng.uniform(-3, 3, (400_000, 2))
    ina = np.hypot(p[:, 0], p[:, 1]) <= 1.5
    inb = np.hypot(p[:, 0] - 1.2, p[:, 1] - 0.7) <= 1.1
    assert circle_iou(a, b)[0, 0] == pytest.approx((ina & inb).sum() / (ina | inb).sum(), abs=5e-3)


def test_rectangle_iou_analytic():
    sq = np.array([[0, 0], [2, 0], [2, 2], [0, 2]], float)
    assert rectangle_iou(sq, sq)[0, 0] == pytest.approx(1.0)
    assert rectangle_iou(sq, sq + [1, 0])[0, 0] == pytest.approx(2 / 6)
    assert rectangle_iou(sq, sq + [3, 0])[0, 0] == 0.0
    # a square and the same square turned 45 degrees about its centre: octagon over the union
    ctr = np.array([1.0, 1.0])
    rot = np.array([[math.cos(math.pi / 4), -math.sin(math.pi / 4)], [math.sin(math.pi / 4), math.cos(math.pi / 4)]])
    sq45 = (sq - ctr) @ rot.T + ctr
    octagon = 8 * (math.sqrt(2) - 1)  # area of the regular octagon inscribed: side 2, overlap 8(sqrt2-1)
    assert rectangle_iou(sq, sq45)[0, 0] == pytest.approx(octagon / (8 - octagon))
    assert rectangle_iou(sq[::-1], sq + [1, 0])[0, 0] == pytest.approx(2 / 6)  # vertex order does not matter


def test_angle_difference_is_modulo_pi():
    d = angle_difference([0.0, 0.0, math.radians(80)], [math.pi - 0.1, 0.1, math.radians(-80)])
    assert d[0, 0] == pytest.approx(0.1) and d[1, 1] == pytest.approx(0.1)
    assert d[2, 2] == pytest.approx(math.radians(20))


def test_metrics_on_hand_made_predictions():
    truth_c = np.array([[100, 100, 40, 0.0], [300, 200, 60, math.radians(60)]])
    truth_r = circles_to_rectangles(truth_c, 20)
    assert circle_correct(truth_c[0], truth_c)
    assert circle_correct([102, 101, 42, math.radians(25)], truth_c)       # 25 deg, IoU high
    assert not circle_correct([102, 101, 42, math.radians(31)], truth_c)   # angle too far
    assert not circle_correct([115, 100, 40, 0.0], truth_c)                # IoU below 0.5
    assert circle_correct([300, 200, 60, math.radians(60 - 179)], truth_c)  # theta modulo pi
    assert rectangle_correct(truth_r[1], truth_r)
    assert not rectangle_correct(circles_to_rectangles([[100, 100, 40, math.radians(45)]])[0], truth_r)
    assert not circle_correct(truth_c[0], np.zeros((0, 4)))
    preds = [truth_c[0], [115, 100, 40, 0.0], None]
    truths = [truth_r, truth_r, truth_r]
    assert top1_accuracy(preds, truths, "circle") == pytest.approx(1 / 3)
    # the 15 px shift: rectangle IoU of two 40 x 20 boxes 15 px apart along the opening is 25/55 > 0.25
    assert top1_accuracy(preds, truths, "rectangle") == pytest.approx(2 / 3)


# -- Cornell data ---------------------------------------------------------------------------------

def test_loader_reads_every_cornell_file():
    images = load_cornell(CORNELL)
    pngs = sorted(glob.glob(os.path.join(CORNELL, "pcd*r.png")))
    assert len(images) == len(pngs) == 100
    total, nan = 0, 0
    for path in sorted(glob.glob(os.path.join(CORNELL, "pcd*cpos.txt"))):
        lines = [ln for ln in open(path) if ln.strip()]
        total += len(lines) // 4
        nan += sum("nan" in "".join(lines[i:i + 4]).lower() for i in range(0, len(lines), 4))
    assert sum(len(im.positive) for im in images) == total - nan
    for im in images:
        assert im.rgb.shape == (480, 640, 3) and im.rgb.dtype == np.uint8
        assert len(im.positive) > 0 and np.all(np.isfinite(im.positive))
        c = im.circles
        assert np.all((c[:, 2] > 0) & (c[:, 2] < 200)) and np.all(np.abs(c[:, 3]) <= math.pi / 2)
    assert sum(len(im.negative) for im in images) > 0


def test_read_rectangles_errors(tmp_path):
    p = tmp_path / "x.txt"
    p.write_text("1 2\n3 4\n5 6\n")
    with pytest.raises(GpdInputError, match="x.txt.*multiple of 4"):
        read_rectangles(p)
    p.write_text("1 2\n3 4\n5 six\n7 8\n")
    with pytest.raises(GpdInputError, match="line 3"):
        read_rectangles(p)
    p.write_text("1 2\n3 4\n5 6\n7 8\nNaN NaN\n1 1\n2 2\n3 3\n")
    rects, skipped = read_rectangles(p)
    assert rects.shape == (1, 4, 2) and skipped == 1
    with pytest.raises(GpdInputError, match="not a directory"):
        load_cornell(tmp_path / "nothing")
    with pytest.raises(GpdInputError, match="no pcdXXXXr.png"):
        load_cornell(tmp_path)


def test_split_is_85_15_and_reproducible():
    tr, te = split_images(100, np.random.default_rng(5))
    assert len(te) == 15 and len(tr) == 85 and not set(tr) & set(te)
    tr2, te2 = split_images(100, np.random.default_rng(5))
    assert np.array_equal(te, te2)


def _dot_image(x, y):
    img = np.zeros((480, 640, 3), np.uint8)
    img[int(y) - 2:int(y) + 3, int(x) - 2:int(x) + 3] = 255
    return img


def test_augmentation_moves_circles_with_the_image():
    rng = np.random.default_rng(1)
    circle = np.array([[350.0, 260.0, 50.0, 0.3]])
    rect = circles_to_rectangles(circle)
    im = CornellImage("dot", _dot_image(350, 260), rect, np.zeros((0, 4, 2)))
    for _ in range(10):
        crop, c = augment(im, rng)
        assert crop.shape == (416, 416, 3)
        if not len(c):
            continue
        ys, xs = np.nonzero(crop[..., 0] > 128)
        assert np.hypot(xs.mean() - c[0, 0], ys.mean() - c[0, 1]) < 1.0
        assert c[0, 2] == pytest.approx(50.0)
    # the centre crop is a pure shift of (112, 32)
    crop, c = centre_crop(im)
    assert np.allclose(c[0, :2], [350 - 112, 260 - 32])
    assert np.array_equal(crop, im.rgb[32:448, 112:528])


def test_rotation_turns_theta():
    A = crop_affine((480, 640), rotation=math.radians(30))
    c = warp_circles(np.array([[319.5, 239.5, 40, math.radians(10)]]), A, math.radians(30))
    assert np.allclose(c[0, :2], [207.5, 207.5])
    assert c[0, 3] == pytest.approx(math.radians(40))
    # a point to the right of the centre turns counter-clockwise as displayed (upwards)
    q = A @ np.array([329.5, 239.5, 1.0])
    assert np.allclose(q, [207.5 + 10 * math.cos(math.radians(30)), 207.5 - 10 * math.sin(math.radians(30))])


# -- network, targets, inference ------------------------------------------------------------------

def test_network_maps_416_to_6x13x13():
    net = GraspCNN()
    out = net(torch.zeros(2, 3, 416, 416))
    assert out.shape == (2, 6, 13, 13)
    kinds = {type(m).__name__ for m in net.modules()} - {"GraspCNN", "Sequential"}
    assert kinds == {"Conv2d", "ReLU"}  # no batch norm, pooling or anything else
    assert {m.kernel_size for m in net.modules() if isinstance(m, torch.nn.Conv2d)} <= {(1, 1), (3, 3)}
    assert [m.out_channels for m in net.features if isinstance(m, torch.nn.Conv2d)][4] == 512
    assert GraspCNN(TINY)(torch.zeros(1, 3, 480, 640)).shape == (1, 6, 15, 20)


def test_targets_encode_and_decode_back():
    rng = np.random.default_rng(2)
    # one circle per cell, so every circle is kept
    cells = rng.choice(169, 30, replace=False)
    x = (cells % 13 + rng.uniform(0.01, 0.99, 30)) * STRIDE
    y = (cells // 13 + rng.uniform(0.01, 0.99, 30)) * STRIDE
    circles = np.column_stack([x, y, rng.uniform(5, 160, 30), wrap_angle(rng.uniform(-2, 2, 30))])
    target, mask = encode_targets([circles], (13, 13))
    assert mask.sum() == 30 and target[0, 0].sum() == 30
    decoded, prob = decode_cells(target[0])
    got = decoded[mask[0].reshape(-1)]
    want = circles[np.argsort(cells)]  # decode_cells is row-major, cell index = row * 13 + col
    assert np.allclose(got[:, :3], want[:, :3], atol=1e-3)
    assert np.allclose(np.diag(angle_difference(got[:, 3], want[:, 3])), 0, atol=1e-5)


def test_shared_cell_keeps_the_circle_nearest_its_centre():
    target, mask = encode_targets([np.array([[2.0, 2.0, 30, 0], [17.0, 15.0, 60, 0.5], [40, 40, 20, 0]])], (2, 2))
    assert mask[0].sum() == 2
    assert target[0, 3, 0, 0] * 160 == pytest.approx(60)


def test_peaks_threshold_and_top_k():
    out = np.zeros((6, 5, 5))
    out[0, 1, 1], out[0, 1, 2] = 0.9, 0.8   # 0.8 is next to 0.9: not a peak
    out[0, 4, 4] = 0.5
    out[0, 3, 0] = 0.3                       # a peak below the threshold
    out[3] = 0.25
    out[5] = 1.0
    c, p = peaks(out)
    assert np.allclose(p, [0.9, 0.5])
    assert np.allclose(c[0], [32 * 1, 32 * 1, 40, 0])
    c, p = peaks(out, top_k=1)
    assert len(p) == 1
    c, p = peaks(out, threshold=0.05)  # (at 0 every flat background cell would be a peak: >= neighbours)
    assert np.allclose(p, [0.9, 0.5, 0.3])
    best, pb = best_circle(out)
    assert pb == pytest.approx(0.9)


def test_loss_is_sum_squared_error():
    pred = torch.zeros(1, 6, 2, 2)
    target = torch.zeros(1, 6, 2, 2)
    target[0, :, 0, 0] = torch.tensor([1.0, 0.5, 0.5, 0.25, 0.0, 1.0])
    mask = torch.zeros(1, 2, 2, dtype=torch.bool)
    mask[0, 0, 0] = True
    assert float(circle_loss(pred, target, mask)) == pytest.approx(1 + 0.25 + 0.25 + 0.0625 + 1)
    pred[0, 0, 1, 1] = 1.0  # a false positive
    assert float(circle_loss(pred, target, mask, no_object_weight=0.5)) == pytest.approx(2.5625 + 0.5)


# -- checkpoints and commands ---------------------------------------------------------------------

def test_checkpoint_round_trip_and_errors(tmp_path):
    torch.manual_seed(0)
    net = GraspCNN(TINY)
    path = tmp_path / "c.pt"
    save_circle_model(path, net, training={"test_images": ["pcd0100"]})
    det = load_circle_model(path)
    assert det.model.args == TINY and det.summary["test_images"] == ["pcd0100"]
    img = np.random.default_rng(0).integers(0, 255, (96, 128, 3), dtype=np.uint8)
    assert np.allclose(det.outputs(img), CircleDetector(net).outputs(img))
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(GpdInputError, match="bad.pt"):
        load_circle_model(bad)
    with pytest.raises(GpdInputError, match="no such file"):
        load_circle_model(tmp_path / "missing.pt")
    torch.save({"format": "something-else"}, tmp_path / "other.pt")
    with pytest.raises(GpdInputError, match="not a GraspCNN circle model"):
        load_circle_model(tmp_path / "other.pt")


def _small_cornell(tmp_path, n=7):
    d = tmp_path / "cornell"
    d.mkdir()
    for name in sorted(os.listdir(CORNELL))[: 3 * n]:
        os.symlink(os.path.join(os.path.abspath(CORNELL), name), d / name)
    return d


def test_train_circles_and_circles_commands(tmp_path, capsys):
    d = _small_cornell(tmp_path)
    model = tmp_path / "m.pt"
    rc = main(["train-circles", str(d), "-o", str(model), "--epochs", "2", "--batch", "4", "--widths", "4", "4", "8",
               "8", "16", "--optimizer", "adam", "--lr", "1e-3", "--eval-every", "1", "--history",
               str(tmp_path / "h.json")])
    assert rc == 0 and model.exists()
    hist = json.loads((tmp_path / "h.json").read_text())["history"]
    assert [h["epoch"] for h in hist] == [1, 2] and "test_circle_accuracy" in hist[-1]
    det = load_circle_model(model)
    assert len(det.summary["test_images"]) == 1 and len(det.summary["train_images"]) == 6

    img = tmp_path / "img.png"
    img.write_bytes(encode_png(load_cornell(d)[0].rgb))
    out, png = tmp_path / "c.json", tmp_path / "c.png"
    rc = main(["circles", str(img), "--model", str(model), "-o", str(out), "--png", str(png), "--threshold", "0"])
    assert rc == 0
    data = json.loads(out.read_text())
    assert 1 <= len(data["circles"]) <= 20
    scores = [c["score"] for c in data["circles"]]
    assert scores == sorted(scores, reverse=True)
    from gpd.io.png import read_png
    assert read_png(png).shape == (480, 640, 3)

    # gpd bench circles: the held-out image the checkpoint records, evaluated as evaluate_circles does
    bench = tmp_path / "b.json"
    rc = main(["bench", "circles", "--model", str(model), "--cornell", str(d), "--repeats", "2", "--json", str(bench)])
    assert rc == 0
    res = json.loads(bench.read_text())
    assert res["n_images"] == 1 and [r["name"] for r in res["per_image"]] == det.summary["test_images"]
    assert res["circle_accuracy"] in (0.0, 1.0) and res["fps"]["median_fps"] > 0
    capsys.readouterr()


def test_circles_command_errors(tmp_path, capsys):
    rc = main(["circles", str(tmp_path / "none.png"), "--model", str(tmp_path / "none.pt")])
    err = capsys.readouterr().err
    assert rc == 2 and "none.pt" in err and len(err.strip().splitlines()) == 1
    net_path = tmp_path / "m.pt"
    save_circle_model(net_path, GraspCNN(TINY))
    rc = main(["circles", str(tmp_path / "none.png"), "--model", str(net_path), "-o", str(tmp_path / "o.json")])
    err = capsys.readouterr().err
    assert rc == 2 and "none.png" in err and not (tmp_path / "o.json").exists()
    rc = main(["circles", str(tmp_path / "none.png"), "--model", str(net_path), "-o", str(tmp_path / "no" / "o.json")])
    assert rc == 2 and "does not exist" in capsys.readouterr().err


CAPTURE = os.path.join(os.path.dirname(__file__), "..", "..", "shared", "data", "clouds", "6dof_graspnet", "blue_mug.npz")


def test_detect_seeded_by_circles(tmp_path, capsys):
    """`gpd detect CAPTURE --seed-image CAPTURE`: every candidate's sample point lies within the
    seed radius of a back-projected circle centre, and the JSON records the seeding."""
    from gpd.graspcnn.seeding import seed_points
    from gpd.io.clouds import load_depth_image

    torch.manual_seed(0)
    model = tmp_path / "c.pt"
    save_circle_model(model, GraspCNN(TINY))
    out = tmp_path / "g.json"
    rc = main(["detect", CAPTURE, "--scorer", "antipodal", "--samples", "60", "--seed-image", CAPTURE,
               "--circle-model", str(model), "--seed-threshold", "0", "--seed-radius", "0.03", "-o", str(out)])
    assert rc == 0, capsys.readouterr().err
    data = json.loads(out.read_text())
    seeding = data["seeding"]
    assert seeding["seeds"] >= 1 and seeding["radius"] == pytest.approx(0.03)
    circles = np.array([[c["x"], c["y"], c["d"], c["theta"]] for c in seeding["circle_list"]])
    depth, intr = load_depth_image(CAPTURE)
    seeds, _ = seed_points(circles, depth, intr)
    samples = np.array([g["sample"] for g in data["grasps"]]).reshape(-1, 3)
    assert len(samples) > 0
    d = np.linalg.norm(samples[:, None] - seeds[None], axis=2).min(axis=1)
    assert np.all(d <= 0.03 + 1e-6)
    capsys.readouterr()


def test_detect_seed_image_errors(tmp_path, capsys):
    torch.manual_seed(0)
    model = tmp_path / "c.pt"
    save_circle_model(model, GraspCNN(TINY))
    pcd = os.path.join(os.path.dirname(CAPTURE), "..", "gpd", "krylon.pcd")
    cases = [
        (["detect", pcd, "--seed-image", CAPTURE, "--circle-model", str(model)], "not a depth image"),
        (["detect", CAPTURE, "--seed-image", str(tmp_path / "no.png"), "--circle-model", str(model)], "no.png"),
        (["detect", CAPTURE, "--seed-radius", "0.02"], "only with --seed-image"),
        (["detect", CAPTURE, "--seed-image", CAPTURE, "--circle-model", str(tmp_path / "none.pt")], "none.pt"),
    ]
    for argv, msg in cases:
        rc = main(argv + ["-o", str(tmp_path / "o.json")])
        err = capsys.readouterr().err
        assert rc == 2 and msg in err and len(err.strip().splitlines()) == 1, (argv, err)
        assert not (tmp_path / "o.json").exists()
