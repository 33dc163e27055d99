"""Training the grasp classifier (:class:`~gpd.scoring.lenet.LeNet`) on labelled grasp images:
from arrays in memory (:func:`train_lenet`) or streamed from a dataset directory made by
``gpd dataset`` (:func:`train_on_dataset`, the ``gpd train`` command), and :func:`evaluate` of a
checkpoint on a dataset.

Reproducible: given the same data, configuration and seed (or numpy Generator) on the same
machine and thread count, training returns bit-identical weights. The network's initial weights
come from ``torch.manual_seed`` (inside ``torch.random.fork_rng``, so the caller's global torch
RNG is left untouched), seeded from an integer drawn from the numpy Generator. The minibatch
order: :func:`train_lenet` draws it from a ``torch.Generator`` seeded the same way;
:func:`train_on_dataset` from ``numpy.random.default_rng([shuffle_seed, epoch])``, a fresh
generator per epoch, so a resumed run needs only the two seeds to continue exactly as an
uninterrupted one would.

Files of a dataset run with ``out_path = model.pt``:

* ``model.pt``: the checkpoint of the epoch of best validation accuracy
  (:func:`~gpd.scoring.checkpoint.save_checkpoint`, atomic, rewritten when an epoch improves);
* ``model.last.pt``: the checkpoint of the last finished epoch, plus an extra key ``resume`` (the
  optimiser state, the seeds, the best epoch's weights) to continue the run with
  ``resume=``; also readable by :func:`~gpd.scoring.checkpoint.load_checkpoint`;
* ``model.curves.png``: the learning curves (:func:`gpd.viz.write_curves_png`).

The three are rewritten after every epoch, each complete or not at all.

Subnormal floats: training and evaluation turn on torch's flush-to-zero mode (subnormal results
and inputs read as 0; see :class:`_Threads` for why: 3x speed on a partly trained network), and
saved best weights have their subnormal values set to 0.
"""
from __future__ import annotations

import dataclasses
import math
import os
import sys
import tempfile
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable, Iterable

import numpy as np

from .config import ImageConfig
from .bench.metrics import classification_metrics, recall_at_precision  # noqa: F401  (recall_at_precision: part of this module's API)
from .errors import GpdInputError
from .types import HandGeometry

if TYPE_CHECKING:  # torch is imported where it is used: `gpd` commands that do not train stay quick
    import torch
    from torch import nn

    from .scoring.lenet import LeNet

INPUT_SCALE = 1.0 / 255.0
_OPTIMIZERS = ("adam", "sgd")
#: Exemplars per forward pass when predicting (validation, evaluation).
PREDICT_BATCH = 256
RESUME_FORMAT = "gpd-train-state"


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


def _check_data(images, labels, image_config: ImageConfig, what: str) -> tuple[np.ndarray, np.ndarray]:
    images = np.asarray(images)
    labels = np.asarray(labels)
    want = (image_config.num_channels, image_config.size, image_config.size)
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


def _to_input(images: np.ndarray, scale: float = INPUT_SCALE) -> torch.Tensor:
    import torch

    return torch.from_numpy(np.ascontiguousarray(images)).to(torch.float32).mul_(scale)


def _predict_batches(model: nn.Module, batches: Iterable, scale: float = INPUT_SCALE) -> tuple[np.ndarray, np.ndarray]:
    """Probabilities of class 1 (float64) and the labels (int64) over ``(images, labels)`` batches."""
    import torch

    probs, labels = [], []
    with torch.inference_mode():
        for x, y in batches:
            probs.append(torch.softmax(model(_to_input(x, scale)), 1)[:, 1].double().numpy())
            labels.append(np.asarray(y, dtype=np.int64))
    if not probs:
        return np.zeros(0), np.zeros(0, np.int64)
    return np.concatenate(probs), np.concatenate(labels)


def _predict(model: nn.Module, images: np.ndarray, batch: int = PREDICT_BATCH) -> np.ndarray:
    """(M,) float64 probabilities of class 1."""
    return _predict_batches(model, ((images[s:s + batch], np.zeros(len(images[s:s + batch]), np.int64))
                                    for s in range(0, images.shape[0], batch)))[0]


def _metrics(p: np.ndarray, labels: np.ndarray) -> dict:
    """Accuracy and recall of ``p > 0.5`` (the argmax of the two logits; ties go to class 0) and
    the recall at 99% precision."""
    m = classification_metrics(p, labels, threshold=0.5, precision=0.99)
    return {"accuracy": m["accuracy"], "recall": m["recall"], "recall_at_99_precision": m["recall_at_precision"]}


def _evaluate(model: nn.Module, images: np.ndarray, labels: np.ndarray) -> dict:
    return _metrics(_predict(model, images), labels)


# ---------------------------------------------------------------------------------------------
# The epoch loop, shared by the in-memory and the dataset trainers
# ---------------------------------------------------------------------------------------------

