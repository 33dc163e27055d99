"""Grasping in simulation (pybullet; the optional ``sim`` extra: ``pip install 'gpd[sim]'``).

* :mod:`gpd.sim.world`: a pybullet world with a table, static walls (a tray, a pouring box) and
  object meshes (convex decomposition for collision), stepped in DIRECT mode.
* :mod:`gpd.sim.hand`: a free-floating Franka Panda hand (two prismatic fingers, 0.08 m opening).
* :mod:`gpd.sim.cameras`: simulated depth cameras (the dataset builder's sensor model, ray cast
  against the simulated poses of the meshes): fixed views and a moving "wrist" sweep, fused.
* :mod:`gpd.sim.execute`: one grasp attempt (pre-grasp, approach, close, retreat) and its outcome.
* :mod:`gpd.sim.clutter`: the clutter-removal protocols (the dense-clutter paper's and VGN/GIGA's)
  for any grasp-planning callable; :mod:`gpd.sim.planners` holds ours.
* :mod:`gpd.sim.labels`: labels by execution: the planner's own hands tried from saved states,
  written as a dataset (``gpd dataset sim``) for fine-tuning the LeNet.

Nothing here runs at import time and pybullet is imported only when a world is made.
"""
