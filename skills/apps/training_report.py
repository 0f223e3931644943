"""Training as a command: checkpoints, the policy file, the learning curve, a summary."""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")  # charts are written to files: no display needed
import matplotlib.pyplot as plt  # noqa: E402

from skills.apps.cli import refuse_installed
from skills.apps.training import Episode, train
from skills.cell import Cell
from skills.errors import SkillsError
from skills.files import save_figure_atomic, writing
from skills.rl.qtable import save_policy
from skills.teach_data import load_teach


def policy_path(cell: Cell) -> Path:
    """Return where a cell's trained policy lives."""
    return cell.directory / "policy" / f"{cell.name}.json"


def plot_learning_curve(history: list[Episode], out: Path, title: str) -> Path:
    """Plot each episode's return and the running success rate."""
    returns = np.array([e.episode_return for e in history])
    success = np.array([e.success for e in history], float)
    window = max(1, min(50, len(history) // 5))
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(returns, color="C0", alpha=0.35, lw=0.8, label="return per episode")
    _running_mean(ax, returns, window, "C0", f"return, mean of {window}")
    ax.set_xlabel("episode")
    ax.set_ylabel("return")
    ax2 = ax.twinx()
    _running_mean(ax2, success, window, "C2", f"success rate, mean of {window}")
    ax2.set_ylim(0, 1.05)
    ax2.set_ylabel("success rate")
    lines = ax.get_legend_handles_labels()
    lines2 = ax2.get_legend_handles_labels()
    ax.legend(lines[0] + lines2[0], lines[1] + lines2[1], loc="lower right", fontsize=8)
    ax.set_title(title)
    fig.tight_layout()
    save_figure_atomic(fig, out)
    plt.close(fig)
    return out


def train_and_save(
    cell: Cell,
    episodes: int | None,
    max_steps: int | None,
    seed: int,
    out: Path | None,
    fresh: bool,
    workers: int = 1,
    reward_kind: str = "paper",
    teach_dir: Path | None = None,
) -> str:
    """Train, write the policy file and its learning curve; return a summary. ``episodes`` and
    ``max_steps`` None: the cell's (``rl.episodes``, ``rl.max_steps``). ``teach_dir``: the
    simulated cell's teach data (default: the cell's teach folder).

    Raises:
        ConfigError: the policy would go into the installed package's own cells.
        BusyError: another process is training into the same policy file.
    """
    teach = load_teach(cell, teach_dir)
    out = Path(out) if out is not None else policy_path(cell)
    refuse_installed(out, "--out FILE.json")
    episodes = cell.rl.episodes if episodes is None else episodes
    max_steps = cell.rl.max_steps if max_steps is None else max_steps
    run = (episodes, max_steps, seed, out, fresh, workers, reward_kind, teach_dir)
    with writing(out, "policy"):
        return _train_and_save(cell, teach, *run)


def _train_and_save(
    cell, teach, episodes, max_steps, seed, out, fresh, workers, reward_kind, teach_dir=None
):
    checkpoint = out.with_suffix(".checkpoint.json")
    if fresh and checkpoint.exists():
        checkpoint.unlink()
    try:
        return _run_and_save(
            cell, teach, episodes, max_steps, seed, out, checkpoint, workers, reward_kind, teach_dir
        )
    except OSError as exc:  # a full disk, say: the last checkpoint is whole (atomic writes)
        done = _episodes_in(checkpoint)
        kept = (
            f"the checkpoint of its first {done} episodes is kept ({checkpoint})"
            if done
            else "no checkpoint was written yet"
        )
        raise SkillsError(
            f"{exc.filename or out}: {exc.strerror or exc}; training stopped, {kept}: make room "
            "and run the same command again to go on from there"
        ) from exc


def _episodes_in(checkpoint: Path) -> int:
    try:
        return int(json.loads(checkpoint.read_text())["episodes_done"])
    except (OSError, ValueError, KeyError, TypeError):
        return 0


def _run_and_save(
    cell, teach, episodes, max_steps, seed, out, checkpoint, workers, reward_kind, teach_dir=None
):
    table, history, wall = train(
        cell,
        teach,
        episodes,
        max_steps,
        seed,
        checkpoint,
        workers=workers,
        teach_dir=teach_dir,
        reward_kind=reward_kind,
    )
    last = history[-100:]
    table.meta = {
        "episodes": episodes,
        "max_steps": max_steps,
        "seed": seed,
        "workers": workers,
        "reward": reward_kind,
        "wall_s": round(wall, 1),
        "teach_created": teach.created,
        "success_last_100": float(np.mean([e.success for e in last])),
        "mean_steps_last_100": float(np.mean([e.steps for e in last])),
    }
    save_policy(table, out)
    curve = plot_learning_curve(history, out.with_suffix(".png"), f"{cell.name}: training")
    checkpoint.unlink(missing_ok=True)
    return (
        f"\ntrained {episodes} episodes in {wall:.0f} s: success over the last 100 "
        f"{table.meta['success_last_100']:.0%}, {table.meta['mean_steps_last_100']:.1f} steps "
        f"on average\npolicy: {out}\nlearning curve: {curve}"
    )


def _running_mean(ax, values: np.ndarray, window: int, color: str, label: str) -> None:
    """Plot the mean of each ``window`` consecutive values (nothing if there are fewer)."""
    if len(values) >= window:
        kernel = np.ones(window) / window
        ax.plot(
            np.arange(window - 1, len(values)),
            np.convolve(values, kernel, "valid"),
            color=color,
            label=label,
        )


def train_on_ray(jobs: list, settings: tuple, address: str | None = None) -> list[str]:
    """Train each (cell, seed, policy file) of ``jobs`` as a task of its own on a Ray cluster
    (``settings``: episodes, max steps, fresh, workers, reward, teach folder, as
    :func:`train_and_save` takes them); return the summaries in job order. The tables are
    those a local run of the same job makes.

    Raises:
        SkillsError: Ray is not installed, the cluster cannot be reached, or a task failed.
    """
    from skills.apps.pool import ray_cluster

    episodes, max_steps, fresh, workers, reward, teach = settings
    with ray_cluster(address) as ray:
        task = ray.remote(num_cpus=workers)(_train_task)
        refs = [
            task.remote(str(cell.path), episodes, max_steps, seed,
                        None if out is None else str(out), fresh, workers, reward,
                        None if teach is None else str(teach))  # fmt: skip
            for cell, seed, out in jobs
        ]
        try:
            return ray.get(refs)
        except ray.exceptions.RayTaskError as exc:
            raise SkillsError(f"a training task failed on the cluster: {exc}") from None


def _train_task(cell_path, episodes, max_steps, seed, out, fresh, workers, reward, teach) -> str:
    """One Ray task: train one cell with one seed, the policy written where it would be here."""
    from skills.cell import load_cell

    cell = load_cell(cell_path)
    out = None if out is None else Path(out)
    teach = None if teach is None else Path(teach)
    return train_and_save(cell, episodes, max_steps, seed, out, fresh, workers, reward, teach)