def _new_model(image_config: ImageConfig, init_seed: int) -> LeNet:
    import torch

    from .scoring.lenet import LeNet

    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(init_seed)
        return LeNet(image_config.num_channels, image_config.size)


def _new_optimizer(model: nn.Module, config: TrainConfig) -> torch.optim.Optimizer:
    import torch

    if config.optimizer == "adam":
        return torch.optim.Adam(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    return torch.optim.SGD(model.parameters(), lr=config.lr, momentum=config.momentum,
                           weight_decay=config.weight_decay)


def _new_history(config: TrainConfig, counts: dict) -> dict:
    return {"epochs": [], "best_epoch": None, "val_accuracy": None, "val_recall_at_99_precision": None,
            "counts": counts, "config": dataclasses.asdict(config)}


def _epoch_line(row: dict, epochs: int) -> str:
    line = (f"epoch {row['epoch']}/{epochs}: train loss {row['train_loss']:.4f}, "
            f"train accuracy {row['train_accuracy']:.3f}")
    if "val_accuracy" in row:
        line += (f", val accuracy {row['val_accuracy']:.3f}, val recall at 99% precision "
                 f"{row['val_recall_at_99_precision']:.3f}")
    return line + f" ({row['seconds']:.1f} s)"


class _NoProgress:
    def start(self, description: str, total: int) -> None:
        pass

    def advance(self, n: int) -> None:
        pass

    def close(self) -> None:
        pass


class _RichProgress(_NoProgress):
    """One rich bar on stderr: the phase (epoch i/N, validation), exemplars done, exemplars/s."""

    def __init__(self, force_terminal: bool = False):
        from rich.console import Console
        from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn,
                                   TimeElapsedColumn, TimeRemainingColumn)

        self._bar = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                             TextColumn("{task.fields[rate]}"), TimeElapsedColumn(), TimeRemainingColumn(),
                             console=Console(stderr=True, force_terminal=force_terminal or None),
                             redirect_stdout=sys.stdout.isatty())
        self._task = None
        self._bar.start()

    def start(self, description: str, total: int) -> None:
        if self._task is not None:
            self._bar.remove_task(self._task)
        self._done, self._t0 = 0, time.perf_counter()
        self._task = self._bar.add_task(description, total=total, rate="")

    def advance(self, n: int) -> None:
        self._done += n
        rate = self._done / max(time.perf_counter() - self._t0, 1e-9)
        self._bar.update(self._task, advance=n, rate=f"{rate:,.0f} exemplars/s")

    def close(self) -> None:
        self._bar.stop()


def _make_progress(progress) -> _NoProgress:
    """progress: False; True (a bar when stderr is a terminal); "always" (a bar regardless)."""
    if progress == "always" or (progress is True and sys.stderr.isatty()):
        return _RichProgress(force_terminal=progress == "always")
    return _NoProgress()


@dataclass
class _Best:
    """The best epoch so far: validation accuracy (-1 before any), epoch, weights."""

    accuracy: float = -1.0
    epoch: int | None = None
    state: dict | None = None


def _fit(model: nn.Module, opt: torch.optim.Optimizer, epochs: range, total_epochs: int,
         batches: Callable[[int], Iterable], n_train: int, validate: Callable[[nn.Module], dict] | None,
         history: dict, best: _Best, log: Callable[[str], None] | None = None,
         after_epoch: Callable[[int], None] | None = None, progress: _NoProgress | None = None) -> None:
    """Train ``model`` for ``epochs`` (1-based numbers out of ``total_epochs``).

    batches(epoch): the training ``(uint8 images, int64 labels)`` batches of that epoch.
    validate(model): metrics of the model in eval mode (None: no validation).
    Appends a row per epoch to ``history["epochs"]``; on a strictly better validation accuracy
    records the epoch in ``best`` (a copy of the weights) and in ``history``; then calls
    ``after_epoch(epoch)`` and ``log``.
    """
    import torch
    from torch import nn

    loss_fn = nn.CrossEntropyLoss()
    progress = progress or _NoProgress()
    for epoch in epochs:
        t0 = time.perf_counter()
        model.train()
        progress.start(f"epoch {epoch}/{total_epochs}", n_train)
        total_loss, correct, n = 0.0, 0, 0
        for images, labels in batches(epoch):
            x, y = _to_input(images), torch.from_numpy(labels)
            opt.zero_grad(set_to_none=True)
            logits = model(x)
            loss = loss_fn(logits, y)
            loss.backward()
            opt.step()
            total_loss += float(loss.detach()) * len(labels)
            correct += int((logits.detach().argmax(1) == y).sum())
            n += len(labels)
            progress.advance(len(labels))
        train_s = time.perf_counter() - t0
        model.eval()
        row = {"epoch": epoch, "train_loss": total_loss / max(n, 1), "train_accuracy": correct / max(n, 1)}
        if validate is not None:
            ev = validate(model)
            row.update(val_accuracy=ev["accuracy"], val_recall=ev["recall"],
                       val_recall_at_99_precision=ev["recall_at_99_precision"])
            if ev["accuracy"] > best.accuracy:
                best.accuracy, best.epoch = ev["accuracy"], epoch
                best.state = _flushed(model.state_dict())
                history.update(best_epoch=epoch, val_accuracy=ev["accuracy"],
                               val_recall_at_99_precision=ev["recall_at_99_precision"])
        else:
            best.epoch, best.state = epoch, None  # no validation: the last epoch is kept
            history["best_epoch"] = epoch
        row["seconds"] = time.perf_counter() - t0
        row["train_exemplars_per_s"] = n / max(train_s, 1e-9)
        history["epochs"].append(row)
        if after_epoch is not None:
            after_epoch(epoch)
        if log is not None:
            log(_epoch_line(row, total_epochs))


