"""The contact state of the paper: each wrench component encoded to -1, 0 or +1 (3^6 states)."""

from __future__ import annotations

import numpy as np

N_STATES = 3**6


def encode(wrench_ee: np.ndarray, force_threshold: float, moment_threshold: float) -> tuple:
    """Return the 6 signs of the EE-frame wrench, 0 where |component| is within its threshold.

    Args:
        wrench_ee: estimated (Fx, Fy, Fz [N], Mx, My, Mz [Nm]) in the EE frame (the fine insert
            gives the moment about the edge's centre: :func:`at_edge`).
        force_threshold: |F| above this is contact [N] (the paper: 4).
        moment_threshold: |M| above this is contact [Nm] (the paper: 0.4).
    """
    w = np.asarray(wrench_ee, float)
    limits = np.array([force_threshold] * 3 + [moment_threshold] * 3)
    return tuple(int(s) for s in np.where(np.abs(w) > limits, np.sign(w), 0.0))


def at_edge(wrench_ee: np.ndarray, edge: np.ndarray) -> np.ndarray:
    """Return the wrench with its moment taken about the part's insertion edge centre, EE frame.

    Args:
        wrench_ee: (F [N], M [Nm]) at the tool point, EE frame.
        edge: the edge's centre in the EE frame [m] (:func:`skills.outline.edge_in_ee`).

    The estimate's moment is about the tool point; a lateral force on the edge (friction, a
    wall) adds its lever along the part, ``tcp_to_edge`` (68 mm on an M.2 card), to it. About
    the edge, the moment says where along the edge and across it the part touches: a press on
    one end reads the press force times that end's lever, whatever pushes sideways.
    """
    w = np.array(wrench_ee, float)
    w[3:] -= np.cross(np.asarray(edge, float), w[:3])  # M_edge = M_tcp - r x F
    return w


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
    """Return whether the state is clear: a moment is detected (the paper's belief) while the
    part is pushed along its axis.

    A moment about the edge with no axial force is not the part resting on something: it is
    a side wall's friction, or the estimate's own error (joint friction holding the arm short
    of its set-point reads as a lateral force at the tool point, and its lever down a long
    part as a moment at the edge: up to 0.07 Nm on an M.2 card, its threshold). Only a push
    makes such a state readable, so it is investigated like one with no moment.
    """
    return state[2] != 0 and any(s != 0 for s in state[3:])
