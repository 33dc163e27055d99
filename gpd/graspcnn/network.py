"""GraspCNN (the paper's section IV): a fully convolutional network of 1x1 and 3x3 convolutions
only (no batch norm, no pooling, no skip connections) that maps an RGB image to a grid of
oriented diameter circles, one per 32 x 32 cell, each with a grasp probability.

Architecture (the paper's Fig. 6; channel widths are arguments, stored in the checkpoint)
1. Feature extraction: five 3x3 stride-2 convolutions, subsampling by 32 (416 x 416 -> 13 x 13),
   the fifth giving ``widths[-1]`` (512) maps.
2. Feature fusion: conv6 and conv7, each 1x1 -> 3x3 -> 1x1; conv8, a 1x1 reduction.
3. Prediction: a 1x1 convolution to 6 maps ``(p, tx, ty, td, sin 2theta, cos 2theta)`` with a
   linear activation; ReLU everywhere else.

Targets (equation 11): a circle belongs to the cell its centre falls in; ``x = 32 tx + cx``,
``y = 32 ty + cy``, ``d = 160 td``, and the angle as ``(sin 2theta, cos 2theta)``.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np
import torch
from scipy import ndimage

from .config import GraspCNNArgs, InputScaling  # noqa: F401  (re-exported: their home was here)
from torch import nn

from .circles import wrap_angle

STRIDE = 32
D_SCALE = 160.0  # pixels: the largest Cornell circle diameter; td = d / D_SCALE
OUTPUTS = ("p", "tx", "ty", "td", "sin2t", "cos2t")


def _conv(cin: int, cout: int, k: int, stride: int = 1) -> list[nn.Module]:
    return [nn.Conv2d(cin, cout, k, stride=stride, padding=k // 2), nn.ReLU(inplace=True)]


class GraspCNN(nn.Module):
    """(B, 3, H, W) float -> (B, 6, H/32, W/32); H and W multiples of 32."""

    def __init__(self, args: GraspCNNArgs = GraspCNNArgs()):
        super().__init__()
        self.args = args
        layers: list[nn.Module] = []
        cin = 3
        for w in args.widths:  # 1. five stride-2 3x3 layers: /32
            layers += _conv(cin, w, 3, 2)
            cin = w
        for _ in range(2):  # 2. conv6, conv7: 1x1, 3x3, 1x1
            a, b, c = args.fusion
            layers += _conv(cin, a, 1) + _conv(a, b, 3) + _conv(b, c, 1)
            cin = c
        layers += _conv(cin, args.conv8, 1)  # conv8
        self.features = nn.Sequential(*layers)
        self.predict = nn.Conv2d(args.conv8, len(OUTPUTS), 1)  # 3. linear prediction layer
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, nonlinearity="relu")
                nn.init.zeros_(m.bias)
        nn.init.normal_(self.predict.weight, std=1e-3)

    @property
    def model_args(self) -> dict:
        return args_dict(self.args)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.predict(self.features(x))


def to_input(images: np.ndarray, scaling: InputScaling = InputScaling()) -> torch.Tensor:
    """uint8 RGB (B, H, W, 3) or (H, W, 3) -> float32 (B, 3, H, W) network input."""
    a = np.asarray(images)
    if a.ndim == 3:
        a = a[None]
    if a.ndim != 4 or a.shape[3] != 3:
        raise ValueError(f"images must be (B, H, W, 3) RGB, got {a.shape}")
    x = torch.from_numpy(np.ascontiguousarray(a)).permute(0, 3, 1, 2).float().div_(255.0)
    mean = torch.tensor(scaling.mean, dtype=torch.float32).view(1, 3, 1, 1)
    std = torch.tensor(scaling.std, dtype=torch.float32).view(1, 3, 1, 1)
    return (x - mean) / std


def encode_targets(circles_per_image, grid: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Training targets for a batch: (B, 6, gh, gw) float32 in :data:`OUTPUTS` order and the
    (B, gh, gw) bool mask of responsible cells. A circle is assigned to the cell its centre lies
    in; when several share a cell, the one nearest the cell's centre wins."""
    gh, gw = grid
    B = len(circles_per_image)
    t = np.zeros((B, len(OUTPUTS), gh, gw), np.float32)
    mask = np.zeros((B, gh, gw), bool)
    for b, circles in enumerate(circles_per_image):
        c = np.asarray(circles, dtype=np.float64).reshape(-1, 4)
        if not len(c):
            continue
        col = np.floor(c[:, 0] / STRIDE).astype(np.int64)
        row = np.floor(c[:, 1] / STRIDE).astype(np.int64)
        ok = (col >= 0) & (col < gw) & (row >= 0) & (row < gh)
        c, col, row = c[ok], col[ok], row[ok]
        dist = np.hypot(c[:, 0] - (col + 0.5) * STRIDE, c[:, 1] - (row + 0.5) * STRIDE)
        for i in np.argsort(-dist, kind="stable"):  # nearest written last, so it wins
            x, y, d, th = c[i]
            t[b, :, row[i], col[i]] = (1.0, x / STRIDE - col[i], y / STRIDE - row[i], d / D_SCALE,
                                       math.sin(2 * th), math.cos(2 * th))
            mask[b, row[i], col[i]] = True
    return t, mask


