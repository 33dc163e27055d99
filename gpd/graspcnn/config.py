"""GraspCNN's settings as plain dataclasses (no torch): the network's shape, the input scaling and
the training configuration. :mod:`gpd.graspcnn.network` and :mod:`gpd.graspcnn.train` re-export
them; the command-line parser reads its defaults from here without loading torch."""
from __future__ import annotations

import math
from dataclasses import dataclass, field


@dataclass(frozen=True)
class GraspCNNArgs:
    """The network's shape: ``widths`` of the five stride-2 layers; ``fusion`` the
    (1x1, 3x3, 1x1) widths of conv6 and conv7; ``conv8`` the reduction width."""

    widths: tuple[int, ...] = (16, 32, 64, 128, 512)
    fusion: tuple[int, int, int] = (128, 256, 512)
    conv8: int = 256

    def __post_init__(self):
        object.__setattr__(self, "widths", tuple(int(w) for w in self.widths))
        object.__setattr__(self, "fusion", tuple(int(w) for w in self.fusion))
        object.__setattr__(self, "conv8", int(self.conv8))
        if len(self.widths) != 5 or len(self.fusion) != 3 or min(self.widths + self.fusion + (self.conv8,)) < 1:
            raise ValueError(f"GraspCNN needs 5 positive widths, 3 fusion widths and conv8 >= 1, got {self}")


@dataclass(frozen=True)
class InputScaling:
    """How an RGB uint8 image becomes the network input: ``(rgb / 255 - mean) / std`` per
    channel."""

    mean: tuple[float, float, float] = (0.5, 0.5, 0.5)
    std: tuple[float, float, float] = (0.25, 0.25, 0.25)


@dataclass(frozen=True)
class CircleTrainConfig:
    """Training settings. The paper's are SGD, momentum 0.9, ``lr`` 1e-4, weight decay 1e-4 and
    plain sum-squared error (``no_object_weight`` = ``coord_weight`` = 1); ``optimizer`` "adam"
    is offered because 85 images give far fewer steps than the paper's 885; ``schedule``
    "cosine" anneals the learning rate to 0 over the epochs. Augmentation:
    translation up to ``max_shift_px`` pixels, rotation up to ``max_rotation`` radians."""

    epochs: int = 150
    batch: int = 8
    optimizer: str = "sgd"
    lr: float = 1e-4
    momentum: float = 0.9
    weight_decay: float = 1e-4
    no_object_weight: float = 1.0
    coord_weight: float = 1.0
    max_shift_px: float = 50.0
    max_rotation: float = math.pi
    test_fraction: float = 0.15
    split_seed: int = 0
    seed: int = 0
    eval_every: int = 10
    schedule: str = "constant"
    eval_train: bool = False
    model: GraspCNNArgs = field(default_factory=GraspCNNArgs)

    def __post_init__(self):
        if self.schedule not in ("constant", "cosine"):
            raise ValueError(f"schedule must be 'constant' or 'cosine', got {self.schedule!r}")
        if self.optimizer not in ("sgd", "adam"):
            raise ValueError(f"optimizer must be 'sgd' or 'adam', got {self.optimizer!r}")
        if self.epochs < 1 or self.batch < 1 or not self.lr > 0:
            raise ValueError("epochs and batch must be >= 1 and lr > 0")


__all__ = ["CircleTrainConfig", "GraspCNNArgs", "InputScaling"]
