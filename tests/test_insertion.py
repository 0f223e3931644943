"""The whole skill on the simulated cell: teach, then run the tree to a seated part."""

from __future__ import annotations

import json

import pytest

from skills.apps.insertion import run_insertion
from skills.apps.teach import teach_in_simulation
from skills.teach_data import load_teach
from tests.conftest import ROOT


@pytest.mark.sim
@pytest.mark.parametrize("cell_name", ["ram", "ssd"])
def test_teach_then_insert(cell_name, request, tmp_path):
    cell = request.getfixturevalue(f"{cell_name}_cell")
    folder, summary = teach_in_simulation(cell, 0, tmp_path / "teach", force=False)
    teach = load_teach(cell, folder)
    assert (folder / "features.png").stat().st_size > 10_000
    assert teach.g_x_d[2, 3] > 0.3  # the detailed view is ~0.39 m further along the EE z
    result = run_insertion(
        cell, ROOT / "trees" / "insert.yaml", 1, tmp_path / "runs", teach_dir=folder
    )
    assert result.success, result.message
    assert result.seated_truth
    assert result.inserted_depth_mm >= cell.slot.success_depth * 1000
    run = tmp_path / "runs" / result.run_dir.split("/")[-1]
    assert (run / "wrench.png").exists() and (run / "tree.png").exists()
    lines = (run / "log.jsonl").read_text().splitlines()
    assert len(lines) > 100
    header = json.loads(lines[0])["header"]
    assert header["seed"] == 1 and header["versions"]["mujoco"]  # what made the run, first
    assert {"t", "phase", "changed", "pose", "wrench", "truth"} <= json.loads(lines[-3]).keys()
    assert {"timeline", "phases", "start"} <= json.loads(lines[-2]).keys()  # where the time went
    last = json.loads(lines[-1])
    assert (last["result"], last["message"]) == ("SUCCESS", result.message)
    assert last["t"] == pytest.approx(result.sim_s, abs=0.001)  # the run's robot time, ended


@pytest.mark.sim
def test_teach_refuses_to_overwrite(ram_cell, tmp_path):
    from skills.errors import ConfigError

    teach_in_simulation(ram_cell, 0, tmp_path / "t", force=False)
    with pytest.raises(ConfigError, match="--force"):
        teach_in_simulation(ram_cell, 0, tmp_path / "t", force=False)
