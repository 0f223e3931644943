"""An assembly in simulation: teaching its slots and pockets, and one run of a tree over it.

Teach data lives in ``<cells>/teach/<assembly>/``: a folder per slot (the single-part teach
data: both views and the seat, taught with the part in the hand and the slots before it
filled, as the run will see the board) and ``tray.json`` (the EE pose grasping each pocket's
part). A run (:func:`run_assembly`) writes one log and one wrench plot per slot, the tree
picture and a summary with a result per part.
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime
import json
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import py_trees

from skills.apps.runner import MAX_SIM_S, JsonLog, finish_run_folder, run_tree
from skills.apps.trial import draw_board_pose
from skills.assembly import Assembly
from skills.errors import ConfigError, SkillsError
from skills.files import new_folder, write_json_atomic
from skills.nodes.poses import TaughtPoses, taught_pose
from skills.nodes.slots import Slots
from skills.rl.qtable import choose_policy
from skills.robot.interface import MotionStatus
from skills.robot.mujoco_assembly import AssemblyRobot, assembly_robot
from skills.teach_data import load_teach, now
from skills.transforms import pose_matrix
from skills.trees import load_tree

TRAY_FORMAT = "skills.tray"
TEACH_COMMAND = ".venv/bin/python tools/teach.py --cell {path}"


def teach_root(assembly: Assembly) -> Path:
    """Where an assembly's teach data lives."""
    return assembly.directory / "teach" / assembly.name


def _run_robot(robot, cap: float, done) -> None:
    t0 = robot.state().time
    while robot.state().time - t0 < cap:
        robot.advance(0.02)
        if done():
            return
    raise SkillsError(f"teaching: a move did not end within {cap:.0f} s of robot time")


def pick_by_hand(robot: AssemblyRobot, assembly: Assembly, slot: str) -> None:
    """Pick ``slot``'s part at its nominal pick pose, as the teach tree's hand would."""
    from skills.nodes.slots import approach

    grip = assembly.spec.gripper
    T_pick = assembly.pick_pose(slot)
    above = T_pick @ pose_matrix((0, 0, -approach(assembly, slot)))
    moving = lambda: robot.motion().status is not MotionStatus.RUNNING  # noqa: E731
    robot.release(grip.open_width, grip.speed)
    robot.move_to(above, 0.1)
    _run_robot(robot, 20, moving)
    robot.move_to(T_pick, 0.02)
    _run_robot(robot, 20, moving)
    thickness = assembly.cells[slot].part.thickness
    robot.grasp(thickness, grip.speed, grip.force, thickness / 2)
    _run_robot(robot, 5, lambda: robot.gripper().status is not MotionStatus.RUNNING)
    if not robot.gripper().holding:
        raise SkillsError(f"teaching {slot}: the part was not picked: {robot.gripper().reason}")
    robot.move_to(above, 0.05)
    _run_robot(robot, 20, moving)


def teach_assembly_in_simulation(
    assembly: Assembly, seed: int, folder: Path | None, force: bool
) -> tuple[Path, str]:
    """Teach every slot and pocket of ``assembly`` on simulated robot ``seed``, board at its
    nominal pose; return (folder, summary).

    Raises:
        ConfigError: teach data exists and ``force`` is false.
        SkillsError: a view could not be derived, reached or captured.
    """
    from skills.apps.guided_teach import capture
    from skills.apps.teach import save_taught
    from skills.teach_views import derive_views

    root = Path(folder) if folder is not None else teach_root(assembly)
    if (root / "tray.json").exists() and not force:
        raise ConfigError(f"{root}: teach data exists; pass --force to replace it")
    lines = []
    with assembly_robot(assembly, seed) as robot:
        for k, slot in enumerate(assembly.slots):
            cell = assembly.cells[slot]
            robot.reset(np.array(cell.home_q))
            for before in assembly.slots[:k]:
                robot.seat_part(before)
            robot.activate(slot)
            T_seat = cell.board.pose.matrix() @ cell.seated_in_board()
            try:
                pick_by_hand(robot, assembly, slot)
                if cell.taught.global_view is not None and cell.taught.detailed_view is not None:
                    # the part cell's views, moved with the slot (skills.assembly)
                    poses = TaughtPoses(
                        taught_pose("global_view", cell, None),
                        taught_pose("detailed_view", cell, None),
                        T_seat,
                    )
                else:
                    views = derive_views(cell, T_seat)
                    poses = TaughtPoses(views.global_, views.detailed, T_seat)
                frames = capture(robot, cell, poses, ("global", "detailed"))
            except SkillsError as exc:
                raise SkillsError(f"teaching slot {slot}: {exc}") from None
            _, summary = save_taught(cell, frames, "mujoco", seed, root / slot, force, "")
            lines.append(f"{slot}: {summary.rstrip('; ')}")
    picks = {slot: assembly.pick_pose(slot).tolist() for slot in assembly.slots}
    write_json_atomic(
        root / "tray.json",
        {"format": TRAY_FORMAT, "assembly": assembly.name, "created": now(), "picks": picks},
    )
    lines.append(f"tray: the pick poses of {len(picks)} pockets")
    return root, "\n".join(lines)


