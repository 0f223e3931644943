"""A tree on a real Franka (or franky-sim): the same tree file and cell, the Franka backend.

The run folder holds the same ``log.jsonl``, ``tree.png`` and ``wrench.png`` as a simulated
run (no simulator truth: there is none), and ``summary.json`` with the loop's timing.
"""

from __future__ import annotations

import contextlib
import datetime
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import py_trees

from skills.apps.runner import JsonLog, finish_run_folder, run_tree, watched
from skills.cell import Cell
from skills.files import new_folder
from skills.rl.qtable import choose_policy
from skills.robot.franka import FrankaRobot
from skills.teach_data import load_teach
from skills.trees import NO_VERDICT, has_verdict, load_tree, motion_phases


@dataclass(frozen=True)
class HardwareResult:
    """How the tree ended on the arm, and how the control loop kept time."""

    success: bool
    status: str
    message: str
    robot_s: float
    wall_s: float
    final_xyz: tuple[float, float, float]  # [m] tool point, base frame
    ticks: int
    late_ticks: int
    client_us_median: float
    client_us_p99: float
    priority: str
    run_dir: str
    fault: str = ""  # the first safety limit or fault that stopped a motion ("" if none)
    cycle_s: float = 0.0  # robot time from the tree's first tick to its verdict
    # with the estimated contact force over 20 N (no simulator here: the estimate, at the ticks)
    time_over_20n_s: float = 0.0
    longest_over_20n_s: float = 0.0
    path_m: float = 0.0  # the tool point's path length
    jerk: float = 0.0  # the tool point's mean jerk [m/s^3] (skills.apps.metrics.mean_jerk)
    phases: dict | None = None  # robot time of each phase [s] (skills.apps.metrics.PHASES)


def open_camera(cell: Cell, camera: str, calibration_target: bool = False):
    """Return the named camera: ``realsense`` (on the wrist), ``scene`` (the simulated cell
    rendered from the arm's pose, for franky-sim; ``calibration_target``: with the cell's
    ChArUco target) or ``none`` (None)."""
    if camera == "realsense":
        from skills.robot.realsense import RealSenseCamera  # needs the realsense extra

        return RealSenseCamera(cell)
    if camera == "scene":
        # renders the MuJoCo cell: a run on a real arm with a real camera never imports MuJoCo
        from skills.robot.scene_camera import SceneCamera

        return SceneCamera(cell, calibration_target=calibration_target)
    return None


@contextlib.contextmanager
def franka_with_camera(cell: Cell, host: str, camera: str, calibration_target: bool = False):
    """Open the camera, then the Franka with it; close both on leaving, or if either fails."""
    eye = open_camera(cell, camera, calibration_target)
    try:
        robot = FrankaRobot(cell, host, camera=eye)
    except BaseException:
        if eye is not None:
            eye.close()
        raise
    with robot:
        yield robot


def run_on_franka(
    cell: Cell,
    tree_path: Path,
    host: str,
    runs_root: Path = Path("runs"),
    policy: str | None = None,
    motion_only: bool = False,
    camera: str = "none",
    on_change: Callable | None = None,
    teach_dir: Path | None = None,
    groot: int | None = None,
    on_step: Callable | None = None,
    command: list[str] | None = None,
) -> HardwareResult:
    """Run the tree once on the Franka at ``host``; write the run folder.

    Args:
        camera: ``realsense`` for a RealSense on the wrist, ``scene`` for the simulated cell
            rendered from the arm's pose (franky-sim), ``none`` for no camera (then only trees
            without vision nodes, or ``motion_only``, can run).
        motion_only: run only the tree's motion nodes.
        teach_dir: the teach data to use (default: the cell's own).
        groot: serve the running tree to Groot2 on this port (``--groot``).
        on_step: called with (node name, record) as each fine-insert step starts.
        command: the command line that runs it again, for its report (default: the
            ``tools/run.py`` line of these arguments).

    Raises:
        SkillsError: bad tree, missing teach data or policy, no robot or camera at the address.
    """
    teach = load_teach(cell, teach_dir)
    table = None if motion_only else choose_policy(cell, policy)
    py_trees.blackboard.Blackboard.clear()
    root = load_tree(tree_path)
    if motion_only:
        root = motion_phases(root)
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    run_dir = new_folder(Path(runs_root), f"{cell.name}-franka-{stamp}")
    header = {"cell": str(cell.path), "tree": str(tree_path), "robot": f"franka {host}"}
    log = JsonLog(run_dir / "log.jsonl", header)
    try:
        with franka_with_camera(cell, host, camera) as robot:
            setup = {"cell": cell, "rng": np.random.default_rng(0), "teach": teach}
            if table is not None:
                setup["policy"] = table
            result = run_tree(
                root,
                robot,
                setup,
                log=log,
                on_change=on_change,
                **watched(run_dir, groot, on_step),
            )
            timing = robot.timing()
            final = robot.state().pose_ee_in_base[:3, 3]
            priority = robot.priority
            stops = robot.stops()
    finally:
        log.close()
    judged = motion_only or has_verdict(root)
    outcome = HardwareResult(
        result.status == "SUCCESS" and judged,
        result.status,
        result.message if judged else f"{result.message}; {NO_VERDICT}",
        round(result.sim_s, 3),
        round(result.wall_s, 3),
        tuple(round(float(v), 5) for v in final),
        timing["ticks"],
        timing["late"],
        round(timing["client_us_median"], 1),
        round(timing["client_us_p99"], 1),
        priority,
        str(run_dir),
        stops[0] if stops else "",
        round(result.sim_s, 3),
        result.over_20n_estimated_s,
        result.longest_over_20n_estimated_s,
        result.path_m,
        result.jerk,
        result.phases,
    )
    again = command or ["tools/run.py", str(tree_path), "--cell", str(cell.path), "--robot",
                        "franka", "--host", host, "--camera", camera]  # fmt: skip
    if command is None:
        again += ["--policy", policy] if policy else []
        again += ["--teach", str(teach_dir)] if teach_dir else []
        again += ["--motion-only"] if motion_only else []
    finish_run_folder(run_dir, asdict(outcome), root, cell, command=again)
    return outcome