def _flushed(state: dict) -> dict:
    """A copy of a state dict with its subnormal floating-point values set to 0."""
    import torch

    out = {}
    for k, v in state.items():
        v = v.detach().clone()
        if v.is_floating_point():
            v[v.abs() < torch.finfo(v.dtype).tiny] = 0
        out[k] = v
    return out


def _flush_to_zero_on() -> bool:
    """Whether the calling thread flushes subnormal float results to zero."""
    import torch

    return float(torch.tensor(torch.finfo(torch.float32).tiny) * 0.5) == 0.0


class _Threads:
    """Set torch's thread count for a block, and turn on flush-to-zero
    (``torch.set_flush_denormal``) in the calling thread; both restored afterwards.

    Why: as the LeNet trains, weight decay drives the fc1 weights of inputs that carry no signal
    towards zero and confident predictions make tiny gradients; both end up subnormal (below
    1.2e-38), and arithmetic on subnormals is many times slower on x86 CPUs (measured: a partly
    trained 15-channel LeNet trained 3x slower than a fresh one). The mode is per thread and
    inherited by threads created later: set before torch's first parallel operation (as
    ``gpd train`` does) it covers every worker; set later, the calling thread and the workers
    started meanwhile (which keep it).
    """

    def __init__(self, threads: int | None):
        from .scoring.scorers import available_cores

        self.threads = threads or available_cores()

    def __enter__(self):
        import torch

        self.flushing = _flush_to_zero_on()
        torch.set_flush_denormal(True)
        self.previous = torch.get_num_threads()
        torch.set_num_threads(self.threads)
        return self

    def __exit__(self, *exc):
        import torch

        torch.set_num_threads(self.previous)
        if not self.flushing:
            torch.set_flush_denormal(False)
        return False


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
    import torch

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
    model = _new_model(image_config, init_seed)
    shuffler = torch.Generator().manual_seed(shuffle_seed)
    opt = _new_optimizer(model, config)

    counts = {"train_positives": int(labels.sum()), "train_negatives": int((labels == 0).sum()),
              "val_positives": 0 if val_labels is None else int(val_labels.sum()),
              "val_negatives": 0 if val_labels is None else int((val_labels == 0).sum())}
    history = _new_history(config, counts)
    history["hand"] = None if hand is None else dataclasses.asdict(hand)
    best = _Best()
    n = images.shape[0]

    def batches(epoch):
        order = torch.randperm(n, generator=shuffler).numpy()
        for s in range(0, n, config.batch_size):
            idx = np.sort(order[s:s + config.batch_size])  # sorted: faster gather, same batch
            yield images[idx], labels[idx]

    validate = None if val_images is None else (lambda m: _evaluate(m, val_images, val_labels))
    with _Threads(threads):
        _fit(model, opt, range(1, config.epochs + 1), config.epochs, batches, n, validate, history, best, log)
    model.load_state_dict(best.state if best.state is not None else _flushed(model.state_dict()))
    model.eval()
    return model, history


def _summary(history: dict, counts: dict | None = None, keep_timing: bool = False) -> dict:
    rows = history.get("epochs", [])
    if not keep_timing:
        rows = [{k: v for k, v in row.items() if k not in ("seconds", "train_exemplars_per_s")} for row in rows]
    return {
        "counts": {**history.get("counts", {}), **dict(counts or {})},
        "epochs": len(history.get("epochs", [])),
        "best_epoch": history.get("best_epoch"),
        "val_accuracy": history.get("val_accuracy"),
        "val_recall_at_99_precision": history.get("val_recall_at_99_precision"),
        "config": history.get("config"),
        "history": [dict(row) for row in rows],
    }


def save_trained(path, model: LeNet, history: dict, image_config: ImageConfig, hand: HandGeometry,
                 counts: dict | None = None) -> None:
    """Write ``model`` with a training summary (:func:`~gpd.scoring.checkpoint.save_checkpoint`).

    counts: exemplar counts to record (e.g. objects, views, candidates, positives), merged over
    the split counts in ``history``.
    """
    from .scoring.checkpoint import save_checkpoint

    save_checkpoint(path, model, image_config, hand, input_scale=INPUT_SCALE, training=_summary(history, counts))


