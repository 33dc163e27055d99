"""The pybullet clutter bench (gpd.sim): scripted grasps with known outcomes, reproducible scenes,
each stopping rule of both protocols, the metrics on a hand-made log, and one tiny CLI round."""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("pybullet", reason="the sim extra is part of the test install (pip install -e '.[test]')")
trimesh = pytest.importorskip("trimesh")

from fixtures import kit_listing  # noqa: E402
from gpd.sim import clutter  # noqa: E402
from gpd.sim.execute import EMPTY_OPENING, ExecutionParams, execute_grasp, target_object  # noqa: E402
from gpd.sim.hand import FINGER_JOINT_Z, FINGER_LENGTH, PALM_Z, PandaHand, T_hand_panda  # noqa: E402
from gpd.sim.planners import Observation  # noqa: E402
from gpd.sim.world import SimWorld  # noqa: E402
from gpd.types import Grasps, HandGeometry  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
GPD = os.path.join(os.path.dirname(sys.executable), "gpd")


def top_grasp(x: float, y: float, z: float, closing=(0.0, 1.0, 0.0)) -> np.ndarray:
    """GPD hand pose approaching straight down, base (finger roots) at (x, y, z)."""
    T = np.eye(4)
    a, b = np.array([0.0, 0.0, -1.0]), np.asarray(closing, dtype=np.float64)
    T[:3, 0], T[:3, 1], T[:3, 2] = a, b, np.cross(a, b)
    T[:3, 3] = [x, y, z]
    return T


def box_world(size=(0.05, 0.05, 0.10), xy=(0.0, 0.0)):
    world = SimWorld()
    hand = PandaHand(world)
    hand.park()
    T = np.eye(4)
    T[:3, 3] = [xy[0], xy[1], size[2] / 2]
    obj = world.add_object(trimesh.creation.box(extents=size), T, "box")
    world.settle()
    return world, hand, obj


def test_panda_frame_maps_gpd_axes():
    T = T_hand_panda()
    # Panda z (approach) is GPD x, Panda y (closing) is GPD y, right-handed
    np.testing.assert_allclose(T[:3, 2], [1, 0, 0])
    np.testing.assert_allclose(T[:3, 1], [0, 1, 0])
    assert np.isclose(np.linalg.det(T[:3, :3]), 1.0)
    # the palm face (Panda z = PALM_Z) lands on GPD's base
    np.testing.assert_allclose((T @ [0, 0, PALM_Z, 1])[:3], [0, 0, 0], atol=1e-12)


def test_panda_collision_check_on_analytic_points():
    from gpd.sim.hand import panda_boxes, panda_collision_free

    T = top_grasp(0.0, 0.0, 0.2)  # base at z = 0.2, approach down, closing along y, hand axis -x
    between = [0.0, 0.0, 0.2 - 0.02]       # 2 cm deep between the open fingers
    in_palm = [0.0, 0.05, 0.2 + 0.03]      # behind the base, within the palm's 0.104 m half length
    in_finger = [0.0, 0.05, 0.2 - 0.02]    # where the open left finger is (y 0.04-0.066)
    swept = [0.0, 0.0, 0.2 + 0.12]         # 12 cm behind the base: only the way in from 5 cm back
    got = [bool(panda_collision_free(T[None], np.array([p]), pregrasp=0.05)[0])
           for p in (between, in_palm, in_finger, swept)]
    assert got == [True, False, False, False]
    assert bool(panda_collision_free(T[None], np.array([swept]), pregrasp=0.0)[0])
    # a point touching the palm's face (the detector's hands rest on the object) is allowed
    assert bool(panda_collision_free(T[None], np.array([[0.0, 0.0, 0.2 - 1e-4]]))[0])
    palm, left, right = panda_boxes()
    assert np.isclose(left[0][1], 0.04 - 1.4e-4) and np.isclose(right[1][1], -0.04 + 1.4e-4)  # the inner pads
    front, back = panda_boxes(tapered=True)[:2]
    assert palm[1][0] == front[1][0] == 0.0 and back[1][0] == front[0][0] and back[0][0] == palm[0][0]


def test_panda_boxes_hold_the_collision_hulls_of_the_open_hand():
    """The palm's and the open fingers' collision hulls (what pybullet collides), their surfaces
    sampled every 2 mm, lie in the boxes the planner checks, and in the tapered palm's; that
    one's front box is thinner than the flange, and a point 1 mm past its side is outside it."""
    from gpd.sampling.collision import points_in_boxes
    from gpd.sim.hand import FINGER_JOINT_Z, panda_boxes, panda_mesh_dir
    from gpd.sim.feasible import _surface_grid

    d = panda_mesh_dir()
    palm, finger = (trimesh.load(os.path.join(d, f), force="mesh").convex_hull for f in ("hand.obj", "finger.obj"))
    finger = _surface_grid(finger, 0.002)  # the +y finger at opening 0
    left = finger + [0.0, 0.04, FINGER_JOINT_Z]
    right = finger * [-1.0, -1.0, 1.0] + [0.0, -0.04, FINGER_JOINT_Z]  # turned by pi about z
    T = T_hand_panda()  # Panda frame -> GPD hand frame
    for tapered in (False, True):
        for part in (_surface_grid(palm, 0.002), left, right):
            p = part @ T[:3, :3].T + T[:3, 3]
            inside = np.zeros(len(p), dtype=bool)
            for lo, hi in panda_boxes(margin=1e-6, tapered=tapered):
                inside |= np.all((p >= lo) & (p <= hi), axis=1)
            assert inside.all()
    front, back = panda_boxes(tapered=True)[:2]
    assert front[1][2] < back[1][2]
    beside = np.array([[front[0][0] / 2, 0.0, front[1][2] + 0.001]])
    assert not points_in_boxes(np.eye(4)[None], beside, panda_boxes(tapered=True))[0]
    assert points_in_boxes(np.eye(4)[None], beside, panda_boxes())[0]


def test_panda_advance_pushes_the_palm_to_the_object_and_the_tips_to_the_table():
    from gpd.sim.hand import FINGER_JOINT_Z, advanced, panda_advance, panda_collision_free

    T = top_grasp(0.0, 0.0, 0.2)  # base at z = 0.2, approaching straight down
    top = np.array([[0.0, y, 0.17] for y in (-0.01, 0.0, 0.01)])  # an object's top 3 cm below the base
    assert panda_advance(T[None], top, max_advance=0.04, margin=0.003)[0] == pytest.approx(0.027)
    assert panda_advance(T[None], top, max_advance=0.01, margin=0.003)[0] == pytest.approx(0.01)
    tips = FINGER_LENGTH + FINGER_JOINT_Z - PALM_Z  # fingertips past the palm's face
    table = np.array([[0.0, 0.05, 0.2 - tips - 0.012]])  # under the open left finger, 12 mm past its tip
    # the tip's box grows by the margin, and stops a margin short of the point
    assert panda_advance(T[None], table, margin=0.002)[0] == pytest.approx(0.008)
    pushed = advanced(Grasps(T[None], [0.03], [0.9], [[0.0, 0.0, 0.17]], [2]), np.array([0.008]))
    assert panda_collision_free(pushed.T_cloud_hand, table, pregrasp=0.05, margin=0.002)[0]
    g = Grasps(T[None], [0.03], [0.9], [[0.0, 0.0, 0.17]], [2])
    moved = advanced(g, np.array([0.027]))
    np.testing.assert_allclose(moved.position[0], [0.0, 0.0, 0.173])
    np.testing.assert_array_equal(moved.T_cloud_hand[0, :3, :3], T[:3, :3])
    np.testing.assert_allclose(g.position[0], [0.0, 0.0, 0.2])  # the input is unchanged
    assert moved.score[0] == 0.9 and moved.width[0] == 0.03


def test_panda_grip_counts_overlap_and_centre_of_the_points_between_the_fingers():
    from gpd.sim.hand import FINGER_JOINT_Z, panda_grip

    tips = FINGER_LENGTH + FINGER_JOINT_Z - PALM_Z
    T = top_grasp(0.0, 0.0, 0.2)  # hand x = world -z, hand y = world y
    inside = np.array([[0.0, y, 0.2 - x] for x in (0.01, 0.02, 0.03) for y in (-0.01, 0.0, 0.02)])
    beside = np.array([[0.0, 0.05, 0.19], [0.02, 0.0, 0.19], [0.0, 0.0, 0.2 - tips - 0.01]])  # past a finger, off the pads, past the tips
    count, overlap, offset, _, span = panda_grip(T[None], np.concatenate([inside, beside]))
    assert count[0] == 9
    assert overlap[0] == pytest.approx(tips - 0.01)
    assert offset[0] == pytest.approx(0.005)
    assert span[0] == pytest.approx(0.03)
    count, overlap, offset, _, span = panda_grip(T[None], beside)
    assert (count[0], overlap[0], offset[0], span[0]) == (0, 0.0, 0.0, 0.0)


def test_panda_grip_finds_the_widest_section_of_a_ball_along_the_hand_axis():
    from gpd.sim.hand import panda_grip

    T = top_grasp(0.0, 0.0, 0.2)  # hand z (axis) = world x
    ball = trimesh.creation.icosphere(4, 0.03).vertices + [0.008, 0.0, 0.2 - 0.033]  # 8 mm along the axis
    _, _, _, axis_offset, _ = panda_grip(T[None], ball, contact_band=0.001)
    assert axis_offset[0] == pytest.approx(0.008, abs=0.001)
    # a slab with flat faces across the whole reach: no preferred section
    ys, zs, xs = np.meshgrid([-0.02, 0.02], np.linspace(-0.03, 0.03, 13), np.linspace(0.0, 0.04, 5), indexing="ij")
    slab = np.stack([zs.ravel(), ys.ravel(), 0.2 - xs.ravel()], axis=1)
    _, _, _, axis_offset, _ = panda_grip(T[None], slab)
    assert axis_offset[0] == pytest.approx(0.0, abs=1e-12)


def _wedge(angle: float, tips: float, n: int = 1001) -> np.ndarray:
    """Points (hand frame) of two planar faces y = +/-(0.02 + (x - tips) tan(angle)) for x in
    [0.005, tips] (``n`` evenly spaced), z in {-8, 0, 8} mm: a slab for angle 0, a wedge that
    widens towards the fingertips for angle > 0."""
    xs, zs = np.meshgrid(np.linspace(0.005, tips, n), [-0.008, 0.0, 0.008], indexing="ij")
    x, z = xs.ravel(), zs.ravel()
    half = 0.02 + (x - tips) * np.tan(angle)
    return np.concatenate([np.stack([x, s * half, z], 1) for s in (1.0, -1.0)])


def test_panda_contact_depth_is_where_the_pads_meet_the_widest_section():
    """A slab between the pads is met along its whole side: depth (tips - 0.005) / 2 exactly (the
    median of its evenly spaced x). A wedge widening towards the tips by 25 degrees is met in the
    3 mm band at its tips: depth 0.003 / tan(25 deg) / 2. One narrowing towards the tips is met
    near the palm: depth tips - 0.005 - that. The same under a random rigid transform of hand and
    points together; a hand with nothing between its fingers has 0."""
    from gpd.sim.hand import FINGER_JOINT_Z, panda_contact_depth
    from gpd.transforms import random_rigid, transform_points

    tips = FINGER_LENGTH + FINGER_JOINT_Z - PALM_Z
    band_x = 0.003 / np.tan(np.radians(25.0))  # the band's length along x on a 25-degree face
    rng = np.random.default_rng(3)
    for deg, expected, tol in ((0.0, (tips - 0.005) / 2, 1e-12), (25.0, band_x / 2, 1e-4),
                               (-25.0, tips - 0.005 - band_x / 2, 1e-4)):
        p = _wedge(np.radians(deg), tips)
        assert panda_contact_depth(np.eye(4)[None], p)[0] == pytest.approx(expected, abs=tol)
        T = random_rigid(rng, 0.5)
        assert panda_contact_depth(T[None], transform_points(T, p))[0] == pytest.approx(expected, abs=tol + 1e-9)
    far = np.eye(4)
    far[:3, 3] = [0.0, 0.0, 1.0]
    depth = panda_contact_depth(np.stack([far, np.eye(4)]), _wedge(np.radians(25.0), tips))
    assert depth[0] == 0.0 and depth[1] == pytest.approx(band_x / 2, abs=1e-4)


def test_panda_unseen_is_the_far_finger_behind_a_face_seen_from_the_side():
    """A face 4 cm wide and 5 cm high at x = 0.5 m, seen from the origin, hides z <= x / 10
    behind it. A hand over it closing along the view puts its far finger there: at the grasp
    pose (finger from z = 0.0138 to 0.0676, x from 0.56 to 0.586) about (0.0573 - 0.0138) /
    0.05385 = 0.81 of the finger is hidden, on the way in from 5 cm back less; the near finger is in
    front of the face. Closing across the view, both fingers pass beside it: nothing hidden."""
    from gpd.encoding.unobserved import unobserved_fraction, unobserved_volume
    from gpd.sim.hand import FINGER_JOINT_Z, panda_finger_boxes, panda_unseen
    from gpd.types import Cloud

    ys, zs = np.meshgrid(np.arange(-0.02, 0.02001, 0.001), np.arange(0.0, 0.05001, 0.001), indexing="ij")
    face = Cloud.from_points(np.stack([np.full(ys.size, 0.5), ys.ravel(), zs.ravel()], 1), camera_position=(0, 0, 0))
    vol = unobserved_volume(face, (0.3, -0.2, -0.02), (0.8, 0.2, 0.3))
    base_z = 0.0138 + FINGER_JOINT_Z - PALM_Z + FINGER_LENGTH  # the fingertips at z = 0.0138
    along, back, across = (top_grasp(0.52, 0.0, base_z, closing=c) for c in ((1, 0, 0), (-1, 0, 0), (0, 1, 0)))
    T = np.stack([along, back, across])
    final = panda_unseen(T, vol, pregrasp=0.0)
    assert final[0] == pytest.approx(0.81, abs=0.05) and final[1] == final[0] and final[2] == 0.0
    swept = panda_unseen(T, vol)
    assert 0.2 < swept[0] < final[0] and swept[1] == swept[0] and swept[2] == 0.0
    per_finger = unobserved_fraction(vol, T[:2], panda_finger_boxes(0.05))  # the +y finger, then the -y one
    assert per_finger[0, 1] == 0.0 and per_finger[1, 0] == 0.0


def test_panda_face_unseen_sees_a_sliver_of_shadow_along_the_pad():
    """The same face (y within 2 cm, z up to 5 cm, at x = 0.5 m, seen from the origin); a hand
    closing across the view, 20 mm off its middle towards -y, so that the +y finger passes just
    beside the face's shadow (|y| <= 0.02 x / 0.5 = 0.0204-0.0212 m over the pad). The shadow
    takes about 1 mm of the finger's 26.5 mm along y but 3 mm of its inner face's 8 mm slab
    (2 mm in front of the pad, 6 mm into it): the whole finger's share (0.03) stays under the 5%
    tier while the face's (0.27) is several times larger. Centred, neither is hidden."""
    from gpd.encoding.unobserved import unobserved_fraction, unobserved_volume
    from gpd.sim.hand import FINGER_JOINT_Z, panda_face_unseen, panda_finger_boxes, panda_finger_faces, panda_unseen
    from gpd.types import Cloud

    boxes, faces = panda_finger_boxes(0.05), panda_finger_faces(0.05)
    for (blo, bhi), (flo, fhi), pad in zip(boxes, faces, (boxes[0][0][1], boxes[1][1][1])):
        np.testing.assert_array_equal([flo[0], fhi[0], flo[2], fhi[2]], [blo[0], bhi[0], blo[2], bhi[2]])
        assert sorted([flo[1], fhi[1]]) == pytest.approx(sorted([pad - np.sign(pad) * 0.002, pad + np.sign(pad) * 0.006]))
    ys, zs = np.meshgrid(np.arange(-0.02, 0.02001, 0.001), np.arange(0.0, 0.05001, 0.001), indexing="ij")
    face = Cloud.from_points(np.stack([np.full(ys.size, 0.5), ys.ravel(), zs.ravel()], 1), camera_position=(0, 0, 0))
    vol = unobserved_volume(face, (0.3, -0.2, -0.02), (0.8, 0.2, 0.3), voxel=0.001)
    base_z = 0.0138 + FINGER_JOINT_Z - PALM_Z + FINGER_LENGTH  # the fingertips at z = 0.0138
    T = np.stack([top_grasp(0.52, -0.020, base_z, closing=(0, 1, 0)), top_grasp(0.52, 0.0, base_z, closing=(0, 1, 0))])
    whole, pad = panda_unseen(T, vol, pregrasp=0.0), panda_face_unseen(T, vol, pregrasp=0.0)
    assert 0.0 < whole[0] < 0.05 and pad[0] > 0.2 and pad[0] > 5 * whole[0]
    assert whole[1] == 0.0 and pad[1] == 0.0
    per_finger = unobserved_fraction(vol, T[:1], panda_finger_faces(0.0))  # the -y finger is far from it
    assert per_finger[0, 0] == pad[0] and per_finger[0, 1] == 0.0
    assert 0.0 < panda_face_unseen(T[:1], vol)[0] < pad[0]  # the way in from 5 cm back passes over the shadow


def test_panda_gap_unseen_is_the_gap_behind_the_cloud_towards_the_far_pad():
    """The face of the tests above (y within 2 cm, z up to 5 cm, at x = 0.5 m, seen from the
    origin), and top grasps with their fingertips at z = 0.0138. Closing along the view with the
    hand's middle at x = 0.52, the face lies at hand y = -0.02: the +y finger's gap near the tips
    (hand y from 3 mm past the middle, as no point lies on that side, to 2 mm before the pad,
    x = 0.523-0.558 in the world) is all in the face's shadow (z <= x / 10, |y| <= x / 25),
    while the -y finger's (3 mm past the face, x = 0.482-0.497) is in front of it and seen.
    Turned round, the fingers swap and the share is the same. At x = 0.47 the face lies at hand
    y = +0.03 and the +y gap, x = 0.503-0.508, is still in its shadow. Closing across the view in
    front of it, both gaps pass beside the face: nothing hidden. A hand with nothing between its
    fingers far from the face sees its gaps. A gap that would begin where the slab does (a margin
    of 38 mm from the middle: 2 mm before the pad at 40 mm) is empty."""
    from gpd.encoding.unobserved import unobserved_volume
    from gpd.sim.hand import FINGER_JOINT_Z, panda_gap_unseen
    from gpd.types import Cloud

    ys, zs = np.meshgrid(np.arange(-0.02, 0.02001, 0.001), np.arange(0.0, 0.05001, 0.001), indexing="ij")
    points = np.stack([np.full(ys.size, 0.5), ys.ravel(), zs.ravel()], 1)
    # 3 mm voxels (the default) over 1 mm points: the shadow has no gaps between the rays
    vol = unobserved_volume(Cloud.from_points(points, camera_position=(0, 0, 0)), (0.3, -0.2, -0.02), (0.8, 0.2, 0.3))
    base_z = 0.0138 + FINGER_JOINT_Z - PALM_Z + FINGER_LENGTH  # the fingertips at z = 0.0138
    T = np.stack([top_grasp(0.52, 0.0, base_z, closing=(1, 0, 0)), top_grasp(0.52, 0.0, base_z, closing=(-1, 0, 0)),
                  top_grasp(0.47, 0.0, base_z, closing=(1, 0, 0)), top_grasp(0.49, 0.0, base_z, closing=(0, 1, 0)),
                  top_grasp(0.40, 0.1, base_z, closing=(0, 1, 0))])
    np.testing.assert_array_equal(panda_gap_unseen(T, points, vol), [1.0, 1.0, 1.0, 0.0, 0.0])
    assert panda_gap_unseen(T[:1], points, vol, margin=0.038)[0] == 0.0  # a gap that starts where the slab does is empty
    assert panda_gap_unseen(T[:1], points, vol, margin=0.037)[0] == 1.0
    assert panda_gap_unseen(np.zeros((0, 4, 4)), points, vol).shape == (0,)


def _seen_from(vertices: np.ndarray, normals: np.ndarray, camera) -> np.ndarray:
    """The surface samples of a convex solid that ``camera`` (3,) sees: facing it."""
    return vertices[np.einsum("ij,ij->i", normals, np.asarray(camera) - vertices) > 0]


def test_panda_mirror_span_restores_a_lying_cylinders_far_side():
    """A cylinder (r = 3 cm) lying along x, seen from the side 30 degrees above the table: its far
    side is seen down to where the rays graze it, about r / 2 out, so the seen span is about
    1.5 r; mirrored about its ridge it is 2 r, from either side. A box's top face is seen whole:
    its mirror span is its width."""
    from gpd.sim.hand import FINGER_JOINT_Z, panda_grip, panda_mirror_span

    r = 0.03
    tips = FINGER_LENGTH + FINGER_JOINT_Z - PALM_Z
    theta = np.linspace(0.0, 2 * np.pi, 721)[:-1]
    xs = np.linspace(-0.01, 0.01, 5)
    th, x = np.meshgrid(theta, xs, indexing="ij")
    normals = np.stack([np.zeros(th.size), np.cos(th).ravel(), np.sin(th).ravel()], axis=1)
    vertices = np.stack([x.ravel(), r * normals[:, 1], r + r * normals[:, 2]], axis=1)
    T = top_grasp(0.0, 0.0, 2 * r + 0.002)  # the palm 2 mm over the ridge, the fingertips below the equator
    assert 2 * r + 0.002 - tips < r
    for camera in ([0.0, -0.52, 0.3 + r], [0.0, 0.52, 0.3 + r]):
        seen = _seen_from(vertices, normals, camera)
        span = panda_grip(T[None], seen)[4][0]
        mirror = panda_mirror_span(T[None], seen, np.array(camera))[0]
        assert mirror == pytest.approx(2 * r, abs=1e-4)
        assert 1.4 * r < span < 1.6 * r
    # a 4 cm box lying on the table, 5 cm high: the top face is seen whole, so nothing to restore
    gy, gz = np.meshgrid(np.linspace(-0.02, 0.02, 41), np.linspace(0.0, 0.05, 51), indexing="ij")
    top = np.stack([np.zeros(gy.size), gy.ravel(), np.full(gy.size, 0.05)], axis=1)
    near = np.stack([np.zeros(gz.size), np.full(gz.size, -0.02), gz.ravel()], axis=1)
    box = np.concatenate([top, near])
    T = top_grasp(0.0, 0.0, 0.052)
    assert panda_mirror_span(T[None], box, np.array([0.0, -0.52, 0.3]))[0] == pytest.approx(0.04, abs=1e-9)
    # nothing between the fingers
    assert panda_mirror_span(T[None], box + [0.0, 0.0, 1.0], np.array([0.0, -0.52, 0.3]))[0] == 0.0


def test_fit_circle_is_exact_on_a_circle_and_refuses_a_line():
    from gpd.sim.hand import fit_circle

    t = np.linspace(-0.3, 2.0, 50)  # an arc of 2.3 rad
    x, y, r = fit_circle(np.c_[0.01 + 0.025 * np.cos(t), -0.02 + 0.025 * np.sin(t)])
    assert (x, y, r) == pytest.approx((0.01, -0.02, 0.025), abs=1e-12)
    assert np.isnan(fit_circle(np.c_[np.linspace(0, 1, 10), np.linspace(0, 2, 10)])[2])


