"""Compiled rigid-body terms of a 7-joint serial arm, for the 1 kHz loop.

Pose and Jacobian of the tool point, gravity torque, mass matrix and C dq + g of the
controller's model, in one call of a few microseconds: the pinocchio model of
:mod:`skills.control.model` is the reference they are tested against, but its per-call
overhead from Python (tens of microseconds for the set the loop needs) would dominate a
tick. Every vector is in the base frame; joints turn about their own z axis.

Small fixed-size loops instead of ``@``: numba's matrix product needs a BLAS this package
does not depend on, and for 3x3 blocks the loops are faster anyway.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin
from numba import njit

N_JOINTS = 7


class Chain(NamedTuple):
    """The model's constants: joint placements, link inertias, tool point, gravity (SI)."""

    R_parent: np.ndarray  # (7, 3, 3) joint frame in the parent joint frame, at q = 0
    p_parent: np.ndarray  # (7, 3)
    mass: np.ndarray  # (7,) [kg], everything rigidly on each joint (hand and payload on 7)
    com: np.ndarray  # (7, 3) centre of mass in the joint frame [m]
    inertia: np.ndarray  # (7, 3, 3) about the centre of mass, joint frame [kg m^2]
    R_tool: np.ndarray  # (3, 3) tool point in the last joint frame
    p_tool: np.ndarray  # (3,)
    gravity: np.ndarray  # (3,) [m/s^2]


class Terms(NamedTuple):
    """Output and work buffers of :func:`chain_terms`, filled in place."""

    T: np.ndarray  # (4, 4) tool point in base
    J: np.ndarray  # (6, 7) tool-point Jacobian, base frame, linear rows first
    g: np.ndarray  # (7,) gravity torque [Nm]
    M: np.ndarray  # (7, 7) mass matrix [kg m^2]
    nle: np.ndarray  # (7,) C(q, dq) dq + g(q) [Nm]
    R_w: np.ndarray  # (7, 3, 3) joint frames in base
    p_w: np.ndarray  # (7, 3) joint origins in base
    c_w: np.ndarray  # (7, 3) centres of mass in base
    I_w: np.ndarray  # (7, 3, 3) inertias about the centres of mass, base axes
    work: np.ndarray  # (2, 3, 3) scratch
    forces: np.ndarray  # (7, 6) link forces and moments of the Newton-Euler pass


def chain_from_pinocchio(model: pin.Model, tool_frame: int) -> Chain:
    """Return the constants of a 7-revolute-joint pinocchio model and one of its frames."""
    if model.nq != N_JOINTS:
        raise ValueError(f"expected a {N_JOINTS}-joint arm, got nq = {model.nq}")
    joints = range(1, N_JOINTS + 1)
    frame = model.frames[tool_frame]
    if frame.parentJoint != N_JOINTS:
        raise ValueError("the tool frame must be on the last joint")
    return Chain(
        np.array([model.jointPlacements[i].rotation for i in joints]),
        np.array([model.jointPlacements[i].translation for i in joints]),
        np.array([model.inertias[i].mass for i in joints]),
        np.array([model.inertias[i].lever for i in joints]),
        np.array([model.inertias[i].inertia for i in joints]),
        np.array(frame.placement.rotation),
        np.array(frame.placement.translation),
        np.array(model.gravity.linear),
    )


def new_terms() -> Terms:
    """Return zeroed buffers."""
    n = N_JOINTS
    return Terms(
        np.eye(4),
        np.zeros((6, n)),
        np.zeros(n),
        np.zeros((n, n)),
        np.zeros(n),
        np.zeros((n, 3, 3)),
        np.zeros((n, 3)),
        np.zeros((n, 3)),
        np.zeros((n, 3, 3)),
        np.zeros((2, 3, 3)),
        np.zeros((n, 6)),
    )


@njit(cache=True, inline="always")
def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@njit(cache=True, inline="always")
def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(cache=True, inline="always")
def _sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


@njit(cache=True, inline="always")
def _add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


@njit(cache=True, inline="always")
def _scale(s, a):
    return (s * a[0], s * a[1], s * a[2])


@njit(cache=True, inline="always")
def _mv(A, x):
    return (
        A[0, 0] * x[0] + A[0, 1] * x[1] + A[0, 2] * x[2],
        A[1, 0] * x[0] + A[1, 1] * x[1] + A[1, 2] * x[2],
        A[2, 0] * x[0] + A[2, 1] * x[1] + A[2, 2] * x[2],
    )


@njit(cache=True, inline="always")
def _mm(A, B, out, transpose_b):
    for r in range(3):
        for c in range(3):
            if transpose_b:
                out[r, c] = A[r, 0] * B[c, 0] + A[r, 1] * B[c, 1] + A[r, 2] * B[c, 2]
            else:
                out[r, c] = A[r, 0] * B[0, c] + A[r, 1] * B[1, c] + A[r, 2] * B[2, c]


@njit(cache=True, inline="always")
def _axis(R):
    return (R[0, 2], R[1, 2], R[2, 2])


