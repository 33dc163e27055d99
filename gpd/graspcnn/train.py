"""Training GraspCNN on Cornell images (the paper's section IV.B): random 85/15 image split,
random translation and rotation, centre crop 416, sum-squared error, SGD with momentum."""
from __future__ import annotations

import logging
import math
import time
from dataclasses import asdict, dataclass

import numpy as np
import torch

from .config import CircleTrainConfig  # noqa: F401  (re-exported: its home was here)
from .cornell import CROP, CornellImage, augment, split_images
from .evaluate import evaluate_circles
from .network import STRIDE, CircleDetector, GraspCNN, InputScaling, circle_loss, encode_targets, to_input

log = logging.getLogger(__name__)


@dataclass
class CircleTrainResult:
    detector: CircleDetector
    history: list[dict]
    train_names: list[str]
    test_names: list[str]
    seconds: float
    extra_images: int = 0

    def summary(self, config: CircleTrainConfig) -> dict:
        cfg = asdict(config)
        return {"config": cfg, "train_images": self.train_names, "test_images": self.test_names,
                "history": self.history, "seconds": self.seconds, "extra_images": self.extra_images,
                "final": self.history[-1] if self.history else {}}


def _batch(images: list[CornellImage], rng: np.random.Generator, cfg: CircleTrainConfig):
    crops, circles = [], []
    for im in images:
        rgb, c = augment(im, rng, max_shift=cfg.max_shift_px, max_rotation=cfg.max_rotation)
        crops.append(rgb)
        circles.append(c)
    target, mask = encode_targets(circles, (CROP // STRIDE, CROP // STRIDE))
    return np.stack(crops), torch.from_numpy(target), torch.from_numpy(mask)


def train_circles(images: list[CornellImage], cfg: CircleTrainConfig = CircleTrainConfig(),
                  progress=None, scaling: InputScaling = InputScaling(),
                  extra: list[CornellImage] = ()) -> CircleTrainResult:
    """Train a GraspCNN from scratch on the training part of the random split of ``images``,
    plus every image of ``extra`` (e.g. rendered ones; never held out).

    Every ``cfg.eval_every`` epochs (and at the end) the history gets the mean training loss and
    both accuracies on the held-out images. ``progress(epoch, record)`` is called after every
    epoch. Deterministic for given seeds on one machine and thread count.
    """
    split_rng = np.random.default_rng(cfg.split_seed)
    train_idx, test_idx = split_images(len(images), split_rng, cfg.test_fraction)
    train = [images[i] for i in train_idx]
    test = [images[i] for i in test_idx]
    cornell_train = list(train)
    train = train + list(extra)
    rng = np.random.default_rng(cfg.seed)
    torch.manual_seed(cfg.seed)
    model = GraspCNN(cfg.model)
    params = model.parameters()
    if cfg.optimizer == "sgd":
        opt = torch.optim.SGD(params, lr=cfg.lr, momentum=cfg.momentum, weight_decay=cfg.weight_decay)
    else:
        opt = torch.optim.Adam(params, lr=cfg.lr, weight_decay=cfg.weight_decay)
    sched = (torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=cfg.epochs) if cfg.schedule == "cosine"
             else None)
    detector = CircleDetector(model, scaling)
    history: list[dict] = []
    t0 = time.perf_counter()
    for epoch in range(1, cfg.epochs + 1):
        model.train()
        order = rng.permutation(len(train))
        losses = []
        for s in range(0, len(order), cfg.batch):
            rgb, target, mask = _batch([train[i] for i in order[s:s + cfg.batch]], rng, cfg)
            pred = model(to_input(rgb, scaling))
            loss = circle_loss(pred, target, mask, no_object_weight=cfg.no_object_weight,
                               coord_weight=cfg.coord_weight)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            losses.append(loss.item())
        if sched is not None:
            sched.step()
        record = {"epoch": epoch, "loss": float(np.mean(losses)), "seconds": time.perf_counter() - t0}
        if epoch % cfg.eval_every == 0 or epoch == cfg.epochs:
            for part, ims in (("test", test), ("train", cornell_train if cfg.eval_train else [])):
                ev = evaluate_circles(detector, ims) if ims else {}
                record.update({f"{part}_{k}": ev[k] for k in ("circle_accuracy", "rectangle_accuracy",
                                                               "above_threshold") if k in ev})
        history.append(record)
        log.info("epoch %d %s", epoch, record)
        if progress is not None:
            progress(epoch, record)
        if not math.isfinite(record["loss"]):
            raise FloatingPointError(f"GraspCNN training diverged at epoch {epoch} (loss {record['loss']})")
    model.eval()
    return CircleTrainResult(detector, history, [im.name for im in cornell_train], [im.name for im in test],
                             time.perf_counter() - t0, len(extra))
