"""Training the residual Q-learning policy on the simulated cell (the paper's training setup).

Each episode starts at the taught detailed view, the EE moved by an error drawn as in the
paper (|e| in the cell's ``rl.initial_error`` range in x and y), and runs the fine-insert node
with an epsilon-greedy learner for at most ``max_steps`` steps. Every episode's randomness
comes from (seed, episode), and a checkpoint is written atomically every few episodes, so a
run that is stopped resumes to exactly the table an uninterrupted run would have made.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import py_trees
from py_trees.common import Status
from py_trees.ports import CONST_PREFIX, DOT_REPLACEMENT

from skills.apps.pool import WorkerPool
from skills.apps.runner import TREE_PERIOD, tick_until_done
from skills.apps.trial import start_trial
from skills.cell import Cell, load_cell, require_simulation
from skills.errors import ConfigError
from skills.files import file_digest, write_json_atomic
from skills.nodes import ResidualRLFineInsert
from skills.rl.qtable import Learner, QTable, new_table
from skills.robot.mujoco import MujocoRobot, taught_robot
from skills.teach_data import TeachData, load_teach, teach_folder
from skills.versions import versions

CHECKPOINT_EVERY = 10  # episodes
CHECKPOINT_FORMAT = "skills.training-checkpoint/2"
EPISODE_CAP = 120.0  # [s] of robot time, a safety cap per episode


@dataclass(frozen=True)
class Episode:
    """One training episode's outcome."""

    success: bool
    steps: int
    presses: int
    episode_return: float
    sim_s: float


def fine_insert_node(max_steps: int, **literals) -> ResidualRLFineInsert:
    """Return a fine-insert node with its outputs on the blackboard's root and ``literals``
    (port: value) as constants, e.g. ``alpha=1.0`` or ``unclear="random"``."""
    node = ResidualRLFineInsert(name="fine insert")
    const = "/" + CONST_PREFIX
    remap = {
        "max_steps": f"{const}{max_steps}",
        "inserted": "/inserted",
        "depth": "/depth",
        "steps": "/steps",
        "presses": "/presses",
        "episode_return": "/episode_return",
    }
    for port, value in literals.items():
        remap[port] = const + str(value).replace(".", DOT_REPLACEMENT)
    node.setup_ports(remap)
    return node


def run_episode(
    robot: MujocoRobot, cell: Cell, teach: TeachData, policy, rng, max_steps: int
) -> Episode:
    """Run one fine-insert episode from the detailed view moved by an initial error."""
    start_trial(robot, cell, rng, moved=False, view=teach.T_detailed)
    py_trees.blackboard.Blackboard.clear()
    # Trained as the paper trains, with alpha fixed: under the dynamic schedule u_RL hardly
    # counts far from the slot, and the rewards of those steps would teach the table noise.
    node = fine_insert_node(max_steps, alpha_far=cell.rl.alpha)
    setup = {"cell": cell, "rng": rng, "teach": teach, "policy": policy}
    status, sim_s = tick_until_done(node, robot, setup, EPISODE_CAP, TREE_PERIOD)
    bb = py_trees.blackboard.Blackboard
    return Episode(
        status is Status.SUCCESS,
        int(bb.get("/steps")),
        int(bb.get("/presses")),
        float(bb.get("/episode_return")),
        sim_s,
    )


def _checkpoint_doc(key: dict, table: QTable, done: int, history: list[Episode]) -> dict:
    return {
        "format": CHECKPOINT_FORMAT,
        "key": key,
        "episodes_done": done,
        "q": table.q.tolist(),
        "history": [asdict(e) for e in history],
    }


def checkpoint_key(
    cell: Cell, teach_dir: Path, max_steps: int, seed: int, workers: int, reward_kind: str
) -> dict:
    """What makes a training run's table, episode by episode: the cell and teach data (their
    files' contents), the steps per episode, the seed, the workers, the reward, the package.

    The episode total is not in it: episode ``n`` draws from (seed, n) whatever the total, so
    a run resumed to more episodes makes the table an uninterrupted run of that total makes.
    """
    teach_files = sorted(p for p in Path(teach_dir).glob("*") if p.suffix in (".json", ".npz"))
    return {
        "cell": cell.name,
        "cell_sha256": file_digest([cell.path]),
        "teach_sha256": file_digest(teach_files),
        "max_steps": max_steps,
        "seed": seed,
        "workers": workers,
        "reward": reward_kind,
        "skills": versions()["skills"],
    }


def resume(checkpoint: Path, key: dict, episodes: int) -> dict | None:
    """Return the checkpoint to resume from, or None if there is none.

    Raises:
        ConfigError: it is unreadable, or of another run (the message says what differs), or
            has more episodes done than asked for; ``--fresh`` starts over.
    """
    if not checkpoint.exists():
        return None
    fresh = "pass --fresh to start over (the checkpoint is then removed)"
    try:
        doc = json.loads(checkpoint.read_text())
        made, done = doc["key"], int(doc["episodes_done"])
        q, history = np.array(doc["q"], float), doc["history"]
        if doc.get("format") != CHECKPOINT_FORMAT or len(history) != done:
            raise ValueError("not a checkpoint of this version")
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ConfigError(f"{checkpoint}: unreadable checkpoint ({exc}); {fresh}") from None
    differ = [f"{k} {made.get(k)!r}, now {v!r}" for k, v in key.items() if made.get(k) != v]
    if differ:
        raise ConfigError(
            f"{checkpoint}: a checkpoint of another run ({'; '.join(differ)}); {fresh}"
        )
    if done > episodes:
        raise ConfigError(
            f"{checkpoint}: {done} episodes done already, more than the {episodes} asked for; "
            f"ask for {done} or more, or {fresh}"
        )
    if not np.all(np.isfinite(q)):
        raise ConfigError(f"{checkpoint}: its table holds NaN or infinity; {fresh}")
    return {"q": q, "history": history}


