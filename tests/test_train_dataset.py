"""Training from a dataset directory: the streaming index and batches (gpd.training_data), the
dataset trainer with its checkpoints, curves and resume, evaluate, and the `gpd train` command
function, on a tiny synthetic dataset written here with the shard writer and a manifest of the
documented layout."""
from __future__ import annotations

import argparse
import json
import os

import numpy as np
import pytest
import torch

from gpd import viz
from gpd.config import Config, ImageConfig
from gpd.dataset.manifest import FORMAT, VERSION
from gpd.dataset.shards import Shard, shard_checksum, shard_path, write_shard
from gpd.encoding.layout import CHANNEL_LAYOUTS
from gpd.errors import GpdInputError
from gpd.scoring.checkpoint import load_checkpoint
from gpd.train import (TrainConfig, add_train_parser, cmd_train, evaluate, side_paths,
                       train_on_dataset)
from gpd.training_data import DatasetIndex, iterate_batches

SIZE = 20
OBJECTS = {"alpha": 200, "beta": 170, "gamma": 230}  # exemplars per object; 4 views each
VIEWS = 4
VAL_VIEWS = [3]
VAL_OBJECTS = ["gamma"]
NAMES15 = CHANNEL_LAYOUTS[15]


def _images(rng, labels, ids, channels):
    """Noise; class 1: a bright 6 px patch in p0_occupied, class 0: in p1_occupied (or, without
    it, nothing). The last row is reserved: [S-1, 0..1] the exemplar id (every channel),
    [S-1, S-1] the channel's index in the 15-channel layout."""
    names = CHANNEL_LAYOUTS[channels]
    m = len(labels)
    img = rng.integers(0, 40, (m, channels, SIZE, SIZE), dtype=np.uint8)
    for i, y in enumerate(labels):
        name = "p0_occupied" if y == 1 else "p1_occupied"
        if name in names:
            r, c = rng.integers(0, SIZE - 8, 2)
            img[i, names.index(name), r:r + 6, c:c + 6] = rng.integers(200, 256, (6, 6), dtype=np.uint8)
    img[:, :, SIZE - 1, :] = 0
    img[:, :, SIZE - 1, 0] = (ids // 256)[:, None]
    img[:, :, SIZE - 1, 1] = (ids % 256)[:, None]
    img[:, :, SIZE - 1, SIZE - 1] = np.array([NAMES15.index(n) for n in names], np.uint8)
    return img


def _make_dataset(root, objects=OBJECTS, channels=15, seed=0):
    """Write shards and a manifest; returns {object: (ids, labels, views)} of what was written."""
    rng = np.random.default_rng(seed)
    config = Config(image=ImageConfig(channels=channels, size=SIZE))
    entries, truth, next_id = [], {}, 0
    for obj, m in objects.items():
        ids = np.arange(next_id, next_id + m)
        next_id += m
        labels = rng.integers(0, 2, m).astype(np.int8)
        views = np.sort(rng.integers(0, VIEWS, m)).astype(np.int16)  # grouped by view, as built
        shard = Shard(obj, _images(rng, labels, ids, channels), labels, np.tile(np.eye(4), (m, 1, 1)),
                      np.full(m, 0.05, np.float32), views, np.tile(np.eye(4), (VIEWS, 1, 1)),
                      np.full(VIEWS, 1000, np.int32),
                      {"channels": channels, "image": config.to_dict()["image"], "mesh_path": f"{obj}.obj",
                       "mesh_sha256": "0" * 64})
        path = shard_path(str(root), obj)
        write_shard(path, shard)
        entries.append({"object": obj, "mesh_path": f"{obj}.obj", "mesh_sha256": "0" * 64, "status": "done",
                        "reason": "", "shard": os.path.relpath(path, root), "shard_sha256": shard_checksum(path),
                        "counts": {"negative": int((labels == 0).sum()), "positive": int((labels == 1).sum())},
                        "views": VIEWS})
        truth[obj] = (ids, labels, views)
    entries.append({"object": "broken", "mesh_path": "broken.obj", "mesh_sha256": "1" * 64, "status": "skipped",
                    "reason": "not watertight", "shard": "", "shard_sha256": "", "counts": {}, "views": 0})
    neg = sum(e["counts"]["negative"] for e in entries if e["status"] == "done")
    pos = sum(e["counts"]["positive"] for e in entries if e["status"] == "done")
    manifest = {"format": FORMAT, "version": VERSION, "code_version": "0.1.0+test", "seed": seed,
                "config": config.to_dict(), "build": {"views_per_object": VIEWS},
                "channels": channels, "channel_names": list(CHANNEL_LAYOUTS[channels]), "objects": entries,
                "split": {"val_objects": VAL_OBJECTS, "val_views": VAL_VIEWS},
                "counts": {"objects": len(objects), "exemplars": neg + pos, "negative": neg, "positive": pos}}
    with open(os.path.join(root, "manifest.json"), "w") as f:
        json.dump(manifest, f)
    return truth


def _expected(truth, part, by):
    """{id: label} of the exemplars of a part, computed from what was written."""
    out = {}
    for obj, (ids, labels, views) in truth.items():
        val = np.full(len(ids), obj in VAL_OBJECTS) if by == "object" else np.isin(views, VAL_VIEWS)
        keep = {"all": np.ones(len(ids), bool), "val": val, "train": ~val}[part]
        out.update(zip(ids[keep].tolist(), labels[keep].tolist()))
    return out


def _ids(images):
    return images[:, 0, SIZE - 1, 0].astype(np.int64) * 256 + images[:, 0, SIZE - 1, 1]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("ds15")
    return str(root), _make_dataset(root)


@pytest.fixture(scope="module")
def trained(dataset, tmp_path_factory):
    """A 3-epoch run on the view split."""
    root, _ = dataset
    out = str(tmp_path_factory.mktemp("run") / "m.pt")
    lines = []
    model, summary = train_on_dataset(root, 15, TrainConfig(epochs=3, batch_size=32), out,
                                      log=lines.append, progress=False)
    return out, model, summary, lines


def test_index_counts_are_exact_and_splits_partition(dataset):
    root, truth = dataset
    for by in ("view", "object"):
        parts = {}
        for part in ("train", "val", "all"):
            index = DatasetIndex(root, part, by)
            want = _expected(truth, part, by)
            assert len(index) == len(want)
            assert index.counts == {"negative": sum(1 for v in want.values() if v == 0),
                                    "positive": sum(1 for v in want.values() if v == 1)}
            assert [s.object for s in index.shards] == list(OBJECTS)  # the skipped object is left out
            parts[part] = {(s.object, int(r)) for s in index.shards for r in s.rows}
            assert len(parts[part]) == len(index)
        assert not parts["train"] & parts["val"]
        assert parts["train"] | parts["val"] == parts["all"]
        assert len(parts["all"]) == sum(OBJECTS.values())
    # the two splits hold out different exemplars
    assert DatasetIndex(root, "val", "view").counts != DatasetIndex(root, "val", "object").counts


def test_channel_subsets_select_by_name(dataset, tmp_path):
    root, _ = dataset
    for channels in (15, 12, 3, 1):
        index = DatasetIndex(root, "all", channels=channels)
        assert index.channels == channels and index.image_config.channels == channels
        assert index.channel_names == CHANNEL_LAYOUTS[channels]
        x, _ = next(iterate_batches(index, 16))
        assert x.shape == (16, channels, SIZE, SIZE)
        want = [NAMES15.index(n) for n in CHANNEL_LAYOUTS[channels]]
        assert (x[:, :, SIZE - 1, SIZE - 1] == np.array(want, np.uint8)).all()
    assert DatasetIndex(root, "all").channel_index is None  # all 15, in order: no copy
    # a 12-channel dataset serves 12, 3 and 1 channels, not 15
    small = tmp_path / "ds12"
    _make_dataset(small, {"delta": 70}, channels=12, seed=3)
    for channels in (12, 3, 1):
        x, _ = next(iterate_batches(DatasetIndex(small, "all", channels=channels), 70))
        want = [NAMES15.index(n) for n in CHANNEL_LAYOUTS[channels]]
        assert (x[:, :, SIZE - 1, SIZE - 1] == np.array(want, np.uint8)).all()
    with pytest.raises(GpdInputError, match="12-channel dataset cannot serve 15-channel"):
        DatasetIndex(small, "all", channels=15)
    with pytest.raises(GpdInputError, match="channels"):
        DatasetIndex(small, "all", channels=7)
    with pytest.raises(GpdInputError, match="no such dataset"):
        DatasetIndex(tmp_path / "missing")
    with pytest.raises(GpdInputError, match="not a gpd dataset"):
        DatasetIndex(tmp_path)


@pytest.mark.parametrize("chunk", [64, 128, 24])
def test_iterate_batches_covers_each_exemplar_once_and_is_reproducible(dataset, chunk):
    root, truth = dataset
    index = DatasetIndex(root, "train", "view")
    want = _expected(truth, "train", "view")

    def epoch(rng, batch=50):
        return list(iterate_batches(index, batch, rng, chunk=chunk, buffer_chunks=3))

    a = epoch(np.random.default_rng(5))
    sizes = [len(y) for _, y in a]
    assert all(s == 50 for s in sizes[:-1]) and 0 < sizes[-1] <= 50 and sum(sizes) == len(index)
    ids = np.concatenate([_ids(x) for x, _ in a])
    assert sorted(ids.tolist()) == sorted(want)  # every exemplar exactly once
    labels = np.concatenate([y for _, y in a])
    assert labels.dtype == np.int64 and [want[i] for i in ids.tolist()] == labels.tolist()
    assert all(x.dtype == np.uint8 and x.flags.c_contiguous and x.flags.writeable for x, _ in a)
    b = epoch(np.random.default_rng(5))
    assert all(np.array_equal(xa, xb) and np.array_equal(ya, yb) for (xa, ya), (xb, yb) in zip(a, b))
    c = np.concatenate([_ids(x) for x, _ in epoch(np.random.default_rng(6))])
    assert not np.array_equal(ids, c) and sorted(c.tolist()) == sorted(want)
    # shuffled across shards: the first batch mixes objects
    first = _ids(a[0][0])
    owners = {obj for obj, (oid, _, _) in truth.items() if np.isin(oid, first).any()}
    assert len(owners) > 1
    # without a generator: sequential, shard by shard, rows ascending
    seq = np.concatenate([_ids(x) for x, _ in epoch(None, batch=64)])
    assert seq.tolist() == list(want)
    assert np.array_equal(np.concatenate([y for _, y in epoch(None)]), index.labels)


def test_train_on_dataset_learns_and_writes_checkpoint_and_curves(dataset, trained):
    root, _ = dataset
    out, model, summary, lines = trained
    assert len(lines) == 3 and lines[0].startswith("epoch 1/3")
    assert summary["val_accuracy"] > 0.9
    accs = [r["val_accuracy"] for r in summary["history"]]
    assert summary["val_accuracy"] == max(accs) and summary["best_epoch"] == accs.index(max(accs)) + 1
    ck = load_checkpoint(out)
    assert ck.image_config == ImageConfig(channels=15, size=SIZE) and ck.input_scale == pytest.approx(1 / 255)
    t = ck.training
    assert t["split"] == "view" and t["epochs"] == 3 and len(t["history"]) == 3
    assert t["dataset"]["path"] == os.path.abspath(root)
    assert t["dataset"]["code_version"] == "0.1.0+test" and t["dataset"]["seed"] == 0
    train, val = DatasetIndex(root, "train"), DatasetIndex(root, "val")
    assert t["counts"] == {"train_positives": train.counts["positive"], "train_negatives": train.counts["negative"],
                           "val_positives": val.counts["positive"], "val_negatives": val.counts["negative"]}
    assert t["config"]["epochs"] == 3 and t["config"]["batch_size"] == 32
    assert all(r["train_exemplars_per_s"] > 0 for r in t["history"])
    sd = model.state_dict()
    assert all(torch.equal(sd[k], v) for k, v in ck.model.state_dict().items())  # the best epoch's weights
    last = load_checkpoint(side_paths(out)["last"])  # also a plain checkpoint
    assert last.training["epochs"] == 3
    png = viz.read_png(side_paths(out)["curves"])
    assert png.shape == (400, 720, 3)
    assert len(np.unique(png.reshape(-1, 3), axis=0)) >= 6  # background, axes, text, four curves
    assert not [f for f in os.listdir(os.path.dirname(out)) if f.startswith(".")]  # no temporaries left


def test_evaluate_reproduces_the_recorded_val_accuracy(dataset, trained):
    root, _ = dataset
    out, _, summary, _ = trained
    r = evaluate(out, root, "val", "view")
    assert r["accuracy"] == summary["val_accuracy"]
    assert r["recall_at_99_precision"] == summary["val_recall_at_99_precision"]
    assert r["n"] == len(DatasetIndex(root, "val")) == r["counts"]["negative"] + r["counts"]["positive"]
    assert evaluate(out, root, "all")["n"] == sum(OBJECTS.values())


def test_resume_continues_exactly(dataset, tmp_path):
    """Epoch 1 + resume to 2 == an uninterrupted 2-epoch run: the per-epoch shuffle comes from
    (shuffle seed, epoch), and the weights, Adam's moments and step count are restored."""
    root, _ = dataset
    cfg = TrainConfig(epochs=2, batch_size=32, seed=4)
    whole = str(tmp_path / "whole.pt")
    train_on_dataset(root, 3, cfg, whole, progress=False)
    part = str(tmp_path / "part.pt")
    train_on_dataset(root, 3, TrainConfig(epochs=1, batch_size=32, seed=4), part, progress=False)
    resumed = str(tmp_path / "resumed.pt")
    _, summary = train_on_dataset(root, 3, cfg, resumed, resume=part, progress=False,
                                  rng=np.random.default_rng(99))  # ignored: the seeds come from the run
    assert summary["resumed_at"] == [1]
    for a, b in ((whole, resumed), (side_paths(whole)["last"], side_paths(resumed)["last"])):
        sa, sb = load_checkpoint(a).model.state_dict(), load_checkpoint(b).model.state_dict()
        assert all(torch.equal(sa[k], sb[k]) for k in sa)
    ha, hb = load_checkpoint(whole).training["history"], load_checkpoint(resumed).training["history"]
    strip = lambda rows: [{k: v for k, v in r.items() if k not in ("seconds", "train_exemplars_per_s")} for r in rows]
    assert strip(ha) == strip(hb)
    # resuming from the .last.pt itself works too; a finished run or another config is refused
    with pytest.raises(GpdInputError, match="already trained 2"):
        train_on_dataset(root, 3, cfg, str(tmp_path / "x.pt"), resume=side_paths(resumed)["last"], progress=False)
    with pytest.raises(GpdInputError, match="lr"):
        train_on_dataset(root, 3, TrainConfig(epochs=2, batch_size=32, seed=4, lr=0.01), str(tmp_path / "x.pt"),
                         resume=part, progress=False)
    with pytest.raises(GpdInputError, match="channels"):
        train_on_dataset(root, 1, cfg, str(tmp_path / "x.pt"), resume=part, progress=False)
    assert not os.path.exists(tmp_path / "x.pt")


def test_saved_weights_carry_no_subnormals():
    from gpd.train import _flush_to_zero_on, _flushed

    # an earlier in-process `gpd train` (cmd_train) leaves flush-to-zero on, which would turn the
    # subnormal inputs below into zeros before _flushed sees them
    was = _flush_to_zero_on()
    torch.set_flush_denormal(False)
    try:
        tiny = torch.finfo(torch.float32).tiny
        state = {"w": torch.tensor([1.0, tiny / 4, -tiny / 8, tiny, 0.0]), "n": torch.tensor([3])}
        assert state["w"][1] > 0  # the input really is subnormal
        out = _flushed(state)
        assert out["w"].tolist() == [1.0, 0.0, 0.0, tiny, 0.0] and out["n"].tolist() == [3]
        assert state["w"][1] > 0  # a copy
    finally:
        torch.set_flush_denormal(was)


def _cli(argv):
    parser = argparse.ArgumentParser(prog="gpd")
    add_train_parser(parser.add_subparsers(dest="command", required=True))
    return parser.parse_args(argv)


def test_cmd_train_with_test_set_and_bad_input(dataset, tmp_path, capsys):
    root, _ = dataset
    out = str(tmp_path / "cli.pt")
    args = _cli(["train", root, "--channels", "1", "--epochs", "2", "--batch", "32", "--split", "object",
                 "--test", root, "--threads", "1", "--progress", "never", "-o", out])
    assert cmd_train(args) == 0
    text = capsys.readouterr().out
    assert "epoch 2/2" in text and "test" in text
    t = load_checkpoint(out).training
    assert t["split"] == "object" and t["threads"] == 1 and t["epochs"] == 2
    assert t["test"]["n"] == sum(OBJECTS.values())
    assert t["test"]["accuracy"] == evaluate(out, root, "all")["accuracy"]
    # --resume takes the run's settings; contradicting ones are refused
    assert cmd_train(_cli(["train", root, "--resume", out, "--epochs", "3", "--progress", "never",
                           "-o", str(tmp_path / "cli3.pt")])) == 0
    t3 = load_checkpoint(tmp_path / "cli3.pt").training
    assert t3["epochs"] == 3 and t3["split"] == "object" and t3["config"]["batch_size"] == 32
    with pytest.raises(GpdInputError, match="--batch 16"):
        cmd_train(_cli(["train", root, "--resume", out, "--epochs", "3", "--batch", "16", "-o", out]))

    bad = tmp_path / "bad"
    bad.mkdir()
    o = str(bad / "m.pt")
    for argv, match in (([str(tmp_path / "nope"), "-o", o], "no such dataset"),
                        ([root, "--epochs", "0", "-o", o], "--epochs"),
                        ([root, "--lr", "-1", "-o", o], "--lr"),
                        ([root, "--lr", "nan", "-o", o], "--lr"),
                        ([root, "--channels", "7", "-o", o], "--channels"),
                        ([root, "--threads", "0", "-o", o], "--threads"),
                        ([root, "-o", str(bad / "missing" / "m.pt")], "does not exist"),
                        ([root, "-o", str(bad)], "is a directory"),
                        ([root, "--test", str(tmp_path / "nope"), "-o", o], "--test"),
                        ([root, "--resume", str(bad / "none.pt"), "-o", o], "no such file")):
        with pytest.raises(GpdInputError, match=match) as e:
            cmd_train(_cli(["train", *argv]))
        assert "\n" not in str(e.value)
    assert os.listdir(bad) == []  # nothing written


def test_bench_recall_command(dataset, trained, tmp_path, capsys):
    """`gpd bench recall` on the dataset: the same figures as evaluate, per object, a plot."""
    from gpd.cli import main

    root, truth = dataset
    model = trained[0]
    out, png = tmp_path / "r.json", tmp_path / "pr.png"
    assert main(["bench", "recall", "--dataset", root, "--model", model, "--json", str(out), "--plot", str(png)]) == 0
    res = json.loads(out.read_text())
    ev = evaluate(model, root, "all")
    assert res["n"] == ev["n"] == sum(len(t[0]) for t in truth.values())
    assert res["accuracy"] == pytest.approx(ev["accuracy"])
    assert res["recall_at_precision"] == pytest.approx(ev["recall_at_99_precision"])
    assert sorted(res["per_object"]) == sorted(OBJECTS)
    assert {k: v["n"] for k, v in res["per_object"].items()} == {k: len(v[0]) for k, v in truth.items()}
    assert np.all(np.diff(res["pr_curve"]["recall"]) >= 0)
    assert viz.read_png(png).shape[2] == 3
    capsys.readouterr()
    assert main(["bench", "recall", "--dataset", str(tmp_path / "none"), "--model", model,
                 "--json", str(tmp_path / "x.json")]) == 2
    assert "none" in capsys.readouterr().err and not (tmp_path / "x.json").exists()
