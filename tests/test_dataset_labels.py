"""Ground-truth labels on meshes (gpd.dataset.labels): hand-built hands on boxes, spheres and a
cylinder whose right answer follows from the geometry; the surface sampler's density and normals."""
import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from gpd.config import AntipodalConfig
from gpd.dataset.labels import ground_truth_labels, hand_hits_meshes, sample_surface
from gpd.sampling.antipodal import label_antipodal
from gpd.sampling.collision import FclHandChecker
from gpd.types import ANTIPODAL_FULL, ANTIPODAL_HALF, Grasps, HandGeometry

HAND = HandGeometry()  # outer diameter 0.12, fingers 0.01: max opening 0.10 m, 6 cm deep


def hands(positions, approaches, binormals) -> Grasps:
    """Grasps with base centres ``positions`` (M, 3), approach and closing directions (M, 3)."""
    p = np.atleast_2d(np.asarray(positions, float))
    a = np.atleast_2d(np.asarray(approaches, float))
    b = np.atleast_2d(np.asarray(binormals, float))
    a = a / np.linalg.norm(a, axis=1, keepdims=True)
    b = b - np.sum(a * b, axis=1, keepdims=True) * a
    b = b / np.linalg.norm(b, axis=1, keepdims=True)
    m = len(p)
    T = np.tile(np.eye(4), (m, 1, 1))
    T[:, :3, 0], T[:, :3, 1], T[:, :3, 2], T[:, :3, 3] = a, b, np.cross(a, b), p
    return Grasps(T, np.zeros(m), np.full(m, np.nan), p + 0.05 * a, np.full(m, -1, np.int8))


def box(extents, centre=(0.0, 0.0, 0.0)):
    mesh = trimesh.creation.box(extents)
    mesh.apply_translation(centre)
    return mesh


def labels(grasps, meshes, seed=0):
    return ground_truth_labels(grasps, meshes, np.random.default_rng(seed), HAND)


# a 6 x 4 x 8 cm box: 4 cm across y, grasped from -x with the hand centred on it
NARROW = (0.06, 0.04, 0.08)
ACROSS_Y = hands([-0.05, 0.0, 0.0], [1.0, 0, 0], [0, 1.0, 0])


def test_narrow_box_grasped_across_its_4cm_faces_is_positive():
    assert HAND.max_opening == pytest.approx(0.10)
    mesh = box(NARROW)
    # approaching along each face (from -x, +x, -z, +z), closing along y, some off the middle
    g = hands([[-0.05, 0, 0], [0.05, 0, 0], [0, 0, 0.06], [0, 0, -0.06], [-0.05, 0.01, 0.02], [-0.045, 0, -0.02]],
              [[1, 0, 0], [-1, 0, 0], [0, 0, -1], [0, 0, 1], [1, 0, 0], [1, 0, 0]],
              [[0, 1, 0], [0, 1, 0], [0, 1, 0], [0, -1, 0], [0, 1, 0], [0, -1, 0]])
    np.testing.assert_array_equal(labels(g, [mesh]), 1)
    assert not hand_hits_meshes(g, [mesh], HAND).any()


def test_label_is_deterministic_and_needs_the_fingers_around_the_object():
    mesh = box(NARROW)
    a = labels(ACROSS_Y, [mesh], seed=3)
    np.testing.assert_array_equal(a, labels(ACROSS_Y, [mesh], seed=3))
    # the same hand pulled back so that its fingertips stop 1 cm short of the box: nothing to hold
    short = hands([-0.10, 0.0, 0.0], [1.0, 0, 0], [0, 1.0, 0])
    assert labels(short, [mesh])[0] == 0
    # closing along z instead, across the 8 cm dimension (faces at z = +/-0.04, fingers at
    # +/-0.055): also inside the 10 cm opening, also positive
    along_z = hands([-0.05, 0.0, 0.0], [1.0, 0, 0], [0, 0, 1.0])
    assert labels(along_z, [mesh])[0] == 1


def test_box_wider_than_the_aperture_is_negative():
    wide = box((0.06, 0.14, 0.08))  # 14 cm across the closing direction, opening 10 cm
    assert labels(ACROSS_Y, [wide])[0] == 0
    assert hand_hits_meshes(ACROSS_Y, [wide], HAND)[0]  # the fingers would cut into it
    surface = sample_surface([wide], np.random.default_rng(0))
    assert label_antipodal(ACROSS_Y, surface, HAND)[0] != ANTIPODAL_FULL  # and nothing to squeeze
    # at no depth and no lateral shift is there a positive across the 14 cm
    depth = np.linspace(-0.12, 0.0, 13)
    shift = np.linspace(-0.05, 0.05, 11)
    D, S = np.meshgrid(depth, shift, indexing="ij")
    g = hands(np.stack([D.ravel(), S.ravel(), np.zeros(D.size)], axis=1), [[1.0, 0, 0]] * D.size, [[0, 1.0, 0]] * D.size)
    assert not labels(g, [wide]).any()
    # while the same sweep over the 4 cm box finds positives
    assert labels(g, [box(NARROW)]).sum() >= 10


