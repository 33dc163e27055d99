"""The antipodal test on hand-built closing regions with known answers."""
import numpy as np

from gpd.config import AntipodalConfig
from gpd.sampling.antipodal import antipodal_label
from gpd.types import ANTIPODAL_FULL, ANTIPODAL_HALF, ANTIPODAL_NONE


def _walls(n=8, tilt_deg=0.0, right=True):
    x = np.linspace(0.01, 0.05, n)
    t = np.radians(tilt_deg)
    left_p = np.c_[x, np.full(n, -0.02), np.zeros(n)]
    left_n = np.tile([0.0, -np.cos(t), np.sin(t)], (n, 1))  # outward: towards the left finger (-y)
    pts, nrm = [left_p], [left_n]
    if right:
        pts.append(np.c_[x, np.full(n, 0.02), np.zeros(n)])
        nrm.append(np.tile([0.0, np.cos(t), np.sin(t)], (n, 1)))
    return np.vstack(pts), np.vstack(nrm)


def test_full_half_none():
    assert antipodal_label(*_walls()) == ANTIPODAL_FULL
    assert antipodal_label(*_walls(right=False)) == ANTIPODAL_HALF
    assert antipodal_label(*_walls(tilt_deg=19.0)) == ANTIPODAL_FULL  # inside the 20 degree cone
    assert antipodal_label(*_walls(tilt_deg=21.0)) == ANTIPODAL_NONE
    assert antipodal_label(np.zeros((0, 3)), np.zeros((0, 3))) == ANTIPODAL_NONE


def test_min_viable_and_overlap():
    assert antipodal_label(*_walls(n=5)) == ANTIPODAL_HALF  # 5 < min_viable = 6
    assert antipodal_label(*_walls(n=5), AntipodalConfig(min_viable=5)) == ANTIPODAL_FULL
    p, n = _walls(n=8)
    p[8:, 0] += 0.1  # right contacts far beyond the left ones along the approach: no overlap
    assert antipodal_label(p, n) == ANTIPODAL_HALF


def test_inward_normals_are_not_antipodal():
    p, n = _walls()
    assert antipodal_label(p, -n) == ANTIPODAL_NONE
