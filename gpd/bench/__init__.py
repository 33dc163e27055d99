"""Benchmarks with published counterparts: ``gpd bench circles`` (GraspCNN on Cornell)."""
