"""The paper's studies on the simulated cell: the ablation (Table I) and the comparison (Table II).

Every trial has its own seed, derived from (study seed, row, trial), and a robot reset clears
all simulator state. The table is therefore the same for any number of worker processes.
Each trial records the robot's verdict and the simulator's truth, and every trial where the two
disagree is reported.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import shlex
import sys
import time
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import matplotlib
import numpy as np
import py_trees
from py_trees.common import Status

matplotlib.use("Agg")  # charts are written to files: no display needed
import matplotlib.pyplot as plt  # noqa: E402

from skills import resources
from skills.apps.metrics import PHASES, RunMeter, wilson
from skills.apps.pool import worker_pool
from skills.apps.runner import TREE_PERIOD, attempt_counts, failure_message, tick_until_done
from skills.apps.training import fine_insert_node
from skills.apps.trial import start_trial
from skills.cell import Cell, load_cell, require_simulation
from skills.errors import ConfigError
from skills.files import save_figure_atomic, write_atomic
from skills.rl.qtable import choose_policy, new_table
from skills.robot.mujoco import taught_robot
from skills.teach_data import load_teach
from skills.trees import load_tree
from skills.versions import versions, versions_line

ABLATION_ROWS = ("no_vision", "no_rl", "random_rl", "no_investigative", "full")
COMPARISON_ROWS = ("teach_direct", "teach_spiral", "vision_direct", "vision_spiral", "full")
# The paper's figures, beside ours in the tables.
PAPER_ABLATION = {
    "no_vision": 92,
    "no_rl": 112,
    "random_rl": 77,
    "no_investigative": 66,
    "full": 179,
}
PAPER_ABLATION_TRIALS = 200
PAPER_COMPARISON = {
    ("teach_direct", "fixed"): "97/100",
    ("teach_direct", "moved"): "0/20",
    ("teach_spiral", "fixed"): "100/100",
    ("teach_spiral", "moved"): "0/20",
    ("vision_direct", "fixed"): "98/100",
    ("vision_direct", "moved"): "81/100",
    ("vision_spiral", "fixed"): "100/100",
    ("vision_spiral", "moved"): "88/100",
    ("full", "fixed"): "100/100",
    ("full", "moved"): "100/100",
}
TRIAL_CAP = 120.0  # [s] of robot time: the safety cap of one trial
VERSIONS_PREFIX = "made with: "


@dataclass(frozen=True)
class Trial:
    """One trial of a study row."""

    row: str
    board: str  # fixed or moved (comparison), "-" (ablation)
    trial: int
    seed: str
    success: bool  # the robot's verdict
    seated_truth: bool  # the simulator's depth
    steps: int
    presses: int
    cycle_s: float  # robot time from the tree's first tick to its verdict
    max_force_n: float
    over_20n_s: float  # with the true contact force over 20 N (mujoco_loop.FORCE_BUDGET)
    longest_over_20n_s: float  # its longest continuous stretch
    path_m: float  # the tool point's path length
    jerk: float  # the tool point's mean jerk [m/s^3] (skills.apps.metrics.mean_jerk)
    phases: str  # robot time of each phase [s], "move=1.2 settle=0.4 ..." (metrics.PHASES)
    grasp_mm: str  # the part in the hand off its taught grasp, EE x y z [mm] (hidden truth)
    reason: str


def ablation_literals(row: str) -> dict:
    """Return the fine-insert node's constants that make ``row`` of the ablation."""
    fixed = {"no_vision": 1.0, "no_rl": 0.0}
    if row in fixed:  # alpha fixed at 1 or 0 everywhere: the cell's dynamic schedule is off
        return {"alpha": fixed[row], "alpha_far": fixed[row]}
    if row == "no_investigative":
        return {"unclear": "random"}
    return {}


def trial_seed(seed: int, row: str, board: str, trial: int) -> list[int]:
    """Return the entropy of one trial's generator: the same whatever runs it, and where."""
    rows = ABLATION_ROWS + COMPARISON_ROWS
    return [seed, rows.index(row), ("-", "fixed", "moved").index(board), trial]


