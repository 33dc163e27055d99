"""gpd: Grasp Pose Detection for parallel-jaw grippers in point clouds.

Importing the package does no work; heavy modules (open3d, fcl) load when a stage that needs them
runs.
"""
from .config import Config  # noqa: F401
from .pipeline import detect, find_candidates, run_detection  # noqa: F401
from .types import Cloud, Grasps, HandGeometry  # noqa: F401

__version__ = "0.1.0"
