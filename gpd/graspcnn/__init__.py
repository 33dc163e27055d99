"""GraspCNN (``../shared/papers/graspcnn.txt``): grasps in an RGB image as oriented diameter
circles, and their use as seeds for the 3-D candidate search.

``circles`` (the representation and the metrics), ``cornell`` (the loader and augmentation),
``network`` (the fully convolutional network, target coding, peaks), ``train`` / ``evaluate`` /
``checkpoint``, ``pose`` (grasp pose localisation, the paper's Algorithm 1), ``seeding`` (circles
to a region of interest), ``render`` (synthetic Cornell-format images from meshes), ``commands``
(``gpd circles``, ``gpd train-circles``). Nothing is imported here: torch loads only with
``network``.
"""