class _Worker:
    """One process's robot and runtime objects, reused across its trials."""

    def __init__(self, cell_path: str, policy: str | None, study: str, seed: int):
        self.cell = load_cell(cell_path)
        self.teach = load_teach(self.cell)
        self.table = choose_policy(self.cell, policy)
        self.study, self.seed = study, seed
        self.robot = taught_robot(self.cell, self.teach.robot_seed)

    def random_table(self):
        """A random Q-table (the ablation's random_rl row), drawn from the study seed."""
        rng = np.random.default_rng([self.seed, 99])
        q = rng.uniform(-1.0, 1.0, self.table.q.shape)
        return new_table(self.cell, f"random, seed {self.seed}", q)

    def run(self, job: tuple[str, str, int]) -> Trial:
        row, board, trial = job
        root, setup = self.prepare(job)
        meter = RunMeter(self.robot.state().time)
        status, _ = tick_until_done(root, self.robot, setup, TRIAL_CAP, TREE_PERIOD, meter)
        if self.study == "ablation":
            reason = root.feedback_message
        else:
            reason = "" if status is Status.SUCCESS else failure_message(root)
        figures = (meter.phase_seconds(), meter.path_m(), meter.jerk())
        return self._record(row, board, trial, status, meter.start, figures, reason)

    def prepare(self, job: tuple[str, str, int]) -> tuple[py_trees.behaviour.Behaviour, dict]:
        """Start one trial: the cell reset and posed as the row and board say, the tree built;
        return the tree and its runtime objects (the trial's rng among them)."""
        row, board, trial = job
        rng = np.random.default_rng(trial_seed(self.seed, row, board, trial))
        py_trees.blackboard.Blackboard.clear()
        if self.study == "ablation":
            cell, table = self.cell, self.random_table() if row == "random_rl" else self.table
            start_trial(self.robot, cell, rng, moved=False, view=self.teach.T_detailed)
            py_trees.blackboard.Blackboard.clear()
            root = fine_insert_node(cell.rl.eval_max_steps, **ablation_literals(row))
        else:
            # The comparison has no step limit, only the trial's time cap (as the paper's).
            unlimited = dataclasses.replace(self.cell.rl, eval_max_steps=1000)
            cell, table = dataclasses.replace(self.cell, rl=unlimited), self.table
            start_trial(self.robot, cell, rng, moved=board == "moved")
            py_trees.blackboard.Blackboard.clear()
            root = load_tree(resources.tree("insert" if row == "full" else f"baselines/{row}"))
        return root, {"cell": cell, "rng": rng, "teach": self.teach, "policy": table}

    def _record(self, row, board, trial, status, start: float, figures, reason) -> Trial:
        """The trial's row: ``figures`` are its (phases, path [m], jerk), from ``start`` [s]."""
        steps, presses = attempt_counts()
        truth = self.robot.truth()
        phases, path_m, jerk = figures
        return Trial(
            row,
            board,
            trial,
            "-".join(map(str, trial_seed(self.seed, row, board, trial))),
            status is Status.SUCCESS,
            truth.seated(self.cell),
            steps,
            presses,
            round(self.robot.state().time - start, 3),
            round(truth.max_contact_force, 2),
            round(truth.time_over_budget, 3),
            round(truth.longest_over_budget, 3),
            round(path_m, 4),
            round(jerk, 3),
            " ".join(f"{k}={v:.3f}" for k, v in phases.items()),
            " ".join(f"{v * 1000:.3f}" for v in truth.grasp_offset),
            "" if status is Status.SUCCESS else reason,
        )


_WORKER: _Worker | None = None


def _init(args) -> None:
    global _WORKER
    _WORKER = _Worker(*args)


def _run(job) -> Trial:
    return _WORKER.run(job)