def test_panda_round_fit_predicts_the_pads_lean_and_the_far_fingers_room():
    """A cylinder (r = 3 cm) lying along x, seen from one side 30 degrees over the table: the
    circle through its seen side is the whole section. With the fingertips below its centre the
    pads meet it at its widest (lean 0) and each finger has 4 cm - |offset| - r of room; with the
    tips 0.3 r and 0.5 r over the centre they meet it on its shoulder, asin 0.3 and asin 0.5 back
    towards the palm. The same under a random rigid transform of cloud and hands. A box's two
    seen faces fit no circle; nor does a hand with nothing between its fingers."""
    from gpd.sim.hand import FINGER_JOINT_Z, panda_round_fit
    from gpd.transforms import random_rigid, transform_points

    r, y = 0.03, 0.004
    tips = FINGER_LENGTH + FINGER_JOINT_Z - PALM_Z
    theta = np.linspace(0.0, 2 * np.pi, 721)[:-1]
    th, x = np.meshgrid(theta, np.linspace(-0.01, 0.01, 5), indexing="ij")
    normals = np.stack([np.zeros(th.size), np.cos(th).ravel(), np.sin(th).ravel()], axis=1)
    vertices = np.stack([x.ravel(), r * normals[:, 1], r + r * normals[:, 2]], axis=1)
    seen = _seen_from(vertices, normals, [0.0, -0.52, 0.3 + r])
    T = np.stack([top_grasp(0.0, y, 2 * r + 0.002), top_grasp(0.0, y, r + tips + 0.3 * r),
                  top_grasp(0.0, y, r + tips + 0.5 * r), top_grasp(0.0, y, 1.0)])
    T_rigid = random_rigid(np.random.default_rng(11), 0.5)
    for cloud, hands in ((seen, T), (transform_points(T_rigid, seen), T_rigid @ T)):
        fit = panda_round_fit(hands, cloud, np.random.default_rng(0))
        np.testing.assert_array_equal(fit.fitted, [True, True, True, False])
        np.testing.assert_allclose(fit.radius[:3], r, atol=1e-9)
        np.testing.assert_allclose(fit.centre_y[:3], -y, atol=1e-9)  # the hand's +y is the world's +y
        np.testing.assert_allclose(fit.centre_x[:3] - tips, [2 * r + 0.002 - r - tips, 0.3 * r, 0.5 * r], atol=1e-9)
        np.testing.assert_allclose(fit.lean[:3], [0.0, np.arcsin(0.3), np.arcsin(0.5)], atol=1e-9)
        np.testing.assert_allclose(fit.clearance[:3], [0.04 - y - r, 0.04 - y - r * np.sqrt(1 - 0.09),
                                                       0.04 - y - r * np.sqrt(0.75)], atol=1e-9)
        assert np.isnan(fit.lean[3]) and np.isnan(fit.clearance[3])
    # a cylinder of 3.9 cm, 4 mm off the hand's middle: the far finger meets it on the way in
    wide = panda_round_fit(top_grasp(0.0, y, 0.078 + 0.002)[None], seen * (0.039 / r), np.random.default_rng(1))
    assert wide.fitted[0] and wide.lean[0] == 0.0
    assert wide.clearance[0] == pytest.approx(0.04 - y - 0.039, abs=1e-9) and wide.clearance[0] < 0
    # a 4 cm box lying on the table, 5 cm high, seen on its top and near faces: no circle
    gy, gz = np.meshgrid(np.linspace(-0.02, 0.02, 41), np.linspace(0.0, 0.05, 51), indexing="ij")
    box = np.concatenate([np.stack([np.zeros(gy.size), gy.ravel(), np.full(gy.size, 0.05)], axis=1),
                          np.stack([np.zeros(gz.size), np.full(gz.size, -0.02), gz.ravel()], axis=1)])
    assert not panda_round_fit(top_grasp(0.0, 0.0, 0.052)[None], box, np.random.default_rng(2)).fitted[0]
    assert not panda_round_fit(np.zeros((0, 4, 4)), box, np.random.default_rng(3)).fitted.size


def _fixed_planner(g, overlap, unseen, face_unseen=None, keep=None, contact_depth=None, span=None, tip_height=None,
                   points=None, fit=None, **options):
    """A GpdPlanner (the antipodal scorer, sim_config without clustering) whose ``feasible()``
    returns the given hands (those indexed by ``keep``, default all), so that selection's tiers
    can be tested on them, in a cloud of ``points`` (default one point far below); with ``fit``,
    the fit model's probabilities of the hands (the planner then has a stand-in fit model, and
    its scorer passes for one of images, as a fit model needs: neither is asked anything). The
    score preference is off unless ``options`` set it, so that each test sees the tiers alone."""
    import dataclasses

    from gpd.config import Config
    from gpd.scoring.scorers import AntipodalScorer
    from gpd.sim.feasible import FeasibleHands
    from gpd.sim.planners import GpdPlanner, sim_config
    from gpd.types import Cloud

    cfg = sim_config(Config())
    cfg = cfg.replace(selection=dataclasses.replace(cfg.selection, cluster=False))
    k = np.ones(len(g), dtype=bool) if keep is None else np.isin(np.arange(len(g)), list(keep))

    class Fixed(GpdPlanner):
        def feasible(self, obs, prune=False):
            cloud = Cloud.from_points(np.array([[0.0, 0.0, -1.0]]) if points is None else points)
            return FeasibleHands(g[k], overlap[k], unseen[k], cloud, None,
                                 cfg, len(g), None if face_unseen is None else face_unseen[k],
                                 None if contact_depth is None else contact_depth[k], None if span is None else span[k],
                                 None if tip_height is None else tip_height[k], fit=None if fit is None else fit[k])

    scorer = AntipodalScorer()
    if fit is not None:
        class Unasked:
            needs_images = True

        scorer.needs_images = True
        options = {"fit_scorer": Unasked(), "min_fit": 0.0, **options}
    return Fixed(scorer, cfg, np.random.default_rng(0), **{"prefer_score": None, **options})


def _fixed_observation() -> Observation:
    from gpd.types import Cloud

    return Observation(Cloud.from_points(np.zeros((1, 3))), (-0.2, 0.2, -0.2, 0.2, 0.0, 0.3), np.eye(4)[None])


def test_gpd_planner_max_lever_sends_the_hand_nearer_the_objects_middle_first():
    """Two hands from above on a bar 12 cm long, the better-scored one 4 cm from its middle: the
    plain planner sends that one, with ``max_lever`` 2 cm the one at the middle; either way the
    sent hand's lever is recorded, and a lever that is not positive is refused."""
    from gpd.config import Config
    from gpd.scoring.scorers import AntipodalScorer
    from gpd.sim.planners import GpdPlanner

    bar = np.array([[x, y, 0.02] for x in np.arange(-0.06, 0.06 + 1e-9, 0.003) for y in np.arange(-0.01, 0.01 + 1e-9, 0.0025)])
    T = np.stack([top_grasp(0.04, 0.0, 0.03), top_grasp(0.0, 0.0, 0.03)])
    g = Grasps(T, [0.02] * 2, [0.99, 0.9], T[:, :3, 3] + [0.0, 0.0, -0.01], [0] * 2)
    sent = {}
    for lever in (None, 0.02):
        planner = _fixed_planner(g, np.array([0.03, 0.03]), np.zeros(2), points=bar, max_lever=lever)
        out = planner(_fixed_observation())
        sent[lever] = (float(out.T_cloud_hand[0, 0, 3]), planner.last["first"]["lever"])
    assert sent[None] == pytest.approx((0.04, 0.04), abs=1e-9)
    assert sent[0.02] == pytest.approx((0.0, 0.0), abs=1e-9)
    with pytest.raises(ValueError, match="max_lever"):
        GpdPlanner(AntipodalScorer(), Config(), np.random.default_rng(0), max_lever=0.0)


def test_gpd_planner_prefers_hands_whose_inner_faces_were_seen():
    """Within the seen tier a hand must also have at most MAX_FACE_UNSEEN of its fingers' inner
    faces unobserved; the planner records the first hand's shares."""
    from gpd.sim.planner_defaults import MAX_FACE_UNSEEN

    T = np.stack([top_grasp(x, 0.0, 0.1) for x in (-0.05, 0.0, 0.05)])
    g = Grasps(T, [0.03] * 3, [0.99, 0.9, 0.8], T[:, :3, 3] + [0.0, 0.0, -0.03], [0] * 3)
    overlap, unseen = np.full(3, 0.03), np.array([0.0, 0.0, 0.3])
    face = np.array([0.5, 0.0, 0.0])  # the best hand's pad goes where no camera looked

    obs = _fixed_observation()
    planner = _fixed_planner(g, overlap, unseen, face)
    np.testing.assert_allclose(planner(obs).T_cloud_hand[0], T[1])
    assert planner.last["max_face_unseen"] == MAX_FACE_UNSEEN
    assert planner.last["first"] == {"overlap": 0.03, "unseen": 0.0, "face_unseen": 0.0, "contact_depth": None,
                                     "span": None, "tip_height": None, "tilt": 0.0, "mirror_span": 0.0, "view_cos": 0.0,
                                     "lever": 0.0, "pad_tilt": 0.0, "round": None, "slide": None, "fit": None}
    off = _fixed_planner(g, overlap, unseen, face, max_face_unseen=None)
    np.testing.assert_allclose(off(obs).T_cloud_hand[0], T[0])
    assert off.last["first"]["face_unseen"] == 0.5
    no_unseen = _fixed_planner(g, overlap, unseen, face, max_unseen=None)  # no seen tier at all
    np.testing.assert_allclose(no_unseen(obs).T_cloud_hand[0], T[0])


def test_gpd_planner_prefers_hands_whose_pads_meet_the_object_inside_the_tips():
    """Within the seen tier a hand must also meet the object at least MIN_CONTACT_DEPTH inside its
    fingertips; a shallower one drops to the next tier with the unseen hands. The planner records
    the limit and the first hand's depth; with ``min_contact_depth=None`` depth sets no limit."""
    from gpd.sim.planner_defaults import MIN_CONTACT_DEPTH

    T = np.stack([top_grasp(x, 0.0, 0.1) for x in (-0.05, 0.0, 0.05)])
    g = Grasps(T, [0.03] * 3, [0.99, 0.9, 0.8], T[:, :3, 3] + [0.0, 0.0, -0.03], [0] * 3)
    overlap, unseen, face = np.full(3, 0.03), np.array([0.0, 0.0, 0.3]), np.zeros(3)
    depth = np.array([0.001, 0.012, 0.02])  # the best hand would hold the object at its tips

    obs = _fixed_observation()
    planner = _fixed_planner(g, overlap, unseen, face, contact_depth=depth)
    np.testing.assert_allclose(planner(obs).T_cloud_hand[0], T[1])
    assert planner.last["min_contact_depth"] == MIN_CONTACT_DEPTH and planner.last["max_unseen"] is not None
    assert planner.last["first"]["contact_depth"] == 0.012
    # only the shallow hand and the unseen one: no hand in the seen tier, the best of the next
    shallow = _fixed_planner(g, overlap, unseen, face, keep=(0, 2), contact_depth=depth, fallback_unseen=None)
    np.testing.assert_allclose(shallow(obs).T_cloud_hand[0], T[0])
    assert shallow.last["max_unseen"] is None and shallow.last["min_contact_depth"] is None
    off = _fixed_planner(g, overlap, unseen, face, contact_depth=depth, min_contact_depth=None)
    np.testing.assert_allclose(off(obs).T_cloud_hand[0], T[0])
    # depth_every_tier: the lower tiers ask for the depth too, so the shallow hand is never sent
    every = _fixed_planner(g, overlap, unseen, face, keep=(0, 2), contact_depth=depth, depth_every_tier=True)
    np.testing.assert_allclose(every(obs).T_cloud_hand[0], T[2])
    assert every.last["max_unseen"] is None and every.last["min_contact_depth"] == MIN_CONTACT_DEPTH
    assert len(_fixed_planner(g, overlap, unseen, face, keep=(0,), contact_depth=depth, depth_every_tier=True)(obs)) == 0
    np.testing.assert_allclose(_fixed_planner(g, overlap, unseen, face, keep=(0,), contact_depth=depth)(obs).T_cloud_hand[0],
                               T[0])
    # without a contact depth it sets no limit anywhere
    none = _fixed_planner(g, overlap, unseen, face, keep=(0,), contact_depth=depth, depth_every_tier=True,
                          min_contact_depth=None)
    np.testing.assert_allclose(none(obs).T_cloud_hand[0], T[0])


def _leaning_grasp(x: float, lean: float, spin: float) -> np.ndarray:
    """GPD hand pose at (x, 0, 0.1) approaching ``lean`` radians from straight down (tilted
    towards +x), turned ``spin`` radians about its approach from a level closing direction (+y):
    its closing direction then leans asin(sin(spin) sin(lean)) out of the horizontal."""
    a = np.array([np.sin(lean), 0.0, -np.cos(lean)])
    b0 = np.array([0.0, 1.0, 0.0])
    b = np.cos(spin) * b0 + np.sin(spin) * np.cross(a, b0)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = a, b, np.cross(a, b), [x, 0.0, 0.1]
    return T


def test_closing_tilt_on_analytic_hands_and_under_rigid_motions():
    """The closing direction's angle out of the table plane: exact on constructed hands, the same
    for the hand's mirror turn, and unchanged when hands and plane move together."""
    from gpd.sim.feasible import closing_tilt

    lean = np.radians(30.0)
    T = np.stack([_leaning_grasp(0.0, lean, s) for s in (0.0, np.pi / 2, -np.pi / 2, np.pi / 6)]
                 + [top_grasp(0.0, 0.0, 0.1, closing=(np.sqrt(0.5), np.sqrt(0.5), 0.0))])
    want = [0.0, lean, lean, np.arcsin(0.25), 0.0]
    np.testing.assert_allclose(closing_tilt(T, None), want, atol=1e-12)
    np.testing.assert_allclose(closing_tilt(T, np.array([0.0, 0.0, 2.0, -0.3])), want, atol=1e-12)  # any normal length
    side = np.eye(4)  # approach along +x, closing straight up: one finger above the other
    side[:3, :3] = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    assert closing_tilt(side, None)[0] == pytest.approx(np.pi / 2)
    rng = np.random.default_rng(7)
    for _ in range(5):
        R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        R *= np.sign(np.linalg.det(R))
        M = np.eye(4)
        M[:3, :3], M[:3, 3] = R, rng.normal(size=3)
        n = R @ np.array([0.0, 0.0, 1.0])
        plane = np.concatenate([n, [-(n @ M[:3, 3])]])
        np.testing.assert_allclose(closing_tilt(M @ T, plane), want, atol=1e-9)


def test_gpd_planner_level_preference_orders_hands_within_a_pass():
    """With ``prefer_level`` the hand closing level comes before a better-scored one that closes
    on a slant in the same tier, but not before a slanted hand of an earlier tier; the planner
    records the first hand's tilt, searches no more for a slanted first tier, and without the
    preference the best score wins."""
    lean = np.radians(30.0)
    T = np.stack([_leaning_grasp(-0.05, lean, np.pi / 2), _leaning_grasp(0.0, lean, 0.0), _leaning_grasp(0.05, lean, 0.0)])
    g = Grasps(T, [0.03] * 3, [0.99, 0.9, 0.8], T[:, :3, 3] + 0.03 * T[:, :3, 0], [0] * 3)
    overlap, face = np.full(3, 0.03), np.zeros(3)
    slanted, level, level_hidden = range(3)
    unseen = np.array([0.0, 0.0, 0.3])
    obs = _fixed_observation()

    def first(keep=range(3), **options):
        planner = _fixed_planner(g, overlap, unseen, face, keep=keep, max_searches=3, **options)
        out = planner(obs)
        return int(np.flatnonzero(np.all(np.isclose(T, out.T_cloud_hand[0]), axis=(1, 2)))[0]), planner.last

    got, last = first(prefer_level=np.radians(15.0))
    assert got == level and last["first"]["tilt"] == 0.0 and last["searches"] == 1
    got, last = first(prefer_level=None)
    assert got == slanted and last["first"]["tilt"] == pytest.approx(lean, abs=1e-4)
    got, last = first(keep=(slanted, level_hidden), prefer_level=np.radians(15.0))  # the first tier before the level
    assert got == slanted and last["max_unseen"] is not None and last["searches"] == 1
    assert first(prefer_level=np.radians(31.0))[0] == slanted  # both within the limit: the score decides
    with pytest.raises(ValueError, match="prefer_level"):
        _fixed_planner(g, overlap, unseen, prefer_level=np.pi / 2)


def test_gpd_planner_fit_preference_orders_hands_within_a_pass():
    """With ``prefer_fit`` the hand the fit model rates at least that likely to fit comes before
    a better-scored one it rates less likely, in the same tier only; both over it, or none, the
    score decides; nothing is dropped, the sent hand records its probability, and the preference
    needs a fit model and a probability in (0, 1)."""
    T = np.stack([_leaning_grasp(x, 0.0, 0.0) for x in (-0.1, -0.05, 0.0, 0.05)])
    g = Grasps(T, [0.03] * 4, [0.99, 0.9, 0.8, 0.95], T[:, :3, 3] + 0.03 * T[:, :3, 0], [0] * 4)
    overlap, face = np.full(4, 0.03), np.zeros(4)
    unsure, likely, likelier, hidden = range(4)
    fit = np.array([0.6, 0.95, 0.97, 0.99])
    unseen = np.array([0.0, 0.0, 0.0, 0.3])  # the last: out of the first tier
    obs = _fixed_observation()

    def first(keep=range(4), **options):
        planner = _fixed_planner(g, overlap, unseen, face, keep=keep, fit=fit, max_searches=3, **options)
        out = planner(obs)
        return int(np.flatnonzero(np.all(np.isclose(T, out.T_cloud_hand[0]), axis=(1, 2)))[0]), planner.last

    got, last = first(prefer_fit=0.9)
    assert got == likely and last["first"]["fit"] == 0.95 and last["searches"] == 1
    assert first()[0] == unsure  # off: the score decides
    assert first(prefer_fit=0.5)[0] == unsure  # all over it: the score decides
    assert first(keep=(unsure,), prefer_fit=0.9)[0] == unsure  # none over it: nothing dropped
    got, last = first(keep=(unsure, hidden), prefer_fit=0.9)  # the first tier before the fit preference
    assert got == unsure and last["max_unseen"] is not None and last["searches"] == 1
    for bad in (0.0, 1.0):
        with pytest.raises(ValueError, match="prefer_fit"):
            _fixed_planner(g, overlap, unseen, face, fit=fit, prefer_fit=bad)
    with pytest.raises(ValueError, match="prefer_fit needs a fit_scorer"):
        _fixed_planner(g, overlap, unseen, face, prefer_fit=0.9)


def test_gpd_planner_face_preference_orders_hands_within_a_pass_before_the_level_one():
    """With ``prefer_face_unseen`` the hand whose inner faces were seen comes before a
    better-scored one whose faces were partly unseen, in the same tier only, and ahead of the
    level order (which then sorts within the seen faces); it needs the faces' shares."""
    lean = np.radians(30.0)
    T = np.stack([_leaning_grasp(-0.05, lean, 0.0), _leaning_grasp(0.0, lean, np.pi / 2),
                  _leaning_grasp(0.05, lean, 0.0), _leaning_grasp(0.1, lean, 0.0)])
    g = Grasps(T, [0.03] * 4, [0.99, 0.9, 0.8, 0.7], T[:, :3, 3] + 0.03 * T[:, :3, 0], [0] * 4)
    overlap = np.full(4, 0.03)
    level_face, slanted_seen, level_seen, hidden_seen = range(4)
    face = np.array([0.015, 0.0, 0.0, 0.0])
    unseen = np.array([0.0, 0.0, 0.0, 0.3])  # the last: out of the first tier
    obs = _fixed_observation()

    def first(keep=range(4), **options):
        planner = _fixed_planner(g, overlap, unseen, face, keep=keep, max_searches=3, **options)
        out = planner(obs)
        return int(np.flatnonzero(np.all(np.isclose(T, out.T_cloud_hand[0]), axis=(1, 2)))[0]), planner.last

    got, last = first(prefer_face_unseen=0.0)
    assert got == slanted_seen and last["first"]["face_unseen"] == 0.0 and last["searches"] == 1
    assert first(prefer_face_unseen=None)[0] == level_face  # off: the score decides
    assert first(prefer_face_unseen=0.02)[0] == level_face  # both within the share: the score decides
    got, _ = first(prefer_face_unseen=0.0, prefer_level=np.radians(15.0))  # faces first, then level among them
    assert got == level_seen
    got, last = first(keep=(level_face, hidden_seen), prefer_face_unseen=0.0)  # the first tier before the seen faces
    assert got == level_face and last["max_unseen"] is not None and last["searches"] == 1
    with pytest.raises(ValueError, match="prefer_face_unseen"):
        _fixed_planner(g, overlap, unseen, face, prefer_face_unseen=1.5)
    with pytest.raises(ValueError, match="needs max_face_unseen"):
        _fixed_planner(g, overlap, unseen, face, max_face_unseen=None, prefer_face_unseen=0.0)


def test_gpd_planner_middle_tier_prefers_the_less_hidden_hands():
    """With a middle tier (``fallback_unseen``, off by default) and no hand in the first tier,
    the hands with at most that share of a finger's way in unseen come before the rest, whatever
    their inner faces and contact depth; then any hand."""
    T = np.stack([top_grasp(x, 0.0, 0.1) for x in (-0.05, 0.0, 0.05)])
    g = Grasps(T, [0.03] * 3, [0.99, 0.9, 0.8], T[:, :3, 3] + [0.0, 0.0, -0.03], [0] * 3)
    overlap, unseen = np.full(3, 0.03), np.array([0.3, 0.08, 0.2])
    face, depth = np.array([0.0, 0.5, 0.0]), np.array([0.02, 0.001, 0.02])  # the 0.08 one: face and depth fail
    obs = _fixed_observation()
    planner = _fixed_planner(g, overlap, unseen, face, contact_depth=depth, fallback_unseen=0.1)
    np.testing.assert_allclose(planner(obs).T_cloud_hand[0], T[1])
    assert planner.last["max_unseen"] == 0.1
    assert planner.last["max_face_unseen"] is None and planner.last["min_contact_depth"] is None
    rest = _fixed_planner(g, overlap, unseen, face, keep=(0, 2), contact_depth=depth, fallback_unseen=0.1)  # none under 10%
    np.testing.assert_allclose(rest(obs).T_cloud_hand[0], T[0])
    assert rest.last["max_unseen"] is None
    off = _fixed_planner(g, overlap, unseen, face, contact_depth=depth)
    np.testing.assert_allclose(off(obs).T_cloud_hand[0], T[0])


