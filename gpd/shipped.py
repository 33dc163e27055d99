"""Where the checkpoints that ship with this checkout live (``models/`` beside the package).

Paths only: nothing here loads a model or touches the disk.
"""
from __future__ import annotations

import os

#: The default ``gpd detect`` model: the LeNet trained on the mesh dataset (``models/``).
SHIPPED_MODEL = "gpd_lenet_15.pt"
#: The clutter planner's default LeNet (:mod:`gpd.sim.planners`): the shipped model fine-tuned, in
#: two stages, on grasps the simulator's Panda executed (``gpd dataset sim``; ``models/README.md``).
SIM_MODEL = "gpd_lenet_15_sim.pt"
#: The GraspCNN circle detector trained on Cornell (``gpd train-circles``).
CIRCLE_MODEL = "graspcnn_cornell.pt"


def models_dir() -> str:
    """The ``models/`` folder beside the package, where the shipped checkpoints live."""
    return os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "models")


def shipped_model_path() -> str:
    """Where the default model lives: ``models/gpd_lenet_15.pt`` beside the package."""
    return os.path.join(models_dir(), SHIPPED_MODEL)


def sim_model_path() -> str:
    """Where the clutter planner's default model lives: ``models/`` :data:`SIM_MODEL`."""
    return os.path.join(models_dir(), SIM_MODEL)


def shipped_circle_model_path() -> str:
    """Where the default circle detector lives: ``models/`` :data:`CIRCLE_MODEL`."""
    return os.path.join(models_dir(), CIRCLE_MODEL)


__all__ = ["CIRCLE_MODEL", "SHIPPED_MODEL", "SIM_MODEL", "models_dir", "shipped_circle_model_path", "shipped_model_path",
           "sim_model_path"]