def load_picks(assembly: Assembly, root: Path | None = None) -> dict:
    """Return {slot: 4x4 taught pick pose} from ``tray.json``.

    Raises:
        ConfigError: missing or not this assembly's; the message says how to teach it.
    """
    path = (Path(root) if root is not None else teach_root(assembly)) / "tray.json"
    hint = TEACH_COMMAND.format(path=assembly.path)
    if not path.exists():
        raise ConfigError(f"{path}: no teach data for the tray; make it with: {hint}")
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
        if meta.get("format") != TRAY_FORMAT or meta.get("assembly") != assembly.name:
            raise ConfigError(
                f"{path}: not the tray teach data of {assembly.name}; teach again with: {hint}"
            )
        picks = {s: np.array(meta["picks"][s], float).reshape(4, 4) for s in assembly.slots}
    except ConfigError:
        raise
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        raise ConfigError(
            f"{path}: unreadable tray teach data ({exc}); teach again with: {hint}"
        ) from None
    return picks


def load_slots(assembly: Assembly, root: Path | None = None, policy: str | None = None) -> Slots:
    """Return the run's view of the assembly: each slot's teach data and policy, the picks.

    Raises:
        ConfigError: teach data or a policy missing or bad (the message says what to run).
    """
    root = Path(root) if root is not None else teach_root(assembly)
    teach = {}
    for slot in assembly.slots:
        folder = root / slot
        if not (folder / "teach.json").exists():
            hint = TEACH_COMMAND.format(path=assembly.path)
            raise ConfigError(f"{folder}: no teach data for slot {slot}; make it with: {hint}")
        teach[slot] = load_teach(assembly.cells[slot], folder)
    tables = {s: choose_policy(assembly.cells[s], policy) for s in assembly.slots}
    return Slots(assembly, teach, tables, load_picks(assembly, root))


@dataclass(frozen=True)
class PartResult:
    """One slot's outcome in an assembly run."""

    name: str
    success: bool  # released after the robot's seated verdict
    seated_truth: bool  # the simulator's depth reached the success depth, as the release began
    inserted_depth_mm: float  # the simulator's depth then
    cycle_s: float  # robot time from the pick's start to the release's end (0: not reached)
    max_contact_force_n: float  # true peak force of the board on the part
    slip_mm: float  # the part's move in the hand from the grasp to the release (or the end)
    skipped: str = ""
    depth_after_release_mm: float = 0.0  # where the part was when the tree left the slot


@dataclass(frozen=True)
class AssemblyResult:
    """An assembly run: every part, and the run."""

    success: bool  # every part seated
    seated: int
    parts: list
    total_cycle_s: float
    message: str
    board_offset: tuple[float, float, float]
    run_dir: str
    sim_s: float
    wall_s: float
    fault: str = ""
    time_over_20n_s: float = 0.0  # with a true contact force over 20 N, the whole run
    longest_over_20n_s: float = 0.0  # its longest continuous stretch
    path_m: float = 0.0  # the tool point's path length
    jerk: float = 0.0  # the tool point's mean jerk [m/s^3] (skills.apps.metrics.mean_jerk)
    phases: dict | None = None  # robot time of each phase [s] (skills.apps.metrics.PHASES)


class _SlotLogs:
    """One log per slot: a tick's line goes to the log of the slot being filled."""

    def __init__(self, run_dir: Path, header: dict, slots: Slots):
        self.run_dir, self.header, self.slots = run_dir, header, slots
        self.logs: dict[str, JsonLog] = {}

    def write(self, record: dict) -> None:
        if "timeline" in record:  # the run's phases: every slot's plot shades its own part
            for log in self.logs.values():
                log.write(record)
            return
        slot = self.slots.active or self.slots.assembly.slots[0]
        if slot not in self.logs:
            header = {**self.header, "slot": slot}
            self.logs[slot] = JsonLog(self.run_dir / f"log-{slot}.jsonl", header)
        self.logs[slot].write(record)

    def close(self) -> None:
        for log in self.logs.values():
            log.close()


