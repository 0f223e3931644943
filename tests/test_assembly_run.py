"""Whole assembly runs through tools/run.py's path: a result per part, the faults, bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from skills.apps.assembly import run_assembly
from skills.assembly import load_assembly

ROOT = Path(__file__).resolve().parents[1]
ASSEMBLY = ROOT / "cells" / "assembly.yaml"
TREE = ROOT / "trees" / "assemble.yaml"
pytestmark = pytest.mark.sim


def test_an_empty_pocket_is_skipped_and_the_rest_are_seated(tmp_path):
    result = run_assembly(load_assembly(ASSEMBLY), TREE, 1, tmp_path, empty=("dimm_b",))
    parts = {p["name"]: p for p in result.parts}
    assert parts["dimm_b"]["skipped"] == "pocket dimm_b is empty" and not parts["dimm_b"]["success"]
    dimm = parts["dimm_a"]
    assert dimm["success"] and dimm["seated_truth"], dimm
    assert 0 < dimm["cycle_s"] < 60 and dimm["max_contact_force_n"] < 60
    assert 0 <= dimm["slip_mm"] < 1
    m2 = parts["m2"]  # tried after the skipped slot, judged as the simulator judges it
    assert m2["cycle_s"] > 0 or not m2["success"]
    assert m2["success"] == m2["seated_truth"], m2
    assert not result.success  # not every part is seated
    assert result.seated == 1 + m2["success"]
    run = Path(result.run_dir)
    for slot in ("dimm_a", "dimm_b", "m2"):
        assert (run / f"log-{slot}.jsonl").exists() and (run / f"wrench-{slot}.png").exists()
    summary = json.loads((run / "summary.json").read_text())
    assert summary["seated"] == result.seated and len(summary["parts"]) == 3


def test_a_dropped_part_stops_the_assembly_and_says_where(tmp_path):
    result = run_assembly(load_assembly(ASSEMBLY), TREE, 1, tmp_path, drop="dimm_a")
    assert not result.success and result.seated == 0
    assert "gone from the hand" in result.message and "backed off" in result.message
    assert re_where(result.message)


def re_where(message: str) -> bool:
    import re

    return re.search(r"at \(-?\d\.\d{3}, -?\d\.\d{3}, -?\d\.\d{3}\) m", message) is not None


def _run(*args):
    return subprocess.run(
        [sys.executable, str(ROOT / "tools" / "run.py"), *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )


@pytest.mark.parametrize(
    ("fault", "says"),
    [
        ("empty_pocket=dimm_c", "no slot 'dimm_c'"),
        ("camera_black=1", "an assembly takes empty_pocket and dropped_part"),
    ],
)
def test_a_bad_assembly_fault_is_one_line_and_exit_2(fault, says):
    done = _run("trees/assemble.yaml", "--cell", "cells/assembly.yaml", "--fault", fault)
    assert done.returncode == 2, done.stderr
    assert done.stderr.count("\n") == 1 and says in done.stderr


def test_an_assembly_naming_a_missing_part_cell_is_one_line_and_exit_2(tmp_path):
    import shutil

    shutil.copytree(ROOT / "cells" / "assets", tmp_path / "assets")
    text = ASSEMBLY.read_text().replace("cell: ssd.yaml\n    pose", "cell: nvme.yaml\n    pose")
    assert "nvme.yaml" in text
    (tmp_path / "assembly.yaml").write_text(text)
    done = _run("trees/assemble.yaml", "--cell", str(tmp_path / "assembly.yaml"))
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1 and "part cell that does not exist" in done.stderr
