"""External-wrench estimate from joint torques, as a Franka does it.

A momentum observer (De Luca et al., 2003) on the *measured* link-side joint torques and the
controller's own (imperfect) model gives tau_ext; the wrench at the tool point is
F = pinv(J^T) tau_ext, then rotated into the EE frame. Model error, sensor noise and offset
all show up in it, as on a real arm.

Compiled (numba) so that the 1 kHz loop of every backend can call it without Python overhead;
each function is also callable from Python.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit


class ObserverState(NamedTuple):
    """Memory of the momentum observer and its output filter (arrays, updated in place)."""

    r: np.ndarray  # (n,) residual = unfiltered tau_ext [Nm]
    integral: np.ndarray  # (n,) integral of (tau_J + C^T dq - g + r) dt [Nm s]
    p0: np.ndarray  # (n,) momentum at the start [Nm s]
    filtered: np.ndarray  # (n,) low-pass filtered residual [Nm]
    started: np.ndarray  # (1,) 0 until the first update


def new_observer(n: int = 7) -> ObserverState:
    """Return an observer that starts its estimate at its first update."""
    return ObserverState(np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(1))


def reset_observer(state: ObserverState) -> None:
    """Forget the history (the next update starts a new estimate)."""
    for array in state:
        array[:] = 0.0


def lowpass_gain(hz: float, dt: float) -> float:
    """Return the update gain of a first-order low-pass of cut-off ``hz`` sampled every ``dt``."""
    return 1.0 - np.exp(-2.0 * np.pi * hz * dt)


@njit(cache=True)
def observer_update(state, gain, filter_gain, dt, momentum, tau_joint, ct_minus_g):
    """Advance one period; return the filtered tau_ext [Nm] (``state.filtered``).

    From M ddq + C dq + g = tau_J + tau_ext and Mdot = C + C^T:
    r = K_O (p - p0 - integral(tau_J + C^T dq - g + r) dt), with p = M dq.

    Args:
        state: the observer's memory (:class:`ObserverState`).
        gain: K_O [1/s].
        filter_gain: update gain of the output low-pass (:func:`lowpass_gain`).
        dt: period [s].
        momentum: p = M(q) dq from the model [Nm s].
        tau_joint: measured link-side joint torques [Nm].
        ct_minus_g: C(q, dq)^T dq - g(q) from the model [Nm].
    """
    if state.started[0] == 0.0:
        state.p0[:] = momentum
        state.started[0] = 1.0
    for i in range(momentum.shape[0]):
        state.integral[i] += (tau_joint[i] + ct_minus_g[i] + state.r[i]) * dt
        state.r[i] = gain * (momentum[i] - state.p0[i] - state.integral[i])
        state.filtered[i] += filter_gain * (state.r[i] - state.filtered[i])
    return state.filtered


@njit(cache=True)
def cholesky(A):
    """Return the lower-triangular L with L L^T = A, A symmetric positive definite."""
    n = A.shape[0]
    L = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1):
            s = A[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = np.sqrt(s) if i == j else s / L[j, j]
    return L


@njit(cache=True)
def solve_spd(A, b):
    """Solve A x = b for a symmetric positive definite A (Cholesky)."""
    return cholesky_solve(cholesky(A), b)


@njit(cache=True)
def cholesky_solve(L, b):
    """Solve L L^T x = b, L from :func:`cholesky`."""
    n = b.shape[0]
    y = np.zeros(n)
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * y[k]
        y[i] = s / L[i, i]
    x = np.zeros(n)
    for i in range(n - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, n):
            s -= L[k, i] * x[k]
        x[i] = s / L[i, i]
    return x


@njit(cache=True)
def wrench_from_torques(J, tau_ext, R_ee):
    """Return the external wrench at the tool point, in the EE frame [N, Nm].

    Args:
        J: 6x7 tool-point Jacobian in the base frame.
        tau_ext: external joint torques [Nm].
        R_ee: rotation of the EE frame in the base frame.
    """
    # Least-squares F with J^T F = tau_ext; the damping keeps it finite near singularities.
    A = np.zeros((6, 6))
    b = np.zeros(6)
    for r in range(6):
        for c in range(6):
            s = 1e-9 if r == c else 0.0
            for k in range(J.shape[1]):
                s += J[r, k] * J[c, k]
            A[r, c] = s
        for k in range(J.shape[1]):
            b[r] += J[r, k] * tau_ext[k]
    F = solve_spd(A, b)
    out = np.zeros(6)
    for r in range(3):
        for k in range(3):
            out[r] += R_ee[k, r] * F[k]
            out[3 + r] += R_ee[k, r] * F[3 + k]
    return out