# ---------------------------------------------------------------------------------------------
# Training on a dataset directory
# ---------------------------------------------------------------------------------------------

def side_paths(out_path) -> dict:
    """The files written beside the checkpoint ``out_path``: ``last`` (``<stem>.last.pt``) and
    ``curves`` (``<stem>.curves.png``), the stem being ``out_path`` without its extension."""
    stem = os.path.splitext(os.fspath(out_path))[0]
    return {"last": stem + ".last.pt", "curves": stem + ".curves.png"}


def _check_writable(path, flag: str = "-o") -> str:
    """GpdInputError (naming ``flag``) when ``path`` could not be written: missing directory, a
    directory itself, or a directory without write permission."""
    from .io.atomic import check_destination

    try:
        path = check_destination(path)
    except GpdInputError as e:
        raise GpdInputError(f"{flag} {e}") from None
    directory = os.path.dirname(os.path.abspath(path))
    if not os.access(directory, os.W_OK | os.X_OK):
        raise GpdInputError(f"{flag} {path}: directory {directory} is not writable")
    return path


def _load_resume(path) -> tuple:
    """(checkpoint, resume state, the file read) of ``path``: a ``.last.pt`` file, or a best
    checkpoint whose ``.last.pt`` sibling exists."""
    import torch

    from .scoring.checkpoint import load_checkpoint

    path = os.fspath(path)
    candidates = [path] + ([side_paths(path)["last"]] if not path.endswith(".last.pt") else [])
    def load(p):
        try:
            return load_checkpoint(p)
        except GpdInputError as e:  # one line naming the file; say which option gave it
            raise GpdInputError(f"--resume {e}") from None

    ck = load(path)
    for p in candidates:
        if not os.path.isfile(p):
            continue
        if p != path:
            ck = load(p)
        try:
            state = torch.load(p, map_location="cpu", weights_only=True).get("resume")
        except Exception as e:  # load_checkpoint read it a moment ago; anything here is corruption
            raise GpdInputError(f"--resume {p}: unreadable ({' '.join(str(e).split())[:100]})") from None
        if isinstance(state, dict) and state.get("format") == RESUME_FORMAT:
            return ck, state, p
    raise GpdInputError(f"--resume {path}: no training state to resume (neither it nor "
                        f"{side_paths(path)['last']} holds one)")


_RESUMABLE_FIELDS = [f.name for f in dataclasses.fields(TrainConfig) if f.name != "epochs"]


def _config_differences(stored: dict, config: TrainConfig) -> list[str]:
    out = []
    for name in _RESUMABLE_FIELDS:
        mine = getattr(config, name)
        if name in stored and stored[name] != mine:
            out.append(f"{name} {mine!r} (now) vs {stored[name]!r} (resumed run)")
    return out


@dataclass
class _Plan:
    """Everything :func:`train_on_dataset` checked before any work."""

    train: object
    val: object
    config: TrainConfig
    out_path: str
    by: str
    resume: tuple | None  # (checkpoint, state, path)
    threads: int | None


def _plan(dataset_dir, image_channels, config: TrainConfig, out_path, by: str, resume, threads) -> _Plan:
    from .training_data import DatasetIndex

    if not isinstance(config, TrainConfig):
        raise TypeError("config must be a TrainConfig")
    if threads is not None and (isinstance(threads, bool) or not isinstance(threads, int) or threads < 1):
        raise GpdInputError(f"threads: must be a positive integer, got {threads!r}")
    out_path = _check_writable(out_path)
    for p in side_paths(out_path).values():
        _check_writable(p)
    train = DatasetIndex(dataset_dir, "train", by, image_channels)
    val = DatasetIndex(dataset_dir, "val", by, image_channels)
    if len(train) == 0:
        raise GpdInputError(f"{dataset_dir}: no training exemplars under the {by} split")
    res = None
    if resume is not None:
        ck, state, path = resume if isinstance(resume, tuple) else _load_resume(resume)
        t = ck.training
        problems = []
        if ck.image_config.channels != train.channels:
            problems.append(f"{train.channels} channels (now) vs {ck.image_config.channels} (resumed run)")
        if t.get("split") != by:
            problems.append(f"split {by!r} (now) vs {t.get('split')!r} (resumed run)")
        mine, theirs = train.fingerprint(), t.get("dataset") or {}
        for k in ("code_version", "seed", "channels", "counts"):
            if mine.get(k) != theirs.get(k):
                problems.append(f"dataset {k} {mine.get(k)!r} (now) vs {theirs.get(k)!r} (resumed run)")
        problems += _config_differences(t.get("config") or {}, config)
        if problems:
            raise GpdInputError(f"--resume {path}: a different run: {'; '.join(problems)}")
        done = int(state.get("epoch", 0))
        if config.epochs <= done:
            raise GpdInputError(f"--resume {path}: already trained {done} epoch(s); ask for more than "
                                f"{done} (epochs {config.epochs})")
        res = (ck, state, path)
    return _Plan(train, val, config, out_path, by, res, threads)


