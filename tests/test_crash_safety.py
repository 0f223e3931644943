"""Teach data and training survive being stopped at the worst moment, and a full disk."""

from __future__ import annotations

import errno
import os
import shutil

import pytest

from skills import files
from skills.apps import training, training_report
from skills.errors import SkillsError
from skills.teach_data import load_teach, save_teach, teach_folder


@pytest.fixture
def taught(ram_cell, tmp_path):
    """A copy of the RAM cell's teach data, in a folder of the test's own."""
    folder = tmp_path / "teach" / "ram"
    shutil.copytree(teach_folder(ram_cell), folder)
    return folder


def test_a_swap_stopped_between_its_renames_is_undone_on_the_next_load(ram_cell, taught):
    os.replace(taught, taught.with_name(".ram.old"))  # the first rename done, then killed
    data = load_teach(ram_cell, taught)
    assert data.cell_name == "ram" and (taught / "teach.json").exists()
    assert not taught.with_name(".ram.old").exists()


def test_the_next_teach_undoes_a_stopped_swap_and_clears_stale_temporaries(ram_cell, taught):
    data = load_teach(ram_cell, taught)
    os.replace(taught, taught.with_name(".ram.old"))
    stale = [taught.with_name(f".ram.{n}") for n in ("a1b2", "c3d4")]  # mkdtemp's, left behind
    for folder in stale:
        folder.mkdir()
    lock = taught.with_name(".ram.lock")
    lock.write_text("")
    with pytest.raises(Exception, match="teach data exists"):  # the old data is back first
        save_teach(data, taught, None, force=False)
    save_teach(data, taught, None, force=True)
    assert not any(f.exists() for f in stale) and lock.exists()
    assert load_teach(ram_cell, taught).created == data.created


def test_a_failed_write_names_its_file_and_keeps_the_old_one(tmp_path, monkeypatch):
    path = tmp_path / "ram.json"
    path.write_text("old")

    def full(*args):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(files.os, "replace", full)
    with pytest.raises(OSError, match="No space left on device") as info:
        files.write_atomic(path, "new")
    assert info.value.filename == str(path)
    assert path.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["ram.json"]


@pytest.mark.sim
def test_training_on_a_full_disk_keeps_its_checkpoint_and_says_so(ram_cell, tmp_path, monkeypatch):
    monkeypatch.setattr(training, "CHECKPOINT_EVERY", 1)

    def full(table, path):
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr(training_report, "save_policy", full)
    out = tmp_path / "ram.json"
    with pytest.raises(SkillsError) as info:
        training_report.train_and_save(ram_cell, 2, 2, 0, out, False, 1, "step-cost")
    message = str(info.value)
    assert message.startswith(f"{out}: No space left on device; training stopped")
    assert "the checkpoint of its first 2 episodes is kept" in message
    assert out.with_suffix(".checkpoint.json").exists()