def test_finger_cutting_into_the_box_is_negative():
    mesh = box(NARROW)
    # shifted 3.5 cm along -y: the right finger (y in [0.05, 0.06] in the hand) sits at y in
    # [0.015, 0.025] in the box frame, across the box's face at y = 0.02
    cut = hands([-0.05, -0.035, 0.0], [1.0, 0, 0], [0, 1.0, 0])
    assert hand_hits_meshes(cut, [mesh], HAND)[0]
    assert labels(cut, [mesh])[0] == 0
    # a finger that only touches a neighbouring object makes an otherwise good grasp negative
    neighbour = box((0.06, 0.028, 0.08), (0.0, 0.066, 0.0))  # y in [0.052, 0.08]: the right finger's space
    surface = sample_surface([mesh, neighbour], np.random.default_rng(0))
    assert label_antipodal(ACROSS_Y, surface, HAND)[0] == ANTIPODAL_FULL
    assert labels(ACROSS_Y, [mesh])[0] == 1
    assert labels(ACROSS_Y, [mesh, neighbour])[0] == 0


def test_hand_buried_inside_a_solid_is_negative_by_the_occupancy_check():
    # a 30 cm solid around the whole hand (no surface crosses any finger or the palm) with the
    # narrow box inside it: FULL antipodal, no surface contact, yet the fingers are in a solid
    mesh, big = box(NARROW), box((0.3, 0.3, 0.3))
    assert not FclHandChecker(HAND, meshes=[mesh, big]).in_collision(ACROSS_Y.T_cloud_hand)[0]
    surface = sample_surface([mesh, big], np.random.default_rng(0))
    assert label_antipodal(ACROSS_Y, surface, HAND)[0] == ANTIPODAL_FULL
    assert hand_hits_meshes(ACROSS_Y, [mesh, big], HAND)[0]
    assert labels(ACROSS_Y, [mesh, big])[0] == 0
    # an open (not watertight) solid cannot tell inside from outside: only surfaces are checked
    open_big = trimesh.Trimesh(big.vertices, big.faces[2:], process=False)
    assert not open_big.is_watertight
    assert labels(ACROSS_Y, [mesh, open_big])[0] == 1


def test_sphere_wider_than_the_aperture_has_no_positive():
    rng = np.random.default_rng(7)
    big = trimesh.creation.icosphere(subdivisions=4, radius=0.07)
    small = trimesh.creation.icosphere(subdivisions=4, radius=0.03)
    m = 300
    a = rng.normal(size=(m, 3))
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    b = rng.normal(size=(m, 3))
    back = rng.uniform(0.06, 0.14, size=m)  # base centre this far behind the centre: fingertips
    # from 8 cm short of the centre (1 cm clear of the surface) to at the centre
    b -= np.sum(a * b, axis=1, keepdims=True) * a
    b /= np.linalg.norm(b, axis=1, keepdims=True)
    lateral = rng.uniform(-0.06, 0.06, size=(m, 1)) * b  # off-centre along the closing direction
    g = hands(-back[:, None] * a + lateral, a, b)
    out = labels(g, [big])
    assert not out.any()
    # not vacuous: many hands do see one-sided contact on the big sphere ...
    surface = sample_surface([big], np.random.default_rng(0))
    assert np.sum(label_antipodal(g, surface, HAND) == ANTIPODAL_HALF) > 10
    # ... and centred hands around a 3 cm sphere, which fits the opening, are positive
    centred = hands(-0.04 * a[:40], a[:40], b[:40])
    assert labels(centred, [small]).mean() > 0.9


def test_cylinder_grasped_across_its_axis_is_positive():
    cyl = trimesh.creation.cylinder(radius=0.02, height=0.12, sections=64)  # axis z
    angles = np.radians([0, 30, 45, 90, 170])
    approach = np.stack([np.cos(angles), np.sin(angles), np.zeros(5)], axis=1)
    binormal = np.stack([-np.sin(angles), np.cos(angles), np.zeros(5)], axis=1)
    g = hands(-0.04 * approach, approach, binormal)  # fingertips 2 cm past the axis
    np.testing.assert_array_equal(labels(g, [cyl]), 1)
    # closing along the 12 cm axis instead: the end faces are 2 cm wider than the opening
    along = hands([-0.04, 0, 0], [1.0, 0, 0], [0, 0, 1.0])
    assert labels(along, [cyl])[0] == 0


