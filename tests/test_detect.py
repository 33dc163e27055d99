"""`gpd detect` and `gpd.detect` end to end, with a small LeNet trained here on grasps labelled
on the meshes of random synthetic scenes (until the shipped model exists)."""
import functools
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from gpd.config import Config, ImageConfig, PreprocessConfig, SearchConfig, TablePlaneConfig
from gpd.synthetic import DEMO_WORKSPACE
from fixtures import run_gpd

CLOUDS = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "clouds"
TABLE_MUG = CLOUDS / "gpd" / "table_mug.pcd"
MUG_CAPTURE = CLOUDS / "6dof_graspnet" / "blue_mug.npz"


_gpd = functools.partial(run_gpd, timeout=300)


def _need(path):
    assert path.exists(), f"shared data missing: {path} (the tests read ../shared/data)"
    return str(path)


@pytest.fixture(scope="module")
def small_model(tmp_path_factory):
    """A 15-channel LeNet trained on 12 random scenes (about 3,400 balanced exemplars)."""
    from gpd.dataset.exemplars import synthetic_exemplars
    from gpd.train import TrainConfig, save_trained, train_lenet

    cfg = Config(preprocess=PreprocessConfig(workspace=DEMO_WORKSPACE), table_plane=TablePlaneConfig(enabled=True),
                 search=SearchConfig(num_samples=150))
    data = synthetic_exemplars(12, cfg, np.random.default_rng(100), max_per_class=150)
    assert 0.3 < data.labels.mean() < 0.7  # both classes present, balanced per view
    model, history = train_lenet(data.images, data.labels, cfg.image, cfg.hand, TrainConfig(epochs=3),
                                 rng=np.random.default_rng(0))
    assert history["val_accuracy"] > 0.8  # it learns: chance is about 0.5
    path = tmp_path_factory.mktemp("model") / "small.pt"
    save_trained(str(path), model, history, cfg.image, cfg.hand, counts={"exemplars": len(data.labels)})
    return path


def _table_config(tmp_path, **extra):
    data = {"table_plane": {"enabled": True}, **extra}
    path = tmp_path / f"detect{len(list(tmp_path.glob('detect*.yaml')))}.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


def _plane(points):
    from gpd.preprocess import fit_table_plane

    plane, _ = fit_table_plane(points, np.random.default_rng(0), TablePlaneConfig(), up_hint=np.zeros(3))
    return plane


