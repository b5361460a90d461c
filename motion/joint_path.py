"""The path of a joint move, sampled: the controller's ``movej`` is a straight line in joint space."""

from __future__ import annotations

import numpy as np

JOINT_PATH_STEP = 0.02  # rad of the largest joint between samples


def joint_move_samples(q_from: np.ndarray, q_to: np.ndarray) -> np.ndarray:
    """The joint-space straight line from ``q_from`` to ``q_to`` (6,) rad, every :data:`JOINT_PATH_STEP`
    of the largest joint, both ends included, shape (n, 6)."""
    q0, q1 = np.asarray(q_from, dtype=float), np.asarray(q_to, dtype=float)
    n = max(2, int(np.ceil(float(np.max(np.abs(q1 - q0))) / JOINT_PATH_STEP)))
    return q0 + np.linspace(0.0, 1.0, n + 1)[:, None] * (q1 - q0)