def test_inside_out_mesh_gets_the_same_labels():
    # half the KIT scans are wound inside out; the labels must not depend on the winding
    mesh = box(NARROW)
    flipped = mesh.copy()
    flipped.invert()
    assert flipped.volume < 0 and flipped.is_watertight
    g = hands([[-0.05, 0, 0], [-0.05, -0.035, 0.0], [-0.10, 0, 0]], [[1, 0, 0]] * 3, [[0, 1, 0]] * 3)
    np.testing.assert_array_equal(labels(g, [mesh]), [1, 0, 0])
    np.testing.assert_array_equal(labels(g, [flipped]), [1, 0, 0])


def test_empty_batch():
    assert labels(Grasps.empty(), [box(NARROW)]).shape == (0,)


def test_friction_cone_decides_on_a_faceted_cylinder():
    # a 12-gon prism: side facet normals at 15 + 30 k degrees about z
    cyl = trimesh.creation.cylinder(radius=0.02, height=0.12, sections=12)

    def label(angle_deg, cone_deg):
        t = np.radians(angle_deg)
        g = hands(-0.04 * np.array([np.cos(t), np.sin(t), 0]), [np.cos(t), np.sin(t), 0], [-np.sin(t), np.cos(t), 0])
        cfg = AntipodalConfig(friction_cone_half_angle_deg=cone_deg)
        return ground_truth_labels(g, [cyl], np.random.default_rng(0), HAND, cfg)[0]

    # closing along y (90 deg): the nearest facets (75, 105 deg) are 15 deg off the closing line
    assert label(0.0, 20.0) == 1 and label(0.0, 10.0) == 0
    # turned by 15 deg a facet faces each finger squarely: even a 5 deg cone holds
    assert label(15.0, 5.0) == 1 and label(-15.0, 5.0) == 1


# ---------------------------------------------------------------- the surface sampler

def test_sample_surface_count_positions_and_outward_normals_on_a_box():
    ext = np.array([0.02, 0.1, 0.2])
    mesh = box(ext, (0.1, 0.2, 0.3))
    spacing = 0.004
    cloud = sample_surface([mesh], np.random.default_rng(0), spacing)
    area = 2 * (ext[0] * ext[1] + ext[1] * ext[2] + ext[0] * ext[2])
    assert len(cloud) == int(np.ceil(area / spacing ** 2))
    p = cloud.points - [0.1, 0.2, 0.3]
    n = cloud.normals
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)
    # each normal is the axis of the face its point lies on, pointing out of the box
    k = np.argmax(np.abs(n), axis=1)
    np.testing.assert_allclose(np.abs(n[np.arange(len(n)), k]), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.abs(p[np.arange(len(p)), k]), ext[k] / 2, atol=1e-12)
    assert np.all(np.sign(n[np.arange(len(n)), k]) == np.sign(p[np.arange(len(p)), k]))
    assert np.all(np.abs(p) <= ext / 2 + 1e-12)
    # area weighting: the two 10 x 20 cm faces get their share of the points
    share = np.mean(k == 0)
    expected = 2 * ext[1] * ext[2] / area
    assert abs(share - expected) < 4 * np.sqrt(expected * (1 - expected) / len(p))
    # the same with the box wound inside out
    flipped = mesh.copy()
    flipped.invert()
    np.testing.assert_array_equal(sample_surface([flipped], np.random.default_rng(0), spacing).normals, n)


def test_sample_surface_spacing_and_normals_on_a_sphere():
    r = 0.05
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=r)
    spacing = 0.003
    cloud = sample_surface([sphere], np.random.default_rng(1), spacing)
    n_expected = int(np.ceil(sphere.area / spacing ** 2))
    assert len(cloud) == n_expected
    p, n = cloud.points, cloud.normals
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)
    radial = p / np.linalg.norm(p, axis=1, keepdims=True)
    assert np.min(np.sum(n * radial, axis=1)) > 0.995  # outward, facets ~2 deg across
    assert np.all(np.linalg.norm(p, axis=1) <= r + 1e-12) and np.all(np.linalg.norm(p, axis=1) > 0.99 * r)
    # uniform density 1 / spacing^2: a Poisson process's mean nearest-neighbour distance is spacing / 2
    d, _ = cKDTree(p).query(p, k=2)
    assert np.mean(d[:, 1]) == pytest.approx(spacing / 2, rel=0.05)
    # and a denser sampling is proportionally denser
    dense = sample_surface([sphere], np.random.default_rng(1), spacing / 2)
    assert len(dense) == int(np.ceil(sphere.area / (spacing / 2) ** 2))


def test_sample_surface_skips_empty_meshes_and_handles_none():
    empty = trimesh.Trimesh(np.zeros((0, 3)), np.zeros((0, 3), int), process=False)
    cloud = sample_surface([empty], np.random.default_rng(0))
    assert len(cloud) == 0 and cloud.normals.shape == (0, 3)
    both = sample_surface([empty, box((0.03, 0.03, 0.03))], np.random.default_rng(0), 0.003)
    assert len(both) == int(np.ceil(6 * 0.03 ** 2 / 0.003 ** 2))
