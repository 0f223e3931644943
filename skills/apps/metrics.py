"""What an integrator measures of a run: where the robot time goes (the phase timeline), the
tool point's path and jerk, and a success rate's confidence interval.

A :class:`RunMeter` watches a tree tick by tick. Each stretch of robot time goes to the phase
the running node was in (its ``activity``, one of :data:`PHASES`). Robot time can also pass
inside a tick: the camera's, while a node's capture waits for its frame (a frame period in
simulation; on a Franka, as long as the camera takes), and on a Franka the tick's own
computing (the vision, a move's planning), which goes to the phase of the node running after
the tick.
"""

from __future__ import annotations

import math

import numpy as np
import py_trees
from py_trees.common import Status

# What a node can be doing (SkillNode.activity), in the order a run meets them.
PHASES = (
    "move",  # free-space moves (to the views, down to the approach pose, backing off)
    "approach",  # the last stretch to the detailed view, along the insertion axis
    "settle",  # waiting for the hand to be still (for a frame, for the tare)
    "camera",  # capturing a frame and fitting it
    "servo",  # the rough locate's steps
    "tare",  # the fine insert's free-space wrench bias
    "step",  # the fine insert's steps
    "press",  # the investigative press (a baseline's push)
    "search",  # a baseline's spiral search
    "handling",  # picking and releasing (an assembly)
    "other",
)
CAMERA = "camera"
FORCE_BUDGET = 20.0  # [N] the estimated force a Franka run is timed over (the simulator: truth)


def wilson(successes: int, trials: int, z: float = 1.96) -> list[float]:
    """Return the Wilson score interval [low, high] of a success rate (95 % at z = 1.96):
    unlike the normal one it stays inside [0, 1] and is not empty at 100/100."""
    if trials <= 0:
        return [0.0, 1.0]
    p = successes / trials
    centre = (p + z * z / (2 * trials)) / (1 + z * z / trials)
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials))
    half /= 1 + z * z / trials
    return [round(max(0.0, centre - half), 4), round(min(1.0, centre + half), 4)]


def running_activity(root: py_trees.behaviour.Behaviour) -> tuple[str, str] | None:
    """Return (node name, phase) of the running leaf, or None once nothing runs."""
    for node in root.iterate():
        if node.status is Status.RUNNING and not node.children:
            phase = getattr(node, "activity", "other")
            return node.name.rpartition(".")[2], phase if phase in PHASES else "other"
    return None


class RunMeter:
    """The timeline, path and jerk of one run, fed after every tick (:meth:`tick`)."""

    def __init__(self, start: float):
        self.start = start
        self.timeline: list[list] = []  # [node, phase, t0, t1], robot time from the start
        self.over_s = 0.0  # with the force given to tick() over FORCE_BUDGET [s]
        self.longest_over_s = 0.0  # its longest stretch [s]
        self._run = 0.0
        self._open: tuple[str, str, float] | None = None
        self._captured = 0.0  # the tree's nodes' capture time seen so far [s]
        self._t: list[float] = []
        self._p: list[np.ndarray] = []

    def tick(
        self, root, before: float, time: float, position: np.ndarray, force: float | None = None
    ) -> None:
        """Record a tick that started at robot time ``before`` and ended at ``time``, the
        tool point then at ``position`` [m] (and, where no simulator times it, the estimated
        contact force then, ``force`` [N])."""
        now = running_activity(root)
        if self._open is not None:
            node, phase, t0 = self._open
            self._add(node, phase, t0, before)
        captured = sum(getattr(n, "capture_s", 0.0) for n in root.iterate())
        camera, self._captured = max(0.0, captured - self._captured), captured
        if time > before + 1e-9:  # robot time passed inside the tick
            who = now or (self._open[:2] if self._open else ("", "other"))
            split = before + min(camera, time - before)
            self._add(who[0], CAMERA, before, split)
            self._add(who[0], who[1], split, time)
        if force is not None and self._t:
            if force > FORCE_BUDGET:
                step = time - self._t[-1]
                self.over_s, self._run = self.over_s + step, self._run + step
                self.longest_over_s = max(self.longest_over_s, self._run)
            else:
                self._run = 0.0
        self._open = (now[0], now[1], time) if now else None
        self._t.append(time)
        self._p.append(np.array(position[:3], float))

    def phase(self) -> str:
        """Return the phase the running node is in now ("" once nothing runs)."""
        return self._open[1] if self._open else ""

    def finish(self, time: float) -> None:
        """Close the timeline at robot time ``time`` (the run's end)."""
        if self._open is not None:
            node, phase, t0 = self._open
            self._add(node, phase, t0, time)
            self._open = None

    def _add(self, node: str, phase: str, t0: float, t1: float) -> None:
        if t1 <= t0:
            return
        t0, t1 = t0 - self.start, t1 - self.start
        last = self.timeline[-1] if self.timeline else None
        if last and last[0] == node and last[1] == phase and abs(last[3] - t0) < 1e-6:
            last[3] = round(t1, 4)
        else:
            self.timeline.append([node, phase, round(t0, 4), round(t1, 4)])

    def phase_seconds(self) -> dict[str, float]:
        """Return the robot time of each phase [s] (those the run met), in PHASES order."""
        total = dict.fromkeys(PHASES, 0.0)
        for _node, phase, t0, t1 in self.timeline:
            total[phase] += t1 - t0
        return {k: round(v, 3) for k, v in total.items() if v > 0}

    def path_m(self) -> float:
        """Return the tool point's path length [m], tick to tick."""
        if len(self._p) < 2:
            return 0.0
        return float(np.sum(np.linalg.norm(np.diff(np.array(self._p), axis=0), axis=1)))

    def jerk(self) -> float:
        """Return the tool point's mean jerk magnitude [m/s^3]: third differences of its
        measured position at the tree's ticks (20 ms apart; longer across a capture)."""
        return mean_jerk(self._t, self._p)


def mean_jerk(times, positions) -> float:
    """Return the mean magnitude of the third time derivative of ``positions`` (n, 3) [m]
    sampled at ``times`` [s], by successive finite differences. A sample no later than the one
    before it (the robot's clock stood still: a lost connection) is left out."""
    t = np.asarray(times, float)
    p = np.asarray(positions, float)
    if len(t):
        later = np.concatenate([[True], t[1:] > np.maximum.accumulate(t)[:-1]])
        t, p = t[later], p[later]
    if len(t) < 4:
        return 0.0
    v = np.diff(p, axis=0) / np.diff(t)[:, None]
    tv = (t[1:] + t[:-1]) / 2
    a = np.diff(v, axis=0) / np.diff(tv)[:, None]
    ta = (tv[1:] + tv[:-1]) / 2
    j = np.diff(a, axis=0) / np.diff(ta)[:, None]
    return float(np.mean(np.linalg.norm(j, axis=1)))
