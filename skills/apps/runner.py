"""Running a skill tree on a robot: the clock (docs/architecture.md), a log, and the result.

The tree is ticked every ``period`` of robot time; between ticks the robot advances by that
period (the MuJoCo backend simulates it, the Franka backend waits for it). Every tick appends
one JSON line to the run log (flushed, so the log is readable up to a crash).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import py_trees
from py_trees.common import Status

from skills.apps.metrics import RunMeter
from skills.apps.plots import plot_tree, plot_wrench
from skills.files import write_json_atomic
from skills.versions import versions

# The run log's format, named on its first line (docs/runs.md describes every record); the
# version goes up when a record changes meaning or loses a field.
LOG_FORMAT = "skills run log"
LOG_VERSION = 2
TREE_PERIOD = 0.02  # [s] a tree is ticked every 20 ms of robot time (50 Hz)
MAX_SIM_S = 300.0  # [s] a safety cap on one run


@dataclass(frozen=True)
class RunResult:
    """How a tree run ended."""

    status: str  # SUCCESS or FAILURE (or TIMEOUT if the cap stopped it)
    message: str  # the failing node and its feedback, or the last success
    ticks: int
    sim_s: float
    wall_s: float
    timeline: tuple = ()  # [node, phase, t0, t1] of robot time from the start (RunMeter)
    phases: dict | None = None  # robot time of each phase [s]
    path_m: float = 0.0  # the tool point's path
    jerk: float = 0.0  # the tool point's mean jerk [m/s^3] (skills.apps.metrics.mean_jerk)
    over_20n_estimated_s: float = 0.0  # with the estimated force over 20 N, at the ticks
    longest_over_20n_estimated_s: float = 0.0  # its longest stretch


def statuses(root: py_trees.behaviour.Behaviour) -> dict[str, str]:
    """Return {node name: status} of every node."""
    return {node.name: node.status.value for node in root.iterate()}


def failure_message(root: py_trees.behaviour.Behaviour) -> str:
    """Return the deepest failing node and its feedback (the reason a person can act on)."""
    failing = [n for n in root.iterate() if n.status is Status.FAILURE and n.feedback_message]
    leaves = [n for n in failing if not n.children]
    node = (leaves or failing or [root])[-1]
    return f"{node.name.rpartition('.')[2]}: {node.feedback_message}"


class JsonLog:
    """One JSON object per line, flushed at once; the first line is ``{"header": ...}``: what
    made the run (``header``, e.g. cell, tree and seed) and the versions it ran on."""

    def __init__(self, path: Path, header: dict | None = None):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        # "x": a log is never opened twice, so no run can truncate another's
        self._f = open(self.path, "x", buffering=1)  # noqa: SIM115 (open for the whole run)
        schema = {"format": LOG_FORMAT, "version": LOG_VERSION}
        self.write({"header": {"schema": schema, **(header or {}), "versions": versions()}})

    def write(self, record: dict) -> None:
        """Append a record."""
        self._f.write(json.dumps(record, default=_jsonable) + "\n")

    def close(self) -> None:
        """Close the file."""
        self._f.close()


def _jsonable(value):
    if isinstance(value, np.ndarray):
        return np.round(value, 6).tolist()
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    return str(value)


def watched(run_dir: Path, groot: int | None, on_step=None) -> dict:
    """:func:`run_tree`'s arguments for a run with a folder: Groot2's replay log, each step's
    frame, the live monitor (``groot``, a port or None) and the steps' lines."""
    run_dir = Path(run_dir)
    return {
        "replay": run_dir / "tree.btlog",
        "views": run_dir / "steps",
        "groot": groot,
        "on_step": on_step,
    }


def finish_run_folder(
    run_dir: Path, summary: dict, root, cell, wrench: bool = True, command: list | None = None
) -> None:
    """Write a run folder's ``summary.json`` (with the versions) and its two pictures: force
    and moment over time (``wrench.png``; ``wrench`` False: the caller plots its own), the
    tree with each node's final status (``tree.png``); with the ``command`` that runs it
    again, its page (``report.html``, :mod:`skills.apps.report`)."""
    summary = {**summary, "versions": versions()}
    write_json_atomic(Path(run_dir) / "summary.json", summary)
    if wrench:
        plot_wrench(Path(run_dir) / "log.jsonl", Path(run_dir) / "wrench.png", cell)
    plot_tree(root, Path(run_dir) / "tree.png")
    if command is not None:
        from skills.apps.report import run_report

        run_report(Path(run_dir), summary, command)


def attempt_counts() -> tuple[int, int]:
    """Return (steps, presses) the insert tree's fine-insert attempts wrote to the blackboard."""
    bb = py_trees.blackboard.Blackboard
    steps = sum(int(bb.get(k)) for k in ("/steps", "/steps2") if bb.exists(k))
    presses = sum(int(bb.get(k)) for k in ("/presses", "/presses2") if bb.exists(k))
    return steps, presses