@njit(cache=True)
def _frames(chain, q, out):
    """Joint frames, centres of mass and base-axes inertias at ``q`` (written in place)."""
    R_w, p_w, c_w, I_w, Rp, tmp = out.R_w, out.p_w, out.c_w, out.I_w, out.work[0], out.work[1]
    for i in range(N_JOINTS):
        if i == 0:
            Rp[:, :] = chain.R_parent[0]
            p_w[0] = chain.p_parent[0]
        else:
            _mm(R_w[i - 1], chain.R_parent[i], Rp, False)
            p_w[i] = _add(p_w[i - 1], _mv(R_w[i - 1], chain.p_parent[i]))
        cq, sq = np.cos(q[i]), np.sin(q[i])
        R = R_w[i]
        for r in range(3):
            R[r, 0] = Rp[r, 0] * cq + Rp[r, 1] * sq
            R[r, 1] = -Rp[r, 0] * sq + Rp[r, 1] * cq
            R[r, 2] = Rp[r, 2]
        c_w[i] = _add(p_w[i], _mv(R, chain.com[i]))
        _mm(R, chain.inertia[i], tmp, False)
        _mm(tmp, R, I_w[i], True)


@njit(cache=True)
def _rnea_velocity_terms(chain, dq, out):
    """C dq + g by recursive Newton-Euler with zero joint acceleration."""
    n = N_JOINTS
    R_w, p_w, c_w, I_w = out.R_w, out.p_w, out.c_w, out.I_w
    forces = out.forces
    w = (0.0, 0.0, 0.0)
    wd = (0.0, 0.0, 0.0)
    g = chain.gravity
    a_o = (-g[0], -g[1], -g[2])  # the base accelerating upwards stands in for gravity
    p_prev = (0.0, 0.0, 0.0)
    for i in range(n):
        z = _axis(R_w[i])
        r = _sub(p_w[i], p_prev)
        a_o = _add(a_o, _add(_cross(wd, r), _cross(w, _cross(w, r))))
        spin = _scale(dq[i], z)
        wd = _add(wd, _cross(w, spin))
        w = _add(w, spin)
        rc = _sub(c_w[i], p_w[i])
        a_c = _add(a_o, _add(_cross(wd, rc), _cross(w, _cross(w, rc))))
        Iw = _mv(I_w[i], w)
        N = _add(_mv(I_w[i], wd), _cross(w, Iw))
        m = chain.mass[i]
        forces[i, 0], forces[i, 1], forces[i, 2] = m * a_c[0], m * a_c[1], m * a_c[2]
        forces[i, 3], forces[i, 4], forces[i, 5] = N
        p_prev = (p_w[i, 0], p_w[i, 1], p_w[i, 2])
    f = (0.0, 0.0, 0.0)
    moment = (0.0, 0.0, 0.0)
    for i in range(n - 1, -1, -1):
        Fi = (forces[i, 0], forces[i, 1], forces[i, 2])
        Ni = (forces[i, 3], forces[i, 4], forces[i, 5])
        lever = _sub(p_w[i + 1], p_w[i]) if i < n - 1 else (0.0, 0.0, 0.0)
        moment = _add(_add(Ni, _cross(_sub(c_w[i], p_w[i]), Fi)), _add(moment, _cross(lever, f)))
        f = _add(Fi, f)
        out.nle[i] = _dot(_axis(R_w[i]), moment)


@njit(cache=True)
def chain_pose(chain, q, out):
    """Fill ``out.T`` and ``out.J`` (and the joint frames) with the tool point's pose and
    Jacobian at joint angles ``q``: the kinematics alone.

    Args:
        chain: the model (:class:`Chain`).
        q: joint angles [rad].
        out: buffers from :func:`new_terms`.
    """
    n = N_JOINTS
    _frames(chain, q, out)
    R_w, p_w = out.R_w, out.p_w
    R_t = out.T[:3, :3]
    _mm(R_w[n - 1], chain.R_tool, R_t, False)
    p_t = _add(p_w[n - 1], _mv(R_w[n - 1], chain.p_tool))
    out.T[0, 3], out.T[1, 3], out.T[2, 3] = p_t
    J = out.J
    for i in range(n):
        z = _axis(R_w[i])
        J[0, i], J[1, i], J[2, i] = _cross(z, _sub(p_t, p_w[i]))
        J[3, i], J[4, i], J[5, i] = z


@njit(cache=True)
def chain_terms(chain, q, dq, out):
    """Fill ``out`` (:class:`Terms`) with the model's terms at joint angles and speeds.

    Args:
        chain: the model (:class:`Chain`).
        q: joint angles [rad].
        dq: joint speeds [rad/s].
        out: buffers from :func:`new_terms`.
    """
    n = N_JOINTS
    chain_pose(chain, q, out)
    R_w, p_w, c_w, I_w = out.R_w, out.p_w, out.c_w, out.I_w
    M, g = out.M, out.g
    M[:, :] = 0.0
    g[:] = 0.0
    jv = np.empty((n, 3))
    for k in range(n):
        m = chain.mass[k]
        for i in range(k + 1):
            jv[i] = _cross(_axis(R_w[i]), _sub(c_w[k], p_w[i]))
            g[i] -= m * _dot(chain.gravity, jv[i])
        for i in range(k + 1):
            Iz = _mv(I_w[k], _axis(R_w[i]))
            for j in range(i + 1):
                val = m * _dot(jv[i], jv[j]) + _dot(_axis(R_w[j]), Iz)
                M[i, j] += val
                if i != j:
                    M[j, i] += val
    _rnea_velocity_terms(chain, dq, out)
