"""The generated cell reference matches the schema."""

from pathlib import Path

from skills.apps.docs import render

ROOT = Path(__file__).resolve().parents[1]


def test_cell_reference_is_current():
    page = (ROOT / "docs" / "cell-reference.md").read_text(encoding="utf-8")
    assert page == render(), "run: python -m skills.apps.docs"