def test_gpd_planner_searches_again_while_the_first_tier_is_empty():
    """With ``max_searches`` > 1, a call whose first search leaves no hand in the first tier
    searches again and pools the hands: a seen hand of the second search beats the first
    search's better-scored unseen one. A first search with a first-tier hand is the only one,
    ``max_searches=1`` keeps the first search's best, and a planner with a single pass searches
    again after an empty first search."""
    import dataclasses

    from gpd.sim.feasible import FeasibleHands

    T = np.stack([top_grasp(x, 0.0, 0.1) for x in (-0.05, 0.0, 0.05)])
    g = Grasps(T, [0.03] * 3, [0.99, 0.9, 0.8], T[:, :3, 3] + [0.0, 0.0, -0.03], [0] * 3)
    overlap, unseen, face, depth = np.full(3, 0.03), np.array([0.3, 0.0, 0.2]), np.zeros(3), np.full(3, 0.01)
    obs = _fixed_observation()
    template = _fixed_planner(g, overlap, unseen, face, contact_depth=depth).feasible(obs)
    draws = [template.grasps[[0, 2]], template.grasps[[1]]]  # the seen hand only in the second draw

    def batch(i):
        idx = [0, 2] if i == 0 else [1]
        return FeasibleHands(draws[i], overlap[idx], unseen[idx], template.cloud, None, template.config, 10 * (i + 1),
                             face[idx], depth[idx])

    merged = batch(0).merged(batch(1))
    np.testing.assert_allclose(merged.grasps.T_cloud_hand, T[[0, 2, 1]])
    np.testing.assert_allclose(merged.unseen, [0.3, 0.2, 0.0])
    assert merged.candidates == 30 and merged.cloud is template.cloud
    assert batch(0).merged(dataclasses.replace(batch(1), contact_depth=None)).contact_depth is None

    def planner(max_searches, first=0):
        p = _fixed_planner(g, overlap, unseen, face, contact_depth=depth, max_searches=max_searches)
        calls = []

        def feasible(o, prune=False):
            calls.append(o)
            return batch(min(first + len(calls) - 1, 1))

        p.feasible, p.calls = feasible, calls
        return p

    again = planner(3)
    np.testing.assert_allclose(again(obs).T_cloud_hand[0], T[1])
    assert len(again.calls) == 2 and again.last["searches"] == 2 and again.last["tier"] == 0
    assert again.last["candidates"] == 30
    once = planner(1)
    np.testing.assert_allclose(once(obs).T_cloud_hand[0], T[0])  # the unseen tier's best
    assert len(once.calls) == 1 and once.last["searches"] == 1 and once.last["tier"] > 0
    seen_first = planner(3, first=1)
    np.testing.assert_allclose(seen_first(obs).T_cloud_hand[0], T[1])
    assert len(seen_first.calls) == 1
    with pytest.raises(ValueError, match="max_searches"):
        _fixed_planner(g, overlap, unseen, face, max_searches=0)

    # a planner with a single pass (no unseen tiers, one overlap) whose first search is empty
    # searches again, as one with several passes does
    single = _fixed_planner(g, overlap, unseen, max_unseen=None, fallback_overlap=None, floor_overlap=None, max_searches=3)
    assert len(single.passes()) == 1
    none = np.zeros(0, dtype=int)
    empty = FeasibleHands(template.grasps[none], overlap[none], unseen[none], template.cloud, None, template.config, 0)
    calls = []

    def empty_then_hands(o, prune=False):
        calls.append(o)
        return empty if len(calls) == 1 else batch(0)

    single.feasible = empty_then_hands
    np.testing.assert_allclose(single(obs).T_cloud_hand[0], T[0])
    assert len(calls) == 2 and single.last["searches"] == 2
    grasps, chose = single.select(empty, obs)
    assert len(grasps) == 0 and chose is False


def test_panda_axis_slide_clears_a_wall_beside_the_fingers():
    """A wall of points 8 mm off the hand's middle along its axis, where only the fingers pass
    (between the palm's face and the tips): the fingers are 10.5 mm thick either side, 13.5 mm
    with the 3 mm margin, so the nearest free slide in 2.5 mm steps is 7.5 mm away from the wall;
    +z would need 21.5 mm. A hand already free does not move; with too short a reach none is found."""
    from gpd.sim.hand import panda_axis_slide, panda_collision_free

    x, y = np.meshgrid(np.linspace(0.01, 0.04, 7), np.linspace(-0.15, 0.15, 61))
    wall = np.stack([x.ravel(), y.ravel(), np.full(x.size, 0.008)], axis=1)
    T = np.stack([np.eye(4), np.eye(4)])
    T[1, :3, 3] = [0.0, 0.0, -0.05]  # clear of the wall already
    assert panda_collision_free(T, wall).tolist() == [False, True]
    slide, found = panda_axis_slide(T, wall, 0.01)
    assert found.tolist() == [True, True]
    assert slide[0] == pytest.approx(-0.0075, abs=1e-12) and slide[1] == 0.0
    moved = T[:1].copy()
    moved[0, :3, 3] += slide[0] * moved[0, :3, 2]
    assert panda_collision_free(moved, wall)[0]
    short, found = panda_axis_slide(T[:1], wall, 0.005)
    assert found.tolist() == [False] and short[0] == 0.0
    # the same in any frame: the wall and the hand moved together
    from scipy.spatial.transform import Rotation

    R = Rotation.random(random_state=np.random.default_rng(3)).as_matrix()
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = R, [0.3, -0.2, 0.5]
    slid, found = panda_axis_slide(M @ T[:1], wall @ R.T + M[:3, 3], 0.01)
    assert found[0] and slid[0] == pytest.approx(-0.0075, abs=1e-12)
    with pytest.raises(ValueError, match="step"):
        panda_axis_slide(T, wall, 0.01, step=0.0)


def test_feasible_hands_subset_cuts_every_per_hand_array_together():
    from gpd.sim.feasible import FeasibleHands

    T = np.stack([top_grasp(x, 0.0, 0.1) for x in (-0.05, 0.0, 0.05)])
    g = Grasps(T, [0.01, 0.02, 0.03], [0.9, 0.8, 0.7], T[:, :3, 3], [0] * 3)
    f = FeasibleHands(g, np.array([1.0, 2.0, 3.0]), np.array([0.1, 0.2, 0.3]), None, None, None, 7,
                      face_unseen=np.array([4.0, 5.0, 6.0]), span=np.array([7.0, 8.0, 9.0]),
                      slide=np.array([-1.0, 0.0, 1.0]), funnel={"candidates": 7})
    cut = f.subset(np.array([True, False, True]))
    np.testing.assert_allclose(cut.grasps.T_cloud_hand, T[[0, 2]])
    np.testing.assert_allclose(cut.grasps.width, [0.01, 0.03])
    for name, want in (("overlap", [1.0, 3.0]), ("unseen", [0.1, 0.3]), ("face_unseen", [4.0, 6.0]),
                       ("span", [7.0, 9.0]), ("slide", [-1.0, 1.0])):
        np.testing.assert_allclose(getattr(cut, name), want)
    assert cut.contact_depth is None and cut.tip_height is None and cut.images is None
    assert cut.candidates == 7 and cut.funnel == {"candidates": 7}
    assert len(f.grasps) == 3  # the original is unchanged


def test_gpd_planner_slides_hands_only_when_the_searches_leave_nothing():
    """``slide_when_empty``: after the searches found no grasp, one more search with slides
    (``feasible(slide=...)``), whose hand is sent and recorded; never when a search found one,
    and not at all when off."""
    from gpd.sim.feasible import FeasibleHands

    T = top_grasp(0.0, 0.0, 0.1)[None]
    g = Grasps(T, [0.03], [0.95], T[:, :3, 3] + [0.0, 0.0, -0.03], [0])
    one = np.ones(1)
    obs = _fixed_observation()
    template = _fixed_planner(g, 0.03 * one, 0 * one, 0 * one, contact_depth=0.01 * one).feasible(obs)
    none = np.zeros(0, dtype=int)
    empty = FeasibleHands(template.grasps[none], np.zeros(0), np.zeros(0), template.cloud, None, template.config, 0,
                          np.zeros(0), np.zeros(0))
    slid = FeasibleHands(template.grasps, 0.03 * one, 0 * one, template.cloud, None, template.config, 5, 0 * one,
                         0.01 * one, slide=np.array([-0.005]))

    def planner(first_empty, **options):
        p = _fixed_planner(g, 0.03 * one, 0 * one, 0 * one, contact_depth=0.01 * one, **options)
        calls = []

        def feasible(o, prune=False, slide=None):
            calls.append(slide)
            if slide is not None:
                return slid
            return empty if first_empty else template

        p.feasible, p.calls = feasible, calls
        return p

    rescued = planner(True, slide_when_empty=0.01)
    np.testing.assert_allclose(rescued(obs).T_cloud_hand, T)
    assert rescued.calls == [None, None, None, 0.01]  # the 3 searches, then the one with slides
    assert rescued.last["slid"] is True and rescued.last["searches"] == 4 and rescued.last["first"]["slide"] == -0.005
    off = planner(True)
    assert len(off(obs)) == 0 and off.calls == [None, None, None] and off.last["slid"] is False
    found = planner(False, slide_when_empty=0.01)
    assert len(found(obs)) == 1 and found.calls == [None] and found.last["first"]["slide"] is None
    with pytest.raises(ValueError, match="slide_when_empty"):
        _fixed_planner(g, one, one, slide_when_empty=0.001)


def test_gpd_planner_tries_away_from_a_failed_grasp_first():
    """With ``avoid_radius``, after a failed grasp the hands closing within that distance of it
    come after the others in each tier: a farther hand of the same tier wins, but a near hand of
    the first tier still comes before a far hand of a lower tier. A success or a new round
    forgets the failure; without ``avoid_radius`` outcomes change nothing."""
    T = np.stack([top_grasp(x, 0.0, 0.1) for x in (0.0, 0.03, 0.12)])
    g = Grasps(T, [0.03] * 3, [0.99, 0.9, 0.8], T[:, :3, 3] + [0.0, 0.0, -0.03], [0] * 3)
    overlap, unseen, face, depth = np.full(3, 0.03), np.zeros(3), np.zeros(3), np.full(3, 0.01)
    obs = _fixed_observation()

    def first(planner):
        return int(np.flatnonzero(np.all(np.isclose(T, planner(obs).T_cloud_hand[0]), axis=(1, 2)))[0])

    p = _fixed_planner(g, overlap, unseen, face, contact_depth=depth, avoid_radius=0.05)
    assert first(p) == 0 and p.last["failures_avoided"] == 0 and not p.last["near_failure"]
    p.outcome(T[0], False)
    assert first(p) == 2 and p.last["failures_avoided"] == 1  # hand 1 closes 3 cm from the failure
    assert not p.last["near_failure"] and p.last["tier"] == 0
    p.outcome(T[2], False)  # every hand is near a failure now: the best of the first tier again
    assert first(p) == 0 and p.last["near_failure"] and p.last["tier"] == 0
    p.outcome(T[0], True)
    assert first(p) == 0 and p.last["failures_avoided"] == 0
    p.outcome(T[0], False)
    p.begin_round()
    assert first(p) == 0 and not p.last["near_failure"]
    # a far hand in a lower tier comes after the near one of the first tier
    lower = _fixed_planner(g, overlap, np.array([0.0, 0.0, 0.4]), face, contact_depth=depth, avoid_radius=0.05)
    lower.outcome(T[0], False)
    assert first(lower) == 0 and lower.last["near_failure"] and lower.last["tier"] == 0
    off = _fixed_planner(g, overlap, unseen, face, contact_depth=depth)
    off.outcome(T[0], False)
    assert first(off) == 0 and off.last["failures_avoided"] == 0


def test_gpd_planner_seen_only_sends_nothing_outside_the_first_tier():
    """With ``seen_only`` the tiers are the first tier's conditions at each overlap; a call whose
    hands are all unseen returns nothing, one with a seen hand returns it."""
    T = np.stack([top_grasp(x, 0.0, 0.1) for x in (-0.05, 0.0, 0.05)])
    g = Grasps(T, [0.03] * 3, [0.99, 0.9, 0.8], T[:, :3, 3] + [0.0, 0.0, -0.03], [0] * 3)
    overlap, unseen, face, depth = np.full(3, 0.03), np.array([0.3, 0.0, 0.2]), np.zeros(3), np.full(3, 0.01)
    obs = _fixed_observation()
    strict = _fixed_planner(g, overlap, unseen, face, contact_depth=depth, seen_only=True)
    assert strict.tiers() == [(0.02, 0.05, None), (0.01, 0.05, None), (0.005, 0.05, None)]
    np.testing.assert_allclose(strict(obs).T_cloud_hand, T[[1]])
    hidden = _fixed_planner(g, overlap, unseen, face, keep=(0, 2), contact_depth=depth, seen_only=True)
    assert len(hidden(obs)) == 0 and hidden.last["max_unseen"] == 0.05
    assert len(_fixed_planner(g, overlap, unseen, face, keep=(0, 2), contact_depth=depth, max_searches=1)(obs)) == 2
    with pytest.raises(ValueError, match="seen_only"):
        _fixed_planner(g, overlap, unseen, face, seen_only=True, max_unseen=None)


def test_panda_tip_height_over_the_table():
    """A hand approaching straight down with its base at z has its fingertips (0.0463 m past the
    base) at z - 0.0463 over the table z = 0; turned 90 degrees about its approach, the same; tilted
    by 30 degrees about its closing axis, the lowest tip corner is lower by the fingers' half
    thickness (0.0105 m) times sin 30."""
    from gpd.sim.hand import FINGER_JOINT_Z, panda_tip_height

    tips = FINGER_LENGTH + FINGER_JOINT_Z - PALM_Z
    table = np.array([0.0, 0.0, 1.0, 0.0])
    T = np.stack([top_grasp(0.0, 0.0, 0.06), top_grasp(0.1, 0.0, 0.06, closing=(1.0, 0.0, 0.0))])
    np.testing.assert_allclose(panda_tip_height(T, table), [0.06 - tips] * 2, atol=1e-12)
    a = np.radians(30.0)
    R = np.array([[np.cos(a), 0.0, np.sin(a)], [0.0, 1.0, 0.0], [-np.sin(a), 0.0, np.cos(a)]])  # about world y
    tilted = T[0].copy()
    tilted[:3, :3] = R @ tilted[:3, :3]
    expected = 0.06 - tips * np.cos(a) - 0.0105 * np.sin(a)
    assert panda_tip_height(tilted[None], table)[0] == pytest.approx(expected, abs=1e-12)
    raised = np.array([0.0, 0.0, 1.0, -0.01])  # the plane z = 0.01
    assert panda_tip_height(T[:1], raised)[0] == pytest.approx(0.05 - tips, abs=1e-12)


def test_gpd_planner_floor_tier_takes_flat_objects_only_with_the_tips_on_the_table():
    """No hand overlaps the object by 10 mm: the floor tier takes a 7 mm one whose fingertips reach
    the table (within FLOOR_REACH) over a better-scored one held 30 mm up; without tip heights,
    or with the tier off, the planner finds nothing; the tier must lie below the other overlaps."""
    from gpd.sim.planner_defaults import FLOOR_OVERLAP, FLOOR_REACH

    T = np.stack([top_grasp(x, 0.0, 0.1) for x in (-0.05, 0.0, 0.05)])
    g = Grasps(T, [0.03] * 3, [0.99, 0.9, 0.8], T[:, :3, 3] + [0.0, 0.0, -0.03], [0] * 3)
    overlap, unseen = np.array([0.007, 0.007, 0.004]), np.zeros(3)
    tips = np.array([0.03, FLOOR_REACH - 0.001, 0.002])  # the third overlaps too little
    obs = _fixed_observation()
    planner = _fixed_planner(g, overlap, unseen, tip_height=tips, max_searches=1)
    np.testing.assert_allclose(planner(obs).T_cloud_hand[0], T[1])
    assert planner.last["min_overlap"] == FLOOR_OVERLAP and planner.last["first"]["tip_height"] == FLOOR_REACH - 0.001
    assert len(_fixed_planner(g, overlap, unseen, max_searches=1)(obs)) == 0
    assert len(_fixed_planner(g, overlap, unseen, tip_height=tips, floor_overlap=None, max_searches=1)(obs)) == 0
    high = _fixed_planner(g, overlap, unseen, tip_height=np.full(3, FLOOR_REACH + 0.001), max_searches=1)
    assert len(high(obs)) == 0
    for bad in (0.0, 0.01, 0.02):
        with pytest.raises(ValueError, match="floor_overlap"):
            _fixed_planner(g, overlap, unseen, floor_overlap=bad)
    with pytest.raises(ValueError, match="floor_reach"):
        _fixed_planner(g, overlap, unseen, floor_reach=0.0)


def test_gpd_planner_score_preference_runs_every_tier_on_the_high_scores_first():
    """With ``prefer_score`` 0.9 a 0.95 hand that only the any-hand tier at 20 mm admits (its
    fingers' way in unseen) beats a 0.8 hand of the first tier; with no hand at 0.9 or more, or
    with the preference off, the selection is the plain one. The planner records the score it
    asked for; a preference at or under the config's min_score (0.5) is off, and one outside
    (0, 1) is refused."""
    T = np.stack([top_grasp(x, 0.0, 0.1) for x in (-0.05, 0.0, 0.05)])
    g = Grasps(T, [0.03] * 3, [0.95, 0.8, 0.6], T[:, :3, 3] + [0.0, 0.0, -0.03], [0] * 3)
    overlap, unseen = np.full(3, 0.03), np.array([0.4, 0.0, 0.0])
    obs = _fixed_observation()
    high = _fixed_planner(g, overlap, unseen, prefer_score=0.9, prefer_scope="all", max_searches=1)
    np.testing.assert_allclose(high(obs).T_cloud_hand[0], T[0])
    assert high.last["score_floor"] == 0.9 and high.tiers()[high.last["tier"]] == (0.02, None, None)
    plain = _fixed_planner(g, overlap, unseen, max_searches=1)
    np.testing.assert_allclose(plain(obs).T_cloud_hand[0], T[1])
    assert plain.last["score_floor"] is None and plain.last["tier"] == 0
    low = _fixed_planner(g, overlap, unseen, keep=(1, 2), prefer_score=0.9, prefer_scope="all", max_searches=1)
    np.testing.assert_allclose(low(obs).T_cloud_hand[0], T[1])
    assert low.last["score_floor"] is None and low.last["tier"] == 0
    for reached in (0.5, 0.3):  # every hand selection sees scores that much already
        assert _fixed_planner(g, overlap, unseen, prefer_score=reached).prefer_score is None
    for bad in (0.0, 1.0):
        with pytest.raises(ValueError, match="prefer_score"):
            _fixed_planner(g, overlap, unseen, prefer_score=bad)


def test_gpd_planner_seen_score_preference_keeps_the_first_tiers_before_any_other():
    """With ``prefer_scope="seen"`` the passes are the first tiers (seen, at 20 mm, 10 mm and the
    floor) on the hands scoring 0.9 or more, the same on all, then the other tiers likewise: a
    0.92 first-tier hand at 15 mm beats a 0.95 hand whose fingers' way in is unseen (which the
    scope "all" sends), a 0.8 first-tier hand beats it too, and the unseen one goes only when no
    first-tier hand is left. Without a preference, the scope changes nothing."""
    T = np.stack([top_grasp(x, 0.0, 0.1) for x in (-0.05, 0.0, 0.05)])
    g = Grasps(T, [0.03] * 3, [0.95, 0.8, 0.92], T[:, :3, 3] + [0.0, 0.0, -0.03], [0] * 3)
    overlap, unseen = np.array([0.03, 0.03, 0.015]), np.array([0.4, 0.0, 0.0])
    obs = _fixed_observation()
    broad = _fixed_planner(g, overlap, unseen, prefer_score=0.9, prefer_scope="all", max_searches=1)
    np.testing.assert_allclose(broad(obs).T_cloud_hand[0], T[0])
    seen = _fixed_planner(g, overlap, unseen, prefer_score=0.9, prefer_scope="seen", max_searches=1)
    tiers = seen.tiers()
    assert [u for _, u, _ in tiers] == [seen.max_unseen, None] * 3  # 20 mm, 10 mm, the floor
    assert seen.passes() == [(0.9, 0), (0.9, 2), (0.9, 4), (None, 0), (None, 2), (None, 4),
                             (0.9, 1), (0.9, 3), (0.9, 5), (None, 1), (None, 3), (None, 5)]
    np.testing.assert_allclose(seen(obs).T_cloud_hand[0], T[2])
    assert seen.last["score_floor"] == 0.9 and tiers[seen.last["tier"]] == (0.01, seen.max_unseen, None)
    lower = _fixed_planner(g, overlap, unseen, keep=(0, 1), prefer_score=0.9, prefer_scope="seen", max_searches=1)
    np.testing.assert_allclose(lower(obs).T_cloud_hand[0], T[1])
    assert lower.last["score_floor"] is None and lower.last["tier"] == 0
    alone = _fixed_planner(g, overlap, unseen, keep=(0,), prefer_score=0.9, prefer_scope="seen", max_searches=1)
    np.testing.assert_allclose(alone(obs).T_cloud_hand[0], T[0])
    assert alone.last["score_floor"] == 0.9 and alone.last["tier"] == 1
    off = _fixed_planner(g, overlap, unseen, prefer_scope="seen")
    assert off.passes() == [(None, t) for t in range(6)]
    with pytest.raises(ValueError, match="prefer_scope"):
        _fixed_planner(g, overlap, unseen, prefer_score=0.9, prefer_scope="first")


def test_gpd_planner_pushes_and_centres_the_panda_on_an_analytic_block():
    from gpd.config import Config
    from gpd.scoring.scorers import AntipodalScorer
    from gpd.sim.hand import FINGER_JOINT_Z
    from gpd.sim.planners import GpdPlanner

    tips = FINGER_LENGTH + FINGER_JOINT_Z - PALM_Z
    # a block 2 cm wide (y 0.01-0.03), 1 cm thick (x), its top at z = 0.05, down to the table
    xs, ys, zs = np.meshgrid([-0.005, 0.0, 0.005], np.linspace(0.01, 0.03, 5), np.linspace(0.0, 0.05, 26), indexing="ij")
    block = np.stack([xs.ravel(), ys.ravel(), zs.ravel()], axis=1)
    g = Grasps(top_grasp(0.0, 0.0, 0.08)[None], [0.02], [0.9], [[0.0, 0.02, 0.05]], [2])
    planner = GpdPlanner(AntipodalScorer(), Config(), np.random.default_rng(0), max_advance=0.04)
    fitted, overlap, span = planner._fit_panda(g, block, None)
    # pushed until the palm is 3 mm over the top, slid along y to the block's middle
    np.testing.assert_allclose(fitted.position[0], [0.0, 0.02, 0.053], atol=1e-9)
    assert overlap[0] == pytest.approx(tips - 0.003)
    assert span[0] == pytest.approx(0.02)  # the block's width between the fingers
    capped = GpdPlanner(AntipodalScorer(), Config(), np.random.default_rng(0), max_advance=0.01)._fit_panda(g, block, None)[0]
    np.testing.assert_allclose(capped.position[0], [0.0, 0.02, 0.07], atol=1e-9)
    fixed = GpdPlanner(AntipodalScorer(), Config(), np.random.default_rng(0), max_advance=0.0, centre=False)._fit_panda(g, block, None)[0]
    np.testing.assert_allclose(fixed.T_cloud_hand, g.T_cloud_hand)


