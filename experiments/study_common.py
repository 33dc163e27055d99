"""Shared pieces of the pretraining and prior-knowledge studies (the dense-clutter paper's Figs. 6
and 7): object subsets of a dataset read into memory, a LeNet trained on in-memory exemplars with
its learning curve measured every so many training exemplars, and markdown tables.

Not part of the package: the studies are small (thousands of exemplars), so their data fit in
memory and each curve point is an evaluation on held-out exemplars, which ``gpd train`` (one
validation per epoch, streamed) does not give.
"""
from __future__ import annotations

import copy
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gpd.bench.metrics import classification_metrics  # noqa: E402
from gpd.errors import GpdInputError  # noqa: E402
from gpd.training_data import DatasetIndex, iterate_batches  # noqa: E402


@dataclass(frozen=True)
class CurveConfig:
    """How one network is trained for a learning curve.

    exemplars: training exemplars presented in all (minibatches drawn epoch by epoch from a fresh
        permutation of the training set, so a set smaller than this is passed over several times);
    eval_every: exemplars between two evaluations (the curve also has a point before training);
    batch_size, lr, weight_decay: Adam's settings (``gpd train``'s defaults);
    threads: torch threads.
    """

    exemplars: int = 4000
    eval_every: int = 1000
    batch_size: int = 64
    lr: float = 1e-3
    weight_decay: float = 5e-4
    threads: int = 1

    def __post_init__(self):
        for name in ("exemplars", "eval_every", "batch_size", "threads"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise GpdInputError(f"{name}: must be a positive integer, got {v!r}")
        if not (self.lr > 0 and self.weight_decay >= 0):
            raise GpdInputError("lr must be positive and weight_decay >= 0")


@dataclass
class Exemplars:
    """In-memory exemplars: ``images`` (N, C, S, S) uint8, ``labels`` (N,) int64, ``objects`` (N,)
    str, ``views`` (N,) int (the view index each came from)."""

    images: np.ndarray
    labels: np.ndarray
    objects: np.ndarray
    views: np.ndarray

    def __len__(self) -> int:
        return int(len(self.labels))

    def take(self, mask_or_index) -> "Exemplars":
        return Exemplars(self.images[mask_or_index], self.labels[mask_or_index], self.objects[mask_or_index],
                         self.views[mask_or_index])

    def subsample(self, n: int | None, rng: np.random.Generator) -> "Exemplars":
        """At most ``n`` exemplars drawn without replacement (all when ``n`` is None or larger)."""
        if n is None or n >= len(self):
            return self
        return self.take(np.sort(rng.choice(len(self), size=n, replace=False)))

    def counts(self) -> dict:
        return {"n": len(self), "positive": int(self.labels.sum()), "objects": int(len(set(self.objects.tolist())))}


def collection_of(entry: dict) -> str:
    """The mesh collection of a manifest object entry: the name of the folder its mesh lies in
    (``kit``, ``ocrtoc``, ``ycb`` for ``../shared/data/meshes``)."""
    return os.path.basename(os.path.dirname(str(entry.get("mesh_path", ""))))


def objects_by_collection(dataset_dir) -> dict[str, list[str]]:
    """{collection: [object names]} of a dataset's done objects, in manifest order."""
    from gpd.dataset.manifest import done_objects, read_manifest

    out: dict[str, list[str]] = {}
    for e in done_objects(read_manifest(os.fspath(dataset_dir))):
        out.setdefault(collection_of(e), []).append(str(e["object"]))
    return out


def layout_or_exit(parser, channels) -> str:
    """The channel layout's name for ``--channels`` (:func:`gpd.encoding.layout.layout_name`), or
    the parser's usage error naming what is wrong."""
    from gpd.encoding.layout import layout_name

    try:
        return layout_name(channels)
    except ValueError as e:
        parser.error(str(e))


def view_split(manifest: dict) -> tuple[list[int], list[int]]:
    """``(val_views, train_views)``: a dataset manifest's held-out view indices and the others."""
    val_views = [int(v) for v in manifest["split"]["val_views"]]
    return val_views, [v for v in range(int(manifest["build"]["views_per_object"])) if v not in val_views]


def load_exemplars(dataset_dir, objects, channels="15", views=None, max_per_object: int | None = None,
                   rng: np.random.Generator | None = None) -> Exemplars:
    """The exemplars of ``objects`` (names) in a dataset, optionally only those seen in ``views``
    (view indices) and at most ``max_per_object`` of each object (drawn with ``rng``), in memory.

    Reads every shard of the objects once, in chunks; memory holds only the kept exemplars.
    """
    import h5py

    index = DatasetIndex(dataset_dir, "all", "view", channels, objects=list(objects))
    parts = []
    for si, sh in enumerate(index.shards):
        with h5py.File(sh.path, "r") as f:
            view = f["view"][()].astype(np.int64)
        keep = np.ones(sh.num_rows, bool) if views is None else np.isin(view, np.asarray(list(views)))
        rows = np.flatnonzero(keep)
        if max_per_object is not None and len(rows) > max_per_object:
            if rng is None:
                raise ValueError("load_exemplars: max_per_object needs a Generator")
            rows = np.sort(rng.choice(rows, size=max_per_object, replace=False))
        if len(rows) == 0:
            continue
        one = _one_shard_index(index, si, rows)
        (x, y), = list(iterate_batches(one, len(rows)))
        parts.append(Exemplars(x, y, np.full(len(rows), sh.object), view[rows]))
    if not parts:
        raise GpdInputError(f"{dataset_dir}: no exemplars of {list(objects)[:5]} in views {views}")
    return Exemplars(*(np.concatenate([getattr(p, k) for p in parts]) for k in ("images", "labels", "objects", "views")))


def _one_shard_index(index: DatasetIndex, si: int, rows: np.ndarray) -> DatasetIndex:
    """A shallow copy of ``index`` serving only ``rows`` of its shard ``si``."""
    from gpd.training_data import ShardPart

    sh = index.shards[si]
    with_labels = dict(zip(sh.rows.tolist(), sh.labels.tolist()))
    one = copy.copy(index)
    one.shards = [ShardPart(sh.object, sh.path, rows.astype(np.int64),
                            np.array([with_labels[int(r)] for r in rows], np.int8), sh.num_rows, sh.chunk_rows)]
    return one


def new_lenet(num_channels: int, size: int, rng: np.random.Generator):
    """A LeNet with initial weights seeded from ``rng`` (the caller's global torch RNG untouched)."""
    import torch

    from gpd.scoring.lenet import LeNet

    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(int(rng.integers(0, 2**63 - 1)))
        return LeNet(num_channels, size)


def predict(model, images: np.ndarray, batch: int = 256) -> np.ndarray:
    """(N,) float64 probabilities of a good grasp for uint8 images (N, C, S, S)."""
    import torch

    out = []
    model.eval()
    with torch.inference_mode():
        for s in range(0, len(images), batch):
            x = torch.from_numpy(np.ascontiguousarray(images[s:s + batch])).float().mul_(1.0 / 255.0)
            out.append(torch.softmax(model(x), 1)[:, 1].double().numpy())
    return np.concatenate(out) if out else np.zeros(0)


def metrics(model, data: Exemplars) -> dict:
    """Accuracy, recall, recall at 99% precision and AP of ``model`` on ``data``."""
    m = classification_metrics(predict(model, data.images), data.labels)
    return {k: m[k] for k in ("n", "accuracy", "recall", "recall_at_precision", "average_precision")}


def train_curve(model, train: Exemplars, evals: dict[str, Exemplars], config: CurveConfig,
                rng: np.random.Generator, log=None) -> tuple[object, list[dict]]:
    """Train ``model`` (in place) on ``train`` for ``config.exemplars`` exemplars with Adam and
    cross-entropy, evaluating on each of ``evals`` before training and every ``eval_every``
    exemplars (and at the end).

    Returns ``(model, curve)``: ``curve`` is a list of ``{"exemplars": n, "seconds": s,
    name: metrics}`` rows, the first at n = 0. The minibatch order comes from ``rng``.
    """
    import torch
    from torch import nn

    if len(train) == 0:
        raise GpdInputError("no training exemplars")
    prev_threads = torch.get_num_threads()
    torch.set_num_threads(config.threads)
    torch.set_flush_denormal(True)  # see gpd.train._Threads: subnormal weights slow training 3x
    try:
        opt = torch.optim.Adam(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
        loss_fn = nn.CrossEntropyLoss()
        curve, seen, t0 = [], 0, time.perf_counter()

        def point():
            row = {"exemplars": seen, "seconds": time.perf_counter() - t0}
            row.update({name: metrics(model, d) for name, d in evals.items()})
            curve.append(row)
            if log:
                log("  " + f"{seen:>6} exemplars: " + ", ".join(
                    f"{k} acc {v['accuracy']:.3f} RA99P {v['recall_at_precision']:.3f}"
                    for k, v in row.items() if isinstance(v, dict)))

        point()
        next_eval = config.eval_every
        while seen < config.exemplars:
            order = rng.permutation(len(train))
            for s in range(0, len(order), config.batch_size):
                idx = np.sort(order[s:s + config.batch_size][:config.exemplars - seen])
                if len(idx) == 0:
                    break
                model.train()
                x = torch.from_numpy(train.images[idx]).float().mul_(1.0 / 255.0)
                y = torch.from_numpy(train.labels[idx])
                opt.zero_grad(set_to_none=True)
                loss = loss_fn(model(x), y)
                loss.backward()
                opt.step()
                seen += len(idx)
                if seen >= next_eval or seen >= config.exemplars:
                    point()
                    next_eval += config.eval_every
                if seen >= config.exemplars:
                    break
        model.eval()
        return model, curve
    finally:
        torch.set_num_threads(prev_threads)


def mean_curve(curves: list[list[dict]], name: str, key: str = "accuracy") -> list[float]:
    """The mean over several curves (same evaluation points) of ``row[name][key]``."""
    return [float(np.mean([c[i][name][key] for c in curves])) for i in range(len(curves[0]))]


def markdown_table(header: list[str], rows: list[list]) -> str:
    def fmt(v):
        return f"{v:.3f}" if isinstance(v, float) else str(v)

    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(fmt(v) for v in r) + " |" for r in rows]
    return "\n".join(lines) + "\n"
