"""Trained classifiers on disk: one ``torch.save`` file holding the weights and everything needed to
check that the images fed to it are made the way its training images were.

File contents (a plain dict, readable with ``torch.load(weights_only=True)``):

* ``format``: :data:`FORMAT`; ``version``: :data:`VERSION` (files of a newer version are refused);
* ``model_class``: ``"LeNet"``; ``model_args``: its constructor arguments;
* ``image``: the :class:`~gpd.config.ImageConfig` the training images were encoded with, as a dict;
* ``hand``: the :class:`~gpd.types.HandGeometry` of the training candidates, as a dict;
* ``layout``: the channel layout's name (:data:`gpd.encoding.layout.CHANNEL_LAYOUTS`, e.g. "15" or
  "approach3"; files written before layouts had names lack it and take ``image["channels"]``);
  the image config's ``channels`` holds the same layout;
* ``channel_names``: the layout's channel names, checked against this version's on loading;
* ``input_scale``: the factor the uint8 images are multiplied by before the network (1/255);
* ``training``: a summary of the training run (exemplar counts, epochs, accuracy, ...): plain
  numbers, strings, lists and dicts;
* ``state_dict``: the network's weights.

Every problem reading a file is a one-line :class:`~gpd.errors.GpdInputError` naming the file.
"""
from __future__ import annotations

import dataclasses
import io
import math
import os
import pickle
import re
import zipfile
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from ..config import ImageConfig
from ..encoding.layout import channel_names, layout_name
from ..errors import GpdInputError
from ..io.atomic import write_atomic
from ..types import HandGeometry
from .lenet import LeNet

FORMAT = "gpd-grasp-classifier"
VERSION = 1
MODEL_CLASSES: dict[str, type[torch.nn.Module]] = {"LeNet": LeNet}
REQUIRED_KEYS = ("format", "version", "model_class", "model_args", "image", "hand", "channel_names",
                 "input_scale", "training", "state_dict")

#: Relative tolerance when comparing the lengths (metres) of two configurations.
_RTOL = 1e-9


@dataclass(frozen=True, eq=False)
class Checkpoint:
    """A loaded classifier: ``model`` (in eval mode) and the settings it was trained with."""

    model: torch.nn.Module
    image_config: ImageConfig
    hand: HandGeometry
    input_scale: float
    training: dict[str, Any] = field(default_factory=dict)
    path: str = "<memory>"

    @property
    def channel_names(self) -> tuple[str, ...]:
        return channel_names(self.image_config.channels)

    @property
    def layout(self) -> str:
        """The channel layout's name, e.g. "15" or "approach3"."""
        return self.image_config.layout

    def describe(self) -> str:
        """e.g. ``"15-channel 60 px images"``, ``"approach3-layout 3-channel 60 px images"``."""
        return f"{_layout_words(self.image_config)} {self.image_config.size} px images"

    def check_compatible(self, image_config: ImageConfig, hand: HandGeometry) -> None:
        """GpdInputError when images made with ``image_config`` for hands ``hand`` differ from the
        training images: channel layout or size, the imaged volume (and, for layouts with the
        unobserved channels, its settings), the dilation, or the hand geometry."""
        mine, theirs = self.image_config, image_config
        if (mine.channels, mine.size) != (theirs.channels, theirs.size):
            what = []
            if mine.channels != theirs.channels:
                what.append(_layout_words(theirs))
            if mine.size != theirs.size:
                what.append(f"{theirs.size} px")
            raise GpdInputError(f"{self.path}: trained on {self.describe()}, but the encoder makes "
                                f"{' '.join(what)} images")
        names = ["depth", "width", "height", "dilate"]
        if any("unobserved" in c for c in self.channel_names):
            names += ["unobserved_length", "unobserved_voxel"]
        diffs = _differences(mine, theirs, names)
        if diffs:
            raise GpdInputError(f"{self.path}: trained with a different image volume: "
                                f"{'; '.join(f'image.{d}' for d in diffs)}")
        diffs = _differences(self.hand, hand, [f.name for f in dataclasses.fields(HandGeometry)])
        if diffs:
            raise GpdInputError(f"{self.path}: trained for a different hand geometry: "
                                f"{'; '.join(f'hand.{d}' for d in diffs)}")