def test_detect_table_mug_end_to_end(small_model, tmp_path):
    from gpd.io.clouds import load_cloud
    from gpd.viz import read_png

    cloud = _need(TABLE_MUG)
    args = ["detect", cloud, "--model", str(small_model), "--config", _table_config(tmp_path),
            "--samples", "300", "--seed", "5", "--top", "8"]
    r = _gpd(*args, "-o", "a.json", "--html", "view.html", "--png", "view.png", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "rank" in r.stdout and "score" in r.stdout
    a = json.loads((tmp_path / "a.json").read_text())
    g = a["grasps"]
    assert len(g) == 8
    scores = [x["score"] for x in g]
    assert scores == sorted(scores, reverse=True) and all(0.0 <= s <= 1.0 for s in scores)
    assert a["scorer"].startswith("model") and {"images", "score", "select"} <= set(a["timing_s"])
    # the grasps lie on the mug: their sample points stand clear of the table plane
    pts = load_cloud(cloud).points
    plane = _plane(pts)
    heights = np.array([np.dot(plane[:3], x["sample"]) + plane[3] for x in g])
    assert np.all(heights > 0.01), heights
    # and their closing regions hold points
    assert all(x["width"] > 0.003 for x in g)
    # same seed, same grasps, bit for bit
    r2 = _gpd(*args, "-o", "b.json", cwd=tmp_path)
    assert r2.returncode == 0, r2.stderr
    b = json.loads((tmp_path / "b.json").read_text())
    assert [x["pose"] for x in a["grasps"]] == [x["pose"] for x in b["grasps"]]
    assert [x["score"] for x in a["grasps"]] == [x["score"] for x in b["grasps"]]
    # scored also in the mirror: the same candidates, other scores, and the scorer says so
    r3 = _gpd(*args, "--reflect", "closing", "-o", "c.json", cwd=tmp_path)
    assert r3.returncode == 0, r3.stderr
    c = json.loads((tmp_path / "c.json").read_text())
    assert c["scorer"].endswith("averaged over reflections closing") and len(c["grasps"]) == 8
    assert [x["score"] for x in c["grasps"]] != scores
    html = (tmp_path / "view.html").read_text()
    assert "<canvas" in html and "https://" not in html
    png = read_png(tmp_path / "view.png")
    assert png.shape[2] == 3 and len(np.unique(png.reshape(-1, 3), axis=0)) > 50


def test_detect_on_a_depth_capture_finds_the_object(small_model, tmp_path):
    """A 6-DOF GraspNet RGB-D capture (depth in metres + intrinsics): every grasp lies on the
    segmented mug, not on the table around it."""
    from scipy.spatial import cKDTree

    path = _need(MUG_CAPTURE)
    obj = np.load(path)["smoothed_object_pc"]
    lo, hi = obj.min(axis=0) - 0.15, obj.max(axis=0) + 0.15
    ws = [f"{v:.3f}" for pair in zip(lo, hi) for v in pair]
    r = _gpd("detect", path, "--model", str(small_model), "--config", _table_config(tmp_path),
             "--workspace", *ws, "--samples", "300", "-o", "mug.json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    g = json.loads((tmp_path / "mug.json").read_text())["grasps"]
    assert len(g) == 10
    dist, _ = cKDTree(obj).query(np.array([x["sample"] for x in g]))
    assert np.all(dist < 0.01), dist


def test_python_api_chains_the_stages(small_model):
    """`gpd.detect` returns the grasp batch; calling each stage by hand gives the same grasps."""
    import gpd
    from gpd.encoding.images import encode_images
    from gpd.io.clouds import load_cloud
    from gpd.scoring.scorers import LeNetScorer
    from gpd.selection import select_grasps

    cloud = load_cloud(_need(TABLE_MUG))
    cfg = Config(table_plane=TablePlaneConfig(enabled=True), search=SearchConfig(num_samples=120))
    scorer = LeNetScorer.from_path(str(small_model))
    grasps = gpd.detect(cloud, cfg, scorer, rng=np.random.default_rng(1))
    assert isinstance(grasps, gpd.Grasps) and len(grasps) == cfg.selection.top_k
    cand = gpd.find_candidates(cloud, cfg, np.random.default_rng(1), label=False)
    images = encode_images(cand.grasps, cand.cloud, cfg.image)
    assert images.shape == (len(cand.grasps), 15, 60, 60)
    scored = scorer.score(cand.grasps, images)
    sel = select_grasps(scored, cand.cloud, cfg.hand, cfg.selection, cand.table_plane)
    assert np.array_equal(sel.grasps.T_cloud_hand, grasps.T_cloud_hand)
    assert np.array_equal(sel.grasps.score, grasps.score)


def test_antipodal_scorer_needs_no_model(tmp_path):
    r = _gpd("detect", _need(TABLE_MUG), "--scorer", "antipodal", "--samples", "100", "-o", "x.json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    g = json.loads((tmp_path / "x.json").read_text())["grasps"]
    assert g and all(x["score"] in (0.0, 0.5, 1.0) for x in g)


def _one_line_error(r, *needles):
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    for n in needles:
        assert n in r.stderr, r.stderr


def test_bad_models_and_configs_fail_cleanly(small_model, tmp_path):
    import torch

    from gpd.scoring.lenet import LeNet
    from gpd.scoring.checkpoint import save_checkpoint
    from gpd.types import HandGeometry

    cloud = _need(TABLE_MUG)
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(small_model.read_bytes()[:5000])
    three = tmp_path / "three.pt"
    torch.manual_seed(0)
    save_checkpoint(str(three), LeNet(3), ImageConfig(channels=3), HandGeometry())
    cases = [
        (["--model", str(corrupt)], [str(corrupt)]),
        (["--model", str(tmp_path / "missing.pt")], ["missing.pt"]),
        (["--model", str(three), "--config", _table_config(tmp_path, image={"channels": 12})], [str(three), "3-channel"]),
        (["--model", str(small_model), "--scorer", "antipodal"], ["--model"]),
        (["--scorer", "antipodal", "--reflect", "closing"], ["--reflect", "antipodal"]),
        (["--model", str(small_model), "--reflect", "closing,approach"], ["--reflect", "closing,approach"]),
        (["--config", str(tmp_path / "nope.yaml")], ["nope.yaml"]),
        (["--config", _table_config(tmp_path, selection={"top_kk": 3})], ["top_kk"]),
        (["--config", _table_config(tmp_path, selection={"top_k": 0})], ["top_k"]),
        (["--config", _table_config(tmp_path, image={"size": 3})], ["image.size"]),
        (["--top", "0"], ["--top"]),
    ]
    for extra, needles in cases:
        r = _gpd("detect", cloud, *extra, "-o", "out.json", "--html", "v.html", cwd=tmp_path)
        _one_line_error(r, *needles)
        assert not (tmp_path / "out.json").exists() and not (tmp_path / "v.html").exists()
    bad_yaml = tmp_path / "bad.yaml"
    bad_yaml.write_text("selection: [unclosed\n")
    _one_line_error(_gpd("detect", cloud, "--config", str(bad_yaml), cwd=tmp_path), "bad.yaml")
    # a 3-channel model with the default config: the model's own image settings are adopted
    r = _gpd("detect", cloud, "--model", str(three), "--samples", "60", "-o", "three.json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert json.loads((tmp_path / "three.json").read_text())["config"]["image"]["channels"] == 3
