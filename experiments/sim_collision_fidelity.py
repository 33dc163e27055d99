"""How far does each object's simulated collision geometry stand off the mesh the cameras see?

The clutter bench renders the meshes themselves but collides their convex hull (meshes that fill
at least 90% of it) or a V-HACD convex decomposition (:func:`gpd.sim.world.collision_file`). Where
the collision geometry lies outside the mesh, a hand that keeps clear of the observed cloud can
still touch the object. For every mesh of a list this samples the surface of each convex piece,
drops the samples that lie inside another piece (the faces where V-HACD cut the mesh: they are
inside the collision body, nothing can touch them, and they lie deep inside the mesh), and prints
the distance of the rest from the visual mesh: mean, 95th percentile and maximum, and the share
of samples dropped.

    .venv/bin/python experiments/sim_collision_fidelity.py test_meshes.txt [--collision auto|hull|vhacd] [--vhacd-resolution N] [--vhacd-concavity C]
"""
from __future__ import annotations

import argparse

import numpy as np


def inside_other_piece(points: np.ndarray, owner: np.ndarray, pieces: list[np.ndarray],
                       tolerance: float = 2e-4) -> np.ndarray:
    """(S,) bool: the ``points`` (S, 3) that lie inside (or within ``tolerance`` metres outside) a
    convex piece other than their own (``owner`` (S,) int, an index into ``pieces``: the vertices
    (P, 3) of each piece, same frame)."""
    from scipy.spatial import ConvexHull

    out = np.zeros(len(points), dtype=bool)
    for i, p in enumerate(pieces):
        eq = ConvexHull(p).equations  # (F, 4): outward normal n and offset d, n.x + d <= 0 inside
        inside = (points @ eq[:, :3].T + eq[:, 3]).max(axis=1) <= tolerance
        out |= inside & (owner != i)
    return out


def standoff(mesh, pieces: list[np.ndarray], rng: np.random.Generator, per_piece: int = 2000) -> tuple[np.ndarray, float]:
    """Metres from points sampled uniformly on the outside of the collision body (each piece's
    convex hull, less what lies inside another piece) to the surface of ``mesh`` (trimesh, same
    frame), (S,); and the share of the samples dropped as inside another piece."""
    import open3d as o3d
    import trimesh

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.asarray(mesh.vertices, np.float32)),
                        o3d.core.Tensor(np.asarray(mesh.faces, np.uint32)))
    samples, owner = [], []
    for i, p in enumerate(pieces):
        hull = trimesh.PointCloud(p).convex_hull
        samples.append(trimesh.sample.sample_surface(hull, per_piece, seed=int(rng.integers(2 ** 31)))[0])
        owner.append(np.full(len(samples[-1]), i))
    pts, owner = np.concatenate(samples), np.concatenate(owner)
    inner = inside_other_piece(pts, owner, pieces)
    d = scene.compute_distance(o3d.core.Tensor(pts[~inner].astype(np.float32))).numpy().astype(np.float64)
    return d, float(inner.mean())


def main() -> None:
    from gpd.bench.clutter import object_pool
    from gpd.dataset.meshes import mesh_list
    from gpd.sim.world import ObjectPhysics, _com, _fill, collision_file, convex_pieces, import_pybullet

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("objects", help="meshes: a folder or a list file")
    ap.add_argument("--collision", choices=("auto", "hull", "vhacd"), default="auto")
    ap.add_argument("--vhacd-resolution", type=int, default=ObjectPhysics().vhacd_resolution)
    ap.add_argument("--vhacd-concavity", type=float, default=ObjectPhysics().vhacd_concavity)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    pb = import_pybullet()
    client = pb.connect(pb.DIRECT)
    physics = ObjectPhysics(collision=args.collision, vhacd_resolution=args.vhacd_resolution,
                            vhacd_concavity=args.vhacd_concavity)
    rng = np.random.default_rng(args.seed)
    print(f"{'object':32s} {'fill':>5s} {'pieces':>6s} {'cut':>5s} {'mean mm':>8s} {'p95 mm':>7s} {'max mm':>7s}")
    try:
        for name, mesh in object_pool(mesh_list(args.objects)):
            local = mesh.copy()
            local.vertices = local.vertices - _com(mesh)  # the body frame, as SimWorld.add_object makes it
            pieces = convex_pieces(collision_file(pb, local, physics))
            d, cut = standoff(local, pieces, rng)
            d = 1000 * d
            print(f"{name:32s} {_fill(local):5.2f} {len(pieces):6d} {cut:5.2f} {d.mean():8.1f} {np.percentile(d, 95):7.1f} {d.max():7.1f}",
                  flush=True)
    finally:
        pb.disconnect(client)


if __name__ == "__main__":
    main()
