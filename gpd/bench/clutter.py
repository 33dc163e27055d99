"""``gpd bench clutter``'s object pool and contingencies (the command is in :mod:`gpd.bench.commands`).

Protocols (benchmarks.md sections 2-3): ``--protocol vgn`` (5 objects, pile or packed, GIGA's
single side view or VGN's six views; GSR and DR over rounds and seeds) and ``--protocol paper``
(10 objects poured into a tray; the paper's four contingencies: ``active`` wrist-camera sweep,
``passive`` two fixed cameras, ``no-selection`` (random accepted grasp) and ``no-classification``
(the antipodal scorer with the selection heuristics)).
"""
from __future__ import annotations

from ..sim.hand import PANDA_MAX_OPENING

#: the paper's contingencies: (planner, cameras)
CONTINGENCIES = {"active": ("gpd", "active"), "passive": ("gpd", "passive"),
                 "no-selection": ("random", "active"), "no-classification": ("antipodal", "active")}


def object_pool(paths, max_width: float = PANDA_MAX_OPENING, report=None) -> list:
    """(name, mesh) of each loadable mesh that a hand opening ``max_width`` metres can span (the
    smallest extent of its oriented bounding box); the others are reported through
    ``report(path, why)``."""
    from ..dataset.meshes import MeshSkipped, load_mesh

    pool = []
    for p in paths:
        try:
            m = load_mesh(p)
        except MeshSkipped as e:
            if report:
                report(p, str(e))
            continue
        try:
            smallest = float(min(m.mesh.bounding_box_oriented.primitive.extents))
        except Exception:
            smallest = float(min(m.mesh.extents))
        if smallest > max_width:
            if report:
                report(p, f"{smallest:.3f} m across at its narrowest: wider than the hand's {max_width} m opening")
            continue
        pool.append((m.name, m.mesh))
    return pool


__all__ = ["CONTINGENCIES", "object_pool"]
