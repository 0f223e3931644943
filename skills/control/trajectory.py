"""Jerk-limited Cartesian trajectories (ruckig) from the current set-point to a goal pose.

Translation is three synchronised degrees of freedom; rotation is one more, the angle about
the fixed axis of R_start^T R_goal. The trajectory is computed once; the 1 kHz loops sample
its jerk profiles with the compiled :func:`sample` (ruckig's own ``at_time`` is the reference).
"""

from __future__ import annotations

import numpy as np
from numba import njit
from ruckig import InputParameter, Result, Ruckig, Trajectory

from skills.transforms import rotvec


class CartesianTrajectory:
    """A time-optimal, jerk-limited straight-line move from ``T_start`` to ``T_goal``.

    Args:
        T_start: 4x4 start pose (base frame).
        T_goal: 4x4 goal pose.
        max_velocity, max_acceleration, max_jerk: (translation, rotation) limits [m, rad, s].
    """

    def __init__(self, T_start, T_goal, max_velocity, max_acceleration, max_jerk):
        self.T_start = np.array(T_start, float)
        self.T_goal = np.array(T_goal, float)
        w = rotvec(self.T_start[:3, :3].T @ self.T_goal[:3, :3])
        self.angle = float(np.linalg.norm(w))
        self.axis = w / self.angle if self.angle > 1e-12 else np.array([0.0, 0.0, 1.0])
        inp = InputParameter(4)
        inp.current_position = [*self.T_start[:3, 3], 0.0]
        inp.target_position = [*self.T_goal[:3, 3], self.angle]
        inp.current_velocity = inp.current_acceleration = [0.0] * 4
        inp.target_velocity = inp.target_acceleration = [0.0] * 4
        lin_v, ang_v = max_velocity
        lin_a, ang_a = max_acceleration
        lin_j, ang_j = max_jerk
        inp.max_velocity = [lin_v] * 3 + [ang_v]
        inp.max_acceleration = [lin_a] * 3 + [ang_a]
        inp.max_jerk = [lin_j] * 3 + [ang_j]
        self._trajectory = Trajectory(4)
        result = Ruckig(4).calculate(inp, self._trajectory)
        if result not in (Result.Working, Result.Finished):
            raise ValueError(f"ruckig could not plan the move: {result}")
        self.duration = float(self._trajectory.duration)
        self.profiles = self._profile_table()

    def _profile_table(self) -> np.ndarray:
        """Return (4 DoF, 7 phases, [t, j, a0, v0, p0]) plus a final row of (_, _, a, v, p)."""
        table = np.zeros((4, 8, 5))
        for dof, profile in enumerate(self._trajectory.profiles[0]):
            if profile.brake.duration > 0:
                raise ValueError("a move must start at rest (no braking phase)")
            table[dof, :7, 0] = profile.t
            table[dof, :7, 1] = profile.j
            table[dof, :, 2] = profile.a
            table[dof, :, 3] = profile.v
            table[dof, :, 4] = profile.p
        return table


@njit(cache=True)
def sample(profiles, t, pos, vel):
    """Fill ``pos`` and ``vel`` (4 each) with the trajectory's state at ``t`` [s] from its
    start.

    Args:
        profiles: :attr:`CartesianTrajectory.profiles` (or a joint-space move's): its first
            ``len(pos)`` rows are sampled.
        t: time since the start [s]; past the end, the goal at rest.
        pos, vel: outputs, (x, y, z [m], angle [rad]) (or the joints' angles [rad]) and
            their rates.
    """
    for dof in range(pos.shape[0]):
        phases = profiles[dof]
        tau = max(t, 0.0)
        done = True
        for k in range(7):
            if tau < phases[k, 0]:
                j, a, v, p = phases[k, 1], phases[k, 2], phases[k, 3], phases[k, 4]
                pos[dof] = p + tau * (v + tau * (a / 2.0 + tau * j / 6.0))
                vel[dof] = v + tau * (a + tau * j / 2.0)
                done = False
                break
            tau -= phases[k, 0]
        if done:
            pos[dof] = phases[7, 4]
            vel[dof] = phases[7, 3]