def test_gpd_planner_prefers_narrow_grasps_whose_fingers_go_where_the_camera_saw():
    """Selection tiers: for overlap >= 20 mm, then the 10 mm fallback: narrow and seen, narrow,
    seen, any; with neither preference the best utility wins."""
    T = np.stack([top_grasp(x, 0.0, 0.1) for x in (-0.1, -0.05, 0.0, 0.05, 0.1)])
    # utility follows the score: best first hidden and wide, then hidden, wide, both fine; a shallow one
    g = Grasps(T, [0.06, 0.03, 0.06, 0.03, 0.03], [0.99, 0.9, 0.8, 0.6, 0.995], T[:, :3, 3] + [0.0, 0.0, -0.03], [0] * 5)
    overlap = np.array([0.03, 0.03, 0.03, 0.03, 0.012])
    unseen = np.array([0.4, 0.4, 0.0, 0.0, 0.0])
    both_bad, hidden, wide, fine, shallow = range(5)

    def first(keep=range(5), **prefs):
        planner = _fixed_planner(g, overlap, unseen, keep=keep, **{"prefer_width": 0.05, **prefs})
        out = planner(_fixed_observation())
        return int(np.flatnonzero(np.all(np.isclose(T, out.T_cloud_hand[0]), axis=(1, 2)))[0]), planner.last

    assert first()[0] == fine
    assert first(keep=(both_bad, hidden, wide, shallow))[0] == hidden  # narrow before seen
    assert first(keep=(both_bad, wide, shallow))[0] == wide
    assert first(keep=(both_bad, shallow))[0] == both_bad  # any 20 mm hand before the 10 mm fallback
    got, last = first(keep=(shallow,))
    assert got == shallow and (last["min_overlap"], last["max_unseen"], last["max_width"]) == (0.01, 0.05, 0.05)
    assert first(keep=range(4), max_unseen=None, prefer_width=None)[0] == both_bad
    assert first(keep=range(4), prefer_width=None)[0] == wide
    assert _fixed_planner(g, overlap, unseen, prefer_width=0.05, fallback_unseen=None).tiers() == [
        (0.02, 0.05, 0.05), (0.02, None, 0.05), (0.02, 0.05, None), (0.02, None, None),
        (0.01, 0.05, 0.05), (0.01, None, 0.05), (0.01, 0.05, None), (0.01, None, None),
        (0.005, 0.05, 0.05), (0.005, None, 0.05), (0.005, 0.05, None), (0.005, None, None)]
    # by overlap first: seen first within it, no middle tier, no width preference
    assert _fixed_planner(g, overlap, unseen, seen_first=False).tiers() == [
        (0.02, 0.05, None), (0.02, None, None), (0.01, 0.05, None), (0.01, None, None),
        (0.005, 0.05, None), (0.005, None, None)]
    assert _fixed_planner(g, overlap, unseen, fallback_unseen=0.1, floor_overlap=None).tiers() == [
        (0.02, 0.05, None), (0.02, 0.1, None), (0.02, None, None),
        (0.01, 0.05, None), (0.01, 0.1, None), (0.01, None, None)]
    assert _fixed_planner(g, overlap, unseen, max_unseen=None, prefer_width=None).tiers() == [
        (0.02, None, None), (0.01, None, None), (0.005, None, None)]


def test_gpd_planner_thin_last_sends_thin_hands_only_when_no_pass_leaves_a_wider_one():
    """With ``thin_last`` 8 mm a 5 mm hand of the first tier, the best by score, comes after a
    30 mm hand that only the any-hand tier admits; alone, it is sent from the first tier of the
    second sweep, with no min width recorded, after the planner has searched as often as it may
    (a thin hand is not the first pass's); a hand exactly 8 mm wide is not thin. Off, the thin hand
    wins at the first search; a limit of 0 is refused."""
    T = np.stack([top_grasp(x, 0.0, 0.1) for x in (-0.05, 0.0, 0.05)])
    g = Grasps(T, [0.005, 0.03, 0.008], [0.99, 0.6, 0.7], T[:, :3, 3] + [0.0, 0.0, -0.03], [0] * 3)
    overlap, unseen = np.full(3, 0.03), np.array([0.0, 0.4, 0.4])
    thin, wide_unseen, edge = range(3)

    def first(keep, **options):
        planner = _fixed_planner(g, overlap, unseen, keep=keep, max_searches=3, **options)
        out = planner(_fixed_observation())
        return int(np.flatnonzero(np.all(np.isclose(T, out.T_cloud_hand[0]), axis=(1, 2)))[0]), planner.last

    got, last = first((thin, wide_unseen), thin_last=0.008)
    assert got == wide_unseen and last["min_width"] == 0.008 and last["max_unseen"] is None
    assert last["searches"] == 3  # the any-hand tier is not the first pass either
    got, last = first((thin,), thin_last=0.008)
    assert got == thin and last["min_width"] is None and last["searches"] == 3
    assert last["max_unseen"] == 0.05  # the first tier of the second sweep
    got, last = first((thin, edge), thin_last=0.008)
    assert got == edge and last["min_width"] == 0.008
    got, last = first((thin, wide_unseen))
    assert got == thin and last["min_width"] is None and last["searches"] == 1
    with pytest.raises(ValueError, match="thin_last"):
        _fixed_planner(g, overlap, unseen, thin_last=0.0)


def test_gpd_planner_seen_first_tries_seen_hands_at_the_fallback_overlap_before_unseen_ones():
    """With ``seen_first`` the tiers loop over the overlaps innermost: a seen hand overlapping by
    12 mm comes before an unseen one overlapping by 30 mm, which wins by overlap first; a seen hand
    at 30 mm comes before both either way."""
    T = np.stack([top_grasp(x, 0.0, 0.1) for x in (-0.05, 0.0, 0.05)])
    g = Grasps(T, [0.03] * 3, [0.9, 0.6, 0.99], T[:, :3, 3] + [0.0, 0.0, -0.03], [0] * 3)
    overlap, unseen = np.array([0.03, 0.03, 0.012]), np.array([0.4, 0.0, 0.0])
    unseen_deep, seen_deep, seen_shallow = range(3)

    def first(keep, seen_first):
        planner = _fixed_planner(g, overlap, unseen, keep=keep, seen_first=seen_first, max_searches=1)
        out = planner(_fixed_observation())
        return int(np.flatnonzero(np.all(np.isclose(T, out.T_cloud_hand[0]), axis=(1, 2)))[0]), planner.last

    got, last = first((unseen_deep, seen_shallow), True)
    assert got == seen_shallow and (last["tier"], last["min_overlap"], last["max_unseen"]) == (1, 0.01, 0.05)
    got, last = first((unseen_deep, seen_shallow), False)
    assert got == unseen_deep and (last["tier"], last["min_overlap"], last["max_unseen"]) == (1, 0.02, None)
    for seen_first in (True, False):
        assert first(range(3), seen_first)[0] == seen_deep
    assert _fixed_planner(g, overlap, unseen, seen_first=True).tiers() == [
        (0.02, 0.05, None), (0.01, 0.05, None), (0.005, 0.05, None), (0.02, None, None), (0.01, None, None),
        (0.005, None, None)]
    assert _fixed_planner(g, overlap, unseen, seen_first=True, prefer_width=0.05, floor_overlap=None).tiers() == [
        (0.02, 0.05, 0.05), (0.01, 0.05, 0.05), (0.02, None, 0.05), (0.01, None, 0.05),
        (0.02, 0.05, None), (0.01, 0.05, None), (0.02, None, None), (0.01, None, None)]
    seen_only = _fixed_planner(g, overlap, unseen, seen_first=True, seen_only=True)
    assert seen_only.tiers() == [(0.02, 0.05, None), (0.01, 0.05, None), (0.005, 0.05, None)]


def test_gpd_planner_drops_hands_that_would_close_on_more_than_they_were_scored_on():
    """With ``max_extra_span`` a hand whose fingers at the fitted pose span more than its scored
    width plus the limit is dropped in every tier (the best-scoring hand here: scored 20 mm wide,
    closing on 60 mm); the planner records the first hand's span; without the limit it wins."""
    T = np.stack([top_grasp(x, 0.0, 0.1) for x in (-0.05, 0.0, 0.05)])
    g = Grasps(T, [0.02, 0.03, 0.03], [0.99, 0.9, 0.8], T[:, :3, 3] + [0.0, 0.0, -0.03], [0] * 3)
    overlap, unseen, span = np.full(3, 0.03), np.zeros(3), np.array([0.06, 0.04, 0.031])
    obs = _fixed_observation()
    checked = _fixed_planner(g, overlap, unseen, span=span, max_extra_span=0.01)
    np.testing.assert_allclose(checked(obs).T_cloud_hand[0], T[1])
    assert checked.last["first"]["span"] == 0.04
    assert len(_fixed_planner(g, overlap, unseen, span=span, max_extra_span=0.005)(obs)) == 1  # only the last
    off = _fixed_planner(g, overlap, unseen, span=span)
    np.testing.assert_allclose(off(obs).T_cloud_hand[0], T[0])
    assert len(_fixed_planner(g, overlap, unseen, span=span, max_extra_span=0.005, keep=(0, 1))(obs)) == 0


def test_workspace_unobserved_reaches_the_shadow_length_behind_the_surface():
    """A wall seen from the origin: a point 0.15 m behind it on a camera ray is unobserved with a
    0.2 m shadow, observed (free) with a 0.1 m one; one in front of it never is. A planner
    refuses a shadow length that is not positive."""
    from gpd.config import Config
    from gpd.scoring.scorers import AntipodalScorer
    from gpd.sim.feasible import workspace_unobserved
    from gpd.sim.planners import GpdPlanner
    from gpd.types import Cloud

    ys, zs = np.meshgrid(np.arange(-0.05, 0.0501, 0.002), np.arange(-0.05, 0.0501, 0.002), indexing="ij")
    wall = Cloud.from_points(np.stack([np.full(ys.size, 0.5), ys.ravel(), zs.ravel()], 1), camera_position=(0, 0, 0))
    ws = (0.4, 0.8, -0.1, 0.1, -0.1, 0.1)
    behind, before = np.array([[0.65, 0.001, 0.001]]), np.array([[0.45, 0.001, 0.001]])
    short, long_ = workspace_unobserved(wall, ws, length=0.1), workspace_unobserved(wall, ws, length=0.2)
    assert not short.contains(behind)[0] and long_.contains(behind)[0]
    assert not short.contains(before)[0] and not long_.contains(before)[0]
    assert short.contains(np.array([[0.55, 0.001, 0.001]]))[0]
    with pytest.raises(ValueError, match="shadow_length"):
        GpdPlanner(AntipodalScorer(), Config(), np.random.default_rng(0), shadow_length=0.0)


def test_box_rests_on_table_and_hand_pose_round_trips():
    world, hand, obj = box_world()
    with world:
        T = world.object_pose(obj)
        assert abs(T[2, 3] - 0.05) < 0.003  # resting on the table (V-HACD hull within a few mm)
        G = top_grasp(0.3, 0.3, 0.3)
        hand.reset(G)
        np.testing.assert_allclose(hand.pose(), G, atol=1e-6)
        assert abs(hand.opening() - hand.params.max_opening) < 1e-9


def test_grasp_on_box_that_fits_succeeds_and_box_leaves():
    world, hand, obj = box_world()
    with world:
        res = execute_grasp(world, hand, top_grasp(0.0, 0.0, 0.105))
        assert res.success and res.failure is None
        assert res.target == "box" and res.lifted == ["box"] and not res.wrong_object
        assert 0.045 < res.opening < 0.06  # the fingers stopped on the 5 cm box
        assert world.objects == []
        assert res.stop_contact is None  # it reached its pose
        assert res.to_dict()["target_extent"] == pytest.approx([-0.025, 0.025], abs=1e-5)
        # the box's centre, 5.5 cm down the approach from the base, on the closing line
        assert res.to_dict()["target_com"] == pytest.approx([0.055, 0.0, 0.0], abs=0.003)
        # each pad pressed flat on a side of the box, about the fingers' force, inside the tips
        assert not res.squeezed and len(res.grip) == 2
        for g in res.grip:
            assert g["contacts"] >= 1 and g["force"] > 20.0
            assert abs(g["lean"]) < np.radians(5.0) and g["tip_distance"] > 0.0


def test_clip_triangles_to_box_keeps_exactly_the_part_inside():
    from gpd.sim.hand import clip_triangles_to_box

    lo, hi = np.zeros(3), np.ones(3)
    tri = np.array([[[0.2, 0.2, 0.5], [0.8, 0.2, 0.5], [0.2, 0.8, 0.5]],  # inside: unchanged
                    [[2.0, 2.0, 2.0], [3.0, 2.0, 2.0], [2.0, 3.0, 2.0]],  # outside: nothing
                    [[0.0, 0.0, 0.5], [2.0, 0.0, 0.5], [0.0, 2.0, 0.5]],  # covers the square x, y in [0, 1]
                    [[-1.0, 0.5, 0.5], [1.0, 0.5, 0.5], [0.0, 0.5, 2.0]]])  # in the plane y = 0.5
    poly, count = clip_triangles_to_box(tri, lo, hi)
    assert count[0] == 3 and np.allclose(poly[0, :3], tri[0])
    assert count[1] == 0
    square = poly[2, :count[2]]
    x, y = square[:, 0], square[:, 1]
    assert 0.5 * abs(np.dot(x, np.roll(y, 1)) - np.dot(y, np.roll(x, 1))) == pytest.approx(1.0)  # shoelace
    assert np.allclose(square.min(axis=0), [0, 0, 0.5]) and np.allclose(square.max(axis=0), [1, 1, 0.5])
    # the last one's section: x from 0 to 1, z from 0.5 up to its sloping edges, cut at z = 1
    part = poly[3, :count[3]]
    assert np.allclose(part[:, 1], 0.5) and part[:, 0].min() == pytest.approx(0.0) and part[:, 0].max() == pytest.approx(1.0)
    assert part[:, 2].min() == pytest.approx(0.5) and part[:, 2].max() == pytest.approx(1.0)


def test_panda_target_extent_is_the_meshs_section_between_the_open_fingers():
    from gpd.sim.hand import panda_finger_boxes, panda_target_extent
    from gpd.transforms import random_rigid

    box = trimesh.creation.box(extents=(0.03, 0.04, 0.05))
    box.apply_translation((0.0, 0.0, 0.025))
    T = top_grasp(0.0, 0.0, 0.07)
    assert panda_target_extent(T, box) == pytest.approx((-0.02, 0.02), abs=1e-12)
    assert panda_target_extent(top_grasp(0.0, 0.01, 0.07), box) == pytest.approx((-0.03, 0.01), abs=1e-12)
    assert panda_target_extent(top_grasp(0.0, 0.0, 0.2), box) is None  # the fingertips end above it
    outer = panda_finger_boxes()[0][1][1]  # the +y finger's outer face
    wide = trimesh.creation.box(extents=(0.03, 0.20, 0.05))
    wide.apply_translation((0.0, 0.0, 0.025))
    assert panda_target_extent(T, wide) == pytest.approx((-outer, outer), abs=1e-12)
    # the same under any rigid motion of both
    rng = np.random.default_rng(4)
    for _ in range(3):
        M = random_rigid(rng)
        moved = box.copy()
        moved.apply_transform(M)
        assert panda_target_extent(M @ T, moved) == pytest.approx((-0.02, 0.02), abs=1e-9)


def test_grasp_on_air_is_a_miss():
    world, hand, obj = box_world()
    with world:
        res = execute_grasp(world, hand, top_grasp(0.25, 0.25, 0.105))
        assert not res.success and res.failure == "missed" and res.target is None
        assert res.opening < 0.1 * hand.params.max_opening
        assert len(world.objects) == 1
        # a success test without the opening threshold still calls closing on nothing a miss
        anyheld = execute_grasp(world, hand, top_grasp(0.25, 0.25, 0.105), ExecutionParams(min_opening_fraction=0.0))
        assert not anyheld.success and anyheld.failure == "missed" and anyheld.opening <= EMPTY_OPENING


def test_hand_spawned_inside_object_fails():
    world, hand, obj = box_world()
    with world:
        # base 8 cm below the box's top: even the pre-grasp (5 cm back) has the palm inside it
        res = execute_grasp(world, hand, top_grasp(0.0, 0.0, 0.02))
        assert not res.success and res.failure == "collision_at_pregrasp"
        assert len(world.objects) == 1


def _plate_attempt(thickness: float, params: ExecutionParams = ExecutionParams()):
    """One top grasp across a 50 x 40 mm plate of ``thickness`` metres standing on the table."""
    world = SimWorld()
    hand = PandaHand(world)
    hand.park()
    T = np.eye(4)
    T[2, 3] = 0.02
    obj = world.add_object(trimesh.creation.box(extents=(0.05, thickness, 0.04)), T, "plate")
    world.settle()
    with world:
        p = world.object_pose(obj)[:3, 3]
        return execute_grasp(world, hand, top_grasp(p[0], p[1], 0.06), params)  # the palm 2 cm over the plate


@pytest.mark.parametrize("thickness, lifted", [(0.004, False), (0.012, True)])
def test_thin_plate_held_under_the_opening_threshold_is_a_held_failure(thickness, lifted):
    """A plate standing on the table, 50 x 40 mm, grasped across its thickness from above: at
    12 mm the fingers end about 14 mm apart and it is a success; at 4 mm they end about 6 mm apart,
    under VGN's 8 mm test, so it counts as missed although both fingers still press on it after
    the retreat (held_thin). A success test that asks only for an object held lifts both."""
    res = _plate_attempt(thickness)
    assert res.success == lifted and res.held_thin == (not lifted)
    assert res.failure == (None if lifted else "missed")
    assert res.final_opening == pytest.approx(thickness + 0.0025, abs=0.0015)  # the collision margins
    assert all(g["force"] > 30.0 and abs(g["lean"]) < np.radians(5.0) for g in res.grip)
    anyheld = _plate_attempt(thickness, ExecutionParams(min_opening_fraction=0.0))
    assert anyheld.success and anyheld.lifted == ["plate"] and not anyheld.held_thin and anyheld.failure is None


def test_box_wider_than_the_hand_is_not_lifted():
    """The open fingers (0.08 m apart) come down on the top of a box 0.12 m wide: the hand stops
    when its fingertips (0.0463 m past the base) meet the top at z = 0.10, 0.041 m short of a
    base at z = 0.105, and records that a finger touched the box there."""
    from gpd.sim.hand import FINGER_JOINT_Z

    world, hand, obj = box_world(size=(0.05, 0.12, 0.10))
    with world:
        res = execute_grasp(world, hand, top_grasp(0.0, 0.0, 0.105))
        assert not res.success
        assert len(world.objects) == 1
        tips = FINGER_LENGTH + FINGER_JOINT_Z - PALM_Z
        assert res.shortfall == pytest.approx(0.10 + tips - 0.105, abs=0.003)
        stop = res.to_dict()["stop_contact"]
        assert stop["part"] in ("finger+y", "finger-y") and stop["body"] == "box"
        assert stop["point"][2] == pytest.approx(0.10, abs=0.002)
        assert stop["in_hand"][0] == pytest.approx(tips, abs=0.002)
        assert 0.039 < abs(stop["in_hand"][1]) < 0.067 and np.sign(stop["in_hand"][1]) == (1 if stop["part"] == "finger+y" else -1)
        # the simulator knew: the box, 0.12 m across, reached past both open fingers' pads
        assert res.target_extent == pytest.approx([-0.06, 0.06], abs=1e-5)


def test_target_com_is_the_targets_centre_of_mass_in_the_hand_frame():
    """A bar 12 cm long lying along world x, grasped 3 cm from its middle: its centre of mass is
    3 cm along the hand axis (world +x here) behind the grasp, whatever the attempt's outcome;
    turning the closing direction half a turn turns the hand axis too."""
    for closing, sign in (((0.0, 1.0, 0.0), -1.0), ((0.0, -1.0, 0.0), 1.0)):
        world, hand, obj = box_world(size=(0.12, 0.04, 0.04))
        with world:
            res = execute_grasp(world, hand, top_grasp(0.03, 0.0, 0.065, closing=closing), remove=False)
            assert res.target == "box"
            assert res.target_com == pytest.approx([0.045, 0.0, sign * 0.03], abs=0.003)
    world, hand, obj = box_world()
    with world:
        res = execute_grasp(world, hand, top_grasp(0.3, 0.3, 0.105))  # on air: no target
        assert res.target is None and res.target_com is None and res.to_dict()["target_com"] is None


def _top_face(width: float, length: float, yaw: float, z: float = 0.02, step: float = 0.0005) -> np.ndarray:
    """Points on the top face of a box ``width`` along world y and ``length`` along x (metres),
    turned by ``yaw`` radians about the vertical, at height ``z``: a grid of ``step`` whose first
    and last rows and columns lie on the edges (sizes that are multiples of ``2 step``), so that
    the extremes a hand sees lie on them."""
    xs, ys = np.arange(-length / 2, length / 2 + 1e-9, step), np.arange(-width / 2, width / 2 + 1e-9, step)
    grid = np.array([[x, y] for x in xs for y in ys])
    c, s = np.cos(yaw), np.sin(yaw)
    xy = grid @ np.array([[c, s], [-s, c]])
    return np.column_stack([xy, np.full(len(xy), z)])


def test_panda_pad_tilt_is_the_turn_of_the_faces_the_pads_close_on():
    """A hand from above closing across a box's top face (its axis along the box's length): the
    faces it closes on are square to it (0) and, with the box turned by a about the vertical,
    tilted by a across the pads' width, on either closing sign and under random rigid motions;
    a box held across a corner (its apex at a pad half's edge) gives 45 degrees; a rod seen only
    in one half of the pads' width gives 0 (too few points to tell)."""
    from gpd.sim.hand import panda_pad_tilt

    T = np.stack([top_grasp(0.0, 0.0, 0.05), top_grasp(0.0, 0.0, 0.05, closing=(0.0, -1.0, 0.0))])
    np.testing.assert_allclose(panda_pad_tilt(T, _top_face(0.04, 0.12, 0.0)), [0.0, 0.0], atol=1e-9)
    rng = np.random.default_rng(4)
    for deg in (20.0, 35.0):
        a = np.radians(deg)
        face = _top_face(0.04, 0.12, a)
        np.testing.assert_allclose(panda_pad_tilt(T, face), [a, a], atol=np.radians(1.0))
        M = np.eye(4)
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        M[:3, :3] = q * np.sign(np.linalg.det(q))
        M[:3, 3] = rng.uniform(-1.0, 1.0, 3)
        np.testing.assert_allclose(panda_pad_tilt(M @ T, face @ M[:3, :3].T + M[:3, 3]), [a, a], atol=np.radians(1.0))
    # a 4 cm square turned 45 degrees: its corner on the +y side at y = 20 sqrt(2) mm; a hand whose
    # axis (world x here) puts that corner at the pads' lower edge (hand z = -10.5 mm)
    square = _top_face(0.04, 0.04, np.radians(45.0))
    corner = top_grasp(0.0105, 0.0, 0.05)
    assert panda_pad_tilt(corner[None], square)[0] == pytest.approx(np.radians(45.0), abs=np.radians(1.0))
    rod = np.array([[x, y, 0.02] for x in np.arange(0.002, 0.008, 0.0005) for y in np.arange(-0.01, 0.01, 0.0005)])
    assert panda_pad_tilt(T[:1], rod)[0] == 0.0


