"""Write docs/cell-reference.md from the cell schema: ``python -m skills.apps.docs``."""

from __future__ import annotations

from pathlib import Path

from skills.cell import Cell
from skills.config import describe_schema

HEADER = """# Cell file reference

Generated from `skills/cell.py` by `python -m skills.apps.docs`; do not edit by hand. A key is
required unless its row says `optional` or gives a default; inside an optional section that is
given, its required keys are required. Unknown keys are errors. Units are SI. Frames: `base`
(robot base), board (top-surface centre), slot (origin at the centre of the slot opening, z out
of the slot, x along it), EE (Franka's tool point, z along the insertion direction). What a real
cell's file must give, what the simulator needs besides, and where each number of the shipped
cells comes from: [cells.md](cells.md).

| key | type | unit and limits | meaning |
|---|---|---|---|
"""


ASSEMBLY_HEADER = """
## Assembly file reference

An assembly (`cells/assembly.yaml`) is a file of its own: the board its slots share, each slot
with the part cell it takes, the tray of pockets the parts are picked from, and the grasp. A
slot's part, slot geometry, contact, press and method constants are its part cell's; the robot
(camera, controller, safety, reflexes, home pose) is the first slot's part cell's, and the part
cells of one assembly must agree on it. Frames: the tray's top-surface centre (z up); a
pocket's floor centre (z up out of it, x along it). Where each number comes from:
[cells.md](cells.md#assemblies).

| key | type | unit and limits | meaning |
|---|---|---|---|
"""


def render() -> str:
    """Return the reference page."""
    from skills.assembly import AssemblyFile, Pocket, SlotEntry
    from skills.cell import Notch

    cell_rows = _with_items(describe_schema(Cell), {"part.notches": Notch})
    assembly_rows = _with_items(
        describe_schema(AssemblyFile), {"slots": SlotEntry, "tray.pockets": Pocket}
    )
    return HEADER + _table(r for r in cell_rows if r[0] != "path") + ASSEMBLY_HEADER + _table(
        assembly_rows
    )


def _with_items(rows, items: dict) -> list:
    """The rows, each list's item keys under it (``key[].name``)."""
    out = []
    for row in rows:
        out.append(row)
        item = items.get(row[0])
        if item is not None:
            out += describe_schema(item, f"{row[0]}[].")
    return out


def _table(rows) -> str:
    """Markdown rows; a ``|`` inside a cell is escaped, or it would split the cell."""
    return "".join(
        "| " + " | ".join([f"`{k}`", *(c.replace("|", "\\|") for c in (t, u, d))]) + " |\n"
        for k, t, u, d in rows
    )


def main() -> int:
    docs = Path(__file__).resolve().parents[2] / "docs"
    out = docs / "cell-reference.md"
    out.write_text(render(), encoding="utf-8")
    from skills.apps.plots import plot_outline
    from skills.cell import load_cell

    for name in ("ssd", "pcie"):  # the sign conventions, on a negative and a two-piece part
        cell = load_cell(docs.parent / "cells" / f"{name}.yaml")
        picture = plot_outline(cell, docs / f"outline-{name}.png")
        print(f"wrote {picture}")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
