"""The width oracle's test (gpd.sim.execute.target_reaches_pad, which experiments/sim_width_oracle.py
and the fit labels of gpd dataset sim use) on analytic boxes (no simulation)."""
import numpy as np
import pytest
from fixtures import pad_reach_boxes

trimesh = pytest.importorskip("trimesh")


def test_the_oracle_drops_the_hands_whose_target_reaches_a_pad():
    """Boxes 40 and 78 mm across (y) standing on the table: a top-down hand centred on the narrow
    one, or 10 mm off its middle (a side 30 mm out), leaves both pads clear; centred on the wide
    one, its sides are 39 mm out, at the pads; a hand over nothing has no target."""
    from gpd.sim.execute import target_reaches_pad as reaches

    narrow, wide, T = pad_reach_boxes()
    np.testing.assert_array_equal(reaches(T, [narrow, wide], 0.0395), [False, False, False, False])
    np.testing.assert_array_equal(reaches(T, [narrow, wide], 0.0385), [False, False, True, False])
    np.testing.assert_array_equal(reaches(T, [narrow, wide], 0.029), [False, True, True, False])
    assert reaches(np.zeros((0, 4, 4)), [narrow], 0.0385).shape == (0,)
    assert not reaches(T, [], 0.0385).any()
