"""GraspCNN checkpoints: the weights with everything needed to rebuild and use them (network
widths, input scaling, the image split it was trained on, a training summary)."""
from __future__ import annotations

import os

import torch

from ..scoring.checkpoint import build_dataclass, check_header, load_state, plain_data, read_payload, write_payload
from .network import CircleDetector, GraspCNN, GraspCNNArgs, InputScaling, args_dict

FORMAT = "gpd-graspcnn"
VERSION = 1
REQUIRED_KEYS = ("model_args", "scaling", "state_dict", "training")


def save_circle_model(path, model: GraspCNN, scaling: InputScaling = InputScaling(),
                      training: dict | None = None) -> None:
    """Write ``model`` to ``path`` atomically (a temporary file, then a rename). ``training``:
    a plain summary (settings, split image names, accuracy, ...)."""
    write_payload(path, {
        "format": FORMAT,
        "version": VERSION,
        "model_args": args_dict(model.args),
        "scaling": plain_data(scaling, "scaling"),
        "training": plain_data(dict(training or {})),
        "state_dict": {k: v.detach().to("cpu").contiguous().clone() for k, v in model.state_dict().items()},
    })


def load_circle_model(path) -> CircleDetector:
    """Rebuild the detector saved by :func:`save_circle_model`, in eval mode on the CPU.
    GpdInputError naming the file when it is missing, not a PyTorch file, another kind of
    checkpoint, newer than this version, or its weights do not fit its stored widths."""
    path = os.fspath(path)
    data = read_payload(path)
    check_header(path, data, FORMAT, VERSION, REQUIRED_KEYS, "GraspCNN circle model")
    args = build_dataclass(path, "model_args", GraspCNNArgs, data["model_args"])
    scaling = build_dataclass(path, "scaling", InputScaling, data["scaling"])
    with torch.random.fork_rng(devices=[]):
        model = GraspCNN(args)
    load_state(path, model, data["state_dict"])
    model.eval()
    training = data["training"] if isinstance(data["training"], dict) else {}
    return CircleDetector(model, scaling, training)