def _write_outputs(plan: _Plan, model: LeNet, opt, best: _Best, history: dict, summary_extra: dict,
                   seeds: tuple[int, int], epoch: int) -> None:
    """After epoch ``epoch``: the best checkpoint (its weights, the summary so far), the
    last-epoch checkpoint with the resume state, and the learning curves; each atomically."""
    import torch

    from . import viz
    from .io.atomic import write_atomic
    from .scoring.checkpoint import save_checkpoint

    image, hand = plan.train.image_config, plan.train.hand
    summary = {**_summary(history, keep_timing=True), **summary_extra}
    best_model = _new_model(image, 0)  # subnormal weights flushed: quick to score with, any thread mode
    best_model.load_state_dict(best.state if best.state is not None else _flushed(model.state_dict()))
    save_checkpoint(plan.out_path, best_model, image, hand, input_scale=INPUT_SCALE, training=summary)

    paths = side_paths(plan.out_path)
    directory = os.path.dirname(os.path.abspath(paths["last"]))
    fd, staging = tempfile.mkstemp(prefix=".tmp-stage-", suffix=".pt", dir=directory)
    os.close(fd)
    try:
        save_checkpoint(staging, model, image, hand, input_scale=INPUT_SCALE, training=summary)
        payload = torch.load(staging, map_location="cpu", weights_only=True)
        payload["resume"] = {
            "format": RESUME_FORMAT, "epoch": int(epoch), "init_seed": int(seeds[0]),
            "shuffle_seed": int(seeds[1]), "optimizer": opt.state_dict(),
            "best_accuracy": float(best.accuracy), "best_epoch": best.epoch,
            "best_state": None if best.state is None or best.epoch == epoch else best.state,
        }
        write_atomic(paths["last"], lambda f: torch.save(payload, f))
    finally:
        if os.path.exists(staging):
            os.unlink(staging)

    rows = history["epochs"]
    curves = {"train loss": [r["train_loss"] for r in rows],
              "train accuracy": [r["train_accuracy"] for r in rows]}
    if any("val_accuracy" in r for r in rows):
        curves["val accuracy"] = [r.get("val_accuracy") for r in rows]
        curves["val recall at 99% precision"] = [r.get("val_recall_at_99_precision") for r in rows]
    viz.write_curves_png(paths["curves"], curves, title=os.path.basename(plan.out_path))


def _run(plan: _Plan, rng: np.random.Generator | None, log, progress, init=None) -> tuple[LeNet, dict]:
    from .training_data import iterate_batches

    config, train, val = plan.config, plan.train, plan.val
    image = train.image_config
    tc, vc = train.counts, val.counts
    counts = {"train_positives": tc["positive"], "train_negatives": tc["negative"],
              "val_positives": vc["positive"], "val_negatives": vc["negative"]}
    summary_extra = {"dataset": train.fingerprint(), "split": plan.by, "channels": train.channels,
                     "resumed_at": []}
    history = _new_history(config, counts)
    best = _Best()
    if plan.resume is None:
        if rng is None:
            rng = np.random.default_rng(config.seed)
        seeds = tuple(int(s) for s in rng.integers(0, 2**63 - 1, size=2))
        model = _new_model(image, seeds[0])
        if init is not None:  # (checkpoint, path): fine-tune its weights instead of random ones
            init[0].check_compatible(image, train.hand)
            model.load_state_dict(init[0].model.state_dict())
            summary_extra["init"] = os.path.abspath(init[1])
            summary_extra["init_training"] = dict(init[0].training)  # the starting point's own summary: the lineage
        opt = _new_optimizer(model, config)
        first = 1
    else:
        ck, state, _ = plan.resume
        t = ck.training
        seeds = (int(state["init_seed"]), int(state["shuffle_seed"]))
        model = _new_model(image, seeds[0])
        model.load_state_dict(ck.model.state_dict())
        opt = _new_optimizer(model, config)
        opt.load_state_dict(state["optimizer"])
        first = int(state["epoch"]) + 1
        history["epochs"] = [dict(r) for r in t.get("history", [])][:first - 1]
        history.update(best_epoch=t.get("best_epoch"), val_accuracy=t.get("val_accuracy"),
                       val_recall_at_99_precision=t.get("val_recall_at_99_precision"))
        best.accuracy = float(state.get("best_accuracy", -1.0))
        best.epoch = state.get("best_epoch")
        best.state = state.get("best_state")
        if best.state is None and best.epoch is not None and val is not None and len(val):
            best.state = _flushed(model.state_dict())
        summary_extra["resumed_at"] = list(t.get("resumed_at") or []) + [first - 1]
        summary_extra.update({k: t[k] for k in ("init", "init_training") if k in t})  # a resumed fine-tune
    summary_extra["seeds"] = {"init": seeds[0], "shuffle": seeds[1]}

    def batches(epoch):
        return iterate_batches(train, config.batch_size, np.random.default_rng([seeds[1], epoch]))

    def validate(m):
        progress_bar.start(f"epoch {len(history['epochs']) + 1}/{config.epochs} validation", len(val))
        p, y = _predict_batches(m, _counting(iterate_batches(val, PREDICT_BATCH, None), progress_bar))
        return _metrics(p, y)

    def after_epoch(epoch):
        _write_outputs(plan, model, opt, best, history, summary_extra, seeds, epoch)

    progress_bar = _make_progress(progress)
    try:
        with _Threads(plan.threads) as th:
            summary_extra["threads"] = th.threads
            _fit(model, opt, range(first, config.epochs + 1), config.epochs, batches, len(train),
                 validate if len(val) else None, history, best, log, after_epoch, progress_bar)
    finally:
        progress_bar.close()
    model.load_state_dict(best.state if best.state is not None else _flushed(model.state_dict()))
    model.eval()
    return model, {**_summary(history, keep_timing=True), **summary_extra}