def _layout_words(image: ImageConfig) -> str:
    """``"15-channel"`` for the count-named layouts, ``"approach3-layout 3-channel"`` for others."""
    if image.layout == str(image.num_channels):
        return f"{image.num_channels}-channel"
    return f"{image.layout}-layout {image.num_channels}-channel"


def _same(a, b) -> bool:
    if isinstance(a, bool) or isinstance(b, bool):
        return a == b
    return math.isclose(float(a), float(b), rel_tol=_RTOL, abs_tol=1e-12)


def _differences(trained, used, names) -> list[str]:
    return [f"{n} {getattr(trained, n)} (model) vs {getattr(used, n)} (now)"
            for n in names if not _same(getattr(trained, n), getattr(used, n))]


def plain_data(x, where: str = "training"):
    """``x`` as plain Python data that ``torch.load(weights_only=True)`` accepts."""
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        x = dataclasses.asdict(x)
    if isinstance(x, dict):
        return {str(k): plain_data(v, f"{where}.{k}") for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [plain_data(v, where) for v in x]
    if isinstance(x, np.ndarray):
        return plain_data(x.tolist(), where)
    if isinstance(x, np.generic):
        return x.item()
    if x is None or isinstance(x, (bool, int, float, str)):
        return x
    raise TypeError(f"{where}: cannot store a {type(x).__name__} in a checkpoint")


def _one_line(e: BaseException) -> str:
    text = " ".join(str(e).split())
    text = text or type(e).__name__
    return text if len(text) <= 160 else text[:157] + "..."


def _torch_reason(e: BaseException) -> str:
    """The gist of a ``torch.load`` error, whose messages run to several sentences of advice."""
    text = re.sub(r"\x1b\[[0-9;]*m", "", str(e))
    if "WeightsUnpickler error:" in text:  # weights_only refused the content, or it is not a pickle
        text = text.split("WeightsUnpickler error:", 1)[1]
    text = " ".join(text.split()).split(" Check the documentation", 1)[0]
    text = re.split(r"(?<=[a-z0-9)])\. ", text, maxsplit=1)[0].rstrip(".")
    if isinstance(e, EOFError) or not text:
        text = "ended early" if isinstance(e, EOFError) else type(e).__name__
    return text if len(text) <= 120 else text[:117] + "..."


def write_payload(path, payload: dict) -> None:
    """``torch.save`` ``payload`` to ``path`` atomically (:func:`gpd.io.atomic.write_atomic`: a
    temporary file beside it, flushed, then renamed; a symbolic link stays a link); a failed write
    leaves any old file untouched. GpdInputError when the file cannot be written."""
    write_atomic(path, lambda f: torch.save(payload, f))


def read_payload(path):
    """``torch.load`` of ``path`` with ``weights_only`` (plain data and tensors only) on the CPU;
    GpdInputError (one line, naming the file) when it is missing, unreadable, truncated or not a
    PyTorch file."""
    from ..io.files import read_bytes

    path = os.fspath(path)
    raw = read_bytes(path, "checkpoint")
    try:
        data = torch.load(io.BytesIO(raw), map_location="cpu", weights_only=True)
    except (pickle.UnpicklingError, RuntimeError, EOFError, zipfile.BadZipFile, ValueError, TypeError,
            AttributeError, ImportError, IndexError, KeyError, OSError, UnicodeDecodeError) as e:
        raise GpdInputError(f"{path}: not a readable checkpoint: corrupt, truncated or not a PyTorch "
                            f"file ({_torch_reason(e)})") from None
    return data


def save_checkpoint(path, model: torch.nn.Module, image_config: ImageConfig, hand: HandGeometry,
                    input_scale: float = 1.0 / 255.0, training: dict | None = None) -> None:
    """Write ``model`` and its training settings to ``path`` atomically: a temporary file in the
    same directory, then ``os.replace``; a failed write leaves any old file untouched.

    ``training``: a summary (counts, epochs, accuracy, ...) of plain numbers, strings, lists,
    dicts, numpy scalars or arrays. GpdInputError when the file cannot be written.
    """
    path = os.fspath(path)
    cls = type(model).__name__
    if MODEL_CLASSES.get(cls) is not type(model):
        raise TypeError(f"save_checkpoint: unsupported model class {cls}")
    args = dict(model.model_args)
    if args.get("in_channels") != image_config.num_channels or args.get("image_size") != image_config.size:
        raise ValueError(f"save_checkpoint: the model takes {args.get('in_channels')}-channel "
                         f"{args.get('image_size')} px images, the image config says "
                         f"{_layout_words(image_config)} {image_config.size} px")
    if not (math.isfinite(input_scale) and input_scale > 0):
        raise ValueError(f"save_checkpoint: input_scale must be positive, got {input_scale}")
    payload = {
        "format": FORMAT,
        "version": VERSION,
        "model_class": cls,
        "model_args": args,
        "image": plain_data(image_config, "image"),
        "hand": plain_data(hand, "hand"),
        "layout": image_config.layout,
        "channel_names": list(image_config.channel_names),
        "input_scale": float(input_scale),
        "training": plain_data(dict(training or {})),
        "state_dict": {k: v.detach().to("cpu").contiguous().clone() for k, v in model.state_dict().items()},
    }
    write_payload(path, payload)


def load_checkpoint(path) -> Checkpoint:
    """Read a file written by :func:`save_checkpoint`; the model comes back in eval mode on the CPU.

    GpdInputError (one line, naming the file) for a missing or unreadable file, a file that is
    not a PyTorch file or is truncated, one of another format or a newer version, missing keys,
    weights that do not fit the stored network shape, a layout name that disagrees with the image
    config, or channel names other than this version's for the layout. The network is rebuilt
    from ``model_args`` and must take the layout's channel count.
    """
    path = os.fspath(path)
    data = read_payload(path)
    check_header(path, data, FORMAT, VERSION, REQUIRED_KEYS, "gpd grasp classifier checkpoint")

    image_config = build_dataclass(path, "image", ImageConfig, data["image"])
    hand = build_dataclass(path, "hand", HandGeometry, data["hand"])

    if "layout" in data:  # absent from files written before layouts had names
        try:
            stored_layout = layout_name(data["layout"])
        except ValueError:
            raise GpdInputError(f"{path}: unknown channel layout {data['layout']!r}") from None
        if stored_layout != image_config.layout:
            raise GpdInputError(f"{path}: its layout {stored_layout!r} disagrees with its image config's "
                                f"channels {image_config.layout!r}")
    expected_names = list(image_config.channel_names)
    stored_names = data["channel_names"]
    if not isinstance(stored_names, (list, tuple)) or list(stored_names) != expected_names:
        if not isinstance(stored_names, (list, tuple)) or len(stored_names) != len(expected_names):
            raise GpdInputError(f"{path}: its channel layout ({len(stored_names) if isinstance(stored_names, (list, tuple)) else '?'} names) does not fit {_layout_words(image_config)} images")
        i = next(i for i, (a, b) in enumerate(zip(stored_names, expected_names)) if a != b)
        raise GpdInputError(f"{path}: made with another channel layout: channel {i} is {stored_names[i]!r}, "
                            f"this version's is {expected_names[i]!r}")

    cls = MODEL_CLASSES.get(data["model_class"]) if isinstance(data["model_class"], str) else None
    if cls is None:
        raise GpdInputError(f"{path}: unknown model class {data['model_class']!r}")
    args = data["model_args"]
    if not isinstance(args, dict):
        raise GpdInputError(f"{path}: model_args is not a mapping")
    try:
        with torch.random.fork_rng(devices=[]):  # the weights are replaced; leave the global RNG alone
            model = cls(**args)
    except (TypeError, ValueError) as e:
        raise GpdInputError(f"{path}: invalid model_args ({_one_line(e)})") from None
    if (model.model_args["in_channels"], model.model_args["image_size"]) != (image_config.num_channels, image_config.size):
        raise GpdInputError(f"{path}: the network takes {model.model_args['in_channels']}-channel "
                            f"{model.model_args['image_size']} px images but the checkpoint's image config "
                            f"is {_layout_words(image_config)} {image_config.size} px")

    load_state(path, model, data["state_dict"])
    model.eval()

    scale = data["input_scale"]
    if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not (math.isfinite(scale) and scale > 0):
        raise GpdInputError(f"{path}: invalid input_scale {scale!r}")
    training = data["training"] if isinstance(data["training"], dict) else {}
    return Checkpoint(model, image_config, hand, float(scale), training, path)


def check_header(path, data, fmt: str, version: int, required, what: str) -> None:
    """GpdInputError naming ``path`` unless ``data`` is a mapping with format tag ``fmt``, a
    version from 1 to ``version`` and every key of ``required``; ``what`` names the kind of file."""
    if not isinstance(data, dict) or data.get("format") != fmt:
        raise GpdInputError(f"{path}: not a {what} (no '{fmt}' format tag)")
    v = data.get("version")
    if not isinstance(v, int) or isinstance(v, bool) or v < 1:
        raise GpdInputError(f"{path}: invalid checkpoint version {v!r}")
    if v > version:
        raise GpdInputError(f"{path}: checkpoint version {v} is newer than this gpd reads ({version})")
    missing = [k for k in required if k not in data]
    if missing:
        raise GpdInputError(f"{path}: checkpoint lacks {', '.join(missing)}")


def build_dataclass(path, key, cls, values):
    """``cls(**values)`` from a checkpoint's mapping ``values`` (lists become tuples);
    GpdInputError naming ``path`` and ``key`` for anything else, unknown fields included."""
    if not isinstance(values, dict):
        raise GpdInputError(f"{path}: '{key}' is not a mapping")
    known = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - known)
    if unknown:
        raise GpdInputError(f"{path}: unknown '{key}' field(s) {unknown}")
    try:
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in values.items()})
    except (TypeError, ValueError) as e:  # GpdInputError is a ValueError
        raise GpdInputError(f"{path}: invalid '{key}' settings ({_one_line(e)})") from None


def load_state(path, model: torch.nn.Module, state) -> None:
    if not isinstance(state, dict):
        raise GpdInputError(f"{path}: state_dict is not a mapping")
    want = model.state_dict()
    missing = [k for k in want if k not in state]
    extra = [k for k in state if k not in want]
    if missing or extra:
        parts = ([f"missing {', '.join(missing)}"] if missing else []) + (
            [f"unexpected {', '.join(map(str, extra))}"] if extra else [])
        raise GpdInputError(f"{path}: the weights do not fit the network ({'; '.join(parts)})")
    for k, ref in want.items():
        v = state[k]
        if not isinstance(v, torch.Tensor) or not v.is_floating_point():
            raise GpdInputError(f"{path}: weight {k} is not a floating-point tensor")
        if tuple(v.shape) != tuple(ref.shape):
            raise GpdInputError(f"{path}: weight {k} has shape {list(v.shape)}, the network needs "
                                f"{list(ref.shape)} (model_args {dict(model.model_args)})")
        if not bool(torch.isfinite(v).all()):
            raise GpdInputError(f"{path}: weight {k} is not finite")
    model.load_state_dict({k: v.to(want[k].dtype) for k, v in state.items()}, strict=True)