def study_jobs(study: str, trials: int) -> list[tuple[str, str, int]]:
    """Every trial of a study, (row, board, trial), in the order its CSV lists them."""
    boards = ("-",) if study == "ablation" else ("fixed", "moved")
    rows = ABLATION_ROWS if study == "ablation" else COMPARISON_ROWS
    return [(row, board, t) for board in boards for row in rows for t in range(trials)]


def run_study(
    study: str,
    cell: Cell,
    trials: int,
    seed: int,
    workers: int,
    policy: str | None = None,
    csv_path: Path | None = None,
    resume: bool = False,
    executor: str = "local",
    address: str | None = None,
) -> tuple[list[Trial], float]:
    """Run every trial of ``study`` in ``workers`` processes; return the trials (in order).

    With ``csv_path`` each trial's row is appended to that CSV, flushed, as it ends
    (:class:`TrialLog`); with ``resume`` the trials already there are read back, not run
    again, so a study stopped any way, even killed, ends with the CSV an unbroken one makes.
    ``executor`` ``ray`` runs the trials on a Ray cluster at ``address``
    (:class:`skills.apps.pool.RayPool`): the same trials, the same CSV.

    Raises:
        ConfigError: the cell lacks what the simulator needs (:func:`require_simulation`),
            or the CSV to resume is another study's.
    """
    require_simulation(cell)  # here, not once in every worker
    jobs = study_jobs(study, trials)
    log = None if csv_path is None else TrialLog(csv_path, study, cell, seed, trials, policy)
    done: list[Trial] = log.open(jobs, resume) if log is not None else []
    args = (str(cell.path), policy, study, seed)
    wall = time.perf_counter()
    try:
        with worker_pool(executor, workers, _init, (args,), address) as pool:
            for trial in pool.imap(_run, jobs[len(done) :]):
                done.append(trial)
                if log is not None:
                    log.append(trial)
                _progress(len(done), len(jobs), wall)
    finally:
        if log is not None:
            log.close()
    sys.stderr.write("\n")
    return done, time.perf_counter() - wall


class TrialLog:
    """A study's CSV as it is made: two comment lines (the versions; the study), the columns,
    then a row a trial, appended and flushed as each ends, in the study's order.

    Raises (:meth:`open`):
        ConfigError: resuming a CSV of another study, other versions, or other trials.
    """

    def __init__(self, path: Path, study: str, cell: Cell, seed: int, trials: int, policy):
        self.path = Path(path)
        what = f"study={study} cell={cell.name} seed={seed} trials={trials}"
        self.head = (
            f"# {VERSIONS_PREFIX}{versions_line()}\n"
            + f"# {what} policy={policy or 'the cell' + chr(39) + 's'}\n"
            + ",".join(f.name for f in fields(Trial))
            + "\r\n"  # the csv module ends its rows so
        )
        self._f = None

    def open(self, jobs: list, resume: bool) -> list[Trial]:
        """Start the CSV, or with ``resume`` read back the trials it holds (a row cut short
        by a kill is dropped, to be run again); return those trials."""
        done: list[Trial] = []
        if resume and self.path.exists():
            text = self.path.read_bytes().decode("utf-8")
            if not text.startswith(self.head):
                raise ConfigError(
                    f"{self.path}: not the CSV of this study as it runs now (its first lines "
                    "name another study, seed, trial count, policy or versions); run it "
                    "without --resume to start again"
                )
            body = text[len(self.head) :]
            complete = body[: body.rfind("\n") + 1]  # up to the last whole row
            for row in csv.DictReader(
                io.StringIO(complete), fieldnames=[f.name for f in fields(Trial)]
            ):
                done.append(_trial_from_row(row))
            expected = [(t.row, t.board, t.trial) for t in done]
            if expected != jobs[: len(done)]:
                raise ConfigError(f"{self.path}: its rows are not this study's trials in order")
            self._f = open(self.path, "r+", newline="")  # noqa: SIM115 (appended to, then closed)
            self._f.seek(len((self.head + complete).encode("utf-8")))
            self._f.truncate()
        else:
            self._f = open(self.path, "w", newline="")  # noqa: SIM115
            self._f.write(self.head)
            self._f.flush()
        self._writer = csv.DictWriter(self._f, fieldnames=[f.name for f in fields(Trial)])
        return done

    def append(self, trial: Trial) -> None:
        """Append one trial's row, flushed to the system at once."""
        self._writer.writerow(asdict(trial))
        self._f.flush()

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None


