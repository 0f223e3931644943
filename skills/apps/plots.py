"""Pictures of a run: force and moment over time (the paper's Fig. 5), and the tree."""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.patches  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import py_trees  # noqa: E402

from skills import outline  # noqa: E402
from skills.apps.metrics import PHASES  # noqa: E402
from skills.cell import Cell  # noqa: E402
from skills.files import save_figure_atomic  # noqa: E402
from skills.rl.encoding import at_edge  # noqa: E402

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
    """Plot Fz and Mx/My over time, estimated (solid) and true (dashed), presses shaded; the
    moments about the part's edge centre, as the contact state reads them, with the
    thresholds."""
    log = read_log(log_path)
    records = [r for r in log if "wrench" in r]  # ticks, not the end lines
    phases = next((r for r in log if "timeline" in r), None)
    fig, axes = plt.subplots(3, 1, figsize=(9, 7.5), sharex=True, height_ratios=(3, 3, 2))
    shown = "investigative presses"
    if records and phases:  # the run's phases (a log written before they were: the presses)
        span = (records[0]["t"], records[-1]["t"])  # an assembly's log: this slot's ticks
        _shade_phases(axes, phases["timeline"], phases["start"], span)
        shown = "the run's phases"
    if records:
        t = np.array([r["t"] for r in records])
        est = np.array([r["wrench"] for r in records])
        true = np.array([r["truth"]["wrench"] if "truth" in r else [np.nan] * 6 for r in records])
        edge = outline.edge_in_ee(cell.part)[:3, 3]
        est, true = (np.array([at_edge(w, edge) for w in ws]) for ws in (est, true))
        if not phases:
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
        _plot_depth(axes[2], log, records, t, cell)
    axes[0].set_ylabel("force, EE frame [N]")
    axes[1].set_ylabel("moment about the edge,\nEE frame [Nm]")
    axes[2].set_ylabel("depth in the slot [mm]")
    axes[2].set_xlabel(f"robot time [s] (shaded: {shown})")
    for ax in axes:
        ax.legend(loc="upper left", fontsize=7, ncol=3)
        ax.grid(alpha=0.3)
    if phases:  # which shade is which phase, under the title
        handles = [
            matplotlib.patches.Patch(color=PHASE_COLOURS[p], label=p)
            for p in PHASES
            if any(seg[1] == p for seg in phases["timeline"])
        ]
        fig.legend(
            handles=handles,
            loc="upper center",
            bbox_to_anchor=(0.5, 0.955),
            ncol=len(handles),
            fontsize=7,
            frameon=False,
        )
    fig.suptitle(f"{cell.name}: contact wrench and depth during the run")
    fig.tight_layout(rect=(0, 0, 1, 0.95))  # room for the phases under the title
    save_figure_atomic(fig, out)
    plt.close(fig)
    return Path(out)


def _plot_depth(ax, log: list[dict], records: list[dict], t: np.ndarray, cell: Cell) -> None:
    """The part's depth in the slot: true (simulation), and the robot's at each fine-insert
    step; the success depth dotted."""
    true = [r["truth"]["depth"] * 1000 if "truth" in r else np.nan for r in records]
    if not np.all(np.isnan(true)):
        ax.plot(t, true, color="C4", ls="--", alpha=0.7, label="true")
    steps = [r["step"] for r in log if "step" in r]
    if steps:
        at, depth = [s["t"] for s in steps], [s["depth_mm"] for s in steps]
        ax.plot(at, depth, "o", color="C4", ms=4, label="the robot's, at each step")
    ax.axhline(cell.slot.success_depth * 1000, color="grey", lw=0.8, ls=":", label="seated")
    ax.set_ylim(-6.0, cell.slot.success_depth * 1000 + 3.0)  # the last few mm above the slot


# One light colour a phase (skills.apps.metrics.PHASES), shaded behind the wrench.
PHASE_COLOURS = dict(
    zip(PHASES, [matplotlib.colormaps["Set3"](i) for i in range(len(PHASES))], strict=True)
)
PHASE_COLOURS["other"] = (0.95, 0.95, 0.95, 1.0)