def run_assembly(
    assembly: Assembly,
    tree_path: Path,
    seed: int,
    runs_root: Path = Path("runs"),
    policy: str | None = None,
    moved: bool = True,
    teach_dir: Path | None = None,
    empty: tuple[str, ...] = (),
    drop: str = "",
    model=None,
    write: bool = True,
    robot: AssemblyRobot | None = None,
    slots: Slots | None = None,
    max_steps: int | None = None,
    cap: float = MAX_SIM_S,
    groot: int | None = None,
    on_step: Callable | None = None,
    command: list[str] | None = None,
) -> AssemblyResult:
    """Run an assembly tree once on a fresh simulated cell; write the run folder.

    Args:
        assembly: the assembly.
        tree_path: the tree (YAML or XML), e.g. ``trees/assemble.yaml``.
        seed: the seed of every draw (board pose, where the parts stand, noise).
        moved: draw the board pose (else the taught one).
        empty: slots whose pocket is empty (the ``empty_pocket`` fault).
        drop: a slot whose part slips out of the fingers 0.5 s after its pick (the
            ``dropped_part`` fault).
        model: a compiled model to share (a study's; needs ``empty`` left out).
        write: write the run folder (a study writes its rows instead).
        robot: a robot to reuse (a study's, one per worker; every trial resets it whole).
        slots: the slots loaded once (:func:`load_slots`; a study's).
        max_steps: every slot's fine-insert step limit (the cells' ``rl.eval_max_steps``
            otherwise); the assembly study lifts it as the comparison study does.
        cap: the run's robot-time cap [s].
        groot: serve the running tree to Groot2 on this port (``--groot``).
        on_step: called with (node name, record) as each fine-insert step starts.
        command: the command line that runs it again, for its report.

    Raises:
        SkillsError: bad tree, missing teach data or policy (the message says what to run).
    """
    if max_steps is not None:
        cells = {
            name: dataclasses.replace(c, rl=dataclasses.replace(c.rl, eval_max_steps=max_steps))
            for name, c in assembly.cells.items()
        }
        assembly = dataclasses.replace(assembly, cells=cells)
    loaded = slots if slots is not None else load_slots(assembly, teach_dir, policy)
    slots = Slots(assembly, loaded.teach, loaded.policy, loaded.picks)  # a fresh record
    py_trees.blackboard.Blackboard.clear()
    root = load_tree(tree_path)
    rng = np.random.default_rng(seed)
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    run_dir = new_folder(Path(runs_root), f"{assembly.name}-seed{seed}-{stamp}") if write else None
    robot_seed = slots.teach[assembly.slots[0]].robot_seed
    if robot is None:
        robot = assembly_robot(assembly, robot_seed, rng, empty=empty, model=model)
        owned = robot
    else:
        owned = contextlib.nullcontext(robot)
    with owned:
        cell = assembly.robot_cell
        if moved:
            board, offset = draw_board_pose(cell, rng)
        else:
            board, offset = cell.board.pose.matrix(), (0.0, 0.0, 0.0)
        robot.set_board_pose(board)
        robot.reseed(rng)
        robot.reset(np.array(cell.home_q))
        robot.activate(next(s for s in assembly.slots if s not in robot.empty))
        robot.place_parts(rng)
        tracker = _Tracker(robot, slots, drop)
        slots.on_change = tracker.activate
        header = {"assembly": assembly.path, "tree": str(tree_path), "seed": seed}
        logs = _SlotLogs(run_dir, header, slots) if write else None
        try:
            result = run_tree(
                root,
                robot,
                {"rng": rng, "slots": slots},
                log=logs,
                truth=tracker.record,
                on_tick=tracker.tick,
                max_sim_s=cap,
                replay=run_dir / "tree.btlog" if write else None,
                views=run_dir / "steps" if write else None,
                groot=groot,
                on_step=on_step,
            )
        finally:
            if logs is not None:
                logs.close()
        tracker.finish()
        stops = robot.stops()
        truth = robot.truth()
    parts = [tracker.part_result(s) for s in assembly.slots]
    seated = sum(p.success for p in parts)
    outcome = AssemblyResult(
        seated == len(parts) and result.status == "SUCCESS",
        seated,
        [asdict(p) for p in parts],
        round(sum(p.cycle_s for p in parts), 3),
        result.message,
        offset,
        str(run_dir or ""),
        round(result.sim_s, 3),
        round(result.wall_s, 3),
        stops[0] if stops else "",
        round(truth.time_over_budget, 3),
        round(truth.longest_over_budget, 3),
        result.path_m,
        result.jerk,
        result.phases,
    )
    if write:
        from skills.apps.plots import plot_wrench

        finish_run_folder(run_dir, asdict(outcome), root, assembly.robot_cell, wrench=False)
        for slot in assembly.slots:
            log = run_dir / f"log-{slot}.jsonl"
            if log.exists():
                plot_wrench(log, run_dir / f"wrench-{slot}.png", assembly.cells[slot])
        from skills.apps.report import run_report
        from skills.versions import versions

        again = command or ["tools/run.py", str(tree_path), "--cell", str(assembly.path)]
        if command is None:
            again += ["--seed", str(seed)] + ([] if moved else ["--fixed-board"])
        run_report(run_dir, {**asdict(outcome), "versions": versions()}, again)
    return outcome