def _trial_from_row(row: dict) -> Trial:
    """A trial read back from its CSV row (the row's text, each field to its type)."""
    values = {}
    for f in fields(Trial):
        text = row[f.name]
        kind = {"bool": bool, "int": int, "float": float}.get(str(f.type), str)
        if kind is bool:
            values[f.name] = text == "True"
        else:
            values[f.name] = kind(text)
    return Trial(**values)


def _progress(done: int, total: int, wall: float) -> None:
    elapsed = time.perf_counter() - wall
    eta = elapsed / done * (total - done)
    sys.stderr.write(f"\r{done}/{total} trials, {elapsed:5.0f} s, ~{eta:4.0f} s left")
    sys.stderr.flush()


# A trial whose true contact force stays over 20 N for longer than this, in one stretch, counts
# in a row's ``over_20n_1s`` (a connector held under load that long can be damaged).
OVER_20N_STRETCH = 1.0  # [s]


def summarise(trials: list[Trial], force_limit: float) -> list[dict]:
    """Return one row per (row, board): successes with their 95 % Wilson interval, trials,
    mean steps, the cycle time's mean and 95th percentile, the peak true contact force, how
    many trials' peak passed ``force_limit`` [N] (the cell's ``safety.max_force``, which the
    robot checks on its estimate), the time over 20 N and how many trials held it over 20 N
    longer than OVER_20N_STRETCH, the tool point's path and jerk, and each phase's mean time."""
    out = []
    keys = list(dict.fromkeys((t.row, t.board) for t in trials))
    for row, board in keys:
        group = [t for t in trials if (t.row, t.board) == (row, board)]
        success = sum(t.success for t in group)
        cycle = [t.cycle_s for t in group]
        entry = {
            "name": row,
            "success": success,
            "trials": len(group),
            "success_ci95": wilson(success, len(group)),
            "mean_steps": round(float(np.mean([t.steps for t in group])), 2),
            "cycle_s_mean": round(float(np.mean(cycle)), 2),
            "cycle_s_p95": round(float(np.percentile(cycle, 95)), 2),
            "seated_truth": sum(t.seated_truth for t in group),
            "disagree": sum(t.success != t.seated_truth for t in group),
            "max_force_n": round(max(t.max_force_n for t in group), 1),
            "over_force_limit": sum(t.max_force_n > force_limit for t in group),
            "over_20n_s_mean": round(float(np.mean([t.over_20n_s for t in group])), 3),
            "over_20n_1s": sum(t.longest_over_20n_s > OVER_20N_STRETCH for t in group),
            "path_m_mean": round(float(np.mean([t.path_m for t in group])), 3),
            "jerk_mean": round(float(np.mean([t.jerk for t in group])), 2),
            "phase_s_mean": phase_means([t.phases for t in group]),
        }
        if board != "-":
            entry["board"] = board
        out.append(entry)
    return out


def phase_means(phases: list[str]) -> dict[str, float]:
    """Each phase's mean robot time [s] over trials' ``phases`` ("move=1.2 settle=0.4 ...";
    a trial that never met a phase counts 0 for it)."""
    total = dict.fromkeys(PHASES, 0.0)
    for text in phases:
        for item in text.split():
            name, seconds = item.split("=")
            total[name] += float(seconds)
    return {k: round(v / len(phases), 3) for k, v in total.items() if v > 0}


def force_check(rows: list[dict], force_limit: float) -> str:
    """One line: how many trials' peak true contact force passed the cell's limit."""
    over = sum(r["over_force_limit"] for r in rows)
    total = sum(r["trials"] for r in rows)
    found = f"{over} of {total} trials (the CSV's max_force_n)" if over else "no trial"
    return f"peak true contact force over the cell's safety.max_force ({force_limit:g} N): {found}"


