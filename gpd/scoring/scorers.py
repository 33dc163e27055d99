"""Scorers: give each grasp candidate a probability of being a good grasp.

A scorer has ``needs_images`` (whether :meth:`Scorer.score` needs the grasp images),
``image_config`` (the :class:`~gpd.config.ImageConfig` its images must be made with; None when it
needs none) and ``score(grasps, images) -> Grasps``, which returns ``grasps.with_scores(p)`` with
``p`` (M,) float64 in [0, 1]. Image scorers also have ``score_images(images) -> p`` for uint8
image batches (M, C, S, S).
"""
from __future__ import annotations

import copy
import os

import numpy as np
import torch

from ..config import ImageConfig
from ..errors import GpdInputError
from ..types import ANTIPODAL_FULL, ANTIPODAL_HALF, ANTIPODAL_NONE, ANTIPODAL_UNKNOWN, Grasps
from .checkpoint import Checkpoint, load_checkpoint


def available_cores() -> int:
    """CPU cores this process may run on (the affinity mask where the OS has one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def check_reflections(names, what: str = "reflections", given=None) -> tuple[str, ...]:
    """``names`` as a tuple when each is a distinct name of :data:`gpd.encoding.images.REFLECTIONS`;
    else GpdInputError naming ``what`` and showing ``given`` (default the names)."""
    from ..encoding.images import REFLECTIONS

    names = tuple(names)
    if any(n not in REFLECTIONS for n in names) or len(set(names)) != len(names):
        shown = repr(given) if given is not None else repr(list(names))
        raise GpdInputError(f"{what}: need distinct names from {', '.join(REFLECTIONS)}, got {shown}")
    return names


def parse_reflections(flag: str, text: str) -> tuple[str, ...]:
    """The reflections a command line names (``closing``, ``axis``, ``closing+axis``, comma
    separated; ``none`` or an empty string: none), for :class:`LeNetScorer`; GpdInputError
    naming ``flag`` on an unknown or repeated name."""
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    return () if names == ("none",) else check_reflections(names, flag, text)


class Scorer:
    """Base of the scorers; subclasses implement :meth:`probabilities`."""

    needs_images: bool = False
    image_config: ImageConfig | None = None
    #: names of :data:`gpd.encoding.images.REFLECTIONS` whose images :func:`gpd.pipeline.score_candidates`
    #: also scores, averaging the probabilities (image scorers only)
    reflections: tuple[str, ...] = ()

    def probabilities(self, grasps: Grasps, images: np.ndarray | None) -> np.ndarray:
        """(M,) float64 in [0, 1], one per grasp."""
        raise NotImplementedError

    def score(self, grasps: Grasps, images: np.ndarray | None = None) -> Grasps:
        """``grasps`` with their scores set (a new batch)."""
        p = np.asarray(self.probabilities(grasps, images), dtype=np.float64)
        if p.shape != (len(grasps),):
            raise RuntimeError(f"{type(self).__name__}: {p.shape[0]} scores for {len(grasps)} grasps")
        return grasps.with_scores(p)


class AntipodalScorer(Scorer):
    """The geometric label as a score: FULL 1.0, HALF 0.5, NONE 0.0; needs no images.

    GpdInputError when a grasp has no antipodal label (-1): run the antipodal test first.
    """

    needs_images = False
    image_config = None
    VALUES = {ANTIPODAL_FULL: 1.0, ANTIPODAL_HALF: 0.5, ANTIPODAL_NONE: 0.0}

    def probabilities(self, grasps: Grasps, images=None) -> np.ndarray:
        labels = grasps.antipodal.astype(np.int64)
        unknown = int(np.count_nonzero(labels == ANTIPODAL_UNKNOWN))
        if unknown:
            raise GpdInputError(f"antipodal scorer: {unknown} of {len(grasps)} grasps have no antipodal "
                                "label; run the antipodal test on the candidates first")
        bad = sorted(set(np.unique(labels).tolist()) - set(self.VALUES))
        if bad:
            raise GpdInputError(f"antipodal scorer: invalid antipodal label(s) {bad}")
        table = np.array([self.VALUES[ANTIPODAL_NONE], self.VALUES[ANTIPODAL_HALF], self.VALUES[ANTIPODAL_FULL]])
        return table[labels]


class LeNetScorer(Scorer):
    """Scores grasp images with a trained network (:func:`~gpd.scoring.checkpoint.load_checkpoint`).

    Inference: float32, images times the checkpoint's ``input_scale``, softmax probability of
    class 1, in batches of ``batch_size`` under ``torch.inference_mode()`` with the weights and
    inputs in channels-last layout (about twice as fast on CPU as the default layout), on
    ``threads`` cores (default: all this process may use; the previous torch thread count is
    restored afterwards).

    ``reflections``: names of :data:`gpd.encoding.images.REFLECTIONS`; :func:`gpd.pipeline.score_candidates`
    then scores each hand as the mean of the network's probabilities for its own image and for
    the image of its frame under each reflection (the same physical grasp seen in the mirror), at
    one more encoding and forward pass per reflection. Default none: the hand's image alone.

    Deterministic: the last, partial batch is padded to ``batch_size``, so every batch has the same
    shape and a grasp's score does not depend on which other grasps are scored with it; for a
    given checkpoint, ``batch_size`` and thread count the same image always gives the same bytes.
    (Another batch size or thread count may change scores in the last bits.)
    """

    needs_images = True

    def __init__(self, checkpoint: Checkpoint, batch_size: int = 64, threads: int | None = None,
                 reflections: tuple[str, ...] = ()):
        self.reflections = check_reflections(reflections)
        if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1:
            raise GpdInputError(f"batch_size: must be a positive integer, got {batch_size!r}")
        if threads is not None and (isinstance(threads, bool) or not isinstance(threads, int) or threads < 1):
            raise GpdInputError(f"threads: must be a positive integer, got {threads!r}")
        self.checkpoint = checkpoint
        self.image_config = checkpoint.image_config
        self.batch_size = batch_size
        self.threads = threads
        self._scale = float(checkpoint.input_scale)
        model = copy.deepcopy(checkpoint.model).eval()
        for p in model.parameters():
            p.requires_grad_(False)
        self._model = model.to(memory_format=torch.channels_last)

    @classmethod
    def from_path(cls, path, batch_size: int = 64, threads: int | None = None,
                  reflections: tuple[str, ...] = ()) -> "LeNetScorer":
        return cls(load_checkpoint(path), batch_size=batch_size, threads=threads, reflections=reflections)

    def check_compatible(self, image_config: ImageConfig, hand) -> None:
        """See :meth:`Checkpoint.check_compatible`."""
        self.checkpoint.check_compatible(image_config, hand)

    def _check_images(self, images) -> np.ndarray:
        images = np.asarray(images)
        cfg = self.image_config
        want = (cfg.num_channels, cfg.size, cfg.size)
        if images.ndim != 4 or images.shape[1:] != want:
            raise GpdInputError(f"{self.checkpoint.path}: expects images of shape (M, {want[0]}, {want[1]}, "
                                f"{want[2]}), got {images.shape}")
        if images.dtype != np.uint8:
            raise GpdInputError(f"{self.checkpoint.path}: expects uint8 images, got {images.dtype}")
        return images

    def score_images(self, images: np.ndarray) -> np.ndarray:
        """uint8 (M, C, S, S) -> (M,) float64 probabilities of a good grasp, in [0, 1]."""
        images = self._check_images(images)
        m, bs = images.shape[0], self.batch_size
        out = np.empty(m, dtype=np.float64)
        if m == 0:
            return out
        previous = torch.get_num_threads()
        torch.set_num_threads(self.threads or available_cores())
        try:
            with torch.inference_mode():
                for start in range(0, m, bs):
                    batch = images[start:start + bs]
                    n = batch.shape[0]
                    if n < bs:
                        pad = np.zeros((bs - n,) + batch.shape[1:], dtype=np.uint8)
                        batch = np.concatenate([batch, pad])
                    x = torch.from_numpy(np.ascontiguousarray(batch))
                    x = x.contiguous(memory_format=torch.channels_last).to(torch.float32).mul_(self._scale)
                    p = torch.softmax(self._model(x), dim=1)[:n, 1]
                    out[start:start + n] = p.numpy()
        finally:
            torch.set_num_threads(previous)
        return np.clip(out, 0.0, 1.0)

    def probabilities(self, grasps: Grasps, images: np.ndarray | None) -> np.ndarray:
        if images is None:
            raise GpdInputError("the network scorer needs the grasp images")
        if len(images) != len(grasps):
            raise GpdInputError(f"{len(images)} grasp images for {len(grasps)} grasps")
        return self.score_images(images)