def _counting(batches, progress):
    for x, y in batches:
        yield x, y
        progress.advance(len(y))


def train_on_dataset(dataset_dir, image_channels: int | str | None, config: TrainConfig, out_path, by: str = "view",
                     resume=None, log: Callable[[str], None] | None = None, progress=True,
                     rng: np.random.Generator | None = None, threads: int | None = None) -> tuple[LeNet, dict]:
    """Train a :class:`LeNet` on the ``train`` part of a dataset directory, validating on its
    ``val`` part after every epoch, streaming the images (:mod:`gpd.training_data`).

    image_channels: the channel layout: 15, 12, 3, 1 or "approach3" (channels the dataset holds,
        picked by name, or derives from them: :class:`gpd.training_data.DatasetIndex`), None
        for the dataset's own.
    config: the :class:`TrainConfig` (``val_fraction`` is unused: the manifest's split decides).
    out_path: the checkpoint of the best validation accuracy (the earliest on ties; the last
        epoch without validation exemplars); ``<stem>.last.pt`` and ``<stem>.curves.png`` beside
        it (see the module doc). Inputs are scaled by :data:`INPUT_SCALE`.
    by: the split, "view" or "object" (:func:`gpd.dataset.manifest.split_mask`).
    resume: a ``.last.pt`` file, or a checkpoint with one beside it: continue that run from its
        last finished epoch (weights, optimiser state, epoch count, seeds) up to
        ``config.epochs``; the dataset, split, channels and every other config field must match.
        The result equals an uninterrupted run's (same machine and thread count).
    log: called with one line per epoch. progress: True for a rich bar on stderr when it is a
        terminal, "always" to force it, False for none.
    rng: draws the initial-weight and shuffle seeds (default ``default_rng(config.seed)``;
        unused when resuming). threads: torch threads (default all cores).

    Returns ``(model, summary)``: the best epoch's model (eval mode) and the training summary
    stored in the checkpoint: ``dataset`` (path, code_version, seed, channels, counts), ``split``,
    ``channels``, ``counts`` (train/val positives and negatives), ``epochs``, ``history`` (a row
    per epoch: losses, accuracies, val recall at 99% precision, seconds, exemplars/s),
    ``best_epoch``, ``val_accuracy``, ``val_recall_at_99_precision``, ``config``, ``seeds``,
    ``threads``, ``resumed_at``, ``seconds``. Bad input is a GpdInputError before any work.
    """
    plan = _plan(dataset_dir, image_channels, config, out_path, by, resume, threads)
    return _run(plan, rng, log, progress)