def decode_cells(output: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One image's network output (6, gh, gw) -> every cell's circle (gh*gw, 4) and its
    probability (gh*gw,), row-major."""
    o = np.asarray(output, dtype=np.float64)
    gh, gw = o.shape[1:]
    rows, cols = np.mgrid[0:gh, 0:gw]
    x = STRIDE * o[1] + STRIDE * cols
    y = STRIDE * o[2] + STRIDE * rows
    d = np.maximum(D_SCALE * o[3], 0.0)
    theta = wrap_angle(0.5 * np.arctan2(o[4], o[5]))
    return np.stack([x, y, d, theta], -1).reshape(-1, 4), o[0].reshape(-1)


def peaks(output: np.ndarray, *, threshold: float = 0.4, top_k: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """The paper's inference: cells whose probability is >= all of its 8-connected neighbours,
    the ``top_k`` highest, those at or above ``threshold``. Returns circles (K, 4) and
    probabilities (K,), best first."""
    p = np.asarray(output[0], dtype=np.float64)
    neighbours = ndimage.maximum_filter(p, size=3, mode="constant", cval=-np.inf)
    is_peak = (p >= neighbours).reshape(-1)
    circles, prob = decode_cells(output)
    idx = np.flatnonzero(is_peak)
    idx = idx[np.argsort(-prob[idx], kind="stable")][:top_k]
    idx = idx[prob[idx] >= threshold]
    return circles[idx], prob[idx]


def best_circle(output: np.ndarray) -> tuple[np.ndarray, float]:
    """The top-1 prediction (the highest-probability cell's circle, no threshold) and its
    probability."""
    circles, prob = decode_cells(output)
    i = int(np.argmax(prob))
    return circles[i], float(prob[i])


def circle_loss(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor, *, no_object_weight: float = 1.0,
                coord_weight: float = 1.0) -> torch.Tensor:
    """Sum-squared error over a batch (the paper's loss, summed, divided by the batch size):
    the probability map everywhere (cells without a grasp weighted ``no_object_weight``), the
    five circle maps only in responsible cells (weighted ``coord_weight``)."""
    m = mask.to(pred.dtype)
    w = m + no_object_weight * (1 - m)
    lp = (w * (pred[:, 0] - target[:, 0]) ** 2).sum()
    lc = (m[:, None] * (pred[:, 1:] - target[:, 1:]) ** 2).sum()
    return (lp + coord_weight * lc) / pred.shape[0]


@dataclass(frozen=True)
class CircleDetector:
    """A trained GraspCNN ready for inference; made by
    :func:`gpd.graspcnn.checkpoint.load_circle_model`."""

    model: GraspCNN
    scaling: InputScaling = InputScaling()
    summary: dict = field(default_factory=dict)

    def outputs(self, rgb: np.ndarray) -> np.ndarray:
        """Raw output (6, gh, gw) for an (H, W, 3) uint8 image; the image is padded with black at
        the right and bottom to multiples of 32 (so circles keep the image's pixel coordinates)."""
        rgb = np.asarray(rgb)
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise ValueError(f"an (H, W, 3) uint8 RGB image is needed, got {rgb.shape} {rgb.dtype}")
        h, w = rgb.shape[:2]
        H, W = -(-h // STRIDE) * STRIDE, -(-w // STRIDE) * STRIDE
        if (H, W) != (h, w):
            rgb = np.pad(rgb, ((0, H - h), (0, W - w), (0, 0)))
        self.model.eval()
        with torch.inference_mode():
            return self.model(to_input(rgb, self.scaling))[0].numpy()

    def detect(self, rgb: np.ndarray, *, threshold: float = 0.4, top_k: int = 20) -> tuple[np.ndarray, np.ndarray]:
        """Circles (K, 4) in the image's pixels and their probabilities (K,), best first."""
        return peaks(self.outputs(rgb), threshold=threshold, top_k=top_k)


def args_dict(args: GraspCNNArgs) -> dict:
    return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(args).items()}