def markdown(study: str, rows: list[dict]) -> str:
    """Return the study's table beside the paper's figures, and where each row's robot time
    goes (the mean seconds of each phase)."""
    ablation = study == "ablation"
    board = "" if ablation else " board |"
    paper = " paper, RAM (of 200) |" if ablation else " paper, RAM |"
    header = (
        f"| row |{board} success | 95 % CI |{paper} mean steps | cycle s, mean | cycle s, p95 | "
        "seated (truth) | verdict disagrees | peak force N | over the force limit | "
        "over 20 N > 1 s | s over 20 N, mean | path m, mean | jerk m/s^3, mean |"
    )
    lines = [header, "|---" * (header.count("|") - 1) + "|"]
    for r in rows:
        low, high = r["success_ci95"]
        ours = f"{r['success']}/{r['trials']}"
        cells = [r["name"]] + ([] if ablation else [r["board"]])
        theirs = PAPER_ABLATION[r["name"]] if ablation else PAPER_COMPARISON[r["name"], r["board"]]
        cells += [
            ours,
            f"{low * 100:.1f}-{high * 100:.1f} %",
            theirs,
            r["mean_steps"],
            r["cycle_s_mean"],
            r["cycle_s_p95"],
            r["seated_truth"],
            r["disagree"],
            r["max_force_n"],
            r["over_force_limit"],
            r["over_20n_1s"],
            r["over_20n_s_mean"],
            r["path_m_mean"],
            r["jerk_mean"],
        ]
        lines.append("| " + " | ".join(str(c) for c in cells) + " |")
    lines += [
        "",
        "Where the robot time goes, mean seconds a trial (skills.apps.metrics.PHASES):",
        "",
    ]
    met = [p for p in PHASES if any(p in r["phase_s_mean"] for r in rows)]
    header = "| row |" + board + "".join(f" {p} |" for p in met)
    lines += [header, "|---" * (header.count("|") - 1) + "|"]
    for r in rows:
        cells = [r["name"]] + ([] if ablation else [r["board"]])
        cells += [f"{r['phase_s_mean'].get(p, 0.0):.2f}" for p in met]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + f"\n\n{VERSIONS_PREFIX}{versions_line()}\n"


def read_csv(path: Path) -> list[dict]:
    """Read a study's trials (its CSV, :class:`TrialLog`) as dicts of strings."""
    with open(path, newline="") as f:
        return list(csv.DictReader(line for line in f if not line.startswith("#")))


def write_json(path: Path, study: str, cell: Cell, seed: int, trials: int, rows, wall) -> Path:
    """Write the study's summary rows, what made them and the versions, atomically."""
    doc = {
        "study": study,
        "cell": cell.name,
        "seed": seed,
        "trials_per_row": trials,
        "rows": rows,
        "wall_s": round(wall, 1),
        "versions": versions(),
    }
    return write_atomic(path, json.dumps(doc, indent=2) + "\n")


def bar_chart(study: str, rows: list[dict], path: Path, title: str) -> Path:
    """Bar chart of the success rate per row, the paper's beside it."""
    labels = [r["name"] + (f"\n({r['board']})" if "board" in r else "") for r in rows]
    ours = [r["success"] / r["trials"] for r in rows]
    if study == "ablation":
        paper = [PAPER_ABLATION[r["name"]] / PAPER_ABLATION_TRIALS for r in rows]
    else:
        paper = []
        for r in rows:
            num, den = PAPER_COMPARISON[r["name"], r["board"]].split("/")
            paper.append(int(num) / int(den))
    x = np.arange(len(rows))
    fig, ax = plt.subplots(figsize=(max(6, 1.1 * len(rows)), 4))
    ax.bar(x - 0.2, ours, 0.4, label="this simulation", color="C0")
    ax.bar(x + 0.2, paper, 0.4, label="paper (real robot)", color="C7")
    ax.set_xticks(x, labels, fontsize=8)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("success rate")
    ax.set_title(title)
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure_atomic(fig, path)
    plt.close(fig)
    return path


