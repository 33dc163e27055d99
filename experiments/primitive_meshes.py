"""Write analytic round objects (balls, upright cylinders) as PLY meshes, and print their paths.

The train split (KIT packaging, OCRTOC household items) has no fruit or balls, so rules chosen
on it say nothing about round objects near the Panda's 0.08 m opening, which the YCB test set is
full of. These shapes fill that gap without touching the test objects:

    .venv/bin/python experiments/primitive_meshes.py /tmp/primitives > /tmp/primitive_meshes.txt
    cat /tmp/train_meshes.txt /tmp/primitive_meshes.txt > /tmp/train_round_meshes.txt

Sizes (metres): balls 0.04-0.075 across; cylinders 0.05-0.075 across and 0.06-0.12 tall (they
stand on their base in packed scenes, which put the mesh's +z up).
"""
from __future__ import annotations

import os
import sys

BALL_DIAMETERS = (0.04, 0.05, 0.06, 0.065, 0.07, 0.075)
CYLINDERS = ((0.05, 0.06), (0.06, 0.1), (0.065, 0.08), (0.07, 0.12), (0.075, 0.07))  # (diameter, height)


def write_primitives(folder: str) -> list[str]:
    """Write the balls and cylinders into ``folder`` (made if missing); returns their paths."""
    import trimesh

    os.makedirs(folder, exist_ok=True)
    shapes = [(f"ball_{round(d * 1000)}mm", trimesh.creation.icosphere(4, d / 2)) for d in BALL_DIAMETERS]
    shapes += [(f"cylinder_{round(d * 1000)}x{round(h * 1000)}mm", trimesh.creation.cylinder(d / 2, h, sections=64))
               for d, h in CYLINDERS]
    paths = []
    for name, mesh in shapes:
        path = os.path.join(folder, name + ".ply")
        tmp = path + ".tmp.ply"
        mesh.export(tmp)
        os.replace(tmp, path)
        paths.append(os.path.abspath(path))
    return paths


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: primitive_meshes.py FOLDER")
    print("\n".join(write_primitives(sys.argv[1])))
