"""One insertion run on the MuJoCo cell: a board pose drawn from the seed, the tree, a run folder.

The run folder holds ``log.jsonl`` (a line per tick: node changes, EE pose, estimated wrench
and, for scoring only, the simulator's true wrench and depth), ``summary.json``, a plot of
force and moment over time (``wrench.png``, like the paper's Fig. 5) and the tree drawn with
each node's final status (``tree.png``).
"""

from __future__ import annotations

import datetime
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import py_trees

from skills.apps.runner import JsonLog, attempt_counts, finish_run_folder, run_tree, watched
from skills.apps.trial import start_trial
from skills.cell import Cell, require_simulation
from skills.files import new_folder
from skills.rl.qtable import choose_policy
from skills.robot.mujoco import taught_robot
from skills.sim.video import SceneVideo
from skills.teach_data import load_teach
from skills.trees import NO_VERDICT, has_verdict, load_tree, motion_phases


@dataclass(frozen=True)
class InsertionResult:
    """The robot's verdict, the simulator's truth, and the run's figures."""

    success: bool  # the tree ended in SUCCESS with its IsInserted (the robot judges it seated)
    seated_truth: bool  # the simulator's inserted depth reached the cell's success depth
    inserted_depth_mm: float
    steps: int
    presses: int
    sim_s: float
    wall_s: float
    max_contact_force_n: float
    message: str
    cycle_s: float  # robot time from the tree's first tick to its verdict
    time_over_20n_s: float  # with the true contact force over 20 N (mujoco_loop.FORCE_BUDGET)
    longest_over_20n_s: float  # its longest continuous stretch
    path_m: float  # the tool point's path length
    jerk: float  # the tool point's mean jerk [m/s^3] (skills.apps.metrics.mean_jerk)
    phases: dict  # robot time of each phase [s] (skills.apps.metrics.PHASES)
    board_offset: tuple[float, float, float]  # dx [m], dy [m], yaw [deg]
    policy: str
    run_dir: str
    fault: str = ""  # the first safety limit or fault that stopped a motion ("" if none)
    # the true contact force passed the cell's limit (safety.max_force), if only for a tick:
    # the part may be damaged, seated or not
    over_force_limit: bool = False


def run_insertion(
    cell: Cell,
    tree_path: Path,
    seed: int,
    runs_root: Path = Path("runs"),
    policy: str | None = None,
    on_change: Callable | None = None,
    moved: bool = True,
    teach_dir: Path | None = None,
    motion_only: bool = False,
    groot: int | None = None,
    on_step: Callable | None = None,
    video: bool = False,
    command: list[str] | None = None,
) -> InsertionResult:
    """Run the tree once on a fresh simulated cell; write the run folder.

    Args:
        cell: the cell.
        tree_path: the tree file (YAML or XML).
        seed: the seed of every random draw of this run (board pose, uncertainty, noise).
        runs_root: where run folders go.
        policy: ``hand-made``, a policy file, or None for the cell's default.
        on_change: called with the tree's root when a node's status changes.
        moved: draw the board pose (else the board stays at its taught pose).
        teach_dir: the teach data to use (default: the cell's own).
        motion_only: run only the tree's motion nodes (:func:`skills.trees.motion_phases`).
        groot: serve the running tree to Groot2 on this port (``--groot``).
        on_step: called with (node name, record) as each fine-insert step starts.
        video: film the cell from a scene camera (``run.webm``, in the report too).
        command: the command line that runs it again, for its report (default: the
            ``tools/run.py`` line of these arguments).

    Raises:
        SkillsError: bad tree, missing teach data or policy (the message says what to run), or
            a cell without what the simulator needs (:func:`skills.cell.require_simulation`).
    """
    require_simulation(cell)  # before the run folder is made
    teach = load_teach(cell, teach_dir)
    table = choose_policy(cell, policy)
    py_trees.blackboard.Blackboard.clear()
    root = load_tree(tree_path)
    if motion_only:
        root = motion_phases(root)
    rng = np.random.default_rng(seed)
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    run_dir = new_folder(Path(runs_root), f"{cell.name}-seed{seed}-{stamp}")
    header = {"cell": str(cell.path), "tree": str(tree_path), "seed": seed, "policy": table.made_by}
    log = JsonLog(run_dir / "log.jsonl", header)
    with taught_robot(cell, teach.robot_seed, rng, faults=True) as robot:
        offset = start_trial(robot, cell, rng, moved).board_offset

        def truth() -> dict:
            t = robot.truth()
            return {
                "wrench": t.contact_wrench_ee,
                "depth": t.inserted_depth,
                "peak_force": t.max_contact_force,
                "grasp": t.grasp_offset,
            }

        setup = {"cell": cell, "rng": rng, "teach": teach, "policy": table}
        try:
            film = SceneVideo(robot, run_dir / "run.webm") if video else None
            result = run_tree(
                root,
                robot,
                setup,
                log=log,
                on_change=on_change,
                truth=truth,
                video=film,
                **watched(run_dir, groot, on_step),
            )
        finally:
            log.close()
        final = robot.truth()
        stops = robot.stops()
    steps, presses = attempt_counts()
    judged = motion_only or has_verdict(root)
    message = result.message if judged else f"{result.message}; {NO_VERDICT}"
    outcome = InsertionResult(
        result.status == "SUCCESS" and judged,
        final.seated(cell),
        round(final.inserted_depth * 1000, 3),
        steps,
        presses,
        round(result.sim_s, 3),
        round(result.wall_s, 3),
        round(final.max_contact_force, 2),
        message,
        round(result.sim_s, 3),
        round(final.time_over_budget, 3),
        round(final.longest_over_budget, 3),
        result.path_m,
        result.jerk,
        result.phases,
        offset,
        table.made_by,
        str(run_dir),
        stops[0] if stops else "",
        final.max_contact_force > cell.safety.max_force,
    )
    again = command or _command(cell, tree_path, seed, policy, moved, teach_dir, motion_only)
    finish_run_folder(run_dir, asdict(outcome), root, cell, command=again)
    return outcome


def _command(cell, tree_path, seed, policy, moved, teach_dir, motion_only) -> list[str]:
    """The ``tools/run.py`` line that runs an insertion again."""
    line = ["tools/run.py", str(tree_path), "--cell", str(cell.path), "--seed", str(seed)]
    line += [] if moved else ["--fixed-board"]
    line += ["--policy", policy] if policy else []
    line += ["--teach", str(teach_dir)] if teach_dir else []
    return line + (["--motion-only"] if motion_only else [])