DROP_AFTER = 0.5  # [s] the dropped_part fault: the grip lets go this long after the pick


class _Tracker:
    """The simulator's side of a run, per slot: peak force, slip, the depth (scoring only)."""

    def __init__(self, robot: AssemblyRobot, slots: Slots, drop: str):
        self.robot, self.slots, self.drop = robot, slots, drop
        self.peak: dict[str, float] = {}
        self.grasped: dict[str, np.ndarray] = {}
        self.slip: dict[str, float] = {}
        self.depth: dict[str, tuple[float, bool]] = {}  # as the release began
        self.after: dict[str, float] = {}  # the depth when the tree left the slot
        self._dropped_at = None

    def activate(self, slot: str) -> None:
        self._close(self.robot.active)
        self.robot.activate(slot)

    def _close(self, slot: str) -> None:
        if slot in self.robot.empty or slot not in self.slots.records:
            return  # no part, or not yet worked on: nothing to score
        truth = self.robot.truth()
        self.peak[slot] = max(self.peak.get(slot, 0.0), truth.max_contact_force)
        self.after[slot] = truth.inserted_depth
        if slot not in self.depth:  # never released: judged where it ended
            self.depth[slot] = (truth.inserted_depth, truth.seated(self.robot.cell))
        if slot in self.grasped and slot not in self.slip:
            self.slip[slot] = self._moved(slot)

    def _moved(self, slot: str) -> float:
        delta = self.robot.part_in_tcp(slot)[:3, 3] - self.grasped[slot][:3, 3]
        return float(np.linalg.norm(delta))

    def tick(self) -> None:
        """After every tick: the grasp, the slip and the verdict's truth, and the drop fault."""
        robot, slot = self.robot, self.robot.active
        record = self.slots.records.get(slot)
        state = robot.gripper()
        if slot not in robot.empty:
            if state.holding and slot not in self.grasped:
                self.grasped[slot] = robot.part_in_tcp(slot)
            opening = state.status is MotionStatus.RUNNING
            releasing = record is not None and not record.held and opening
            if slot in self.grasped and releasing and slot not in self.slip:
                # the release began: the slip is what it was, and the part is judged as the
                # robot judged it, in the hand (an M.2 card let go at its socket's 20 deg
                # tilts down about the socket, as a real one does until it is screwed down)
                self.slip[slot] = self._moved(slot)
                t = robot.truth()
                self.depth[slot] = (t.inserted_depth, t.seated(robot.cell))
            held = record is not None and record.held
            if slot == self.drop and held and self._dropped_at is None:
                self._dropped_at = robot.state().time + DROP_AFTER
            if self._dropped_at is not None and robot.state().time >= self._dropped_at:
                robot.drop_part(slot)

    def record(self) -> dict:
        """The log line's truth (scoring only)."""
        robot = self.robot
        state = robot.gripper()
        t = robot.truth()
        return {
            "wrench": t.contact_wrench_ee,
            "depth": t.inserted_depth,
            "peak_force": t.max_contact_force,
            "grasp": t.grasp_offset,
            "width": state.width,
        }

    def finish(self) -> None:
        self._close(self.robot.active)

    def part_result(self, slot: str) -> PartResult:
        record = self.slots.records.get(slot)
        depth, seated = self.depth.get(slot, (0.0, False))
        cycle = 0.0
        if record is not None and record.start is not None and record.end is not None:
            cycle = record.end - record.start
        return PartResult(
            slot,
            bool(record is not None and record.seated),
            bool(seated),
            round(depth * 1000, 3),
            round(cycle, 3),
            round(self.peak.get(slot, 0.0), 2),
            round(self.slip.get(slot, 0.0) * 1000, 3),
            record.skipped if record is not None else "",
            round(self.after.get(slot, 0.0) * 1000, 3),
        )