def tick_until_done(
    root: py_trees.behaviour.Behaviour,
    robot,
    setup: dict,
    cap: float,
    period: float = TREE_PERIOD,
    meter: RunMeter | None = None,
) -> tuple[Status, float]:
    """Set up and tick a tree (no log, no display) until it ends or ``cap`` seconds of robot
    time pass, when the robot holds and the tree is stopped; return (status, robot time [s]).
    A ``meter`` (started at the robot's time now) is fed every tick."""
    tree = py_trees.trees.BehaviourTree(root)
    tree.setup(timeout=py_trees.common.Duration.INFINITE, robot=robot, **setup)
    start = robot.state().time
    while robot.state().time - start < cap:
        before = robot.state().time
        tree.tick()
        if meter is not None:
            state = robot.state()
            meter.tick(root, before, state.time, state.pose_ee_in_base[:3, 3])
        if root.status in (Status.SUCCESS, Status.FAILURE):
            break
        robot.advance(period)
    else:
        robot.hold()
        tree.interrupt()
        root.feedback_message = f"safety cap: {cap:.0f} s of robot time"
    if meter is not None:
        meter.finish(robot.state().time)
    return root.status, robot.state().time - start


def run_tree(
    root: py_trees.behaviour.Behaviour,
    robot,
    setup: dict,
    period: float = TREE_PERIOD,
    max_sim_s: float = MAX_SIM_S,
    log: JsonLog | None = None,
    on_change: Callable[[py_trees.behaviour.Behaviour], None] | None = None,
    truth: Callable[[], dict] | None = None,
    on_tick: Callable[[], None] | None = None,
    replay: Path | None = None,
    groot: int | None = None,
    on_step: Callable[[str, dict], None] | None = None,
    views: Path | None = None,
    video=None,
) -> RunResult:
    """Tick ``root`` until it ends, advancing ``robot`` by ``period`` between ticks.

    Args:
        root: the tree.
        robot: the backend (it is also passed to the nodes).
        setup: the runtime objects for ``tree.setup`` (cell, rng, teach, policy, ...).
        period: robot time between ticks [s].
        max_sim_s: stop (holding) after this much robot time [s].
        log: where to write a line per tick.
        on_change: called with the root whenever a node's status changes.
        truth: simulator ground truth for the log (scoring only; never given to the nodes).
        on_tick: called after every tick, log or not (a simulated run's scoring).
        replay: write Groot2's replay log of the run here (``tree.btlog``,
            :class:`skills.apps.groot.ReplayLog`).
        groot: serve the running tree to Groot2 on this port
            (:class:`skills.apps.groot.Groot2Publisher`).
        on_step: called with (node name, record) for each fine-insert step as it starts
            (``step_records`` of a node; the log gets a ``{"step": ...}`` line too).
        views: write each fine-insert step's camera frame, its fitted features drawn, here
            (``<node>-<step>.jpg``, for the run's report).
        video: what films the run, fed the robot time after every tick (``tick(t)``) and
            closed at the end (:class:`skills.sim.video.SceneVideo`).
    """
    watchers = None
    try:
        watchers = _Watchers(root, robot.state().time, replay, groot, on_step, views, video)
        tree = py_trees.trees.BehaviourTree(root)
        tree.setup(timeout=py_trees.common.Duration.INFINITE, robot=robot, **setup)
        return _ticks(
            tree, root, robot, period, max_sim_s, log, on_change, truth, on_tick, watchers
        )
    finally:
        if watchers is not None:
            watchers.close()
        elif video is not None:  # the watchers never started: the film is still the caller's
            video.close()


class _Watchers:
    """What follows a run from outside, tick by tick: Groot2's replay log and live monitor."""

    def __init__(self, root, t0, replay, groot, on_step=None, views=None, video=None):
        from skills.apps.groot import Groot2Publisher, ReplayLog

        self.on_step, self.views, self.video = on_step, views, video
        self.stepping = [n for n in root.iterate() if hasattr(n, "step_records")]
        for node in self.stepping:
            node.keep_views = views is not None
        if views is not None:
            Path(views).mkdir(parents=True, exist_ok=True)
        self.seen: dict[int, tuple[list, int]] = {}  # node -> (its list, records passed on)
        tree_id = root.name.rpartition(".")[2]
        self.replay = ReplayLog(replay, root, t0, tree_id) if replay is not None else None
        try:
            self.live = Groot2Publisher(root, groot, tree_id) if groot is not None else None
        except BaseException:
            self.close()
            raise

    def new_steps(self) -> list[tuple[str, dict]]:
        """Return the fine-insert steps begun since the last call: (node name, record)."""
        out = []
        for node in self.stepping:
            records = node.step_records
            which, done = self.seen.get(id(node), (records, 0))
            if which is not records:  # the node started again (a retry): a new list
                done = 0
            name = node.name.rpartition(".")[2]
            out += [(name, r) for r in records[done:]]
            if self.views is not None:
                for record, view in zip(records[done:], node.step_views[done:], strict=False):
                    if view is not None:
                        _write_view(self.views, view_name(name, record), *view)
            self.seen[id(node)] = (records, len(records))
        return out

    def tick(self, t: float) -> None:
        if self.video is not None:
            self.video.tick(t)
        if self.replay is not None:
            self.replay.update(t)
        if self.live is not None:
            self.live.update()

    def close(self) -> None:
        for watcher in (self.replay, getattr(self, "live", None), self.video):
            if watcher is not None:
                watcher.close()