def _progress(done: int, total: int, history: list[Episode], wall: float) -> None:
    recent = history[-50:]
    rate = np.mean([e.success for e in recent]) if recent else 0.0
    ret = np.mean([e.episode_return for e in recent]) if recent else 0.0
    width = 30
    bar = "#" * int(width * done / total) + "." * (width - int(width * done / total))
    eta = wall / max(done, 1) * (total - done)
    sys.stderr.write(
        f"\r[{bar}] {done}/{total} episodes, success (last 50) {rate:4.0%}, "
        f"return {ret:6.2f}, {wall:5.0f} s, ~{eta:4.0f} s left"
    )
    sys.stderr.flush()


class _Recorder(Learner):
    """Act like the learner on a frozen table, and keep the transitions for the trainer."""

    def __init__(self, table: QTable, epsilon: float, reward_kind: str):
        super().__init__(table, epsilon, 0.0, 0.0, reward_kind)
        self.transitions: list[tuple] = []

    def observe(self, state, action, reward, next_state, done) -> None:
        """Record, do not learn (the trainer applies it in episode order)."""
        self.transitions.append((state, action, reward, next_state, done))


_WORKER: dict = {}


def _worker_init(cell_path: str, teach_dir: str | None) -> None:
    cell = load_cell(cell_path)
    teach = load_teach(cell, Path(teach_dir) if teach_dir else None)
    _WORKER.update(cell=cell, teach=teach, robot=taught_robot(cell, teach.robot_seed))


def _worker_episode(job) -> tuple[Episode, list[tuple]]:
    q, seed, episode, max_steps, reward_kind = job
    cell, teach, robot = _WORKER["cell"], _WORKER["teach"], _WORKER["robot"]
    table = new_table(cell, "snapshot", q)
    recorder = _Recorder(table, cell.rl.epsilon, reward_kind)
    rng = np.random.default_rng([seed, episode])
    result = run_episode(robot, cell, teach, recorder, rng, max_steps)
    return result, recorder.transitions


def train(
    cell: Cell,
    teach: TeachData,
    episodes: int,
    max_steps: int,
    seed: int,
    checkpoint: Path,
    progress: Callable = _progress,
    workers: int = 1,
    teach_dir: Path | None = None,
    reward_kind: str = "step-cost",
) -> tuple[QTable, list[Episode], float]:
    """Train a Q-table; resume from ``checkpoint`` if it is of this run. Return the table,
    every episode's outcome and the wall time of this call [s].

    With ``workers`` > 1, episodes run in batches of ``workers`` processes on the same
    snapshot of the table, and their updates are applied in episode order after the batch:
    the result depends on the seed and the number of workers, never on timing.

    Raises:
        ConfigError: the cell lacks what the simulator needs (:func:`require_simulation`).
    """
    require_simulation(cell)  # here, not once in every worker
    rl = cell.rl
    table = new_table(
        cell,
        f"tools/train.py --episodes {episodes} --max-steps {max_steps} --seed {seed} "
        f"--workers {workers} --reward {reward_kind}",
    )
    history: list[Episode] = []
    key = checkpoint_key(
        cell, teach_dir or teach_folder(cell), max_steps, seed, workers, reward_kind
    )
    found = resume(checkpoint, key, episodes)
    if found is not None:
        table.q = found["q"]
        history = [Episode(**e) for e in found["history"]]
    wall = time.perf_counter()

    def after(done: int) -> None:
        if done % CHECKPOINT_EVERY == 0 or done == episodes:
            write_json_atomic(checkpoint, _checkpoint_doc(key, table, done, history))
        progress(done, episodes, history, time.perf_counter() - wall)

    if workers <= 1:
        learner = Learner(table, rl.epsilon, rl.learning_rate, rl.discount, reward_kind)
        with taught_robot(cell, teach.robot_seed) as robot:
            for episode in range(len(history), episodes):
                rng = np.random.default_rng([seed, episode])
                history.append(run_episode(robot, cell, teach, learner, rng, max_steps))
                after(episode + 1)
        return table, history, time.perf_counter() - wall
    init = (str(cell.path), str(teach_dir) if teach_dir else None)
    with WorkerPool(workers, _worker_init, init) as pool:
        start = len(history)
        for first in range(start, episodes, workers):
            batch = range(first, min(first + workers, episodes))
            jobs = [(table.q.copy(), seed, e, max_steps, reward_kind) for e in batch]
            for result, transitions in pool.imap(_worker_episode, jobs):
                for state, action, r, next_state, done in transitions:
                    table.update(state, action, r, next_state, done, rl.learning_rate, rl.discount)
                history.append(result)
            after(batch[-1] + 1)
    return table, history, time.perf_counter() - wall
