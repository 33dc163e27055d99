"""Training the grasp classifier (:class:`~gpd.scoring.lenet.LeNet`) on labelled grasp images.

Reproducible: given the same data, configuration and seed (or numpy Generator) on the same
machine and thread count, :func:`train_lenet` returns bit-identical weights. The network's
initial weights come from ``torch.manual_seed`` (inside ``torch.random.fork_rng``, so the caller's
global torch RNG is left untouched) and the minibatch order from a ``torch.Generator``, both
seeded from integers drawn from the numpy Generator.
"""
from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np
import torch
from torch import nn

from .config import ImageConfig
from .errors import GpdInputError
from .scoring.checkpoint import save_checkpoint
from .scoring.lenet import LeNet
from .scoring.scorers import available_cores
from .types import HandGeometry

INPUT_SCALE = 1.0 / 255.0
_OPTIMIZERS = ("adam", "sgd")


@dataclass(frozen=True)
class TrainConfig:
    """epochs: passes over the training set; batch_size: minibatch size; lr: learning rate;
    weight_decay: L2 penalty (the optimiser's ``weight_decay``); optimizer: "adam" or "sgd" (with
    ``momentum``); seed: used when no Generator is passed; val_fraction: share of the exemplars
    held out for validation (stratified by label) when no validation set is given; 0 for none."""

    epochs: int = 10
    batch_size: int = 64
    lr: float = 1e-3
    weight_decay: float = 5e-4
    optimizer: str = "adam"
    seed: int = 0
    val_fraction: float = 0.1
    momentum: float = 0.9

    def __post_init__(self):
        if isinstance(self.epochs, bool) or not isinstance(self.epochs, int) or self.epochs < 1:
            raise GpdInputError(f"epochs: must be a positive integer, got {self.epochs!r}")
        if isinstance(self.batch_size, bool) or not isinstance(self.batch_size, int) or self.batch_size < 1:
            raise GpdInputError(f"batch_size: must be a positive integer, got {self.batch_size!r}")
        if not (math.isfinite(self.lr) and self.lr > 0):
            raise GpdInputError(f"lr: must be positive, got {self.lr}")
        if not (math.isfinite(self.weight_decay) and self.weight_decay >= 0):
            raise GpdInputError(f"weight_decay: must be >= 0, got {self.weight_decay}")
        if self.optimizer not in _OPTIMIZERS:
            raise GpdInputError(f"optimizer: must be one of {list(_OPTIMIZERS)}, got {self.optimizer!r}")
        if not (0 <= self.val_fraction < 1):
            raise GpdInputError(f"val_fraction: must be in [0, 1), got {self.val_fraction}")
        if not (0 <= self.momentum < 1):
            raise GpdInputError(f"momentum: must be in [0, 1), got {self.momentum}")


def recall_at_precision(scores, labels, precision: float = 0.99) -> float:
    """The recall of the best threshold whose precision is at least ``precision``.

    A threshold ``t`` predicts positive for ``scores >= t``; only the thresholds at the scores
    themselves are tried (no interpolation), so tied scores are always predicted together.
    0.0 when no threshold reaches the precision or there are no positives.
    """
    scores = np.asarray(scores, dtype=np.float64).reshape(-1)
    labels = np.asarray(labels).reshape(-1)
    if scores.shape != labels.shape:
        raise ValueError(f"{scores.shape[0]} scores for {labels.shape[0]} labels")
    if np.isnan(scores).any():
        raise ValueError("scores contain NaN")
    if not np.isin(labels, (0, 1)).all():
        raise ValueError("labels must be 0 or 1")
    positives = int(np.count_nonzero(labels == 1))
    if positives == 0:
        return 0.0
    order = np.argsort(-scores, kind="stable")
    s, y = scores[order], labels[order].astype(np.int64)
    tp = np.cumsum(y)
    fp = np.cumsum(1 - y)
    last_of_tie = np.r_[s[1:] != s[:-1], True]
    tp, fp = tp[last_of_tie], fp[last_of_tie]
    ok = tp / (tp + fp) >= precision
    if not ok.any():
        return 0.0
    return float(tp[ok].max() / positives)