def test_gpd_planner_max_pad_tilt_drops_exactly_the_hands_on_turned_faces():
    """A box 5 x 9 x 3 cm lying turned 30 degrees, one side view: most hands close on faces
    square to their pads within the cloud's noise and a few across its corners; the tilt limit
    keeps exactly the hands whose :func:`panda_pad_tilt` is within it, the sent hand records its
    tilt, and a limit outside (0, pi/2) is refused."""
    from gpd.sim.cameras import capture_world
    from gpd.sim.clutter import camera_poses
    from gpd.sim.hand import panda_pad_tilt
    from gpd.sim.feasible import above_table
    from gpd.sim.planner_defaults import MAX_PAD_TILT
    from gpd.sim.planners import planner_from_name

    with SimWorld() as world:
        T = np.eye(4)
        c, s = np.cos(np.radians(30.0)), np.sin(np.radians(30.0))
        T[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
        T[:3, 3] = [0.0, 0.0, 0.015]
        world.add_object(trimesh.creation.box(extents=(0.05, 0.09, 0.03)), T, "box")
        world.settle()
        cams = camera_poses("side", [0.0, 0.0, 0.05])
        obs = Observation(capture_world(world, cams, np.random.default_rng(6)), (-0.15, 0.15, -0.15, 0.15, 0.0, 0.3), cams)
    plain = planner_from_name("gpd", np.random.default_rng(7), samples=100, threads=1,
                              max_pad_tilt=None).feasible(obs, prune=True)
    above = plain.cloud.points[above_table(plain.cloud.points, plain.table_plane)]
    tilt = panda_pad_tilt(plain.grasps.T_cloud_hand, above)
    limit = np.arctan(0.8)
    assert np.median(tilt) < np.radians(10.0) and 0 < (tilt > limit).sum() < len(tilt) / 4
    limited = planner_from_name("gpd", np.random.default_rng(7), samples=100, threads=1,
                                max_pad_tilt=limit).feasible(obs, prune=True)
    np.testing.assert_array_equal(limited.grasps.T_cloud_hand, plain.grasps.T_cloud_hand[tilt <= limit])
    planner = planner_from_name("gpd", np.random.default_rng(7), samples=100, threads=1)
    assert planner.max_pad_tilt == MAX_PAD_TILT == np.radians(38.7)  # the default: on, at the friction cone
    sent = planner(obs)
    assert len(sent)
    assert planner.last["first"]["pad_tilt"] == pytest.approx(panda_pad_tilt(sent.T_cloud_hand[:1], above)[0], abs=1e-4)
    for bad in (0.0, np.pi / 2):
        with pytest.raises(ValueError, match="max_pad_tilt"):
            planner_from_name("antipodal", np.random.default_rng(0), max_pad_tilt=bad)


def test_gpd_planner_fit_scorer_drops_the_hands_it_scores_under_min_fit():
    """A fit model (here a stand-in that reads the images it is given) is asked about each hand
    left after the shape limits, on the image that hand was scored on; the hands it gives less
    than ``min_fit`` are dropped and the rest are exactly the plain planner's, the sent hand
    records its probability, and a floor outside [0, 1) or a scorer without images is refused."""
    from gpd.sim.cameras import capture_world
    from gpd.sim.clutter import camera_poses
    from gpd.sim.planner_defaults import MIN_FIT
    from gpd.sim.planners import GpdPlanner, planner_from_name

    class ImageMean:
        """P(fit): the mean of the image's first channel, over 255; remembers its inputs."""
        needs_images = True

        def __init__(self):
            self.seen = []

        def probabilities(self, grasps, images):
            assert len(images) == len(grasps)
            self.seen.append(np.array(images))
            return images[:, 0].reshape(len(images), -1).mean(axis=1) / 255.0

    with SimWorld() as world:
        T = np.eye(4)
        T[:3, 3] = [0.0, 0.0, 0.015]
        world.add_object(trimesh.creation.box(extents=(0.05, 0.06, 0.03)), T, "box")
        world.settle()
        cams = camera_poses("side", [0.0, 0.0, 0.05])
        obs = Observation(capture_world(world, cams, np.random.default_rng(6)), (-0.15, 0.15, -0.15, 0.15, 0.0, 0.3), cams)
    plain = planner_from_name("gpd", np.random.default_rng(7), samples=60, threads=1).feasible(obs, prune=True,
                                                                                               keep_images=True)
    assert plain.fit is None and len(plain.grasps) > 4
    p = plain.images[:, 0].reshape(len(plain.images), -1).mean(axis=1) / 255.0
    floor = float(np.median(p))
    fit = ImageMean()
    base = planner_from_name("gpd", np.random.default_rng(7), samples=60, threads=1)
    planner = GpdPlanner(base.scorer, base.config, np.random.default_rng(7), fit_scorer=fit, min_fit=floor)
    kept = planner.feasible(obs, prune=True)
    np.testing.assert_array_equal(fit.seen[0], plain.images)  # the scored images of the hands the limits left
    np.testing.assert_array_equal(kept.grasps.T_cloud_hand, plain.grasps.T_cloud_hand[p >= floor])
    np.testing.assert_allclose(kept.fit, p[p >= floor])
    assert kept.images is None  # kept for the fit model, not returned unless asked for
    sender = GpdPlanner(base.scorer, base.config, np.random.default_rng(7), fit_scorer=ImageMean(), min_fit=floor)
    assert len(sender(obs))
    assert sender.last["first"]["fit"] >= round(floor, 4)
    assert MIN_FIT == 0.5
    for bad in (-0.1, 1.0):
        with pytest.raises(ValueError, match="min_fit"):
            GpdPlanner(base.scorer, base.config, np.random.default_rng(0), fit_scorer=fit, min_fit=bad)
    with pytest.raises(ValueError, match="fit_scorer must score images"):
        GpdPlanner(base.scorer, base.config, np.random.default_rng(0), fit_scorer=object())
    with pytest.raises(ValueError, match="no fit model"):
        planner_from_name("antipodal", np.random.default_rng(0), fit_model="any.pt")


def test_panda_lever_is_the_seen_objects_moment_arm_about_the_pads_line():
    """Points on the top face of a bar 12 cm long along world x: a hand from above at its middle
    has no lever, one 3 cm along it a lever of exactly 3 cm, with either closing sign and under a
    random turn about the vertical and a shift; a second bar 2 cm beyond the first's end is not
    part of the object; with the hand's axis vertical (a hand from the side, closing across the
    bar) the bar's weight hangs along the approach, off the pads' line by the depth of the grasp
    along the approach; no point between the fingers gives 0."""
    from gpd.sim.hand import panda_lever

    xs, ys = np.arange(-0.06, 0.06 + 1e-9, 0.003), np.arange(-0.01, 0.01 + 1e-9, 0.0025)
    bar = np.array([[x, y, 0.02] for x in xs for y in ys])
    other = np.array([[0.08, y, 0.02] for y in np.arange(-0.05, 0.05, 0.003)])
    T = np.stack([top_grasp(0.0, 0.0, 0.03), top_grasp(0.03, 0.0, 0.03), top_grasp(0.03, 0.0, 0.03, closing=(0.0, -1.0, 0.0)),
                  top_grasp(0.5, 0.0, 0.03)])
    np.testing.assert_allclose(panda_lever(T, bar), [0.0, 0.03, 0.03, 0.0], atol=1e-12)
    np.testing.assert_allclose(panda_lever(T, np.vstack([bar, other])), [0.0, 0.03, 0.03, 0.0], atol=1e-12)
    rng = np.random.default_rng(3)
    for _ in range(3):
        M = np.eye(4)
        a = rng.uniform(-np.pi, np.pi)
        M[:3, :3] = [[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]]
        M[:3, 3] = rng.uniform(-1.0, 1.0, 3)
        moved = bar @ M[:3, :3].T + M[:3, 3]
        np.testing.assert_allclose(panda_lever(M @ T, moved), [0.0, 0.03, 0.03, 0.0], atol=1e-9)
    side = np.eye(4)
    side[:3, 0], side[:3, 1], side[:3, 2] = [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]
    side[:3, 3] = [-0.07, 0.0, 0.02]  # approach +x from the bar's end, closing across it, axis up
    assert panda_lever(side[None], bar)[0] == pytest.approx(0.07, abs=1e-12)


def test_finger_grip_lean_and_tip_distance_on_analytic_contacts():
    """The push of the object on a finger, in the (approach, closing) plane: along the closing
    direction is a lean of 0; tilted back towards the palm by a, a lean of a, on either finger."""
    from gpd.sim.hand import finger_grip, squeezed_out

    a = np.radians(30.0)
    # the +y finger: the object pushes it towards +y; leaning back means a -x component
    g = finger_grip([[0.040, 0.03, 0.0], [0.030, 0.03, 0.005]], [[-np.sin(a), np.cos(a), 0.0]] * 2, [10.0, 30.0],
                    1.0, 0.046)
    assert g["contacts"] == 2 and g["force"] == pytest.approx(40.0)
    assert g["lean"] == pytest.approx(a, abs=1e-4)
    assert g["tip_distance"] == pytest.approx(0.046 - (10 * 0.040 + 30 * 0.030) / 40, abs=1e-5)
    # the -y finger, mirrored; and a surface facing the tips instead leans the other way
    assert finger_grip([[0.04, -0.03, 0.0]], [[-np.sin(a), -np.cos(a), 0.0]], [5.0], -1.0, 0.046)["lean"] == pytest.approx(a, abs=1e-4)
    assert finger_grip([[0.04, -0.03, 0.0]], [[np.sin(a), -np.cos(a), 0.0]], [5.0], -1.0, 0.046)["lean"] == pytest.approx(-a, abs=1e-4)
    # the resultant decides: two equal pushes at +a and -a cancel
    g = finger_grip([[0.04, 0.03, 0.0]] * 2, [[-np.sin(a), np.cos(a), 0.0], [np.sin(a), np.cos(a), 0.0]], [7.0, 7.0],
                    1.0, 0.046)
    assert g["lean"] == pytest.approx(0.0, abs=1e-9)
    # nothing touched: no lean, no distance
    empty = finger_grip(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), 1.0, 0.046)
    assert empty == {"contacts": 0, "force": 0.0, "tip_distance": None, "lean": None}
    # squeezed out beyond the friction cone's half-angle only: atan(0.8) = 38.7 degrees
    lean = lambda deg: {"contacts": 1, "force": 1.0, "tip_distance": 0.0, "lean": np.radians(deg)}  # noqa: E731
    assert squeezed_out([lean(40.0), empty], 0.8) and not squeezed_out([lean(38.0), lean(-60.0)], 0.8)
    assert not squeezed_out([empty, empty], 0.8)


@pytest.mark.parametrize("above, lifted", [(0.0, True), (0.8, False)])
def test_ball_held_past_its_widest_section_is_squeezed_out(above, lifted):
    """A 3 cm ball on the table, grasped from above with the fingertips ``above`` x r over its
    centre: at its widest section (0) it is held flat and lifted; at 0.8 r the tips meet it
    where its surface leans back by asin(0.8) = 53 degrees, beyond the friction cone (38.7), and
    it slips out as the hand lifts."""
    r = 0.03
    world = SimWorld()
    hand = PandaHand(world)
    hand.park()
    T = np.eye(4)
    T[2, 3] = r
    obj = world.add_object(trimesh.creation.icosphere(subdivisions=4, radius=r), T, "ball")
    world.settle()
    with world:
        c = world.object_pose(obj)[:3, 3]
        tips = FINGER_LENGTH + FINGER_JOINT_Z - PALM_Z
        res = execute_grasp(world, hand, top_grasp(c[0], c[1], c[2] + above * r + tips))
        assert res.success == lifted and res.squeezed == (not lifted)
        assert res.failure == (None if lifted else "slipped")
        for g in res.grip:
            assert g["contacts"] >= 1
            assert g["lean"] == pytest.approx(np.arcsin(above), abs=np.radians(6.0))


def test_target_is_the_object_in_the_closing_region():
    world, hand, obj = box_world(xy=(0.1, 0.0))
    with world:
        assert target_object(world, top_grasp(0.1, 0.0, 0.105)).name == "box"
        assert target_object(world, top_grasp(-0.1, 0.0, 0.105)) is None


def _meshes(k):
    sizes = [(0.04, 0.05, 0.08), (0.05, 0.05, 0.05), (0.03, 0.06, 0.07), (0.045, 0.045, 0.09), (0.05, 0.04, 0.06)]
    return [trimesh.creation.box(extents=s) for s in sizes[:k]], [f"box{i}" for i in range(k)]


@pytest.mark.parametrize("scene", ["pile", "packed", "tray"])
def test_scene_with_a_fixed_seed_is_reproducible(scene):
    from gpd.sim.scenes import SCENES

    meshes, names = _meshes(3)
    poses = []
    for _ in range(2):
        with SimWorld() as world:
            SCENES[scene](world, meshes, names, np.random.default_rng(7))
            poses.append([world.object_pose(o) for o in world.objects])
            assert all(abs(T[0, 3]) < 0.15 and abs(T[1, 3]) < 0.15 for T in poses[-1])
    assert len(poses[0]) == len(poses[1]) >= 2
    for a, b in zip(*poses):
        np.testing.assert_array_equal(a, b)


def test_scaled_object_is_simulated_at_its_scale():
    """A 0.04 x 0.06 x 0.10 m box whose frame is 0.01 m off its centre, added at scale 0.5: its
    mesh, centre of mass and collision shape are half size (pybullet's bounding box adds its
    contact margin), and it comes to rest standing 0.05 m tall on the table."""
    m = trimesh.creation.box(extents=(0.04, 0.06, 0.10))
    m.apply_translation((0.01, 0.0, 0.05))
    with SimWorld() as world:
        T = np.eye(4)
        T[:3, 3] = (0.0, 0.0, 0.002)
        o = world.add_object(m, T, "box", scale=0.5)
        np.testing.assert_allclose(o.mesh.extents, (0.02, 0.03, 0.05), atol=1e-12)
        np.testing.assert_allclose(o.com, (0.005, 0.0, 0.025), atol=1e-12)
        assert o.scale == 0.5
        lo, hi = world.pb.getAABB(o.body, physicsClientId=world.client)
        np.testing.assert_allclose(np.subtract(hi, lo), (0.02, 0.03, 0.05), atol=0.003)
        world.settle()
        bounds = world.meshes_in_world()[0].bounds
        assert bounds[0, 2] == pytest.approx(0.0, abs=0.002) and bounds[1, 2] == pytest.approx(0.05, abs=0.002)
        with pytest.raises(ValueError, match="scale"):
            world.add_object(m, T, "bad", scale=0.0)


@pytest.mark.parametrize("scene", ["pile", "packed"])
def test_scene_scales_each_object_within_its_range(scene):
    """With ``object_scale`` (0.7, 0.9) every object's scale is in that range and its mesh is the
    source mesh times it; a single value draws nothing, so (1, 1) lays out the same scene as the
    default parameters."""
    from gpd.sim.scenes import SCENES, SceneParams

    meshes, names = _meshes(3)
    source = dict(zip(names, meshes))
    with SimWorld() as world:
        SCENES[scene](world, meshes, names, np.random.default_rng(7), SceneParams(object_scale=(0.7, 0.9)))
        assert len(world.objects) >= 2
        for o in world.objects:
            assert 0.7 <= o.scale <= 0.9
            np.testing.assert_allclose(o.mesh.vertices, o.scale * source[o.name].vertices, atol=1e-12)
        assert len({o.scale for o in world.objects}) == len(world.objects)
    poses = []
    for params in (SceneParams(), SceneParams(object_scale=(1.0, 1.0))):
        with SimWorld() as world:
            SCENES[scene](world, meshes, names, np.random.default_rng(7), params)
            assert all(o.scale == 1.0 for o in world.objects)
            poses.append([world.object_pose(o) for o in world.objects])
    for a, b in zip(*poses):
        np.testing.assert_array_equal(a, b)
    for bad in ((0.0, 1.0), (0.9, 0.8)):
        with pytest.raises(ValueError, match="object_scale"):
            SceneParams(object_scale=bad)


def test_vgn_protocol_scales_objects_as_vgn_does():
    """VGN's scenes scale objects by U(0.8, 1.0) in piles and U(0.7, 0.9) packed; (1, 1) keeps
    them full size; the paper's protocol does not scale; a round records each object's scale."""
    assert clutter.vgn_protocol("pile").object_scale == (0.8, 1.0)
    assert clutter.vgn_protocol("packed").object_scale == (0.7, 0.9)
    assert clutter.vgn_protocol("pile", object_scale=(1, 1)).object_scale == (1.0, 1.0)
    assert clutter.paper_protocol().object_scale == (1.0, 1.0)
    log = _round(NothingPlanner(), clutter.vgn_protocol("packed"))
    assert len(log["scales"]) == len(log["objects"]) == 2 and all(0.7 <= v <= 0.9 for v in log["scales"])
    log = _round(NothingPlanner(), clutter.vgn_protocol("packed", object_scale=(1.0, 1.0)))
    assert log["scales"] == [1.0, 1.0]


class OraclePlanner:
    """Knows the scene holds upright boxes: a top grasp at the centre of the highest top face."""

    def __call__(self, obs: Observation) -> Grasps:
        p = obs.cloud.points
        q = p[(np.abs(p[:, 0]) < 0.15) & (np.abs(p[:, 1]) < 0.15) & (p[:, 2] > 0.01)]
        if not len(q):
            return Grasps.empty("world")
        top = q[q[:, 2] > q[:, 2].max() - 0.004].mean(axis=0)
        T = top_grasp(top[0], top[1], float(q[:, 2].max()) + 0.003)
        return Grasps(T[None], [0.05], [1.0], top[None], [2], "world")


class AirPlanner:
    def __call__(self, obs):
        T = top_grasp(0.3, 0.3, 0.2)  # over the bare table, outside the workspace
        return Grasps(T[None], [0.05], [1.0], T[None, :3, 3], [2], "world")


class NothingPlanner:
    def __call__(self, obs):
        return Grasps.empty("world")


def _round(planner, protocol, k=2):
    meshes, names = _meshes(k)
    return clutter.run_round(planner, meshes, names, protocol, np.random.default_rng(3)).to_dict()


def test_scene_view_is_what_a_round_sees():
    """scene_view lays out the protocol's scene and returns the planner's observation: the side
    camera's cloud over the workspace (points above the table), the walls as obstacles; the same
    seed gives the same cloud."""
    meshes, names = _meshes(2)
    clouds = []
    for _ in range(2):
        with SimWorld() as world:
            obs = clutter.scene_view(world, list(zip(names, meshes)), clutter.vgn_protocol("packed"),
                                     np.random.default_rng(4))
            assert len(world.objects) == 2
        clouds.append(obs.cloud.points)
    assert obs.workspace == clutter.workspace_box(0.15, 0.3) and obs.T_world_cameras.shape == (1, 4, 4)
    assert clutter.cloud_has_objects(obs.cloud, obs.workspace) and obs.obstacles == ()
    np.testing.assert_array_equal(clouds[0], clouds[1])


def test_gpd_planner_view_width_drops_from_a_single_view_only_the_hands_over_the_limit():
    """``hidden_width`` on a real view of two boxes (the antipodal planner): the hands it keeps
    are those the planner finds without it that fit the view's limit (:func:`fits_the_view`),
    since the filter draws nothing; with two cameras it drops none."""
    import dataclasses

    from gpd.sim.feasible import fits_the_view, view_cosine
    from gpd.sim.planners import planner_from_name

    meshes, names = _meshes(2)
    with SimWorld() as world:
        obs = clutter.scene_view(world, list(zip(names, meshes)), clutter.vgn_protocol("packed"), np.random.default_rng(4))

    def hands(observation, **options):
        planner = planner_from_name("antipodal", np.random.default_rng(5), samples=40, reflections=(), **options)
        return planner.feasible(observation, prune=True)

    base, view = hands(obs), hands(obs, hidden_width=0.03)
    camera = obs.T_world_cameras[0, :3, 3]
    fits = fits_the_view(base.grasps.T_cloud_hand, base.span, camera, 0.03, base.config.selection.max_width)
    assert 0 < fits.sum() < len(fits)  # the 30 mm allowance drops some of these hands, not all
    np.testing.assert_allclose(view.grasps.T_cloud_hand, base.grasps.T_cloud_hand[fits])
    assert np.all(view.span + 0.03 * view_cosine(view.grasps.T_cloud_hand, camera) <= 0.065 + 1e-12)
    two = dataclasses.replace(obs, T_world_cameras=np.concatenate([obs.T_world_cameras] * 2))
    np.testing.assert_allclose(hands(two, hidden_width=0.03).grasps.T_cloud_hand, hands(two).grasps.T_cloud_hand)


def test_gpd_planner_round_width_drops_the_hands_on_circles_wider_than_the_limit():
    """``round_width`` on a real view of a ball 80 mm across beside a box (the antipodal planner):
    the hands it keeps are those the planner finds without it less those whose closing plane's
    circle (:func:`gpd.sim.hand.panda_round_fit`) is wider across than the 65 mm limit, since the
    fit draws from a generator of its own. The slab's circles measure this ball 64-70 mm across
    (a section off its middle, from one side), so some of its hands go and some stay."""
    from gpd.sim.hand import panda_round_fit
    from gpd.sim.feasible import above_table
    from gpd.sim.planner_defaults import ROUND_FIT_SEED
    from gpd.sim.planners import planner_from_name

    ball = trimesh.creation.icosphere(subdivisions=4, radius=0.04)
    box = trimesh.creation.box(extents=(0.04, 0.05, 0.08))
    with SimWorld() as world:
        obs = clutter.scene_view(world, [("ball", ball), ("box", box)], clutter.vgn_protocol("packed"), np.random.default_rng(4))

    def hands(**options):
        planner = planner_from_name("antipodal", np.random.default_rng(5), samples=60, reflections=(), **options)
        return planner.feasible(obs, prune=True)

    base, kept = hands(), hands(round_width=True)
    above = base.cloud.points[above_table(base.cloud.points, base.table_plane)]
    fit = panda_round_fit(base.grasps.T_cloud_hand, above, np.random.default_rng(ROUND_FIT_SEED))
    wide = fit.fitted & (2 * fit.radius > 0.065)
    assert wide.any() and not wide.all()
    np.testing.assert_allclose(kept.grasps.T_cloud_hand, base.grasps.T_cloud_hand[~wide])


def test_round_ends_when_cleared():
    log = _round(OraclePlanner(), clutter.vgn_protocol("packed"), k=2)
    assert log["end"] == "cleared"
    assert sorted(log["removed"]) == sorted(log["objects"]) and len(log["objects"]) == 2
    assert all(a["success"] for a in log["attempts"])
    assert log["left"] == []


def test_round_ends_after_two_consecutive_failures_vgn():
    log = _round(AirPlanner(), clutter.vgn_protocol("packed"))
    assert log["end"] == "consecutive_failures"
    assert [a["failure"] for a in log["attempts"]] == ["missed", "missed"]
    # nothing lifted: every object is left, where the packed scene stood it (no walls, inside)
    assert [o["name"] for o in log["left"]] == log["objects"]
    assert not any(o["on_wall"] or o["past_workspace"] for o in log["left"])


def test_leftovers_on_analytic_boxes_in_a_tray():
    """:func:`clutter.leftovers` on boxes at rest in a tray of 15 cm inner half side: its bounds
    are the mesh's (a box on the floor: exactly its extents about its centre), a box 1 mm from
    the wall rests on it and one 2 cm away does not, and a plank lying across the rim reaches
    past the workspace while the boxes inside do not."""
    with SimWorld() as world:
        world.add_walls((0.0, 0.0), 0.15, 0.04)
        T = np.eye(4)
        for name, extents, xyz in (("middle", (0.04, 0.04, 0.04), (0.0, 0.0, 0.02)),
                                   ("by_wall", (0.04, 0.04, 0.04), (0.15 - 0.021, 0.05, 0.02)),
                                   ("near_wall", (0.04, 0.04, 0.04), (0.15 - 0.04, -0.06, 0.02)),
                                   ("plank", (0.02, 0.12, 0.01), (-0.05, 0.14, 0.045))):
            T[:3, 3] = xyz
            world.add_object(trimesh.creation.box(extents=extents), T, name)
        left = {o["name"]: o for o in clutter.leftovers(world, 0.15)}
    assert list(left) == ["middle", "by_wall", "near_wall", "plank"]
    np.testing.assert_allclose(left["middle"]["lo"], [-0.02, -0.02, 0.0], atol=1e-6)
    np.testing.assert_allclose(left["middle"]["hi"], [0.02, 0.02, 0.04], atol=1e-6)
    assert [left[k]["on_wall"] for k in left] == [False, True, False, True]
    assert [left[k]["past_workspace"] for k in left] == [False, False, False, True]
    assert clutter.WALL_CONTACT == 0.002


