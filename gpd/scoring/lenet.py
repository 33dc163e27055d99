"""The grasp classifier: the reference LeNet of GPD (ten Pas, Gualtieri et al.).

conv 5x5 x ``conv1`` -> max-pool 2 -> conv 5x5 x ``conv2`` -> max-pool 2 -> flatten ->
fully connected ``hidden`` + ReLU -> fully connected 2 (logits; class 1 = good grasp).

As in the original network there is no non-linearity after the convolutions. The input is a float
image batch (N, C, S, S), already scaled (see the checkpoint's ``input_scale``). Parameters get
PyTorch's default initialisation; callers make it reproducible by seeding ``torch.manual_seed``
with an integer drawn from their numpy Generator before constructing the network.
"""
from __future__ import annotations

import torch
from torch import nn

KERNEL = 5
POOL = 2


def flatten_size(image_size: int, conv2: int = 50) -> int:
    """Features entering the first fully connected layer for ``image_size`` px inputs
    (7200 = 12 x 12 x 50 for 60 px); ValueError when the image is too small for the two stages."""
    s = int(image_size)
    for _ in range(2):
        s = s - KERNEL + 1
        if s < POOL:
            raise ValueError(f"LeNet: a {image_size} px image is too small (needs at least 16 px)")
        s //= POOL
    return s * s * int(conv2)


class LeNet(nn.Module):
    """GPD's LeNet for ``in_channels``-channel, ``image_size`` px square grasp images.

    ``model_args`` holds the constructor arguments, so a checkpoint can rebuild the network with
    ``LeNet(**model_args)``.
    """

    def __init__(self, in_channels: int, image_size: int = 60, conv1: int = 20, conv2: int = 50,
                 hidden: int = 500):
        super().__init__()
        for name, v in (("in_channels", in_channels), ("image_size", image_size), ("conv1", conv1),
                        ("conv2", conv2), ("hidden", hidden)):
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"LeNet: {name} must be a positive integer, got {v!r}")
        self.model_args = {"in_channels": in_channels, "image_size": image_size, "conv1": conv1,
                           "conv2": conv2, "hidden": hidden}
        self.flatten_size = flatten_size(image_size, conv2)
        self.conv1 = nn.Conv2d(in_channels, conv1, KERNEL)
        self.conv2 = nn.Conv2d(conv1, conv2, KERNEL)
        self.pool = nn.MaxPool2d(POOL)
        self.fc1 = nn.Linear(self.flatten_size, hidden)
        self.fc2 = nn.Linear(hidden, 2)

    @property
    def in_channels(self) -> int:
        return self.model_args["in_channels"]

    @property
    def image_size(self) -> int:
        return self.model_args["image_size"]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(N, C, S, S) float -> (N, 2) logits."""
        x = self.pool(self.conv1(x))
        x = self.pool(self.conv2(x))
        x = torch.flatten(x, 1)
        return self.fc2(torch.relu(self.fc1(x)))
