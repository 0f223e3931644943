"""The set-up path of docs/setting-up.md on the simulated cell: a cell with no taught poses and a
mount typed wrong becomes a working cell with the tools alone."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from skills.apps.commands import calibrate, run, teach
from skills.cell import load_cell

ROOT = Path(__file__).resolve().parents[1]


def _untaught_copy(tmp_path: Path) -> Path:
    """The RAM cell without its taught: section, beside its assets and trained policy."""
    folder = tmp_path / "cell"
    shutil.copytree(ROOT / "cells" / "assets", folder / "assets")
    shutil.copytree(ROOT / "cells" / "policy", folder / "policy")
    text = (ROOT / "cells" / "ram.yaml").read_text()
    start = text.index("\ntaught:\n")
    end = text.index("\n\n", start + 1)
    path = folder / "ram.yaml"
    path.write_text(text[:start] + text[end:])
    return path


def _json(main, argv, capsys) -> tuple[int, dict]:
    code = main(argv)
    out, err = capsys.readouterr()
    assert code == 0, err
    return code, json.loads(out.strip().splitlines()[-1])


@pytest.mark.sim
def test_a_cell_with_no_taught_poses_and_a_wrong_mount_is_set_up_by_the_tools(tmp_path, capsys):
    path = _untaught_copy(tmp_path)
    cell = load_cell(path)
    assert cell.taught.global_view is None and cell.taught.detailed_view is None
    runs = str(tmp_path / "runs")
    # the camera's true mount is 5 mm and 2 deg off what the file says
    argv = ["--cell", str(path), "--true-mount-offset", "5", "2", "--write", "--json"]
    _, calibrated = _json(calibrate.main, [*argv, "--runs", runs], capsys)
    assert calibrated["mount_error_mm"] <= 0.3 and calibrated["mount_error_deg"] <= 0.1
    _, taught = _json(teach.main, ["--cell", str(path), "--guide", "--yes", "--json"], capsys)
    assert taught["seat_error_mm"] <= 0.3
    assert Path(taught["teach_dir"]) == path.parent / "teach" / "ram"
    argv = ["trees/insert.yaml", "--cell", str(path), "--seed", "4", "--quiet", "--json"]
    _, result = _json(run.main, [*argv, "--runs", runs], capsys)
    assert result["success"] and result["seated_truth"]


@pytest.mark.sim
def test_training_takes_the_simulated_cells_teach_data_from_a_folder_of_its_own(tmp_path, capsys):
    from skills.apps.commands import train

    teach_dir = tmp_path / "sim-teach"
    shutil.copytree(ROOT / "cells" / "teach" / "ram", teach_dir)
    out = tmp_path / "ram.json"
    argv = ["--cell", "cells/ram.yaml", "--episodes", "2", "--max-steps", "3", "--out", str(out)]
    assert train.main([*argv, "--teach", str(teach_dir)]) == 0, capsys.readouterr().err
    assert json.loads(out.read_text())["meta"]
    assert train.main([*argv, "--teach", str(tmp_path / "none"), "--fresh"]) == 2
    assert "tools/teach.py" in capsys.readouterr().err


@pytest.mark.sim
def test_training_runs_the_cells_own_episodes_unless_told_otherwise(tmp_path):
    import dataclasses

    from skills.apps.commands import train

    cell = load_cell(ROOT / "cells" / "ram.yaml")
    cell = dataclasses.replace(cell, rl=dataclasses.replace(cell.rl, episodes=2))
    settings = (3, False, 1, "step-cost", None)  # max steps, fresh, workers, reward, teach
    for episodes, expected in ((None, 2), (3, 3)):
        out = tmp_path / f"ram-{expected}.json"
        train._train_one(cell, 0, out, episodes, *settings)
        assert json.loads(out.read_text())["meta"]["episodes"] == expected


def test_teach_data_taken_before_a_calibration_is_refused_as_stale(tmp_path):
    from skills.apps.calibrate import write_mount
    from skills.errors import ConfigError
    from skills.teach_data import load_teach
    from skills.transforms import pose_matrix

    path = _untaught_copy(tmp_path)
    shutil.copytree(ROOT / "cells" / "teach" / "ram", path.parent / "teach" / "ram")
    load_teach(load_cell(path))  # taught with the file's mount: fine
    write_mount(path, pose_matrix((0.0652, 0.0004, -0.0897), (0.2, -25.1, 0.1)))
    with pytest.raises(ConfigError) as error:
        load_teach(load_cell(path))
    message = str(error.value)
    assert "taught with the camera mounted 0.54 mm and 0.277 deg from the cell's" in message
    assert message.endswith(f"tools/teach.py --cell {path} --guide --force")


def test_the_hint_for_missing_teach_data_names_the_guided_teach_and_the_folder(tmp_path):
    from skills.errors import ConfigError
    from skills.teach_data import load_teach

    path = _untaught_copy(tmp_path)
    with pytest.raises(ConfigError, match=r"make it with: .*tools/teach.py --cell .* --guide$"):
        load_teach(load_cell(path))
    other = tmp_path / "sim-teach"
    with pytest.raises(ConfigError, match=f"--guide --out {other}$"):
        load_teach(load_cell(path), other)