def test_round_tells_a_closed_loop_planner_each_outcome():
    """run_round calls ``begin_round()`` once the scene is built and ``outcome(T, success)``
    after each executed grasp, with the pose it executed."""
    class Recording(AirPlanner):
        def __init__(self):
            self.calls = []

        def begin_round(self):
            self.calls.append("begin")

        def outcome(self, T_world_hand, success):
            self.calls.append((np.array(T_world_hand), success))

    planner = Recording()
    log = _round(planner, clutter.vgn_protocol("packed"))
    assert planner.calls[0] == "begin" and len(planner.calls) == 1 + len(log["attempts"]) == 3
    for (T, success), a in zip(planner.calls[1:], log["attempts"]):
        np.testing.assert_allclose(T, top_grasp(0.3, 0.3, 0.2))
        assert success is False and a["failure"] == "missed"
    oracle = OraclePlanner()
    oracle.outcome = lambda T, success: oracle.__dict__.setdefault("seen", []).append(success)
    log = _round(oracle, clutter.vgn_protocol("packed"))
    assert oracle.seen == [a["success"] for a in log["attempts"]] and all(oracle.seen)


def test_round_ends_when_planner_finds_nothing():
    log = _round(NothingPlanner(), clutter.vgn_protocol("packed"))
    assert log["end"] == "no_grasp" and len(log["attempts"]) == 1 and not log["attempts"][0]["planned"]
    log = _round(NothingPlanner(), clutter.paper_protocol("passive", objects=2))
    assert log["end"] == "no_grasp" and len(log["attempts"]) == 3  # the paper: three times


def test_round_ends_on_same_failure_three_times_paper():
    # air grasps have no target: the same failure on "no object" is not the paper's rule, so the
    # round runs to the attempt limit; a planner that always misses the same object hits the rule
    class BesideBox:
        def __call__(self, obs):
            p = obs.cloud.points
            q = p[(np.abs(p[:, 0]) < 0.15) & (np.abs(p[:, 1]) < 0.15) & (p[:, 2] > 0.01)]
            top = q[q[:, 2] > q[:, 2].max() - 0.003].mean(axis=0)
            # the closing region's middle 2-3 cm from the box's side (so it is the target), the
            # fingers (+/- 1 cm along x) beside it, over air
            T = top_grasp(top[0] + 0.048, top[1], top[2] + 0.003)
            return Grasps(T[None], [0.05], [1.0], top[None], [2], "world")

    upright = clutter.Protocol("paper", "packed", 1, "passive", max_consecutive_failures=None, max_no_grasp=3,
                               same_failure_limit=3)
    log = _round(BesideBox(), upright, k=1)
    assert log["end"] == "same_failure"
    assert len(log["attempts"]) == 3 and [a["target"] for a in log["attempts"]] == ["box0"] * 3
    assert len({a["failure"] for a in log["attempts"]}) == 1
    # grasps on no object count as one target: three misses there end the round too
    log = _round(AirPlanner(), upright, k=1)
    assert log["end"] == "same_failure" and [a["target"] for a in log["attempts"]] == [None] * 3
    # the attempt limit: failures that alternate between two classes never repeat three times
    class Alternating:
        def __init__(self):
            self.k = 0

        def __call__(self, obs):
            self.k += 1
            return (BesideBox() if self.k % 2 else AirPlanner())(obs)

    log = _round(Alternating(), upright, k=1)
    assert log["end"] == "attempt_limit" and len(log["attempts"]) == upright.max_attempts


def test_summarise_hand_made_log():
    rounds = [
        {"objects": ["a", "b", "c"], "removed": ["a", "b"], "fell_out": ["c"], "end": "cleared", "seconds": 10.0,
         "attempts": [{"planned": True, "success": True, "failure": None, "wrong_object": False},
                      {"planned": True, "success": False, "failure": "slipped", "squeezed": True},
                      {"planned": True, "success": True, "failure": None, "wrong_object": True, "squeezed": True}]},
        {"objects": ["d", "e"], "removed": [], "fell_out": [], "end": "no_grasp", "seconds": 20.0,
         "attempts": [{"planned": True, "success": False, "failure": "missed"},
                      {"planned": False, "success": False, "failure": "no_grasp"}]},
    ]
    # empty plans: each counted at the first funnel stage that held none
    funnel = {"candidates": 40, "clear_of_obstacles": 38, "width": 30, "approach": 20, "score": 0, "panda_free": 0,
              "best_score": 0.31}
    rounds[1]["attempts"][0]["held_thin"] = True
    rounds[1]["attempts"] += [
        {"planned": False, "success": False, "failure": "no_grasp", "planner": {"funnel": funnel}},
        {"planned": False, "success": False, "failure": "no_grasp", "planner": {"funnel": funnel | {"score": 5, "panda_free": 0}}},
        {"planned": False, "success": False, "failure": "no_grasp", "planner": {"funnel": funnel | {"score": 5, "panda_free": 2}}},
        {"planned": False, "success": False, "failure": "no_grasp", "planner": {"funnel": funnel | {"candidates": 0}}},
        # recorded since the shape limits were counted: the pad tilt (on by default) left none, or some
        {"planned": False, "success": False, "failure": "no_grasp",
         "planner": {"funnel": funnel | {"score": 5, "panda_free": 2, "shape_limits": 0}}},
        {"planned": False, "success": False, "failure": "no_grasp",
         "planner": {"funnel": funnel | {"score": 5, "panda_free": 2, "shape_limits": 1}}}]
    # a file without shape_limits (made before it was counted) passes over it: "tiers", as then
    assert [clutter.empty_plan_stage(a) for a in rounds[1]["attempts"][1:]] == ["unknown", "score", "panda_free", "tiers",
                                                                              "candidates", "shape_limits", "tiers"]
    from gpd.sim.feasible import FUNNEL_STAGES

    assert clutter.EMPTY_PLAN_STAGES == FUNNEL_STAGES + ("tiers", "unknown")
    s = clutter.summarise(rounds)
    assert s["empty_plans"] == 7
    assert s["empty_plan_stages"] == {"candidates": 1, "score": 1, "panda_free": 1, "shape_limits": 1, "tiers": 2, "unknown": 1}
    assert list(s["empty_plan_stages"]) == ["candidates", "score", "panda_free", "shape_limits", "tiers", "unknown"]  # the funnel's order
    assert (s["objects"], s["attempts"], s["successes"], s["removed"]) == (5, 4, 2, 2)
    assert s["success_rate"] == 0.5 and s["cleared_rate"] == 0.4
    assert s["failures"] == {"missed": 1, "slipped": 1}
    assert s["squeezed"] == {"slipped": 1, "success": 1}  # the attempts without the key count as not squeezed
    assert s["held_thin"] == {"missed": 1}
    assert s["ends"] == {"cleared": 1, "no_grasp": 1}
    assert s["wrong_object"] == 1 and s["fell_out"] == 1 and s["seconds_per_round"] == 15.0
    # rounds made before the leftovers were recorded: no counts rather than zeros
    assert (s["left"], s["left_on_wall"], s["left_past_workspace"]) == (None, None, None)
    rounds[0]["left"] = []
    rounds[1]["left"] = [{"name": "d", "on_wall": True, "past_workspace": True},
                         {"name": "e", "on_wall": True, "past_workspace": False}]
    s = clutter.summarise(rounds)
    assert (s["left"], s["left_on_wall"], s["left_past_workspace"]) == (2, 2, 1)
    assert clutter.mean_std([0.5, 1.0, None]) == (0.75, 0.25)


def _seed_result(seed: int, rounds: list[dict], **settings) -> dict:
    """A results dict as gpd bench clutter writes it, for one seed's hand-made rounds."""
    per_seed = [{"seed": seed, "summary": clutter.summarise(rounds), "rounds": rounds}]
    return {"protocol": {"name": "vgn", "scene": "pile"}, "seeds": [seed], "rounds_per_seed": len(rounds),
            "per_seed": per_seed, "overall": clutter.overall_summary(per_seed), "planner": "gpd",
            "model": f"/checkout{seed}/models/m.pt", "objects": f"/home/u{seed}/test_meshes.txt", "min_score": 0.5,
            **settings}


def _hand_round(objects: int, removed: int, outcomes: list[bool], index: int = 0) -> dict:
    names = [f"o{i}" for i in range(objects)]
    return {"index": index, "objects": names, "removed": names[:removed], "fell_out": [], "end": "cleared", "seconds": 10.0,
            "attempts": [{"planned": True, "success": ok, "failure": None if ok else "slipped"} for ok in outcomes]}


def test_merge_results_of_disjoint_seeds_recomputes_the_totals_and_the_spread():
    """Two runs on seeds 3 and 1 (one round each) merge into one result whose seeds are in order
    and whose GSR and DR over the seeds are the exact mean and population std of the two; runs
    that differ in a setting, or share a seed, do not merge, and the error names the file."""
    from gpd.bench.clutter import merge_results
    from gpd.errors import GpdInputError

    a = _seed_result(3, [_hand_round(5, 4, [True, True, False, True, True])])  # GSR 0.8, DR 0.8
    b = _seed_result(1, [_hand_round(4, 1, [True, False])])  # GSR 0.5, DR 0.25
    before = json.dumps([a, b], sort_keys=True)
    m = merge_results([a, b], ["a.json", "b.json"])
    assert json.dumps([a, b], sort_keys=True) == before  # the inputs are left as they were
    assert m["seeds"] == [1, 3] and [p["seed"] for p in m["per_seed"]] == [1, 3]
    o = m["overall"]
    assert (o["objects"], o["attempts"], o["successes"], o["removed"]) == (9, 7, 5, 5)
    assert o["gsr_mean"] == pytest.approx(0.65) and o["gsr_std"] == pytest.approx(0.15)
    assert o["dr_mean"] == pytest.approx(0.525) and o["dr_std"] == pytest.approx(0.275)
    assert m["merged_from"] == ["a.json", "b.json"] and m["min_score"] == 0.5 and m["objects"] == a["objects"]
    single = merge_results([a], ["a.json"])
    assert single["overall"] == a["overall"]  # merging one run changes nothing but the provenance
    with pytest.raises(GpdInputError, match=r"^b\.json: min_score differs"):
        merge_results([a, {**b, "min_score": 0.8}], ["a.json", "b.json"])
    with pytest.raises(GpdInputError, match=r"^b\.json: protocol differs"):
        merge_results([a, {**b, "protocol": {"name": "vgn", "scene": "packed"}, "label": "x"}], ["a.json", "b.json"])
    with pytest.raises(GpdInputError, match=r"^b\.json: model differs"):
        merge_results([a, {**b, "model": "/elsewhere/other.pt"}], ["a.json", "b.json"])
    with pytest.raises(GpdInputError, match=r"^c\.json: round 0 of seed 3 is also in a\.json"):
        merge_results([a, b, _seed_result(3, [_hand_round(2, 2, [True])])], ["a.json", "b.json", "c.json"])
    # a file made before pool_width and search_floor existed merges with one that holds the values
    # every run had then, and not with one that holds others
    new_b = {**b, "pool_width": 0.08, "search_floor": None}
    assert merge_results([a, new_b], ["a.json", "b.json"])["overall"] == m["overall"]
    with pytest.raises(GpdInputError, match=r"^b\.json: pool_width differs from a\.json's \(0\.065 against 0\.08\)"):
        merge_results([a, {**new_b, "pool_width": 0.065}], ["a.json", "b.json"])
    with pytest.raises(GpdInputError, match=r"^b\.json: search_floor differs"):
        merge_results([a, {**new_b, "search_floor": 0.005}], ["a.json", "b.json"])
    # the same for the first round and the objects' physics, recorded since; every earlier run had
    # pybullet's V-HACD defaults, so a file without physics does not merge with today's default
    import dataclasses

    from gpd.sim.world import VHACD_DEFAULT_CONCAVITY, VHACD_DEFAULT_RESOLUTION, ObjectPhysics

    earlier = ObjectPhysics(vhacd_resolution=VHACD_DEFAULT_RESOLUTION, vhacd_concavity=VHACD_DEFAULT_CONCAVITY)
    newer_b = {**new_b, "first_round": 0, "physics": dataclasses.asdict(earlier)}
    assert merge_results([a, newer_b], ["a.json", "b.json"])["overall"] == m["overall"]
    with pytest.raises(GpdInputError, match=r"^b\.json: physics differs"):
        merge_results([a, {**newer_b, "physics": dataclasses.asdict(ObjectPhysics())}], ["a.json", "b.json"])
    with pytest.raises(GpdInputError, match=r"^merged runs: every seed needs the same unbroken rounds, but seed 1 has rounds 0-0 \(1\) and seed 3 has rounds 2-2 \(1\)$"):
        moved = _seed_result(3, [_hand_round(5, 4, [True], index=2)], first_round=2)
        merge_results([moved, {**newer_b, "first_round": 0}], ["a.json", "b.json"])
    # and each setting recorded since: a file without it holds the value every earlier run had
    # (ADDED_KEYS), so it merges with one that states that value and not with another
    for key, earlier_value, other in (("thin_last", None, 0.008), ("far_shift", None, 0.01),
                                      ("max_mirror_span", None, 0.065), ("depth_every_tier", False, True),
                                      ("slide_when_empty", None, 0.01), ("max_round_lean", None, 0.35),
                                      ("min_span", None, 0.004), ("reflections", [], ["closing"]), ("score_fitted", False, True),
                                      ("success_opening", 0.008, 0.0), ("hidden_width", None, 0.01),
                                      ("round_width", False, True), ("cluster", False, True), ("max_lever", None, 0.045),
                                      ("max_pad_tilt", None, 0.675), ("rim", None, 0.05)):
        assert merge_results([a, {**newer_b, key: earlier_value}], ["a.json", "b.json"])["overall"] == m["overall"]
        with pytest.raises(GpdInputError, match=rf"^b\.json: {key} differs"):
            merge_results([a, {**newer_b, key: other}], ["a.json", "b.json"])


def test_object_pool_takes_the_objects_narrower_than_the_limit_in_any_pose(tmp_path):
    """Boxes 50, 60 and 70 mm across at their narrowest, each saved under a random rigid motion:
    a 65 mm limit keeps the first two, 80 mm all three, 55 mm the first; each one left out is
    reported with its path and width. The protocols' defaults: the planner's width for the
    paper's tray, the Panda's opening for VGN's scaled scenes."""
    from gpd.bench.clutter import object_pool, pool_width
    from gpd.sim.hand import PANDA_MAX_OPENING

    rng = np.random.default_rng(7)
    paths = []
    for mm in (50, 60, 70):
        box = trimesh.creation.box(extents=(0.12, mm / 1000.0, 0.09))
        box.apply_transform(trimesh.transformations.random_rotation_matrix(rng.random(3)))
        box.apply_translation(rng.uniform(-1, 1, 3))
        paths.append(str(tmp_path / f"box{mm}.ply"))
        box.export(paths[-1])
    for limit, kept in ((0.065, ["box50", "box60"]), (0.08, ["box50", "box60", "box70"]), (0.055, ["box50"])):
        skipped = {}
        pool = object_pool(paths, limit, report=lambda p, why: skipped.__setitem__(p, why))
        assert [n for n, _ in pool] == kept
        assert sorted(skipped) == paths[len(kept):]
        for p, why in skipped.items():
            assert f"{p[-6:-4]}.0 mm across at its narrowest" in why and f"{limit * 1000:g} mm" in why
    assert pool_width("paper", 0.06) == 0.06 and pool_width("vgn", 0.06) == PANDA_MAX_OPENING
    with pytest.raises(ValueError, match="unknown protocol"):
        pool_width("tray", 0.06)


def test_merge_results_joins_blocks_of_rounds_of_the_same_seeds():
    """Rounds 0-1 and round 2 of seeds 0 and 1, from two runs (the second with --first-round 2),
    merge into 3 rounds of each seed in round order, each seed's summary and the totals as a run of
    all three rounds would give; a round in two files, or seeds left with different or broken
    ranges of rounds, do not merge."""
    from gpd.bench.clutter import merge_results
    from gpd.errors import GpdInputError

    def rounds(seed, indices):
        return [_hand_round(4, (seed + i) % 3, [True] * ((seed + i) % 3) + [False] * (i % 2), index=i) for i in indices]

    def run(indices, seeds=(0, 1)):
        per = [_seed_result(s, rounds(s, indices))["per_seed"][0] for s in seeds]
        return {**_seed_result(0, []), "seeds": list(seeds), "first_round": indices[0], "rounds_per_seed": len(indices),
                "per_seed": per, "overall": clutter.overall_summary(per)}

    whole, head, tail = run([0, 1, 2]), run([0, 1]), run([2])
    m = merge_results([tail, head], ["tail.json", "head.json"])
    assert (m["first_round"], m["rounds_per_seed"], m["seeds"]) == (0, 3, [0, 1])
    assert [[r["index"] for r in p["rounds"]] for p in m["per_seed"]] == [[0, 1, 2], [0, 1, 2]]
    assert [p["summary"] for p in m["per_seed"]] == [p["summary"] for p in whole["per_seed"]]
    assert m["overall"] == whole["overall"] and m["merged_from"] == ["tail.json", "head.json"]
    with pytest.raises(GpdInputError, match=r"^again\.json: round 1 of seed 0 is also in head\.json$"):
        merge_results([head, run([1])], ["head.json", "again.json"])
    with pytest.raises(GpdInputError, match=r"seed 0 has rounds 0-2 \(3\) and seed 1 has rounds 0-1 \(2\)$"):
        merge_results([head, run([2], seeds=(0,))], ["head.json", "tail.json"])
    with pytest.raises(GpdInputError, match=r"seed 0 has rounds 0-1 \(2\) and seed 1 has rounds 0-3 \(3\), with gaps$"):
        merge_results([head, run([3], seeds=(1,))], ["head.json", "gap.json"])
    unnamed = run([2])
    del unnamed["per_seed"][1]["rounds"][0]["index"]
    with pytest.raises(GpdInputError, match=r"^old\.json: a round of seed 1 has no index$"):
        merge_results([head, unnamed], ["head.json", "old.json"])