def _shade_phases(axes, timeline: list, start: float, span: tuple[float, float]) -> None:
    """Shade each stretch of the run by its phase within ``span`` [s] of robot time;
    ``start`` is the run's first robot time."""
    for _node, phase, t0, t1 in timeline:
        a, b = max(start + t0, span[0]), min(start + t1, span[1])
        if b <= a:
            continue
        for ax in axes:
            ax.axvspan(a, b, color=PHASE_COLOURS.get(phase, "white"), lw=0)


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


def plot_outline(cell: Cell, out: Path) -> Path:
    """Draw the part's outline over its slot, face on, with the sign conventions: distances
    along the edge from the edge's centre, positive along the EE's x (the slot's x); the
    notches, the key, the tool point and the centre of mass where the cell puts them."""
    from matplotlib.patches import Rectangle

    from skills.sim.scene import slot_geoms

    part = cell.part
    fig, ax = plt.subplots(figsize=(9, 4.8))
    mm = 1000.0
    for p in outline.pieces(part):
        x, z = p.centre[0] - p.half[0], -(p.centre[2] + p.half[2])  # up: away from the slot
        ax.add_patch(Rectangle((x * mm, z * mm), 2 * p.half[0] * mm, 2 * p.half[2] * mm,
                               color="#2e8b57", alpha=0.85, lw=0))
    for name, half, centre, _ in slot_geoms(cell):
        if name.startswith(("slot_wall", "slot_lead")):
            continue  # the long walls stand in front of and behind the card: not drawn
        x, z = centre[0] - half[0], centre[2] - half[2]
        ax.add_patch(Rectangle((x * mm, z * mm), 2 * half[0] * mm, 2 * half[2] * mm,
                               color="#333a44", alpha=0.8, lw=0))
    top = part.total_height * mm
    ax.axhline(0, color="grey", lw=0.6, ls=":")
    low = -cell.slot.depth * mm - cell.slot.wall_thickness * mm  # under the slot's floor
    ax.annotate("", xy=(15, low - 12), xytext=(0, low - 12),
                arrowprops={"arrowstyle": "->", "color": "C3"})
    ax.text(16, low - 12, "+x (EE x = slot x)", color="C3", va="center", fontsize=8)
    ax.plot([0], [0], "o", color="C3")
    ax.text(0, 0.02 * top, " edge centre: 0", color="C3", fontsize=8)
    for k, n in enumerate(part.notches):
        y = (0.2 + 0.08 * k) * top
        ax.annotate("", xy=(n.offset * mm, y), xytext=(0, y),
                    arrowprops={"arrowstyle": "->", "color": "C0"})
        ax.text(n.offset * mm, y, f" notch offset {n.offset * mm:+.2f} mm", color="C0",
                fontsize=8, va="bottom", ha="left" if n.offset >= 0 else "right")
    key = cell.slot.key_offset * mm
    ax.annotate("", xy=(key, low - 5), xytext=(0, low - 5),
                arrowprops={"arrowstyle": "->", "color": "C1"})
    ax.text(key, low - 5, f" key offset {key:+.2f} mm ", color="C1", fontsize=8, va="center",
            ha="left" if key >= 0 else "right")
    tcp = (part.grip.along * mm, part.tcp_to_edge * mm)
    ax.plot(*tcp, "+", color="k", ms=12, mew=2)
    ax.text(tcp[0], tcp[1], f"  tool point: grip.along {tcp[0]:+.1f}, tcp_to_edge {tcp[1]:.1f} mm",
            fontsize=8, va="center")
    c = part.center_of_mass
    ax.plot(c.along * mm, c.above_edge * mm, "x", color="C4", ms=9, mew=2)
    ax.text(c.along * mm, c.above_edge * mm, "  centre of mass", color="C4", fontsize=8,
            va="top")
    xs = [p.centre[0] + s * p.half[0] for p in outline.pieces(part) for s in (-1, 1)]
    left, right = min(xs) * mm, max(xs) * mm
    pad = max(0.25 * (right - left), 45.0)  # [mm] room for the labels
    ax.set_xlim(left - pad, right + pad)
    ax.set_ylim(low - 18, top + 8)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("along the edge [mm]")
    ax.set_ylabel("up from the insertion edge [mm]")
    ax.set_title(f"{cell.name}: the part's outline over its slot, seen from the EE's +y side")
    ax.grid(alpha=0.2)
    fig.tight_layout()
    save_figure_atomic(fig, out)
    plt.close(fig)
    return Path(out)
