"""Labelled, encoded exemplars from one rendered view of known meshes (paper section IV.C):
search candidates in the view, label each on the full meshes, balance the classes, encode the
images from the view as detection would see them."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..config import Config
from ..encoding.images import encode_images
from ..pipeline import find_candidates
from ..types import Cloud, Grasps
from .labels import ground_truth_labels


@dataclass(frozen=True)
class Exemplars:
    """images (M, C, S, S) uint8; labels (M,) int8 (1 good grasp); grasps (M) in the view's frame."""

    images: np.ndarray
    labels: np.ndarray
    grasps: Grasps


def balance(labels: np.ndarray, max_per_class: int, rng: np.random.Generator) -> np.ndarray:
    """Sorted indices keeping at most ``max_per_class`` of each label, drawn with ``rng``."""
    keep = []
    for value in np.unique(labels):
        idx = np.flatnonzero(labels == value)
        if len(idx) > max_per_class:
            idx = rng.choice(idx, max_per_class, replace=False)
        keep.append(idx)
    return np.sort(np.concatenate(keep)) if keep else np.zeros(0, np.int64)


def exemplars_from_view(cloud: Cloud, meshes: Sequence, config: Config, rng: np.random.Generator,
                        max_per_class: int = 250) -> Exemplars:
    """Candidates in ``cloud`` (a view of ``meshes``, same frame), labelled on the meshes,
    balanced to at most ``max_per_class`` per label, and their images (``config.image``)."""
    cand = find_candidates(cloud, config, rng, label=False)
    labels = ground_truth_labels(cand.grasps, meshes, rng, config.hand, config.antipodal)
    keep = balance(labels, max_per_class, rng)
    grasps = cand.grasps[keep]
    images = encode_images(grasps, cand.cloud, config.image)
    return Exemplars(images, labels[keep], grasps)


def synthetic_exemplars(num_scenes: int, config: Config, rng: np.random.Generator,
                        max_per_class: int = 250) -> Exemplars:
    """Exemplars from ``num_scenes`` random table-top scenes of simple shapes
    (:func:`gpd.synthetic.random_scene`), each seen once; the same generator state gives the
    same exemplars."""
    from ..synthetic import random_scene

    parts = []
    for _ in range(num_scenes):
        cloud, meshes = random_scene(rng)
        parts.append(exemplars_from_view(cloud, list(meshes.values()), config, rng, max_per_class))
    return Exemplars(np.concatenate([p.images for p in parts]), np.concatenate([p.labels for p in parts]),
                     Grasps.concatenate([p.grasps for p in parts]))
