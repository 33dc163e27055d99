"""The width oracle's test (gpd.sim.execute.target_reaches_pad, which experiments/sim_width_oracle.py
and the fit labels of gpd dataset sim use) on analytic boxes (no simulation)."""
import numpy as np
import pytest

trimesh = pytest.importorskip("trimesh")


def _reaches():
    from gpd.sim.execute import target_reaches_pad

    return target_reaches_pad


def _top_grasp(x, y, z):
    T = np.eye(4)
    a, b = np.array([0.0, 0.0, -1.0]), np.array([0.0, 1.0, 0.0])
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = a, b, np.cross(a, b), [x, y, z]
    return T


def test_the_oracle_drops_the_hands_whose_target_reaches_a_pad():
    """Boxes 40 and 78 mm across (y) standing on the table: a top-down hand centred on the narrow
    one, or 10 mm off its middle (a side 30 mm out), leaves both pads clear; centred on the wide
    one, its sides are 39 mm out, at the pads; a hand over nothing has no target."""
    reaches = _reaches()
    narrow = trimesh.creation.box(extents=(0.03, 0.04, 0.05))
    narrow.apply_translation((0.0, 0.0, 0.025))
    wide = trimesh.creation.box(extents=(0.03, 0.078, 0.05))
    wide.apply_translation((0.3, 0.0, 0.025))
    T = np.stack([_top_grasp(0.0, 0.0, 0.07), _top_grasp(0.0, 0.01, 0.07), _top_grasp(0.3, 0.0, 0.07),
                  _top_grasp(0.6, 0.0, 0.07)])
    np.testing.assert_array_equal(reaches(T, [narrow, wide], 0.0395), [False, False, False, False])
    np.testing.assert_array_equal(reaches(T, [narrow, wide], 0.0385), [False, False, True, False])
    np.testing.assert_array_equal(reaches(T, [narrow, wide], 0.029), [False, True, True, False])
    assert reaches(np.zeros((0, 4, 4)), [narrow], 0.0385).shape == (0,)
    assert not reaches(T, [], 0.0385).any()
