"""gpd: Grasp Pose Detection for parallel-jaw grippers in point clouds.

Importing the package does no work; heavy modules (open3d, fcl) load when a stage that needs them
runs.
"""
from .types import Cloud, Grasps, HandGeometry  # noqa: F401

__version__ = "0.1.0"
