"""Training data from meshes: rendered views, ground-truth labels, and (later) shards."""
