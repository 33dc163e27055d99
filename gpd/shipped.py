"""Where the checkpoints that ship with this checkout live (``models/`` beside the package).

Paths only: nothing here loads a model or touches the disk.
"""
from __future__ import annotations

import os

#: The default ``gpd detect`` model: the LeNet trained on the mesh dataset (``models/``).
SHIPPED_MODEL = "gpd_lenet_15.pt"


def models_dir() -> str:
    """The ``models/`` folder beside the package, where the shipped checkpoints live."""
    return os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "models")


def shipped_model_path() -> str:
    """Where the default model lives: ``models/gpd_lenet_15.pt`` beside the package."""
    return os.path.join(models_dir(), SHIPPED_MODEL)
