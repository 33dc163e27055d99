"""`gpd train --init CKPT`: fine-tuning starts from a checkpoint's weights (on the tiny synthetic
dataset of test_train_dataset)."""
from __future__ import annotations

import argparse

import numpy as np
import pytest
import torch

from gpd.errors import GpdInputError
from gpd.scoring.checkpoint import load_checkpoint
from gpd.train import TrainConfig, add_train_parser, cmd_train, train_on_dataset

from test_train_dataset import _make_dataset


def _cli(argv):
    p = argparse.ArgumentParser()
    add_train_parser(p.add_subparsers(dest="cmd"))
    return p.parse_args(argv)


def _weights(path):
    return torch.cat([p.detach().flatten() for p in load_checkpoint(path).model.state_dict().values()])


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    root = tmp_path_factory.mktemp("ds")
    _make_dataset(root)
    out = str(tmp_path_factory.mktemp("base") / "base.pt")
    train_on_dataset(str(root), 15, TrainConfig(epochs=1, batch_size=32, seed=7), out, progress=False)
    return str(root), out


def test_init_starts_from_the_checkpoint(base, tmp_path):
    root, start = base
    tuned, fresh = str(tmp_path / "tuned.pt"), str(tmp_path / "fresh.pt")
    common = [root, "--epochs", "1", "--lr", "1e-7", "--weight-decay", "0", "--threads", "1", "--progress", "never"]
    assert cmd_train(_cli(["train", *common, "--init", start, "-o", tuned])) == 0
    assert cmd_train(_cli(["train", *common, "-o", fresh])) == 0
    w0, wt, wf = _weights(start), _weights(tuned), _weights(fresh)
    # a near-zero learning rate keeps the starting weights: the checkpoint's with --init, random without
    assert float((wt - w0).abs().max()) < 1e-3 < float((wf - w0).abs().max())
    tuned_t, start_t = load_checkpoint(tuned).training, load_checkpoint(start).training
    assert tuned_t["init"].endswith("base.pt")
    # the starting checkpoint's own summary travels with the fine-tuned one
    assert tuned_t["init_training"] == start_t and "init_training" not in start_t
    resumed = str(tmp_path / "resumed.pt")  # resuming the fine-tune keeps where it started
    more = [root, "--epochs", "2", "--lr", "1e-7", "--weight-decay", "0", "--threads", "1", "--progress", "never"]
    assert cmd_train(_cli(["train", *more, "--resume", tuned, "-o", resumed])) == 0
    t = load_checkpoint(resumed).training
    assert t["resumed_at"] == [1] and t["init"] == tuned_t["init"] and t["init_training"] == start_t
    assert "init" not in load_checkpoint(fresh).training


def test_init_refuses_resume_and_other_image_settings(base, tmp_path):
    root, start = base
    with pytest.raises(GpdInputError, match="--init: not with --resume"):
        cmd_train(_cli(["train", root, "--init", start, "--resume", start, "-o", str(tmp_path / "x.pt")]))
    with pytest.raises(GpdInputError, match="no such file|not|missing"):
        cmd_train(_cli(["train", root, "--init", str(tmp_path / "none.pt"), "-o", str(tmp_path / "x.pt")]))
    # a 3-channel run from the 15-channel checkpoint: refused before any training
    with pytest.raises(GpdInputError) as e:
        cmd_train(_cli(["train", root, "--init", start, "--channels", "3", "-o", str(tmp_path / "y.pt")]))
    assert "\n" not in str(e.value)
    assert not (tmp_path / "y.pt").exists()
    assert np.isfinite(_weights(start).numpy()).all()
