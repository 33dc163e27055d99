"""Ground-truth grasp labels from the full meshes (paper section IV.C; reference: labels).

A candidate found in a partial view is labelled on the whole object: it is positive when the
antipodal test passes FULL on points sampled densely over every mesh, with their true normals,
and the hand body touches no mesh (python-fcl for the surfaces, an occupancy test so that a
finger buried inside a solid also counts).
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from ..config import AntipodalConfig
from ..sampling.antipodal import label_antipodal
from ..sampling.collision import FclHandChecker
from ..types import ANTIPODAL_FULL, Cloud, Grasps, HandGeometry


def sample_surface(meshes: Sequence, rng: np.random.Generator, spacing: float = 0.003) -> Cloud:
    """Points spread over the meshes' surfaces (area-weighted, about one per ``spacing``^2 square
    metres) with their faces' outward normals, as a Cloud (camera at the origin, all seen).

    The normals follow the faces' winding; a watertight mesh wound inside out (negative signed
    volume, e.g. half the KIT scans) has them flipped to point outwards. Open meshes are taken
    as wound (:func:`gpd.dataset.meshes.load_mesh` orients them).

    meshes: objects with ``vertices`` (V, 3) and ``faces`` (F, 3), metres.
    """
    pts, nrm = [], []
    for mesh in meshes:
        v = np.asarray(mesh.vertices, dtype=np.float64)
        f = np.asarray(mesh.faces, dtype=np.int64)
        if len(f) == 0:
            continue
        a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
        cross = np.cross(b - a, c - a)
        area = np.linalg.norm(cross, axis=1) / 2
        total = float(area.sum())
        if total <= 0:
            continue
        n = max(int(np.ceil(total / spacing ** 2)), 1)
        face = rng.choice(len(f), size=n, p=area / total)
        r1, r2 = rng.random(n), rng.random(n)
        flip = r1 + r2 > 1
        r1, r2 = np.where(flip, 1 - r1, r1), np.where(flip, 1 - r2, r2)
        pts.append(a[face] + r1[:, None] * (b - a)[face] + r2[:, None] * (c - a)[face])
        unit = cross / np.maximum(2 * area[:, None], 1e-300)
        if getattr(mesh, "is_watertight", False) and np.einsum("ij,ij->", a, cross) < 0:
            unit = -unit  # a closed mesh wound inside out (negative signed volume): flip to outward
        nrm.append(unit[face])
    if not pts:
        return Cloud.from_points(np.zeros((0, 3)), normals=np.zeros((0, 3)))
    return Cloud.from_points(np.concatenate(pts), normals=np.concatenate(nrm))


def _inside_solids(meshes: Sequence, points: np.ndarray) -> np.ndarray:
    """(N,) bool: points inside any watertight mesh (open3d occupancy); non-watertight meshes are
    skipped (their surfaces are still checked by FCL)."""
    import open3d as o3d

    out = np.zeros(len(points), dtype=bool)
    solids = [m for m in meshes if getattr(m, "is_watertight", False)]
    if not solids or len(points) == 0:
        return out
    scene = o3d.t.geometry.RaycastingScene()
    for mesh in solids:
        scene.add_triangles(o3d.core.Tensor(np.asarray(mesh.vertices, dtype=np.float32)),
                            o3d.core.Tensor(np.asarray(mesh.faces, dtype=np.uint32)))
    occ = scene.compute_occupancy(o3d.core.Tensor(points.astype(np.float32)))
    return occ.numpy().astype(bool)


def hand_hits_meshes(grasps: Grasps, meshes: Sequence, hand: HandGeometry = HandGeometry()) -> np.ndarray:
    """(M,) bool: the hand body touches a mesh surface (FCL: boxes against triangles, exact) or
    has a box centre or corner inside a watertight mesh (a finger buried in a solid)."""
    T = grasps.T_cloud_hand
    hit = FclHandChecker(hand, meshes=meshes).in_collision(T) if len(grasps) else np.zeros(0, bool)
    corners = []
    for lo, hi in hand.boxes().values():
        corners.append((lo + hi) / 2)
        corners.extend(np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]))
    c = np.array(corners)  # (K, 3) hand frame
    q = np.einsum("mij,kj->mki", T[:, :3, :3], c) + T[:, None, :3, 3]
    inside = _inside_solids(meshes, q.reshape(-1, 3)).reshape(len(T), len(c))
    return hit | inside.any(axis=1)


def ground_truth_labels(grasps: Grasps, meshes: Sequence, rng: np.random.Generator,
                        hand: HandGeometry = HandGeometry(), cfg: AntipodalConfig = AntipodalConfig(),
                        spacing: float = 0.003) -> np.ndarray:
    """(M,) int8: 1 when the hand is FULL antipodal on the whole meshes and touches none, else 0.

    grasps: hands in the meshes' frame; rng: draws the surface samples.
    """
    if len(grasps) == 0:
        return np.zeros(0, np.int8)
    surface = sample_surface(meshes, rng, spacing)
    # only points the closing regions can reach matter
    reach = float(np.linalg.norm([hand.depth, hand.outer_diameter / 2, hand.height / 2])) + 1e-6
    near = np.all((surface.points >= grasps.position.min(axis=0) - reach)
                  & (surface.points <= grasps.position.max(axis=0) + reach), axis=1)
    full = label_antipodal(grasps, surface.select(near), hand, cfg) == ANTIPODAL_FULL
    return (full & ~hand_hits_meshes(grasps, meshes, hand)).astype(np.int8)