def parse_job(text: str, study: str) -> tuple[str, str, int]:
    """Read a trial's name, ``ROW:BOARD:TRIAL`` (an ablation's board is ``-``), as
    :func:`replay_command` writes it.

    Raises:
        ConfigError: not a trial of ``study``, with what is.
    """
    rows = ABLATION_ROWS if study == "ablation" else COMPARISON_ROWS
    boards = ("-",) if study == "ablation" else ("fixed", "moved")
    parts = text.split(":")
    if len(parts) != 3 or parts[0] not in rows or parts[1] not in boards or not parts[2].isdigit():
        raise ConfigError(
            f"--replay {text}: a trial is ROW:BOARD:TRIAL, ROW one of {', '.join(rows)}, BOARD "
            f"one of {', '.join(boards)}, TRIAL a number from 0 (e.g. {rows[-1]}:{boards[-1]}:3)"
        )
    return parts[0], parts[1], int(parts[2])


def replay_command(study: str, cell: Cell, seed: int, trial: Trial, policy: str | None) -> str:
    """The one line that runs a study's trial again, alone, with a run folder and its page."""
    line = [
        "tools/evaluate.py", "--study", study, "--cell", str(cell.path), "--seed", str(seed),
        "--replay", f"{trial.row}:{trial.board}:{trial.trial}",
    ]  # fmt: skip
    return shlex.join(line + (["--policy", policy] if policy else []))


def replay_trial(
    study: str,
    cell: Cell,
    seed: int,
    job: tuple[str, str, int],
    runs_root: Path,
    policy: str | None = None,
    video: bool = False,
    command: list[str] | None = None,
) -> tuple[Trial, Path]:
    """Run one trial of a study again, as the study ran it (the same start, the same draws),
    with a run folder: its log, pictures and page; return its row and the folder."""
    require_simulation(cell)
    worker = _Worker(str(cell.path), policy, study, seed)
    with worker.robot:
        return _replay(worker, study, cell, seed, job, Path(runs_root), policy, video, command)


def _replay(worker, study, cell, seed, job, runs_root, policy, video, command):
    from skills.apps.runner import JsonLog, finish_run_folder, run_tree
    from skills.files import new_folder
    from skills.sim.video import SceneVideo

    row, board, trial = job
    root, setup = worker.prepare(job)
    robot = worker.robot
    name = f"{study}-{cell.name}-seed{seed}-{row}-{board.strip('-') or 'board'}-{trial}"
    run_dir = new_folder(runs_root, name)
    header = {"cell": str(cell.path), "study": study, "seed": seed, "trial": list(job)}
    log = JsonLog(run_dir / "log.jsonl", header)
    start = robot.state().time
    try:
        film = SceneVideo(robot, run_dir / "run.webm") if video else None
        result = run_tree(
            root, robot, setup, max_sim_s=TRIAL_CAP, log=log, replay=run_dir / "tree.btlog",
            views=run_dir / "steps", video=film,
        )  # fmt: skip
    finally:
        log.close()
    status = Status.SUCCESS if result.status == "SUCCESS" else Status.FAILURE
    reason = root.feedback_message if study == "ablation" else result.message
    figures = (result.phases, result.path_m, result.jerk)
    record = worker._record(row, board, trial, status, start, figures, reason)
    truth = robot.truth()
    summary = {
        **asdict(record),
        "message": result.message,
        "max_contact_force_n": record.max_force_n,
        "inserted_depth_mm": round(truth.inserted_depth * 1000, 3),
        "policy": setup["policy"].made_by,
    }
    again = command or shlex.split(replay_command(study, cell, seed, record, policy))
    finish_run_folder(run_dir, summary, root, cell, command=again)
    return record, run_dir