def _check_data(images, labels, image_config: ImageConfig, what: str) -> tuple[np.ndarray, np.ndarray]:
    images = np.asarray(images)
    labels = np.asarray(labels)
    want = (image_config.channels, image_config.size, image_config.size)
    if images.ndim != 4 or images.shape[1:] != want:
        raise GpdInputError(f"{what} images: expected shape (M, {want[0]}, {want[1]}, {want[2]}) "
                            f"for the image config, got {images.shape}")
    if images.dtype != np.uint8:
        raise GpdInputError(f"{what} images: expected uint8, got {images.dtype}")
    if labels.shape != (images.shape[0],):
        raise GpdInputError(f"{what} labels: expected shape ({images.shape[0]},), got {labels.shape}")
    if not np.isin(labels, (0, 1)).all():
        raise GpdInputError(f"{what} labels: must be 0 or 1")
    return images, labels.astype(np.int64)


def _stratified_split(labels: np.ndarray, fraction: float, rng: np.random.Generator):
    """Indices (train, val): ``round(fraction * n_c)`` of each class c to validation."""
    val = []
    for c in (0, 1):
        idx = np.flatnonzero(labels == c)
        idx = idx[rng.permutation(idx.size)]
        val.append(idx[:int(round(fraction * idx.size))])
    val = np.sort(np.concatenate(val))
    train = np.setdiff1d(np.arange(labels.size), val)
    return train, val


def _to_input(images: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.ascontiguousarray(images)).to(torch.float32).mul_(INPUT_SCALE)


def _predict(model: nn.Module, images: np.ndarray, batch: int = 256) -> np.ndarray:
    """(M,) float64 probabilities of class 1."""
    out = np.empty(images.shape[0], dtype=np.float64)
    with torch.inference_mode():
        for s in range(0, images.shape[0], batch):
            out[s:s + batch] = torch.softmax(model(_to_input(images[s:s + batch])), 1)[:, 1].numpy()
    return out


def _evaluate(model: nn.Module, images: np.ndarray, labels: np.ndarray) -> dict:
    p = _predict(model, images)
    pred = (p > 0.5).astype(np.int64)  # argmax of the two logits; ties go to class 0
    pos = labels == 1
    return {
        "accuracy": float(np.mean(pred == labels)),
        "recall": float(np.mean(pred[pos] == 1)) if pos.any() else 0.0,
        "recall_at_99_precision": recall_at_precision(p, labels, 0.99),
    }


