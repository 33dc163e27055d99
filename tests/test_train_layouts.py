"""Named channel layouts in training and detection: a 15-channel dataset serves the approach-axis
layout "approach3" (its union channel derived from two stored channels), object subsets of a
dataset, `gpd train --channels approach3`, and detection with an approach3 model, whose images
equal those derived from 15-channel ones."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
import torch

from test_train_dataset import NAMES15, OBJECTS, SIZE, _cli, _ids, _make_dataset
from gpd.config import ImageConfig
from gpd.encoding.layout import CHANNEL_LAYOUTS, select_channels
from gpd.errors import GpdInputError
from gpd.scoring.checkpoint import Checkpoint, load_checkpoint, save_checkpoint
from gpd.scoring.lenet import LeNet
from gpd.scoring.scorers import LeNetScorer
from gpd.train import cmd_train, evaluate
from gpd.training_data import DatasetIndex, iterate_batches
from gpd.types import HandGeometry

A3 = CHANNEL_LAYOUTS["approach3"]
TABLE_MUG = os.path.join(os.path.dirname(__file__), "..", "..", "shared", "data", "clouds", "gpd", "table_mug.pcd")


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("ds15_layouts")
    return str(root), _make_dataset(root)


def test_a_15_channel_dataset_serves_approach3(dataset, tmp_path):
    root, _ = dataset
    full = DatasetIndex(root, "all")
    index = DatasetIndex(root, "all", channels="approach3")
    assert index.channels == "approach3" and index.layout == "approach3" and index.num_channels == 3
    assert index.image_config.channels == "approach3" and index.channel_names == A3
    assert index.derived and index.channel_index is None and index.dataset_channels == 15
    (x15, y15), = list(iterate_batches(full, len(full)))
    (x3, y3), = list(iterate_batches(index, len(index)))
    assert x3.shape == (len(full), 3, SIZE, SIZE) and np.array_equal(y3, y15)
    o, u = NAMES15.index("p1_occupied"), NAMES15.index("p1_unobserved")
    assert np.array_equal(x3[:, 0], x15[:, o]) and np.array_equal(x3[:, 1], x15[:, u])
    assert np.array_equal(x3[:, 2], np.maximum(x15[:, o], x15[:, u]))
    assert np.any(x3[:, 2] != x3[:, 0]) and np.any(x3[:, 2] != x3[:, 1])
    # the marker pixel holds each channel's 15-channel index: the union's is max(8, 9) = 9
    assert (x3[:, :, SIZE - 1, SIZE - 1] == np.array([o, u, max(o, u)], np.uint8)).all()
    assert np.array_equal(_ids(x3), _ids(x15))
    # "3" (normals along the hand axis) is another layout with the same channel count
    assert DatasetIndex(root, "all", channels="3").channel_names != A3
    small = tmp_path / "ds12"
    _make_dataset(small, {"delta": 70}, channels=12, seed=3)
    with pytest.raises(GpdInputError, match="12-channel dataset cannot serve approach3-layout images "
                                            r"\(it lacks p1_unobserved, p1_union\)"):
        DatasetIndex(small, "all", channels="approach3")
    with pytest.raises(GpdInputError, match="channels: must be one of 15, 12, 3, 1, approach3"):
        DatasetIndex(root, "all", channels="approach4")


def test_object_subsets(dataset):
    root, truth = dataset
    index = DatasetIndex(root, "train", "view", objects=["alpha", "gamma"])
    assert [s.object for s in index.shards] == ["alpha", "gamma"]
    assert index.fingerprint()["objects"] == ["alpha", "gamma"]
    full = DatasetIndex(root, "train", "view")
    assert len(index) == sum(len(s.rows) for s in full.shards if s.object in ("alpha", "gamma"))
    assert set(index.objects_in_order) == {"alpha", "gamma"} and len(index.objects_in_order) == len(index)
    (x, _), = list(iterate_batches(index, len(index)))
    ids = set(_ids(x).tolist())
    assert ids == set(np.concatenate([truth[o][0][~np.isin(truth[o][2], [3])] for o in ("alpha", "gamma")]).tolist())
    with pytest.raises(GpdInputError, match="no object\\(s\\) broken, zeta"):
        DatasetIndex(root, "all", objects=["alpha", "zeta", "broken"])  # a skipped object is not there


def test_gpd_train_with_the_approach3_layout(dataset, tmp_path, capsys):
    root, _ = dataset
    out = str(tmp_path / "a3.pt")
    args = _cli(["train", root, "--channels", "approach3", "--epochs", "2", "--batch", "32", "--test", root,
                 "--threads", "1", "--progress", "never", "-o", out])
    assert cmd_train(args) == 0
    assert "approach3 layout (3 channels)" in capsys.readouterr().out
    raw = torch.load(out, weights_only=True)
    assert raw["layout"] == "approach3" and raw["channel_names"] == list(A3)
    ck = load_checkpoint(out)
    assert ck.image_config.channels == "approach3" and ck.model.in_channels == 3
    assert ck.training["channels"] == "approach3" and ck.training["test"]["n"] == sum(OBJECTS.values())
    assert evaluate(out, root, "all")["accuracy"] == ck.training["test"]["accuracy"]
    # the patches are in p0/p1_occupied: approach3 sees class 0's patch (in p1_occupied) only
    assert ck.training["test"]["accuracy"] > 0.6
    # resuming keeps the layout; another layout is refused
    assert cmd_train(_cli(["train", root, "--resume", out, "--epochs", "3", "--channels", "approach3",
                           "--progress", "never", "-o", str(tmp_path / "a3b.pt")])) == 0
    with pytest.raises(GpdInputError, match="--channels 3: the resumed run used approach3"):
        cmd_train(_cli(["train", root, "--resume", out, "--epochs", "3", "--channels", "3", "-o", out]))
    with pytest.raises(GpdInputError, match="--channels: must be one of 15, 12, 3, 1, approach3, got approach"):
        cmd_train(_cli(["train", root, "--channels", "approach", "-o", str(tmp_path / "x.pt")]))


def _cylinder():
    from test_encoding import _cylinder_candidates

    return _cylinder_candidates(60)


def test_detection_scores_approach3_images_made_like_the_training_ones():
    """The pipeline's images of an approach3 model, made in chunks with one unobserved volume, are
    the approach3 channels derived from the 15-channel images of the same hands."""
    from gpd.config import Config
    from gpd.encoding.images import encode_images
    from gpd.pipeline import score_candidates

    cloud, grasps = _cylinder()
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(0)
        model = LeNet(3).eval()
    image = ImageConfig(channels="approach3")
    scorer = LeNetScorer(Checkpoint(model, image, HandGeometry(), 1 / 255), threads=1)
    scored, images, _ = score_candidates(grasps, cloud, Config(image=image), scorer, chunk=7, keep_images=True)
    want = select_channels(encode_images(grasps, cloud, ImageConfig()), NAMES15, A3)
    assert images.shape == (len(grasps), 3, 60, 60) and np.array_equal(images, want)
    assert scored.score.tobytes() == scorer.score_images(want).tobytes()


def test_gpd_detect_with_an_approach3_model(tmp_path):
    assert os.path.exists(TABLE_MUG), f"shared data missing: {TABLE_MUG}"
    torch.manual_seed(0)
    model = tmp_path / "a3.pt"
    save_checkpoint(str(model), LeNet(3), ImageConfig(channels="approach3"), HandGeometry())
    r = subprocess.run([sys.executable, "-m", "gpd.cli", "detect", TABLE_MUG, "--model", str(model), "--samples",
                        "60", "--seed", "1", "--top", "5", "--threads", "1", "-o", "a3.json"], cwd=tmp_path,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    out = json.loads((tmp_path / "a3.json").read_text())
    assert out["config"]["image"]["channels"] == "approach3" and out["scorer"].startswith("model")
    assert 1 <= len(out["grasps"]) <= 5 and all(0 <= g["score"] <= 1 for g in out["grasps"])
    # a config asking for the other 3-channel layout is refused with one line naming the model
    cfg = tmp_path / "three.yaml"
    cfg.write_text("image:\n  channels: 3\n")
    r = subprocess.run([sys.executable, "-m", "gpd.cli", "detect", TABLE_MUG, "--model", str(model), "--config",
                        str(cfg), "-o", "x.json"], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and str(model) in r.stderr and "approach3-layout" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not (tmp_path / "x.json").exists()
