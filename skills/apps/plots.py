"""Pictures of a run: force and moment over time (the paper's Fig. 5), and the tree."""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import py_trees  # noqa: E402

from skills.cell import Cell  # noqa: E402
from skills.files import save_figure_atomic  # noqa: E402

STATUS_COLOURS = {
    "SUCCESS": "#7fc97f",
    "FAILURE": "#f08080",
    "RUNNING": "#fdd49e",
    "INVALID": "#e0e0e0",
}


def read_log(path: Path) -> list[dict]:
    """Return a run log's tick records (the header left out), up to a line cut short."""
    records = []
    with open(path) as f:
        for line in f:
            line = line.strip()
            if line:
                try:
                    record = json.loads(line)
                except json.JSONDecodeError:
                    break  # a run cut short mid-line: plot what is complete
                if "header" not in record:
                    records.append(record)
    return records


def plot_wrench(log_path: Path, out: Path, cell: Cell) -> Path:
    """Plot Fz and Mx/My over time, estimated (solid) and true (dashed), presses shaded."""
    records = [r for r in read_log(log_path) if "wrench" in r]  # ticks, not the end line
    fig, axes = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
    if records:
        t = np.array([r["t"] for r in records])
        est = np.array([r["wrench"] for r in records])
        true = np.array([r["truth"]["wrench"] if "truth" in r else [np.nan] * 6 for r in records])
        pressing = np.array([r["motion"].startswith("press:running") for r in records])
        for ax in axes:
            _shade(ax, t, pressing)
        axes[0].plot(t, est[:, 2], color="C0", label="Fz estimated")
        axes[0].plot(t, true[:, 2], color="C0", ls="--", alpha=0.6, label="Fz true")
        thr = cell.contact.force_threshold
        axes[0].axhline(-thr, color="grey", lw=0.8, ls=":")
        axes[0].axhline(thr, color="grey", lw=0.8, ls=":", label=f"+-{thr:g} N")
        for k, name, colour in ((3, "Mx", "C2"), (4, "My", "C3")):
            axes[1].plot(t, est[:, k], color=colour, label=f"{name} estimated")
            axes[1].plot(t, true[:, k], color=colour, ls="--", alpha=0.6, label=f"{name} true")
        thr = cell.contact.moment_threshold
        axes[1].axhline(-thr, color="grey", lw=0.8, ls=":")
        axes[1].axhline(thr, color="grey", lw=0.8, ls=":", label=f"+-{thr:g} Nm")
    axes[0].set_ylabel("force, EE frame [N]")
    axes[1].set_ylabel("moment, EE frame [Nm]")
    axes[1].set_xlabel("robot time [s] (shaded: investigative presses)")
    for ax in axes:
        ax.legend(loc="upper left", fontsize=7, ncol=3)
        ax.grid(alpha=0.3)
    fig.suptitle(f"{cell.name}: contact wrench during the run")
    fig.tight_layout()
    save_figure_atomic(fig, out)
    plt.close(fig)
    return Path(out)


def _shade(ax, t: np.ndarray, mask: np.ndarray) -> None:
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(int), [0]])))
    for start, stop in zip(edges[::2], edges[1::2], strict=True):
        ax.axvspan(t[start], t[min(stop, len(t) - 1)], color="#c6dbef", alpha=0.6, lw=0)


def _layout(node, depth: int, x: list[float], out: list) -> float:
    """Place leaves left to right, parents over the middle of their children."""
    kids = (
        list(node.children)
        if not isinstance(node, py_trees.decorators.Decorator)
        else [node.decorated]
    )
    if not kids:
        pos = x[0]
        x[0] += 1.0
    else:
        pos = float(np.mean([_layout(k, depth + 1, x, out) for k in kids]))
    out.append((node, pos, depth, kids))
    return pos


def plot_tree(root: py_trees.behaviour.Behaviour, out: Path) -> Path:
    """Draw the tree (type, name, final status and message of each node) as a PNG."""
    placed: list = []
    _layout(root, 0, [0.0], placed)
    where = {id(n): (x, d) for n, x, d, _ in placed}
    width = max(x for _, x, _, _ in placed) + 1
    depth = max(d for _, _, d, _ in placed) + 1
    fig, ax = plt.subplots(figsize=(max(6, 2.3 * width), 1.5 * depth + 1))
    for _node, x, d, kids in placed:
        for kid in kids:
            kx, kd = where[id(kid)]
            ax.plot([x, kx], [-d, -kd], color="grey", lw=1, zorder=1)
    for node, x, d, _ in placed:
        kind = type(node).__name__
        label = f"{kind}\n{node.name.rpartition('.')[2]}"
        if node.feedback_message and node.status.value in ("FAILURE", "SUCCESS"):
            label += "\n" + _wrap(node.feedback_message)
        ax.text(
            x,
            -d,
            label,
            ha="center",
            va="center",
            fontsize=6.5,
            zorder=2,
            bbox={
                "boxstyle": "round,pad=0.4",
                "fc": STATUS_COLOURS.get(node.status.value, "#ffffff"),
                "ec": "#555555",
            },
        )
    ax.set_xlim(-0.7, width - 0.3)
    ax.set_ylim(-depth + 0.4, 0.6)
    ax.axis("off")
    handles = [plt.Rectangle((0, 0), 1, 1, fc=c) for c in STATUS_COLOURS.values()]
    ax.legend(handles, STATUS_COLOURS, loc="lower right", fontsize=7, ncol=4)
    fig.tight_layout()
    save_figure_atomic(fig, out)
    plt.close(fig)
    return Path(out)


def _wrap(text: str, width: int = 34, lines: int = 3) -> str:
    words, out, line = text.split(), [], ""
    for w in words:
        if len(line) + len(w) + 1 > width:
            out.append(line)
            line = w
        else:
            line = f"{line} {w}".strip()
    out.append(line)
    return "\n".join(out[:lines]) + ("..." if len(out) > lines else "")