VIEW_WIDTH = 320  # [px] a step's frame in the report (half a 640 px camera frame)


def view_name(node: str, record: dict) -> str:
    """The file a fine-insert step's frame is written to: ``<node>-<attempt>-<step>.jpg``."""
    name = "".join(c if c.isalnum() else "-" for c in node)
    return f"{name}-{record.get('attempt', 1)}-{record['step']:03d}.jpg"


def _write_view(folder: Path, file: str, rgb: np.ndarray, pixels: np.ndarray) -> None:
    """Write a step's frame with its fitted (inlier) features circled, as a small JPEG."""
    import cv2

    from skills.vision.draw import LINE_RGB

    image = np.ascontiguousarray(rgb[..., ::-1])  # BGR, for OpenCV
    for u, v in np.rint(np.asarray(pixels, float).reshape(-1, 2)).astype(int):
        cv2.circle(image, (int(u), int(v)), 4, LINE_RGB[::-1], 1, cv2.LINE_AA)
    scale = VIEW_WIDTH / image.shape[1]
    small = cv2.resize(image, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    cv2.imwrite(str(Path(folder) / file), small, [cv2.IMWRITE_JPEG_QUALITY, 80])


def _ticks(tree, root, robot, period, max_sim_s, log, on_change, truth, on_tick, watchers):
    """run_tree's loop: tick, log and watch until the tree ends or the cap."""
    wall = time.perf_counter()
    start = robot.state().time
    meter = RunMeter(start)
    last: dict[str, str] = {}
    ticks = 0
    status = "TIMEOUT"
    while robot.state().time - start < max_sim_s:
        before = robot.state().time
        tree.tick()
        ticks += 1
        state = robot.state()
        estimate = float(np.linalg.norm(state.wrench_ee[:3]))
        meter.tick(root, before, state.time, state.pose_ee_in_base[:3, 3], estimate)
        if on_tick is not None:
            on_tick()
        watchers.tick(state.time)
        for name, record in watchers.new_steps():
            if log is not None:
                log.write({"t": round(state.time, 4), "step": {"node": name, **record}})
            if watchers.on_step is not None:
                watchers.on_step(name, record)
        now = statuses(root)
        changed = {k: v for k, v in now.items() if last.get(k) != v}
        if changed and on_change is not None:
            on_change(root)
        if log is not None:
            record = {
                "t": round(state.time, 4),
                "tick": ticks,
                "phase": meter.phase(),
                "changed": changed,
                "feedback": {
                    n.name.rpartition(".")[2]: n.feedback_message
                    for n in root.iterate()
                    if n.status is Status.RUNNING and not n.children
                },
                "pose": state.pose_ee_in_base[:3, 3],
                "wrench": state.wrench_ee,
                "motion": robot.motion().kind + ":" + robot.motion().status.value,
            }
            if truth is not None:
                record["truth"] = truth()
            log.write(record)
        last = now
        if root.status in (Status.SUCCESS, Status.FAILURE):
            status = root.status.value
            break
        robot.advance(period)
    else:
        robot.hold()
        tree.interrupt()
        root.feedback_message = f"safety cap: {max_sim_s:.0f} s of robot time"
    message = (
        failure_message(root)
        if status != "SUCCESS"
        else f"{root.name}: {root.feedback_message or 'done'}"
    )
    if status == "TIMEOUT":
        message = f"stopped after {max_sim_s:.0f} s of robot time; {failure_message(root)}"
    meter.finish(robot.state().time)
    phases = meter.phase_seconds()
    if log is not None:  # the timeline; the last line says how the run ended, and why
        log.write(
            {
                "t": round(robot.state().time, 4),
                "start": round(start, 4),
                "timeline": meter.timeline,
                "phases": phases,
            }
        )
        log.write({"t": round(robot.state().time, 4), "result": status, "message": message})
    tree.shutdown()
    return RunResult(
        status,
        message,
        ticks,
        robot.state().time - start,
        time.perf_counter() - wall,
        tuple(meter.timeline),
        phases,
        round(meter.path_m(), 4),
        round(meter.jerk(), 3),
        round(meter.over_s, 3),
        round(meter.longest_over_s, 3),
    )