def train_lenet(images, labels, image_config: ImageConfig, hand: HandGeometry | None = None,
                config: TrainConfig = TrainConfig(), val=None, log: Callable[[str], None] | None = None,
                rng: np.random.Generator | None = None, threads: int | None = None):
    """Train a :class:`LeNet` to tell good grasps (label 1) from bad (0).

    images: uint8 (M, C, S, S) made with ``image_config``; labels: (M,) 0/1.
    val: (images, labels) for validation, or None to hold out ``config.val_fraction`` of the
        exemplars (stratified, drawn with ``rng``).
    log: called with one line per epoch.
    rng: numpy Generator for the split, the initial weights and the minibatch order; default
        ``np.random.default_rng(config.seed)``.
    threads: torch threads while training (default all cores; restored afterwards).
    hand: the hand geometry of the candidates (only recorded in the history).

    Returns ``(model, history)``: the model in eval mode with the weights of the epoch of best
    validation accuracy (the earliest on ties; the last epoch without a validation set), and a
    plain dict: ``epochs`` (one dict per epoch: epoch, train_loss, train_accuracy, and with
    validation val_accuracy, val_recall, val_recall_at_99_precision, seconds), ``best_epoch``,
    ``val_accuracy`` / ``val_recall_at_99_precision`` of that epoch (None without validation),
    ``counts`` (train/val positives and negatives), ``config`` (the TrainConfig as a dict).
    """
    images, labels = _check_data(images, labels, image_config, "training")
    if rng is None:
        rng = np.random.default_rng(config.seed)
    if val is None:
        if config.val_fraction > 0:
            tr, va = _stratified_split(labels, config.val_fraction, rng)
            val_images, val_labels = images[va], labels[va]
            images, labels = images[tr], labels[tr]
        else:
            val_images = val_labels = None
    else:
        val_images, val_labels = _check_data(val[0], val[1], image_config, "validation")
        if val_images.shape[0] == 0:
            val_images = val_labels = None
    if images.shape[0] == 0:
        raise GpdInputError("no training exemplars")

    init_seed, shuffle_seed = (int(s) for s in rng.integers(0, 2**63 - 1, size=2))
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(init_seed)
        model = LeNet(image_config.channels, image_config.size)
    shuffler = torch.Generator().manual_seed(shuffle_seed)
    if config.optimizer == "adam":
        opt = torch.optim.Adam(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    else:
        opt = torch.optim.SGD(model.parameters(), lr=config.lr, momentum=config.momentum,
                              weight_decay=config.weight_decay)
    loss_fn = nn.CrossEntropyLoss()
    targets = torch.from_numpy(labels)

    counts = {"train_positives": int(labels.sum()), "train_negatives": int((labels == 0).sum()),
              "val_positives": 0 if val_labels is None else int(val_labels.sum()),
              "val_negatives": 0 if val_labels is None else int((val_labels == 0).sum())}
    history = {"epochs": [], "best_epoch": None, "val_accuracy": None, "val_recall_at_99_precision": None,
               "counts": counts, "config": dataclasses.asdict(config),
               "hand": None if hand is None else dataclasses.asdict(hand)}
    best_state, best_acc = None, -1.0

    previous_threads = torch.get_num_threads()
    torch.set_num_threads(threads or available_cores())
    try:
        n = images.shape[0]
        for epoch in range(1, config.epochs + 1):
            t0 = time.perf_counter()
            model.train()
            order = torch.randperm(n, generator=shuffler).numpy()
            total_loss, correct = 0.0, 0
            for s in range(0, n, config.batch_size):
                idx = np.sort(order[s:s + config.batch_size])  # sorted: faster gather, same batch
                x, y = _to_input(images[idx]), targets[idx]
                opt.zero_grad(set_to_none=True)
                logits = model(x)
                loss = loss_fn(logits, y)
                loss.backward()
                opt.step()
                total_loss += float(loss.detach()) * idx.size
                correct += int((logits.detach().argmax(1) == y).sum())
            model.eval()
            row = {"epoch": epoch, "train_loss": total_loss / n, "train_accuracy": correct / n}
            if val_images is not None:
                ev = _evaluate(model, val_images, val_labels)
                row.update(val_accuracy=ev["accuracy"], val_recall=ev["recall"],
                           val_recall_at_99_precision=ev["recall_at_99_precision"])
                if ev["accuracy"] > best_acc:
                    best_acc = ev["accuracy"]
                    best_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
                    history.update(best_epoch=epoch, val_accuracy=ev["accuracy"],
                                   val_recall_at_99_precision=ev["recall_at_99_precision"])
            row["seconds"] = time.perf_counter() - t0
            history["epochs"].append(row)
            if log is not None:
                line = (f"epoch {epoch}/{config.epochs}: train loss {row['train_loss']:.4f}, "
                        f"train accuracy {row['train_accuracy']:.3f}")
                if val_images is not None:
                    line += (f", val accuracy {row['val_accuracy']:.3f}, val recall at 99% precision "
                             f"{row['val_recall_at_99_precision']:.3f}")
                log(line + f" ({row['seconds']:.1f} s)")
    finally:
        torch.set_num_threads(previous_threads)

    if best_state is not None:
        model.load_state_dict(best_state)
    else:
        history["best_epoch"] = config.epochs
    model.eval()
    return model, history


def save_trained(path, model: LeNet, history: dict, image_config: ImageConfig, hand: HandGeometry,
                 counts: dict | None = None) -> None:
    """Write ``model`` with a training summary (:func:`~gpd.scoring.checkpoint.save_checkpoint`).

    counts: exemplar counts to record (e.g. objects, views, candidates, positives), merged over
    the split counts in ``history``.
    """
    summary = {
        "counts": {**history.get("counts", {}), **dict(counts or {})},
        "epochs": len(history.get("epochs", [])),
        "best_epoch": history.get("best_epoch"),
        "val_accuracy": history.get("val_accuracy"),
        "val_recall_at_99_precision": history.get("val_recall_at_99_precision"),
        "config": history.get("config"),
        "history": [{k: v for k, v in row.items() if k != "seconds"} for row in history.get("epochs", [])],
    }
    save_checkpoint(path, model, image_config, hand, input_scale=INPUT_SCALE, training=summary)