def test_cli_bench_merge_writes_the_merged_result_and_rejects_bad_files(tmp_path):
    a = _seed_result(0, [_hand_round(5, 5, [True] * 5)])
    b = _seed_result(1, [_hand_round(5, 0, [False, False])])
    for name, res in (("a.json", a), ("b.json", b)):
        (tmp_path / name).write_text(json.dumps(res))
    out = tmp_path / "all.json"
    r = subprocess.run([GPD, "bench", "merge", str(tmp_path / "a.json"), str(tmp_path / "b.json"), "--json", str(out)],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    merged = json.loads(out.read_text())
    assert merged["seeds"] == [0, 1] and merged["overall"]["gsr_mean"] == pytest.approx(0.5)
    assert "50.0 +/- 50.0" in r.stdout  # GSR over the seeds: 100 and 0
    (tmp_path / "bad.json").write_text("{not json")
    (tmp_path / "other.json").write_text(json.dumps({"rows": []}))
    for bad, why in (("bad.json", "not valid JSON"), ("other.json", "not the results of gpd bench clutter"),
                     ("none.json", "no such file")):
        r = subprocess.run([GPD, "bench", "merge", str(tmp_path / "a.json"), str(tmp_path / bad), "--json",
                            str(tmp_path / "x.json")], capture_output=True, text=True, cwd=ROOT)
        assert r.returncode != 0 and bad in r.stderr and why in r.stderr and "Traceback" not in r.stderr
        assert len(r.stderr.strip().splitlines()) == 1 and not (tmp_path / "x.json").exists()


def test_benchmark_takes_any_planner_and_is_reproducible():
    meshes, names = _meshes(3)
    pool = list(zip(names, meshes))
    runs = [clutter.run_benchmark(lambda rng: OraclePlanner(), pool, clutter.vgn_protocol("packed", objects=2),
                                  rounds=1, seeds=[0, 1]) for _ in range(2)]
    def timeless(run):
        return {k: v for k, v in run["overall"].items() if "seconds" not in k}

    assert timeless(runs[0]) == timeless(runs[1])
    def attempts(run):
        return [{k: v for k, v in a.items() if k not in ("seconds", "plan_s", "seconds_per_round")}
                for p in run["per_seed"] for r in p["rounds"] for a in r["attempts"]]

    assert attempts(runs[0]) == attempts(runs[1]) and len(attempts(runs[0])) == 4
    o = runs[0]["overall"]
    assert o["rounds"] == 2 and o["objects"] == 4 and o["gsr_mean"] == 1.0 and o["gsr_std"] == 0.0


def test_benchmark_first_round_replays_a_round_of_a_longer_run():
    """Rounds 1-2 of seed 4 run alone (first_round=1) are those of a run from round 0: the same
    objects, scales and attempts, with their indices; first_round < 0 is refused."""
    meshes, names = _meshes(3)
    pool = list(zip(names, meshes))
    protocol = clutter.vgn_protocol("packed", objects=2)
    whole = clutter.run_benchmark(lambda rng: OraclePlanner(), pool, protocol, rounds=3, seeds=[4])
    tail = clutter.run_benchmark(lambda rng: OraclePlanner(), pool, protocol, rounds=2, seeds=[4], first_round=1)

    def played(run):
        return [{"index": r["index"], "objects": r["objects"], "scales": r["scales"], "removed": r["removed"],
                 "attempts": [{k: v for k, v in a.items() if k not in ("seconds", "plan_s", "seconds_per_round")} for a in r["attempts"]]}
                for r in run["per_seed"][0]["rounds"]]

    assert played(tail) == played(whole)[1:] and [r["index"] for r in played(tail)] == [1, 2]
    assert (tail["first_round"], whole["first_round"]) == (1, 0) and tail["overall"]["rounds"] == 2
    assert played(whole)[0]["objects"] != played(whole)[1]["objects"] or played(whole)[0]["scales"] != played(whole)[1]["scales"]
    with pytest.raises(ValueError):
        clutter.run_benchmark(lambda rng: OraclePlanner(), pool, protocol, rounds=1, seeds=[4], first_round=-1)


def test_benchmark_gives_each_round_its_own_planner_generator():
    """Round r of seed s gets a planner made with default_rng([s, 1, r]): its draws do not
    depend on what the planners of earlier rounds drew, and a round's draws are the same whether
    or not more rounds follow."""
    meshes, names = _meshes(2)
    pool = list(zip(names, meshes))

    class Drawing(NothingPlanner):
        def __init__(self, rng, greedy):
            self.rng, self.greedy = rng, greedy

        def __call__(self, obs):
            self.rng.random(1000 if self.greedy else 1)  # an earlier round drawing more changes nothing later
            draws.append(float(self.rng.random()))
            return super().__call__(obs)

    runs = []
    for greedy, rounds in ((False, 3), (True, 3), (False, 2)):
        draws = []
        clutter.run_benchmark(lambda rng: Drawing(rng, greedy and not draws), pool,
                              clutter.vgn_protocol("packed", objects=1), rounds=rounds, seeds=[5])
        runs.append(draws)
    def second_draw(r):
        g = np.random.default_rng([5, 1, r])
        g.random(1)
        return float(g.random())

    expected = [second_draw(r) for r in range(3)]
    assert runs[0] == expected and runs[1][1:] == expected[1:] and runs[1][0] != expected[0]
    assert runs[2] == expected[:2]


def test_cli_bench_clutter_tiny_round(tmp_path):
    listing = kit_listing(tmp_path)
    out = tmp_path / "res.json"
    vid = tmp_path / "vid"
    r = subprocess.run([GPD, "bench", "clutter", "--objects", str(listing), "--rounds", "1",
                        "--objects-per-round", "1", "--planner", "antipodal", "--samples", "40", "--scene", "packed",
                        "--json", str(out), "--video", str(vid)], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    res = json.loads(out.read_text())
    o = res["overall"]
    assert o["rounds"] == 1 and o["objects"] == 1 and o["attempts"] >= 0
    assert (res["prefer_score"], res["prefer_scope"]) == (0.9, "seen")  # the CLI's default preference
    assert res["max_width"] == 0.065  # the CLI's default width limit (PANDA_MAX_WIDTH), in metres
    assert res["pool_width"] == 0.08 and res["pool"] == ["Amicelli", "BakingSoda"]  # vgn: the Panda's opening
    assert res["search_floor"] is None  # off unless asked for
    assert res["first_round"] == 0 and res["thin_last"] is None and res["far_shift"] is None  # the defaults, recorded
    assert res["max_mirror_span"] is None and res["depth_every_tier"] is False and res["slide_when_empty"] is None
    assert res["max_round_lean"] is None and res["min_span"] is None and res["reflections"] == []
    assert res["score_fitted"] is False and res["cluster"] is False and res["max_lever"] is None and res["rim"] is None
    left = res["per_seed"][0]["rounds"][0]["left"]  # the objects left, counted in the summary
    assert res["overall"]["left"] == len(left) == 1 - res["overall"]["removed"] - res["overall"]["fell_out"]
    assert res["max_pad_tilt"] == math.radians(38.7)  # on by default: the friction cone's atan 0.8, to 0.1 degree
    assert res["success_opening"] == 0.008  # VGN's 10% of the Panda's opening, in metres
    assert (res["physics"]["vhacd_concavity"], res["physics"]["vhacd_resolution"]) == (0.0005, 1_000_000)
    assert res["overall"]["empty_plans"] == sum(not a["planned"] for a in res["per_seed"][0]["rounds"][0]["attempts"])
    assert "| vgn packed" in r.stdout
    pngs = os.listdir(vid)
    assert len(pngs) == len(res["per_seed"][0]["rounds"][0]["attempts"]) and all(p.endswith(".png") for p in pngs)


def _untimed(value):
    """A results file's rounds without their timings (seconds, plan_s, seconds_per_round), which differ run to run."""
    if isinstance(value, dict):
        return {k: _untimed(v) for k, v in value.items() if k not in ("seconds", "plan_s", "seconds_per_round")}
    if isinstance(value, list):
        return [_untimed(v) for v in value]
    return value


def test_cli_bench_clutter_workers_play_the_same_rounds(tmp_path):
    """Two rounds of two seeds spread over two worker processes are the rounds one process plays,
    listed in the same order, with the same totals, and the workers write the snapshots;
    --workers is recorded and checked, and so is --max-pad-tilt-deg 0 (the default limit off)."""
    listing = kit_listing(tmp_path)
    runs = {}
    for workers in ("1", "2"):
        out = tmp_path / f"res{workers}.json"
        video = ["--video", str(tmp_path / "vid")] if workers == "2" else []
        r = subprocess.run([GPD, "bench", "clutter", "--objects", str(listing), "--rounds", "2", "--seeds", "2",
                            "--objects-per-round", "1", "--planner", "antipodal", "--samples", "40", "--scene", "packed",
                            "--threads", "1", "--workers", workers, "--max-pad-tilt-deg", "0", "--json", str(out)] + video,
                           capture_output=True, text=True, cwd=ROOT)
        assert r.returncode == 0, r.stderr
        assert r.stderr.count(" round ") >= 4  # a progress line per round, from the parent
        runs[workers] = json.loads(out.read_text())
    one, two = runs["1"], runs["2"]
    assert (one["workers"], two["workers"]) == (1, 2)
    assert one["max_pad_tilt"] is None and two["max_pad_tilt"] is None  # 0 turns the default limit off
    assert [[rd["index"] for rd in p["rounds"]] for p in two["per_seed"]] == [[0, 1], [0, 1]]
    assert _untimed(one["per_seed"]) == _untimed(two["per_seed"])
    assert _untimed(one["overall"]) == _untimed(two["overall"])
    attempts = [a for p in two["per_seed"] for rd in p["rounds"] for a in rd["attempts"]]
    assert len(os.listdir(tmp_path / "vid")) == len(attempts)  # the workers wrote every attempt's snapshot
    r = subprocess.run([GPD, "bench", "clutter", "--objects", str(listing), "--workers", "0"],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode != 0 and "--workers" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_cli_bench_clutter_killed_resumes_to_the_unbroken_run(tmp_path):
    """With --json, each finished round goes to a journal beside it; a run killed part way and
    started again plays only the rounds left, and its results are those of a run never stopped.
    A journal of other settings is refused in one line and left alone; a last line cut short by
    the kill is dropped; the journal is gone once the results are written."""
    import signal
    import time

    from gpd.bench.clutter import journal_path

    listing = kit_listing(tmp_path)

    def cmd(out, samples="40"):
        return [GPD, "bench", "clutter", "--objects", str(listing), "--rounds", "6", "--seeds", "1", "--objects-per-round", "1",
                "--planner", "antipodal", "--samples", samples, "--scene", "packed", "--threads", "1", "--workers", "1",
                "--json", str(out)]

    whole = tmp_path / "whole.json"
    r = subprocess.run(cmd(whole), capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert not os.path.exists(journal_path(str(whole)))
    out = tmp_path / "res.json"
    journal = journal_path(str(out))
    proc = subprocess.Popen(cmd(out), cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            if os.path.exists(journal) and open(journal).read().count("\n") >= 2:  # the header and a round
                break
            time.sleep(0.05)
        proc.send_signal(signal.SIGTERM)
        err = proc.communicate(timeout=60)[1]
    finally:
        proc.kill()
    assert proc.returncode == 143, err
    assert not out.exists()
    played = open(journal).read().count("\n") - 1
    assert 1 <= played < 6
    with open(journal, "a") as fh:
        fh.write('{"seed": 0, "index": 5, "att')  # a line the kill cut short
    before = open(journal).read()
    r = subprocess.run(cmd(out, samples="41"), capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert journal in r.stderr and "samples" in r.stderr
    assert open(journal).read() == before and not out.exists()
    r = subprocess.run(cmd(out), capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert f"{played} of 6 rounds already played" in r.stderr
    assert r.stderr.count(" round ") == 6 - played  # only the rounds left were played
    assert not os.path.exists(journal)
    one, two = json.loads(whole.read_text()), json.loads(out.read_text())
    assert _untimed(one) == _untimed(two)


def test_protocol_execution_is_each_protocols_success_test():
    from gpd.sim.execute import SUCCESS_OPENING

    vgn = clutter.protocol_execution(clutter.vgn_protocol())
    assert vgn.min_opening_fraction == pytest.approx(0.1) and SUCCESS_OPENING == 0.008  # VGN's 10% of 0.08 m
    assert clutter.protocol_execution(clutter.paper_protocol()).min_opening_fraction == 0.0  # any object held
    assert clutter.protocol_execution(clutter.paper_protocol(), 0.008).min_opening_fraction == pytest.approx(0.1)
    assert clutter.protocol_execution(clutter.vgn_protocol(), 0.0).min_opening_fraction == 0.0
    for bad in (-0.001, 0.08):
        with pytest.raises(ValueError, match="success opening"):
            clutter.protocol_execution(clutter.vgn_protocol(), bad)


def test_cli_bench_clutter_paper_round_counts_any_object_held(tmp_path):
    """The paper's protocol end to end on a one-object tray: its success test is an object held
    after the retreat (no opening threshold) unless --success-opening-mm says otherwise."""
    listing = kit_listing(tmp_path, ("BakingSoda",))
    runs = {}
    for extra in ([], ["--success-opening-mm", "8"]):
        out = tmp_path / f"res{len(runs)}.json"
        r = subprocess.run([GPD, "bench", "clutter", "--objects", str(listing), "--protocol", "paper", "--rounds", "1",
                            "--objects-per-round", "1", "--planner", "antipodal", "--samples", "40", "--threads", "1",
                            "--no-progress", "--json", str(out)] + extra, capture_output=True, text=True, cwd=ROOT)
        assert r.returncode == 0, r.stderr
        assert "| paper, active" in r.stdout
        runs[tuple(extra)] = json.loads(out.read_text())
    held, vgn_test = runs[()], runs[("--success-opening-mm", "8")]
    assert held["success_opening"] == 0.0 and vgn_test["success_opening"] == 0.008
    assert held["protocol"]["name"] == "paper" and held["overall"]["objects"] == 1
    # the same tray, the same planner: only the test differs, and a box this wide passes both
    a, b = (r["per_seed"][0]["rounds"][0]["attempts"] for r in (held, vgn_test))
    assert [x["T_world_hand"] for x in a] == [x["T_world_hand"] for x in b]
    assert [x["success"] for x in a] == [x["success"] for x in b]


def test_cli_bench_clutter_errors(tmp_path):
    r = subprocess.run([GPD, "bench", "clutter", "--objects", str(tmp_path / "none.txt")],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode != 0 and "none.txt" in r.stderr and "Traceback" not in r.stderr
    r = subprocess.run([GPD, "bench", "clutter", "--objects", ".", "--contingency", "passive"],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode != 0 and "--contingency" in r.stderr
    for flag, value in (("--max-unseen", "1.5"), ("--max-face-unseen", "-0.1"), ("--prefer-width-mm", "-5"),
                        ("--max-advance-mm", "200"), ("--min-contact-depth-mm", "-1"),
                        ("--fallback-unseen", "2"), ("--max-searches", "0"), ("--avoid-failures-mm", "-3"),
                        ("--min-score", "1.0"), ("--max-extra-span-mm", "-1"),
                        ("--shadow-length-mm", "0"), ("--floor-overlap-mm", "10"), ("--prefer-score", "-0.1"),
                        ("--prefer-score", "1.0"), ("--max-width-mm", "0"), ("--max-width-mm", "81"),
                        ("--prefer-level-deg", "-1"), ("--prefer-level-deg", "90"),
                        ("--prefer-face-unseen", "-0.5"), ("--prefer-face-unseen", "2"),
                        ("--pool-width-mm", "0"), ("--pool-width-mm", "81"),
                        ("--search-floor-mm", "-1"), ("--search-floor-mm", "25"), ("--thin-last-mm", "-1"), ("--thin-last-mm", "81"), ("--far-shift-mm", "-1"), ("--far-shift-mm", "41"), ("--max-mirror-span-mm", "-1"), ("--max-mirror-span-mm", "81"), ("--slide-when-empty-mm", "1"), ("--slide-when-empty-mm", "41"), ("--max-round-lean-deg", "-1"), ("--max-round-lean-deg", "90"), ("--max-pad-tilt-deg", "-1"), ("--max-pad-tilt-deg", "90"), ("--min-span-mm", "-1"), ("--min-span-mm", "81"), ("--rim-mm", "-1"), ("--rim-mm", "101"), ("--success-opening-mm", "-1"), ("--success-opening-mm", "80"), ("--first-round", "-1"), ("--vhacd-concavity", "0"), ("--vhacd-resolution", "5000"), ("--reflect", "approach"), ("--reflect", "axis,axis"), ("--min-fit", "1"), ("--min-fit", "-0.1"),
                        ("--fit-model", "no-such.pt"), ("--prefer-fit", "0.9")):
        r = subprocess.run([GPD, "bench", "clutter", "--objects", ".", flag, value], capture_output=True, text=True, cwd=ROOT)
        assert r.returncode != 0 and flag in r.stderr and "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
    for extra in (["--object-scale", "0.9", "0.8"], ["--object-scale", "0", "1"],
                  ["--protocol", "paper", "--object-scale", "0.8", "1.0"]):
        r = subprocess.run([GPD, "bench", "clutter", "--objects", ".", *extra], capture_output=True, text=True, cwd=ROOT)
        assert r.returncode != 0 and "--object-scale" in r.stderr and "Traceback" not in r.stderr
        assert len(r.stderr.strip().splitlines()) == 1
    for flag in (["--reflect", "closing"], ["--score-fitted"], ["--fit-model", "README.md"]):  # the antipodal scorer scores no images
        r = subprocess.run([GPD, "bench", "clutter", "--objects", ".", "--planner", "antipodal", *flag],
                           capture_output=True, text=True, cwd=ROOT)
        assert r.returncode != 0 and flag[0] in r.stderr and len(r.stderr.strip().splitlines()) == 1
    r = subprocess.run([GPD, "bench", "clutter", "--objects", ".", "--fit-model", "README.md", "--prefer-fit", "1"],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode != 0 and "--prefer-fit" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    r = subprocess.run([GPD, "bench", "clutter", "--objects", ".", "--prefer-face-unseen", "0", "--max-face-unseen", "1"],
                       capture_output=True, text=True, cwd=ROOT)  # the preference without the faces' shares
    assert r.returncode != 0 and "--prefer-face-unseen" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_planner_from_name_passes_the_score_floor_to_selection():
    """``min_score`` reaches the selection config of the LeNet and the antipodal contingencies,
    and a hand under it is dropped before the Panda's fit (kept_wherever)."""
    from gpd.selection import kept_wherever
    from gpd.sim.planner_defaults import MIN_SCORE
    from gpd.sim.planners import planner_from_name

    assert planner_from_name("antipodal", np.random.default_rng(0)).config.selection.min_score == MIN_SCORE
    assert planner_from_name("gpd", np.random.default_rng(0), min_score=0.7).config.selection.min_score == 0.7
    # the reflections reach the LeNet scorer; the antipodal scorer takes none
    assert planner_from_name("gpd", np.random.default_rng(0)).scorer.reflections == ()
    assert planner_from_name("gpd", np.random.default_rng(0), reflections=("axis",)).scorer.reflections == ("axis",)
    with pytest.raises(ValueError, match="takes no reflections"):
        planner_from_name("antipodal", np.random.default_rng(0), reflections=("axis",))
    strict = planner_from_name("antipodal", np.random.default_rng(0), min_score=0.7)
    assert strict.config.selection.min_score == 0.7
    T = np.stack([top_grasp(x, 0.0, 0.1) for x in (-0.05, 0.0, 0.05)])
    g = Grasps(T, [0.03] * 3, [0.69, 0.7, 0.95], T[:, :3, 3] + [0.0, 0.0, -0.03], [0] * 3)
    np.testing.assert_array_equal(kept_wherever(g, strict.config.hand, strict.config.selection), [False, True, True])


def test_planner_from_name_passes_the_clustering_to_selection_and_nothing_else():
    """``cluster`` turns on the original's clustering in the planner's selection config (off by
    default, as the original's), and leaves every other setting of sim_config as it was."""
    import dataclasses

    from gpd.sim.planners import planner_from_name, sim_config

    plain = planner_from_name("antipodal", np.random.default_rng(0))
    clustered = planner_from_name("antipodal", np.random.default_rng(0), cluster=True)
    assert plain.config.selection.cluster is False and clustered.config.selection.cluster is True
    assert dataclasses.replace(clustered.config.selection, cluster=False) == plain.config.selection
    assert clustered.config.search == plain.config.search
    assert sim_config(cluster=True).selection.min_inliers == sim_config().selection.min_inliers == 1


def test_planner_from_name_passes_the_width_limit_to_search_and_selection():
    """``max_width`` (metres) bounds the search's aperture and selection's width, and a hand
    wider than it is dropped before the Panda's fit (kept_wherever); the default is
    :data:`PANDA_MAX_WIDTH`."""
    from gpd.selection import kept_wherever
    from gpd.sim.planner_defaults import PANDA_MAX_WIDTH
    from gpd.sim.planners import planner_from_name

    plain = planner_from_name("antipodal", np.random.default_rng(0))
    assert plain.config.selection.max_width == PANDA_MAX_WIDTH == plain.config.search.max_aperture
    wide = planner_from_name("antipodal", np.random.default_rng(0), max_width=0.075)
    assert wide.config.selection.max_width == 0.075 == wide.config.search.max_aperture
    assert plain.config.search.floor_clearance is None
    assert planner_from_name("antipodal", np.random.default_rng(0), search_floor=0.005).config.search.floor_clearance == 0.005
    T = np.stack([top_grasp(x, 0.0, 0.1) for x in (-0.05, 0.0, 0.05)])
    g = Grasps(T, [0.06, 0.07, 0.08], [0.95] * 3, T[:, :3, 3] + [0.0, 0.0, -0.03], [0] * 3)
    np.testing.assert_array_equal(kept_wherever(g, plain.config.hand, plain.config.selection), [True, False, False])
    np.testing.assert_array_equal(kept_wherever(g, wide.config.hand, wide.config.selection), [True, True, False])


def test_execution_params_side_angle_in_radians():
    assert np.isclose(ExecutionParams().side_angle, np.pi / 3)
    assert HandGeometry().depth == 0.06


def test_gpd_planner_with_its_default_model_respects_the_panda_limits():
    from gpd.shipped import shipped_model_path, sim_model_path
    from gpd.sim.cameras import capture_world
    from gpd.sim.clutter import camera_poses
    from gpd.sim.hand import panda_collision_free
    from gpd.sim.planner_defaults import PANDA_MAX_WIDTH
    from gpd.sim.planners import planner_from_name
    from gpd.sim.scenes import packed_scene
    from gpd.selection import kept_wherever

    if not os.path.isfile(shipped_model_path()) or not os.path.isfile(sim_model_path()):
        pytest.fail(f"the shipped model {shipped_model_path()} or the planner's {sim_model_path()} is missing")
    meshes, names = _meshes(3)
    with SimWorld() as world:
        packed_scene(world, meshes, names, np.random.default_rng(5))
        cams = camera_poses("side", [0.0, 0.0, 0.05])
        cloud = capture_world(world, cams, np.random.default_rng(6))
        obs = Observation(cloud, (-0.15, 0.15, -0.15, 0.15, 0.0, 0.3), cams)
        planner = planner_from_name("gpd", np.random.default_rng(7), samples=60, threads=1)
        grasps = planner(obs)
        # pruning before the Panda's fit drops only hands selection would drop: the same selection
        full = planner_from_name("gpd", np.random.default_rng(7), samples=60, threads=1).feasible(obs)
        pruned = planner_from_name("gpd", np.random.default_rng(7), samples=60, threads=1).feasible(obs, prune=True)
    assert planner.last["candidates"] >= planner.last["panda_feasible"]
    assert (planner.prefer_score, planner.prefer_scope) == (0.9, "seen")  # the default: first-tier hands at 0.9 first
    assert len(grasps) >= 1 and grasps.frame == cloud.frame
    assert np.all(grasps.width <= PANDA_MAX_WIDTH)
    down = np.degrees(np.arccos(np.clip(grasps.approach @ [0.0, 0.0, -1.0], -1, 1)))
    assert np.all(down <= 60.0 + 1e-6)
    # the planner checked its preprocessed cloud with a 3 mm margin; the raw cloud clears without one
    assert np.all(panda_collision_free(grasps.T_cloud_hand, cloud.points, margin=0.0))
    assert np.all((grasps.score >= 0.5) & (grasps.score <= 1))  # accepted by the network (min_score 0.5)
    kept = kept_wherever(full.grasps, full.config.hand, full.config.selection)
    assert 0 < len(pruned.grasps) < len(full.grasps) and np.all(pruned.grasps.score >= 0.5)
    np.testing.assert_array_equal(pruned.grasps.T_cloud_hand, full.grasps.T_cloud_hand[kept])
    np.testing.assert_array_equal(pruned.overlap, full.overlap[kept])
    np.testing.assert_array_equal(pruned.contact_depth, full.contact_depth[kept])
    # the funnel counts every candidate whether or not feasible() pruned; its last stage is the pruned hands
    from gpd.sim.feasible import FUNNEL_STAGES

    assert full.funnel == pruned.funnel and full.funnel["candidates"] == full.candidates
    counts = [pruned.funnel[k] for k in FUNNEL_STAGES]
    assert counts == sorted(counts, reverse=True) and counts[-1] == len(pruned.grasps) == int(kept.sum()) > 0
    assert float(pruned.grasps.score.max()) - 1e-4 <= pruned.funnel["best_score"] <= 1.0  # a kept hand is within the limits
    assert planner.last["funnel"]["candidates"] == planner.last["candidates"]
    twice = pruned.merged(pruned).funnel
    assert [twice[k] for k in FUNNEL_STAGES] == [2 * c for c in counts] and twice["best_score"] == pruned.funnel["best_score"]
    (_, tier_full, _, sel_full, _, _), (_, tier, _, sel, _, _) = planner._select(full, obs), planner._select(pruned, obs)
    assert tier_full == tier
    np.testing.assert_array_equal(sel_full.grasps.T_cloud_hand, sel.grasps.T_cloud_hand)
    # the mirror span of the hand sent is recorded, never under its seen span; with a limit, the
    # same search keeps exactly the fitted hands whose mirror span is within it
    from gpd.sim.hand import panda_mirror_span
    from gpd.sim.feasible import above_table

    first = planner.last["first"]
    assert first["mirror_span"] >= first["span"] - 1e-5
    above = pruned.cloud.points[above_table(pruned.cloud.points, pruned.table_plane)]
    mirror = panda_mirror_span(pruned.grasps.T_cloud_hand, above, cams[:, :3, 3].mean(axis=0))
    limit = float(np.median(mirror))
    limited = planner_from_name("gpd", np.random.default_rng(7), samples=60, threads=1,
                                max_mirror_span=limit).feasible(obs, prune=True)
    np.testing.assert_array_equal(limited.grasps.T_cloud_hand, pruned.grasps.T_cloud_hand[mirror <= limit])
    assert 0 < len(limited.grasps) < len(pruned.grasps)
    for bad in (0.0, -0.01):
        with pytest.raises(ValueError, match="max_mirror_span"):
            planner_from_name("antipodal", np.random.default_rng(0), max_mirror_span=bad)
    # the round fit of the hand sent is recorded (None: no circle fits what is between its fingers)
    assert first["round"] is None or (first["round"]["radius"] > 0 and first["round"]["lean"] >= 0)
    for bad in (-0.1, np.pi / 2):
        with pytest.raises(ValueError, match="max_round_lean"):
            planner_from_name("antipodal", np.random.default_rng(0), max_round_lean=bad)
    np.testing.assert_array_equal(sel.grasps.T_cloud_hand, grasps.T_cloud_hand)


def test_round_lean_span_floor_and_fitted_rescoring_on_a_can_and_a_ball():
    """A lying can (r = 3 cm) and a ball in a pile, one side view: circles fit most of the hands'
    closing planes, with the radius seen; a lean limit keeps exactly the hands whose circle
    predicts a lean within it and room for both fingers, and drops some; a span floor keeps the
    hands closing on that much; scoring again at the fitted pose keeps every hand and gives each
    the mean of its two scores."""
    from gpd.sim.cameras import capture_world
    from gpd.sim.clutter import camera_poses
    from gpd.sim.hand import panda_round_fit
    from gpd.sim.feasible import above_table
    from gpd.sim.planner_defaults import ROUND_CLEARANCE, ROUND_FIT_SEED
    from gpd.sim.planners import planner_from_name
    from gpd.sim.scenes import pile_scene

    meshes = [trimesh.creation.cylinder(radius=0.03, height=0.1, sections=64), trimesh.creation.icosphere(3, radius=0.032)]
    with SimWorld() as world:
        pile_scene(world, meshes, ["can", "ball"], np.random.default_rng(5))
        cams = camera_poses("side", [0.0, 0.0, 0.05])
        obs = Observation(capture_world(world, cams, np.random.default_rng(6)), (-0.15, 0.15, -0.15, 0.15, 0.0, 0.3), cams)
    plain = planner_from_name("gpd", np.random.default_rng(7), samples=60, threads=1).feasible(obs, prune=True)
    above = plain.cloud.points[above_table(plain.cloud.points, plain.table_plane)]
    fit = panda_round_fit(plain.grasps.T_cloud_hand, above, np.random.default_rng(ROUND_FIT_SEED))
    assert fit.fitted.sum() > len(fit.fitted) / 2
    assert np.all((fit.radius[fit.fitted] > 0.027) & (fit.radius[fit.fitted] < 0.034))
    for lean in (0.0, np.radians(20)):
        ok = ~(fit.fitted & ((fit.lean > lean) | (fit.clearance < ROUND_CLEARANCE)))
        assert 0 < ok.sum() < len(ok)
        limited = planner_from_name("gpd", np.random.default_rng(7), samples=60, threads=1,
                                    max_round_lean=lean).feasible(obs, prune=True)
        np.testing.assert_array_equal(limited.grasps.T_cloud_hand, plain.grasps.T_cloud_hand[ok])
    # the hand a planner call sends records its circle: the same fit, its centre from the tips
    from gpd.sim.hand import panda_closing_region

    planner = planner_from_name("gpd", np.random.default_rng(7), samples=60, threads=1)
    sent = planner(obs)
    assert len(sent)
    one = panda_round_fit(sent.T_cloud_hand[:1], above, np.random.default_rng(ROUND_FIT_SEED))
    record = planner.last["first"]["round"]
    assert one.fitted[0] and record is not None  # this scene's sent hand closes on the can or the ball
    assert record["radius"] == pytest.approx(one.radius[0], abs=1e-5) and 0.027 < record["radius"] < 0.034
    assert record["beyond_tips"] == pytest.approx(one.centre_x[0] - panda_closing_region()[1][0], abs=1e-5)
    assert record["lean"] == pytest.approx(one.lean[0], abs=1e-4)
    assert record["clearance"] == pytest.approx(one.clearance[0], abs=1e-5)
    # a span floor keeps exactly the hands closing on at least that much of the cloud
    floor = float(np.median(plain.span))
    thick = planner_from_name("gpd", np.random.default_rng(7), samples=60, threads=1, min_span=floor).feasible(obs, prune=True)
    np.testing.assert_array_equal(thick.grasps.T_cloud_hand, plain.grasps.T_cloud_hand[plain.span >= floor])
    assert 0 < len(thick.grasps) < len(plain.grasps)
    for bad in (0.0, -0.001):
        with pytest.raises(ValueError, match="min_span"):
            planner_from_name("antipodal", np.random.default_rng(0), min_span=bad)
    # scored again at the fitted pose: the same hands, each ranked by the mean of its two scores
    from gpd.encoding.images import encode_images

    twice = planner_from_name("gpd", np.random.default_rng(7), samples=60, threads=1,
                              score_fitted=True).feasible(obs, prune=True)
    np.testing.assert_array_equal(twice.grasps.T_cloud_hand, plain.grasps.T_cloud_hand)
    scorer = planner.scorer
    again = scorer.score_images(encode_images(plain.grasps, plain.cloud, plain.config.image))
    np.testing.assert_allclose(twice.grasps.score, (plain.grasps.score + again) / 2, rtol=0, atol=1e-6)
    assert np.abs(twice.grasps.score - plain.grasps.score).max() > 1e-3
    with pytest.raises(ValueError, match="score_fitted needs a scorer that scores images"):
        planner_from_name("antipodal", np.random.default_rng(0), score_fitted=True)


def test_planner_searches_again_on_the_step_1_it_made_once(monkeypatch):
    """A planner searching one observation again preprocesses its cloud once and finds exactly the
    hands of a planner that preprocesses it afresh each time (step 1 draws nothing from the
    generator); another observation's cloud is preprocessed anew."""
    import dataclasses

    import gpd.preprocess
    from gpd.sim.cameras import capture_world
    from gpd.sim.clutter import camera_poses
    from gpd.sim.planners import planner_from_name
    from gpd.sim.scenes import pile_scene

    meshes = [trimesh.creation.cylinder(radius=0.03, height=0.1, sections=64), trimesh.creation.icosphere(3, radius=0.032)]
    with SimWorld() as world:
        pile_scene(world, meshes, ["can", "ball"], np.random.default_rng(5))
        cams = camera_poses("side", [0.0, 0.0, 0.05])
        obs = Observation(capture_world(world, cams, np.random.default_rng(6)), (-0.15, 0.15, -0.15, 0.15, 0.0, 0.3), cams)
    calls = []
    real = gpd.preprocess.preprocess

    def counting(cloud, config):
        calls.append(cloud)
        return real(cloud, config)

    monkeypatch.setattr(gpd.preprocess, "preprocess", counting)
    kept = planner_from_name("gpd", np.random.default_rng(7), samples=60, threads=1)
    fresh = planner_from_name("gpd", np.random.default_rng(7), samples=60, threads=1)
    runs = {"kept": [], "fresh": []}
    for _ in range(2):
        runs["kept"].append(kept.feasible(obs, prune=True))
        fresh._step1 = fresh._volume = None  # forget step 1: preprocess again
        runs["fresh"].append(fresh.feasible(obs, prune=True))
    assert len(calls) == 1 + 2 and all(c is obs.cloud for c in calls)
    for a, b in zip(runs["kept"], runs["fresh"]):
        assert len(a.grasps) > 0
        np.testing.assert_array_equal(a.grasps.T_cloud_hand, b.grasps.T_cloud_hand)
        np.testing.assert_array_equal(a.grasps.score, b.grasps.score)
        np.testing.assert_array_equal(a.unseen, b.unseen)
        np.testing.assert_array_equal(a.face_unseen, b.face_unseen)
    assert not np.array_equal(runs["kept"][0].grasps.T_cloud_hand[:1], runs["kept"][1].grasps.T_cloud_hand[:1])
    other = dataclasses.replace(obs, cloud=dataclasses.replace(obs.cloud))
    kept.feasible(other, prune=True)
    assert len(calls) == 4 and calls[-1] is other.cloud


def test_sim_modules_and_the_parser_load_neither_pybullet_nor_torch():
    code = ("import sys\n"
            "import gpd.sim.world, gpd.sim.hand, gpd.sim.cameras, gpd.sim.execute, gpd.sim.scenes, gpd.sim.clutter, "
            "gpd.sim.planners, gpd.bench.clutter\n"
            "from gpd.cli import build_parser\n"
            "build_parser().parse_args(['bench', 'clutter', '--objects', 'x'])\n"
            "assert 'pybullet' not in sys.modules, 'pybullet loaded at import time'\n"
            "assert 'torch' not in sys.modules, 'building the parser loaded torch'\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert r.returncode == 0, r.stderr


def test_closing_region_holding_a_wall_is_detected():
    from gpd.sim.feasible import obstacle_between_fingers

    wall = trimesh.creation.box(extents=(0.01, 0.3, 0.04), transform=np.array(
        [[1, 0, 0, 0.155], [0, 1, 0, 0], [0, 0, 1, 0.02], [0, 0, 0, 1.0]]))
    across = top_grasp(0.155, 0.0, 0.045, closing=(1.0, 0.0, 0.0))  # fingers either side of the wall
    inside = top_grasp(0.0, 0.0, 0.045, closing=(1.0, 0.0, 0.0))    # 15 cm away from it
    got = obstacle_between_fingers(np.stack([across, inside]), [wall], HandGeometry())
    assert got.tolist() == [True, False]


def test_rim_region_reaches_past_the_workspace_and_keeps_off_the_walls():
    """:func:`rim_region` on analytic points beside a wall 1 cm thick whose inner face stands on
    the workspace's side (x = 0.15): a point in the middle, one over the rim 3 cm outside, one 5 mm
    from the wall's face and one on its top are judged by the grown box and the 1 cm clearance;
    the same points with no obstacle, by the box alone. A planner refuses a rim that is not
    positive metres."""
    from gpd.sim.feasible import rim_region
    from gpd.sim.planner_defaults import RIM, RIM_CLEARANCE
    from gpd.sim.planners import planner_from_name

    assert RIM is None and RIM_CLEARANCE == 0.01
    wall = trimesh.creation.box(extents=(0.01, 0.32, 0.04), transform=np.array(
        [[1, 0, 0, 0.155], [0, 1, 0, 0], [0, 0, 1, 0.02], [0, 0, 0, 1.0]]))
    ws = (-0.15, 0.15, -0.15, 0.15, 0.0, 0.3)
    pts = np.array([[0.0, 0.0, 0.02],      # the middle of the tray
                    [0.18, 0.0, 0.06],     # over the rim, 3 cm past the workspace, 2 cm over the wall
                    [0.145, 0.0, 0.02],    # 5 mm from the wall's inner face
                    [0.155, 0.0, 0.041],   # on the wall's top
                    [0.22, 0.0, 0.06],     # 7 cm past the workspace
                    [0.18, 0.0, 0.02],     # outside the wall, 2 cm up, 2 cm from its outer face: under its top
                    [0.18, 0.05, 0.045]])  # outside, 5 mm over the wall's top: not clear of it
    roi = rim_region(pts, ws, 0.05, [wall])
    assert roi.box == (-0.2, 0.2, -0.2, 0.2, 0.0, 0.3)
    assert roi.contains(pts).tolist() == [True, True, False, False, False, False, False]
    assert rim_region(pts, ws, 0.05).contains(pts).tolist() == [True, True, True, True, False, True, True]
    # The seeds are exactly the points inside the grown box, clear of the wall, and outside the
    # workspace only over the wall's top: the middle and the point over the rim.
    assert roi.seeds.tolist() == pts[:2].tolist()
    # The square the crop and the unobserved volume are built over: grown on the sides only.
    ws_arr = np.array(ws)
    assert planner_from_name("antipodal", np.random.default_rng(0), reflections=(), rim=0.05).reach(ws).tolist() == [
        -0.2, 0.2, -0.2, 0.2, 0.0, 0.3]
    assert (planner_from_name("antipodal", np.random.default_rng(0), reflections=()).reach(ws) == ws_arr).all()
    for bad in (0.0, -0.01, float("nan")):
        with pytest.raises(ValueError, match="rim"):
            planner_from_name("antipodal", np.random.default_rng(0), reflections=(), rim=bad)


def test_cloud_has_objects_counts_points_above_the_table():
    from gpd.types import Cloud

    ws = (-0.15, 0.15, -0.15, 0.15, 0.0, 0.3)
    table = np.c_[np.random.default_rng(0).uniform(-0.1, 0.1, (500, 2)), np.zeros(500)]
    assert not clutter.cloud_has_objects(Cloud.from_points(table), ws)
    above = np.c_[np.zeros((50, 2)), np.full(50, 0.02)]
    outside = np.c_[np.full((50, 2), 0.2), np.full(50, 0.02)]
    assert clutter.cloud_has_objects(Cloud.from_points(np.r_[table, above]), ws)
    assert not clutter.cloud_has_objects(Cloud.from_points(np.r_[table, outside]), ws)


def test_round_ends_when_the_cloud_shows_no_object():
    tiny = [trimesh.creation.box(extents=(0.004, 0.004, 0.004))]  # too small to give 50 points at 0.6 m
    log = clutter.run_round(NothingPlanner(), tiny, ["speck"], clutter.vgn_protocol("packed", objects=1),
                            np.random.default_rng(0)).to_dict()
    assert log["objects"] == ["speck"] and log["end"] == "cloud_empty" and log["attempts"] == []


def test_collision_file_follows_the_physics_decomposition_settings():
    """A U of three 2 cm boxes (it fills well under 90% of its hull) is decomposed by V-HACD into
    several convex pieces that stay within its bounds; a lower concavity is a different cached
    decomposition with at least as many pieces; a box is its own hull; bad settings are refused."""
    from gpd.sim.world import ObjectPhysics, collision_file, import_pybullet
    from gpd.sim.world import convex_pieces as pieces

    def block(x0, x1, y0, y1):
        return trimesh.creation.box(bounds=[(x0, y0, 0.0), (x1, y1, 0.02)])

    u = trimesh.util.concatenate([block(-0.03, -0.01, -0.03, 0.03), block(0.01, 0.03, -0.03, 0.03),
                                  block(-0.01, 0.01, -0.03, -0.01)])
    pb = import_pybullet()
    client = pb.connect(pb.DIRECT)
    try:
        coarse = collision_file(pb, u, ObjectPhysics(vhacd_concavity=0.0025, vhacd_resolution=100_000))
        fine = collision_file(pb, u, ObjectPhysics())  # the default: 0.0005, 1,000,000 voxels
        box = collision_file(pb, block(0, 0.02, 0, 0.02), ObjectPhysics())
    finally:
        pb.disconnect(client)
    assert coarse != fine
    got_coarse, got_fine = pieces(coarse), pieces(fine)
    assert len(got_coarse) >= 2 and len(got_fine) >= len(got_coarse)
    for p in got_coarse + got_fine:
        assert np.all(p >= [-0.031, -0.031, -0.001]) and np.all(p <= [0.031, 0.031, 0.021])
    assert len(pieces(box)) == 1 and np.allclose(np.ptp(pieces(box)[0], axis=0), 0.02)
    for bad in ({"vhacd_concavity": 0.0}, {"vhacd_concavity": 1.5}, {"vhacd_resolution": 5000}):
        with pytest.raises(ValueError):
            ObjectPhysics(**bad)

    # at pybullet's default concavity V-HACD is called as before the setting existed (no concavity
    # argument: passing pybullet's default explicitly cuts some meshes differently); at any other
    # (the default's 0.0005 among them) it is passed
    class Recorder:
        def __init__(self):
            self.calls = []

        def vhacd(self, src, out, log, **kw):
            self.calls.append(kw)
            with open(out, "w") as fh:
                fh.write(open(src).read())

    recorder = Recorder()
    shifted = u.copy()
    shifted.vertices = shifted.vertices + 0.001  # a mesh not cached yet
    collision_file(recorder, shifted, ObjectPhysics(vhacd_concavity=0.0025, vhacd_resolution=100_000))
    collision_file(recorder, shifted, ObjectPhysics())
    assert recorder.calls == [{"resolution": 100_000}, {"resolution": 1_000_000, "concavity": 0.0005}]


def test_collision_files_are_kept_on_disk_for_other_processes(tmp_path, monkeypatch):
    """A decomposition is written once into GPD_CACHE_DIR's collision folder, with nothing else
    left there, and another process finds it there without running V-HACD again; a V-HACD that
    fails half-way leaves no file behind; an empty GPD_CACHE_DIR keeps the files in a folder of
    the process's own instead."""
    from gpd.sim.world import CACHE_ENV, ObjectPhysics, collision_cache_dir, collision_file

    class Recorder:
        def __init__(self):
            self.calls = 0

        def vhacd(self, src, out, log, **kw):
            self.calls += 1
            with open(out, "w") as fh:
                fh.write(open(src).read())
            open(log, "w").write("log")

    u = trimesh.util.concatenate([trimesh.creation.box(bounds=[(x, -0.03, 0.0), (x + 0.02, 0.03, 0.02)])
                                  for x in (-0.03, 0.01)] + [trimesh.creation.box(bounds=[(-0.01, -0.03, 0.0), (0.01, -0.01, 0.02)])])
    u.vertices = u.vertices + 0.0007  # a mesh of this test's own
    monkeypatch.setenv(CACHE_ENV, str(tmp_path))
    assert collision_cache_dir() == str(tmp_path / "collision")
    recorder = Recorder()
    path = collision_file(recorder, u, ObjectPhysics(collision="vhacd"))
    assert recorder.calls == 1 and os.path.dirname(path) == str(tmp_path / "collision")
    assert os.listdir(tmp_path / "collision") == [os.path.basename(path)]
    assert collision_file(recorder, u, ObjectPhysics(collision="vhacd")) == path and recorder.calls == 1

    code = ("import sys, numpy, trimesh\n"
            "from gpd.sim.world import ObjectPhysics, collision_file\n"
            "class Refuse:\n"
            "    def vhacd(self, *a, **k):\n"
            "        raise SystemExit('V-HACD ran again')\n"
            "d = numpy.load(sys.argv[1])\n"
            "m = trimesh.Trimesh(vertices=d['vertices'], faces=d['faces'], process=False)\n"
            "print(collision_file(Refuse(), m, ObjectPhysics(collision='vhacd')))\n")
    source = tmp_path / "u.npz"
    np.savez(source, vertices=np.asarray(u.vertices), faces=np.asarray(u.faces))  # exactly as they are
    done = subprocess.run([sys.executable, "-c", code, str(source)], capture_output=True, text=True, timeout=120,
                          env={**os.environ, CACHE_ENV: str(tmp_path)})
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == path

    class Broken:
        def vhacd(self, src, out, log, **kw):
            open(out, "w").write("v 0 0")
            raise RuntimeError("V-HACD crashed")

    other = u.copy()
    other.vertices = other.vertices + 0.001
    with pytest.raises(RuntimeError):
        collision_file(Broken(), other, ObjectPhysics(collision="vhacd"))
    assert os.listdir(tmp_path / "collision") == [os.path.basename(path)]

    monkeypatch.setenv(CACHE_ENV, "")
    own = collision_cache_dir()
    assert os.path.isdir(own) and not own.startswith(str(tmp_path))
    assert os.path.dirname(collision_file(Recorder(), u, ObjectPhysics(collision="vhacd"))) == own


def test_view_cosine_and_the_view_width_limit_on_analytic_hands():
    """A camera on the -y side, 0.52 m out and 0.35 m up: a top-down hand at the origin closing
    along y closes along its level ray (cosine 1), one closing along x across it (0), one turned
    60 degrees between (0.5), whatever the ray's height; a hand right under the camera has no level
    ray (0). The same under a turn of hands and camera about the vertical. The view's limit adds
    ``hidden_width`` times the cosine to the span: a 58 mm span along the view with 10 mm
    hidden is over a 65 mm limit, across it is not; the planner refuses a negative allowance."""
    from gpd.config import Config
    from gpd.scoring.scorers import AntipodalScorer
    from gpd.sim.feasible import fits_the_view, view_cosine
    from gpd.sim.planners import GpdPlanner

    camera = np.array([0.0, -0.52, 0.35])
    turn = np.pi / 3
    T = np.stack([top_grasp(0.0, 0.0, 0.1), top_grasp(0.0, 0.0, 0.1, closing=(1.0, 0.0, 0.0)),
                  top_grasp(0.0, 0.0, 0.1, closing=(np.sin(turn), np.cos(turn), 0.0)), top_grasp(0.0, -0.52, 0.1)])
    want = np.array([1.0, 0.0, 0.5, 0.0])
    np.testing.assert_allclose(view_cosine(T, camera), want, atol=1e-12)
    np.testing.assert_allclose(view_cosine(T, camera + [0.0, 0.0, 0.5]), want, atol=1e-12)
    c, s = np.cos(0.7), np.sin(0.7)
    Rz = np.eye(4)
    Rz[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    np.testing.assert_allclose(view_cosine(Rz @ T, Rz[:3, :3] @ camera), want, atol=1e-12)
    assert view_cosine(np.zeros((0, 4, 4)), camera).shape == (0,)
    span = np.array([0.058, 0.058, 0.058, 0.058])
    np.testing.assert_array_equal(fits_the_view(T, span, camera, 0.01, 0.065), [False, True, True, True])
    np.testing.assert_array_equal(fits_the_view(T, span, camera, 0.0, 0.065), [True] * 4)
    np.testing.assert_array_equal(fits_the_view(T, span + 0.01, camera, 0.01, 0.065), [False, False, False, False])
    with pytest.raises(ValueError, match="hidden_width"):
        GpdPlanner(AntipodalScorer(), Config(), np.random.default_rng(0), hidden_width=-0.001)


def test_far_slide_moves_hands_towards_the_unseen_side_within_the_opening():
    """A slab 40 mm across between the fingers of a top-down hand closing along world x: a
    camera on the -x side slides the hand to +x (its far side) by far_shift, at most so far that
    5 mm stay between the slab and the near pad (80 mm opening: (80 - 40) / 2 - 5 = 15 mm); a
    camera on the +x side slides it the other way; one along the hand's axis, not at all; the
    cosine scales it in between; the planner refuses a non-positive shift."""
    from gpd.config import Config
    from gpd.scoring.scorers import AntipodalScorer
    from gpd.sim.feasible import far_slide
    from gpd.sim.planner_defaults import FAR_CLEARANCE
    from gpd.sim.planners import GpdPlanner

    T = np.eye(4)
    T[:3, :3] = np.column_stack([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])  # approach, closing, axis
    y, z = np.meshgrid(np.linspace(-0.02, 0.02, 21), np.linspace(-0.005, 0.005, 5))
    slab = np.column_stack([y.ravel(), z.ravel(), np.full(y.size, -0.03)])  # world (x, y, z): 30 mm below the hand
    assert FAR_CLEARANCE == 0.005
    far = np.array([-1.0, 0.0, 0.0])
    np.testing.assert_allclose(far_slide(T[None], slab, far, 0.01), [0.01], atol=1e-12)
    np.testing.assert_allclose(far_slide(T[None], slab, far, 0.03), [0.015], atol=1e-12)
    np.testing.assert_allclose(far_slide(T[None], slab, -far, 0.01), [-0.01], atol=1e-12)
    np.testing.assert_allclose(far_slide(T[None], slab, [0.0, 1.0, 0.0], 0.01), [0.0], atol=1e-12)
    c = np.cos(np.pi / 3)
    np.testing.assert_allclose(far_slide(T[None], slab, [-c, np.sin(np.pi / 3), 0.0], 0.01), [0.01 * c], atol=1e-12)
    wide = slab * [2.0, 1.0, 1.0]  # 80 mm: no room left
    np.testing.assert_allclose(far_slide(T[None], wide, far, 0.01), [0.0], atol=1e-12)
    assert far_slide(np.zeros((0, 4, 4)), slab, far, 0.01).shape == (0,)
    for bad in (0.0, -0.01):
        with pytest.raises(ValueError):
            GpdPlanner(AntipodalScorer(), Config(), np.random.default_rng(0), far_shift=bad)
    # in the Panda fit (no push, so only the centring and the slide move the hand): off, the hand
    # stays centred on the slab; on, it moves 10 mm to the far side; no camera, no slide
    g = Grasps(T[None], [0.04], [0.9], [[0.0, 0.0, -0.03]], [0])
    kw = {"max_advance": 0.0}
    off, _, _ = GpdPlanner(AntipodalScorer(), Config(), np.random.default_rng(0), **kw)._fit_panda(g, slab, None, far)
    on = GpdPlanner(AntipodalScorer(), Config(), np.random.default_rng(0), far_shift=0.01, **kw)
    moved, _, span = on._fit_panda(g, slab, None, far)
    np.testing.assert_allclose(off.T_cloud_hand[0, :3, 3], [0.0, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(moved.T_cloud_hand[0, :3, 3], [0.01, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(span, [0.04], atol=1e-9)  # the slab is still all between the fingers
    np.testing.assert_allclose(on._fit_panda(g, slab, None)[0].T_cloud_hand, off.T_cloud_hand, atol=1e-12)
