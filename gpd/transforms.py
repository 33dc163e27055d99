"""4x4 homogeneous transforms, named by their frames: ``p_a = T_a_b @ p_b``."""
from __future__ import annotations

import numpy as np


def make_T(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Pose(s) from rotation (..., 3, 3) and translation (..., 3) -> (..., 4, 4) float64."""
    R = np.asarray(R, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    T = np.zeros(R.shape[:-2] + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1.0
    return T


def invert(T_a_b: np.ndarray) -> np.ndarray:
    """``T_b_a`` from ``T_a_b`` (..., 4, 4), using the rigid-transform structure."""
    T_a_b = np.asarray(T_a_b, dtype=np.float64)
    R_t = np.swapaxes(T_a_b[..., :3, :3], -1, -2)
    return make_T(R_t, -np.einsum("...ij,...j->...i", R_t, T_a_b[..., :3, 3]))


def transform_points(T_a_b: np.ndarray, p_b: np.ndarray) -> np.ndarray:
    """Points (N, 3) in frame b -> (N, 3) in frame a."""
    p_b = np.asarray(p_b, dtype=np.float64).reshape(-1, 3)
    return p_b @ T_a_b[:3, :3].T + T_a_b[:3, 3]


def transform_vectors(T_a_b: np.ndarray, v_b: np.ndarray) -> np.ndarray:
    """Directions (N, 3) in frame b -> (N, 3) in frame a (rotation only)."""
    v_b = np.asarray(v_b, dtype=np.float64).reshape(-1, 3)
    return v_b @ T_a_b[:3, :3].T


def rotation_about(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix (3, 3) by ``angle`` radians about unit ``axis`` (3,), Rodrigues' formula."""
    k = np.asarray(axis, dtype=np.float64)
    k = k / np.linalg.norm(k)
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * (K @ K)


def random_rigid(rng: np.random.Generator, max_translation: float = 1.0) -> np.ndarray:
    """A random rigid transform (4, 4): uniform rotation (from a unit quaternion) and a translation
    uniform in ``[-max_translation, max_translation]^3`` metres."""
    R = quaternion_to_matrix(rng.normal(size=4))
    return make_T(R, rng.uniform(-max_translation, max_translation, size=3))


def quaternion_to_matrix(q_wxyz: np.ndarray) -> np.ndarray:
    """Rotation (3, 3) from a quaternion (w, x, y, z) (normalised here)."""
    w, x, y, z = np.asarray(q_wxyz, dtype=np.float64) / np.linalg.norm(q_wxyz)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])
