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


def render() -> str:
    """Return the reference page."""
    rows = [r for r in describe_schema(Cell) if r[0] != "path"]
    return HEADER + "".join(f"| `{k}` | {t} | {u} | {d} |\n" for k, t, u, d in rows)


def main() -> int:
    out = Path(__file__).resolve().parents[2] / "docs" / "cell-reference.md"
    out.write_text(render(), encoding="utf-8")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