def predict_dataset(checkpoint_path, dataset_dir, part: str = "all", by: str = "view",
                    threads: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
    """A checkpoint's probabilities on ``part`` of a dataset: scores (N,) float64, labels (N,)
    int64, the object name of each exemplar (N,) str, and ``{"counts", "dataset", "channels"}``.

    The dataset must hold the model's channels (a subset is picked by name) and have been made
    with the model's image volume and hand (else GpdInputError).
    """
    from .scoring.checkpoint import load_checkpoint
    from .training_data import DatasetIndex, iterate_batches

    ck = load_checkpoint(checkpoint_path)
    index = DatasetIndex(dataset_dir, part, by, ck.image_config.channels)
    ck.check_compatible(index.image_config, index.hand)
    if len(index) == 0:
        raise GpdInputError(f"{dataset_dir}: no exemplars in the {part!r} part under the {by} split")
    with _Threads(threads):
        p, y = _predict_batches(ck.model, iterate_batches(index, PREDICT_BATCH, None), ck.input_scale)
    objects = np.repeat(np.array([s.object for s in index.shards]), [len(s.rows) for s in index.shards])
    return p, y, objects, {"counts": index.counts, "dataset": index.fingerprint(), "channels": index.channels}


def evaluate(checkpoint_path, dataset_dir, part: str = "all", by: str = "view", threads: int | None = None) -> dict:
    """Accuracy and recall at 99% precision of a checkpoint on ``part`` of a dataset.

    Returns ``accuracy``, ``recall`` (at the 0.5 threshold), ``recall_at_99_precision``, ``n``,
    ``counts`` (``negative``/``positive``), ``part``, ``by`` and ``dataset`` (its fingerprint).
    """
    p, y, _, info = predict_dataset(checkpoint_path, dataset_dir, part, by, threads)
    return {**_metrics(p, y), "n": int(len(y)), "counts": info["counts"], "part": part, "by": by,
            "dataset": info["dataset"]}


# ---------------------------------------------------------------------------------------------
# gpd train
# ---------------------------------------------------------------------------------------------

_DEFAULTS = {"epochs": 10, "batch": 64, "lr": 1e-3, "weight_decay": TrainConfig.weight_decay,
             "optimizer": "adam", "seed": 0, "split": "view"}


def add_train_parser(subparsers):
    """Register ``gpd train`` on an argparse subparsers object; returns the parser."""
    p = subparsers.add_parser(
        "train", help="train the grasp classifier (LeNet) on a dataset made by `gpd dataset`",
        description="Train the LeNet on the train part of DATASET, validating on its val part every "
                    "epoch; writes the best epoch's checkpoint to -o, <stem>.last.pt (to --resume) "
                    "and <stem>.curves.png beside it.")
    p.add_argument("dataset", metavar="DATASET", help="dataset directory (manifest.json + shards/)")
    p.add_argument("-o", "--output", required=True, metavar="MODEL.pt", help="checkpoint to write")
    p.add_argument("--channels", metavar="LAYOUT", help="image channel layout: 15, 12, 3, 1 or approach3 "
                                                        "(default: the dataset's)")
    p.add_argument("--epochs", type=int, help=f"passes over the training part (default {_DEFAULTS['epochs']}; "
                                              "with --resume, the new total)")
    p.add_argument("--batch", type=int, help=f"minibatch size (default {_DEFAULTS['batch']})")
    p.add_argument("--lr", type=float, help=f"learning rate (default {_DEFAULTS['lr']:g})")
    p.add_argument("--weight-decay", type=float, help=f"L2 penalty (default {_DEFAULTS['weight_decay']:g})")
    p.add_argument("--optimizer", choices=_OPTIMIZERS, help="adam (default) or sgd (momentum 0.9)")
    p.add_argument("--seed", type=int, help="seed of the initial weights and the batch order (default 0)")
    p.add_argument("--split", choices=("view", "object"),
                   help="hold out the manifest's validation views of every object (default) or its validation objects")
    p.add_argument("--resume", metavar="CKPT", help="continue the run of CKPT (its .last.pt) up to --epochs")
    p.add_argument("--init", metavar="CKPT", help="start from the weights of CKPT (fine-tuning; same channels, "
                                                  "image settings and hand) instead of random ones")
    p.add_argument("--test", metavar="DATASET", help="at the end, evaluate the best checkpoint on all of this "
                                                     "dataset and record the figures in the checkpoint")
    p.add_argument("--threads", type=int, help="CPU threads for torch (default: all)")
    p.add_argument("--progress", choices=("auto", "always", "never"), default="auto",
                   help="progress bar on stderr: auto (when it is a terminal), always, never")
    p.set_defaults(func=cmd_train)
    return p


def _positive(flag: str, v, zero_ok: bool = False):
    if v is None:
        return
    ok = math.isfinite(v) and (v >= 0 if zero_ok else v > 0)
    if not ok:
        raise GpdInputError(f"{flag}: must be {'>= 0' if zero_ok else 'positive'}, got {v}")


def _layout_flag(v):
    """The canonical layout of ``--channels`` (None when not given); GpdInputError when unknown."""
    from .encoding.layout import CHANNEL_LAYOUTS, layout_key

    if v is None:
        return None
    try:
        return layout_key(v)
    except ValueError:
        raise GpdInputError(f"--channels: must be one of {', '.join(CHANNEL_LAYOUTS)}, got {v}") from None


def _config_from_args(args, stored: dict | None) -> tuple[TrainConfig, str]:
    """The TrainConfig and split from the flags; with a resumed run, unset flags take its values."""
    for flag, v, zero in (("--epochs", args.epochs, False), ("--batch", args.batch, False),
                          ("--lr", args.lr, False), ("--weight-decay", args.weight_decay, True),
                          ("--threads", args.threads, False)):
        _positive(flag, v, zero_ok=zero)
    if args.seed is not None and args.seed < 0:
        raise GpdInputError(f"--seed: must be >= 0, got {args.seed}")
    _layout_flag(args.channels)
    src = dict(_DEFAULTS)
    if stored is not None:
        cfg = stored.get("config") or {}
        src.update({k: cfg[f] for k, f in (("epochs", "epochs"), ("batch", "batch_size"), ("lr", "lr"),
                                           ("weight_decay", "weight_decay"), ("optimizer", "optimizer"),
                                           ("seed", "seed")) if f in cfg})
        src["split"] = stored.get("split", src["split"])
        for flag, name in (("--batch", "batch"), ("--lr", "lr"), ("--weight-decay", "weight_decay"),
                           ("--optimizer", "optimizer"), ("--seed", "seed"), ("--split", "split")):
            given = getattr(args, name)
            if given is not None and given != src[name]:
                raise GpdInputError(f"{flag} {given}: the resumed run used {src[name]}; leave it out or "
                                    f"start a new run")
    pick = {k: (getattr(args, k) if getattr(args, k) is not None else src[k]) for k in src}
    extra = {}
    if stored is not None:  # settings gpd train does not expose: keep the resumed run's
        extra = {k: v for k, v in (stored.get("config") or {}).items() if k in ("momentum", "val_fraction")}
    config = TrainConfig(epochs=pick["epochs"], batch_size=pick["batch"], lr=pick["lr"],
                         weight_decay=pick["weight_decay"], optimizer=pick["optimizer"], seed=pick["seed"],
                         **extra)
    return config, pick["split"]


def cmd_train(args) -> int:
    """``gpd train``: check everything, train, optionally test, print a summary."""
    import torch

    torch.set_flush_denormal(True)  # before torch starts its worker threads, so they inherit it
    from .scoring.checkpoint import Checkpoint, load_checkpoint, save_checkpoint
    from .training_data import DatasetIndex

    if not os.path.isdir(args.dataset):
        raise GpdInputError(f"{args.dataset}: no such dataset directory")
    stored = resume = None
    channels = _layout_flag(args.channels)
    init = None
    if getattr(args, "init", None):
        if args.resume:
            raise GpdInputError("--init: not with --resume (a resumed run keeps its own weights)")
        init = (load_checkpoint(args.init), args.init)
        channels = channels if channels is not None else init[0].image_config.channels
    if args.resume:
        resume = _load_resume(args.resume)
        ck, stored = resume[0], resume[0].training
        if channels is not None and channels != ck.image_config.channels:
            raise GpdInputError(f"--channels {channels}: the resumed run used {ck.image_config.channels}")
        channels = ck.image_config.channels
    config, split = _config_from_args(args, stored)
    plan = _plan(args.dataset, channels, config, args.output, split, resume, args.threads)
    test = None
    if args.test:
        if not os.path.isdir(args.test):
            raise GpdInputError(f"--test {args.test}: no such dataset directory")
        test = DatasetIndex(args.test, "all", "view", plan.train.channels)
        if len(test) == 0:
            raise GpdInputError(f"--test {args.test}: holds no exemplars")
        Checkpoint(None, plan.train.image_config, plan.train.hand, INPUT_SCALE,
                   path=f"--test {args.test}").check_compatible(test.image_config, test.hand)

    tc, vc = plan.train.counts, plan.val.counts
    print(f"{args.dataset}: {len(plan.train)} training exemplars ({tc['positive']} positive), "
          f"{len(plan.val)} validation ({vc['positive']} positive), {split} split, "
          f"{plan.train.channels} layout ({plan.train.num_channels} channels), {plan.train.size} px images")
    if len(plan.val) == 0:
        print(f"note: no validation exemplars under the {split} split; keeping the last epoch", file=sys.stderr)
    if plan.resume is not None:
        print(f"resuming {plan.resume[2]} after epoch {plan.resume[1]['epoch']}")
    progress = {"auto": True, "always": "always", "never": False}[args.progress]
    if init is not None:
        init[0].check_compatible(plan.train.image_config, plan.train.hand)
        print(f"starting from the weights of {init[1]}")
    model, summary = _run(plan, None, lambda line: print(line, flush=True), progress, init)
    paths = side_paths(plan.out_path)
    line = f"wrote {plan.out_path} (best epoch {summary['best_epoch']}"
    if summary.get("val_accuracy") is not None:
        line += (f": val accuracy {summary['val_accuracy']:.3f}, recall at 99% precision "
                 f"{summary['val_recall_at_99_precision']:.3f}")
    print(line + f"), {paths['last']}, {paths['curves']}")
    if test is not None:
        result = evaluate(plan.out_path, args.test, "all", threads=args.threads)
        ck = load_checkpoint(plan.out_path)
        training = {**ck.training, "test": result}
        save_checkpoint(plan.out_path, ck.model, ck.image_config, ck.hand, ck.input_scale, training=training)
        print(f"test {args.test}: {result['n']} exemplars, accuracy {result['accuracy']:.3f}, recall at 99% "
              f"precision {result['recall_at_99_precision']:.3f} (recorded in {plan.out_path})")
    return 0
