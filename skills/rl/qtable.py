"""The Q-table (3^6 contact states x 6 actions) and its versioned policy file.

The file records what the table means (encoding thresholds, action set and size, the cell it
was made for, how it was made) so that it is never used with a cell it does not fit.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from skills.cell import Cell
from skills.config import read_input
from skills.errors import ConfigError
from skills.files import write_json_atomic
from skills.rl.actions import N_ACTIONS, NAMES
from skills.rl.encoding import N_STATES, index, state_of
from skills.versions import versions

MAX_POLICY_BYTES = 16 * 2**20  # a policy file is about 60 KB
FORMAT = "skills.policy"
VERSION = 1


@dataclass
class QTable:
    """Q(s, a) with the constants it was made under."""

    q: np.ndarray  # (N_STATES, N_ACTIONS)
    cell: str
    force_threshold: float
    moment_threshold: float
    step: float
    made_by: str
    meta: dict = field(default_factory=dict)

    def greedy(
        self, state: tuple, rng: np.random.Generator, exclude: frozenset = frozenset()
    ) -> int:
        """Return the best action of a state not in ``exclude`` (ties broken at random)."""
        row = self.q[index(state)]
        if exclude:
            row = row.copy()
            row[sorted(exclude)] = -np.inf
        best = np.flatnonzero(row == row.max())
        return int(best[0] if len(best) == 1 else rng.choice(best))

    def act(self, state: tuple, rng: np.random.Generator, epsilon: float) -> int:
        """Return an epsilon-greedy action."""
        if epsilon > 0 and rng.random() < epsilon:
            return int(rng.integers(N_ACTIONS))
        return self.greedy(state, rng)

    def update(self, state, action, reward, next_state, done, learning_rate, discount) -> float:
        """Apply the Bellman update; return the temporal-difference error."""
        target = reward if done else reward + discount * float(self.q[index(next_state)].max())
        row = index(state)
        td = target - self.q[row, action]
        self.q[row, action] += learning_rate * td
        return float(td)

    def fits(self, cell: Cell) -> str | None:
        """Return why this table does not fit ``cell``, or None if it does."""
        c = cell.contact
        if self.cell != cell.name:
            return f"made for cell '{self.cell}', not '{cell.name}'"
        if (self.force_threshold, self.moment_threshold) != (c.force_threshold, c.moment_threshold):
            return (
                f"encoded with thresholds {self.force_threshold} N / {self.moment_threshold} Nm, "
                f"the cell uses {c.force_threshold} N / {c.moment_threshold} Nm"
            )
        if self.step != cell.rl.step:
            return f"made for action size {self.step} m, the cell uses {cell.rl.step} m"
        return None


def new_table(cell: Cell, made_by: str, q: np.ndarray | None = None) -> QTable:
    """Return a table for ``cell`` (zeros unless ``q`` is given)."""
    return QTable(
        np.zeros((N_STATES, N_ACTIONS)) if q is None else np.asarray(q, float),
        cell.name,
        cell.contact.force_threshold,
        cell.contact.moment_threshold,
        cell.rl.step,
        made_by,
    )


def hand_made_table(cell: Cell) -> QTable:
    """Return a table written from the physics of a card-edge part on its slot.

    Pressed down, a part that overhangs one end of the slot rests on that end: the board pushes
    up there, so My = x_c F has the sign of the overhang along EE x (measured in the MuJoCo cell:
    +2.5 mm gives My = +1.5 Nm at 25 N, -2.5 mm gives -1.0 Nm). Move against it. A moment about
    x means the part rests on one long wall: move away from it. With no moment the part is free
    or blocked on the walls' top; push on (+z) and leave the lateral error to vision.
    """
    q = np.zeros((N_STATES, N_ACTIONS))
    best = {"+x": 0, "-x": 1, "+y": 2, "-y": 3, "+z": 4, "-z": 5}
    for row in range(N_STATES):
        _, _, _, mx, my, _ = state_of(row)
        if my > 0:
            choice = "-x"
        elif my < 0:
            choice = "+x"
        elif mx > 0:
            choice = "+y"
        elif mx < 0:
            choice = "-y"
        else:
            choice = "+z"
        q[row, best[choice]] = 1.0
    return new_table(
        cell, "hand-made from the contact physics (skills.rl.qtable.hand_made_table)", q
    )


def save_policy(table: QTable, path: Path) -> Path:
    """Write the policy file atomically."""
    return write_json_atomic(
        path,
        {
            "format": FORMAT,
            "version": VERSION,
            "cell": table.cell,
            "encoding": {
                "force_threshold": table.force_threshold,
                "moment_threshold": table.moment_threshold,
                "components": ["Fx", "Fy", "Fz", "Mx", "My", "Mz"],
            },
            "actions": {"names": list(NAMES), "step": table.step},
            "made_by": table.made_by,
            "meta": table.meta,
            "versions": versions(),
            "q": table.q.round(6).tolist(),
        },
    )


def load_policy(path: Path, cell: Cell) -> QTable:
    """Read a policy file and check it fits ``cell``.

    Raises:
        ConfigError: missing, malformed, or made for another cell, encoding or action set.
    """
    path = Path(path)
    if not path.exists():
        raise ConfigError(
            f"{path}: no policy; make one with: python tools/train.py --cell {cell.path}"
        )
    data = read_input(path, MAX_POLICY_BYTES)
    try:
        doc = json.loads(data.decode("utf-8"))
        if not isinstance(doc, dict):
            raise ConfigError(f"{path}: not a policy file (a JSON object)")
        if doc.get("format") != FORMAT or doc.get("version") != VERSION:
            raise ConfigError(f"{path}: not a policy file of version {VERSION}")
        if list(doc["actions"]["names"]) != list(NAMES):
            raise ConfigError(f"{path}: action set {doc['actions']['names']}, expected {NAMES}")
        q = np.array(doc["q"], float)
        if q.shape != (N_STATES, N_ACTIONS):
            raise ConfigError(f"{path}: table is {q.shape}, expected {(N_STATES, N_ACTIONS)}")
        bad = np.argwhere(~np.isfinite(q))
        if len(bad):
            row, col = bad[0]
            raise ConfigError(
                f"{path}: the table holds {len(bad)} NaN or infinite "
                f"value{'s' if len(bad) > 1 else ''} (first: state {row}, action {NAMES[col]}); "
                "train it again"
            )
        table = QTable(
            q,
            doc["cell"],
            float(doc["encoding"]["force_threshold"]),
            float(doc["encoding"]["moment_threshold"]),
            float(doc["actions"]["step"]),
            str(doc["made_by"]),
            dict(doc.get("meta", {})),
        )
    except ConfigError:
        raise
    except (ValueError, KeyError, TypeError, AttributeError) as exc:
        raise ConfigError(f"{path}: malformed policy file ({exc})") from exc
    numbers = (table.force_threshold, table.moment_threshold, table.step)
    if not all(np.isfinite(v) and v > 0 for v in numbers):
        raise ConfigError(f"{path}: thresholds and step must be finite and > 0, got {numbers}")
    reason = table.fits(cell)
    if reason:
        raise ConfigError(f"{path}: {reason}; train one for this cell")
    return table


PUSH = NAMES.index("+z")  # along the insertion axis, into the slot


class Greedy:
    """Act greedily on a table; learn nothing (evaluation and deployment)."""

    reward_kind = "paper"  # how the node scores steps (it only matters to a learner)

    def __init__(self, table: QTable):
        self.table = table

    def act(self, state: tuple, rng: np.random.Generator, tried: frozenset = frozenset()) -> int:
        """Return the best action of ``state`` that is not in ``tried`` (actions that have not
        changed the contact where the part sits now); the best of all once all were tried.

        In the free state (no component over its threshold, after the investigative press
        too) the answer is to push on along the insertion axis (:data:`PUSH`), whatever the
        table holds: nothing touches the part, so no lateral step can follow from the wrench,
        and the table's value there is what training's noise made of a blind move.
        """
        if not any(state):
            return PUSH
        return self.table.greedy(state, rng, tried if len(tried) < N_ACTIONS else frozenset())

    def observe(self, state, action, reward, next_state, done) -> None:
        """Nothing to learn."""


class Learner(Greedy):
    """Act epsilon-greedily and apply the Bellman update (eq. 14) after every step."""

    def __init__(
        self,
        table: QTable,
        epsilon: float,
        learning_rate: float,
        discount: float,
        reward_kind: str = "paper",
    ):
        super().__init__(table)
        self.epsilon, self.learning_rate, self.discount = epsilon, learning_rate, discount
        self.reward_kind = reward_kind

    def act(self, state: tuple, rng: np.random.Generator, tried: frozenset = frozenset()) -> int:
        """Return an epsilon-greedy action (``tried`` is not used: exploration already varies
        the choice, and the update learns the greedy values whatever was chosen)."""
        return self.table.act(state, rng, self.epsilon)

    def observe(self, state, action, reward, next_state, done) -> None:
        """Update Q(state, action)."""
        self.table.update(
            state, action, reward, next_state, done, self.learning_rate, self.discount
        )


def as_policy(policy) -> Greedy:
    """Return ``policy`` as something with act/observe (a bare table acts greedily)."""
    return Greedy(policy) if isinstance(policy, QTable) else policy


HAND_MADE = "hand-made"  # the policy argument that asks for the hand-made table


def policy_folder(cell: Cell) -> Path:
    """Return where a cell's trained policy file lives."""
    return cell.directory / "policy"


def choose_policy(cell: Cell, path: str | None) -> QTable:
    """Return the policy: ``hand-made``, a file, or (default) the cell's trained file if any."""
    if path == HAND_MADE:
        return hand_made_table(cell)
    if path is not None:
        return load_policy(Path(path), cell)
    default = policy_folder(cell) / f"{cell.name}.json"
    return load_policy(default, cell) if default.exists() else hand_made_table(cell)
