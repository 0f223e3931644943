"""Training resumes only a checkpoint of the same run: anything else is one line, and --fresh."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

from skills.apps import training
from skills.errors import ConfigError
from skills.teach_data import teach_folder
from tests.conftest import ROOT


@pytest.fixture
def key(ram_cell):
    return training.checkpoint_key(ram_cell, teach_folder(ram_cell), 50, 2, 2, "step-cost")


def _write(path, key, done=4, q=None, **changes):
    doc = {
        "format": training.CHECKPOINT_FORMAT,
        "key": {**key, **changes},
        "episodes_done": done,
        "q": (np.zeros((729, 6)) if q is None else q).tolist(),
        "history": [
            {"success": True, "steps": 3, "presses": 2, "episode_return": -1.0, "sim_s": 4.0}
        ]
        * done,  # fmt: skip
    }
    path.write_text(json.dumps(doc))
    return path


def test_the_same_run_resumes(key, tmp_path):
    found = training.resume(_write(tmp_path / "c.json", key), key, 500)
    assert len(found["history"]) == 4 and found["q"].shape == (729, 6)


@pytest.mark.parametrize(
    ("changes", "says"),
    [
        ({"max_steps": 5}, "max_steps 5, now 50"),
        ({"seed": 0}, "seed 0, now 2"),
        ({"workers": 1}, "workers 1, now 2"),
        ({"reward": "paper"}, "reward 'paper', now 'step-cost'"),
        ({"cell_sha256": "0" * 64}, "cell_sha256 '000"),
        ({"teach_sha256": "0" * 64}, "teach_sha256 '000"),
        ({"skills": "0.1.0"}, "skills '0.1.0'"),
    ],
)
def test_a_checkpoint_of_another_run_is_refused_with_what_differs(key, tmp_path, changes, says):
    path = _write(tmp_path / "c.json", key, **changes)
    with pytest.raises(ConfigError, match="another run") as info:
        training.resume(path, key, 500)
    assert says in str(info.value) and "--fresh" in str(info.value)


def test_the_key_follows_the_cells_and_teach_datas_contents(ram_cell, tmp_path, key):
    copy = tmp_path / "teach"
    shutil.copytree(teach_folder(ram_cell), copy)
    assert training.checkpoint_key(ram_cell, copy, 50, 2, 2, "step-cost") == key
    meta = json.loads((copy / "teach.json").read_text())
    meta["created"] = "another day"
    (copy / "teach.json").write_text(json.dumps(meta))
    changed = training.checkpoint_key(ram_cell, copy, 50, 2, 2, "step-cost")
    assert changed["teach_sha256"] != key["teach_sha256"]


@pytest.mark.parametrize(
    ("content", "says"),
    [
        ("{not json", "unreadable checkpoint"),
        ("", "unreadable checkpoint"),
        ('{"key": {}}', "unreadable checkpoint"),
        ("[1, 2]", "unreadable checkpoint"),
    ],
)
def test_a_corrupt_checkpoint_is_one_line(key, tmp_path, content, says):
    path = tmp_path / "c.json"
    path.write_text(content)
    with pytest.raises(ConfigError, match=says) as info:
        training.resume(path, key, 500)
    assert "\n" not in str(info.value) and "--fresh" in str(info.value)


def test_more_episodes_done_than_asked_is_refused(key, tmp_path):
    with pytest.raises(ConfigError, match="20 episodes done already, more than the 6"):
        training.resume(_write(tmp_path / "c.json", key, done=20), key, 6)


def test_a_table_with_nan_is_refused(key, tmp_path):
    q = np.zeros((729, 6))
    q[3, 1] = np.nan
    with pytest.raises(ConfigError, match="NaN"):
        training.resume(_write(tmp_path / "c.json", key, q=q), key, 500)


def test_train_on_another_runs_checkpoint_is_one_line_and_exit_2(key, tmp_path):
    out = tmp_path / "ram.json"
    _write(out.with_suffix(".checkpoint.json"), key, max_steps=50)  # this run: --max-steps 5
    args = ["--cell", "cells/ram.yaml", "--out", str(out), "--episodes", "6", "--max-steps", "5",
            "--seed", "2", "--workers", "2"]  # fmt: skip
    done = subprocess.run(
        [sys.executable, "tools/train.py", *args], cwd=ROOT, capture_output=True, text=True
    )
    errors = [line for line in done.stderr.splitlines() if line.startswith("error")]
    assert done.returncode == 2 and len(errors) == 1, done.stderr
    assert "max_steps 50, now 5" in errors[0] and not out.exists()
