"""The contact state of the paper: each wrench component encoded to -1, 0 or +1 (3^6 states)."""

from __future__ import annotations

import numpy as np

N_STATES = 3**6


def encode(wrench_ee: np.ndarray, force_threshold: float, moment_threshold: float) -> tuple:
    """Return the 6 signs of the EE-frame wrench, 0 where |component| is within its threshold.

    Args:
        wrench_ee: estimated (Fx, Fy, Fz [N], Mx, My, Mz [Nm]) in the EE frame.
        force_threshold: |F| above this is contact [N] (the paper: 4).
        moment_threshold: |M| above this is contact [Nm] (the paper: 0.4).
    """
    w = np.asarray(wrench_ee, float)
    limits = np.array([force_threshold] * 3 + [moment_threshold] * 3)
    return tuple(int(s) for s in np.where(np.abs(w) > limits, np.sign(w), 0.0))


def index(state: tuple) -> int:
    """Return the row of a state in a Q-table (base-3 number of the signs shifted to 0..2)."""
    row = 0
    for s in state:
        row = row * 3 + (s + 1)
    return row


def state_of(row: int) -> tuple:
    """Return the state of a Q-table row (inverse of :func:`index`)."""
    signs = []
    for _ in range(6):
        signs.append(row % 3 - 1)
        row //= 3
    return tuple(reversed(signs))


def belief(state: tuple) -> bool:
    """Return whether the state is clear: the paper's belief is true when a moment is detected."""
    return any(s != 0 for s in state[3:])
