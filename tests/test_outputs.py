"""Runs and outputs never collide: run folders are claimed, outputs are written by one process
at a time, and the second writer is told who holds it."""

from __future__ import annotations

import json
import multiprocessing
import signal
import subprocess
import sys
import time

import pytest

from skills.apps.runner import JsonLog
from skills.errors import BusyError
from skills.files import new_folder, writing
from tests.conftest import ROOT

HOLDER = (
    "import sys, time\n"
    "from skills.files import writing\n"
    "with writing(sys.argv[1], 'policy'):\n"
    "    print('held', flush=True)\n"
    "    time.sleep(60)\n"
)


def _claim(args):
    root, stem, n = args
    return [str(new_folder(root, stem)) for _ in range(n)]


def test_folders_claimed_at_once_by_several_processes_are_all_distinct(tmp_path):
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(4) as pool:
        claimed = [f for part in pool.map(_claim, [(tmp_path, "ram-seed3-x", 5)] * 4) for f in part]
    assert len(set(claimed)) == 20
    assert sorted(p.name for p in tmp_path.iterdir())[:2] == ["ram-seed3-x", "ram-seed3-x-10"]


def test_a_log_is_never_opened_over_another(tmp_path):
    JsonLog(tmp_path / "log.jsonl").close()
    with pytest.raises(FileExistsError):
        JsonLog(tmp_path / "log.jsonl")


@pytest.fixture
def held(tmp_path):
    """A policy file another process is writing (it holds the lock until killed)."""
    path = tmp_path / "ram.json"
    proc = subprocess.Popen(
        [sys.executable, "-c", HOLDER, str(path)], cwd=ROOT, stdout=subprocess.PIPE, text=True
    )
    assert proc.stdout.readline().strip() == "held"
    yield path, proc
    proc.kill()
    proc.wait()


def test_a_second_writer_is_refused_with_the_holder_named(held):
    path, proc = held
    with (
        pytest.raises(
            BusyError, match=rf"ram.json: the policy is being written by process {proc.pid}"
        ),
        writing(path, "policy"),
    ):
        pass


def test_a_killed_writer_leaves_no_stale_lock(held):
    path, proc = held
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    with writing(path, "policy"):  # the system dropped the dead holder's lock
        pass


def test_training_into_a_policy_being_written_is_one_line_and_exit_2(held):
    path, proc = held
    out = subprocess.run(
        [sys.executable, "tools/train.py", "--cell", "cells/ram.yaml", "--out", str(path)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    lines = [line for line in out.stderr.splitlines() if line.startswith("error")]
    assert out.returncode == 2 and len(lines) == 1
    assert f"being written by process {proc.pid}" in lines[0]


@pytest.mark.sim
def test_two_runs_of_one_seed_started_together_keep_their_own_folders(tmp_path):
    command = [sys.executable, "tools/run.py", "trees/insert.yaml", "--cell", "cells/ram.yaml",
               "--seed", "3", "--quiet", "--json", "--runs", str(tmp_path)]  # fmt: skip
    runs = [subprocess.Popen(command, cwd=ROOT, stdout=subprocess.PIPE, text=True) for _ in "ab"]
    results = [json.loads(p.communicate(timeout=300)[0].splitlines()[-1]) for p in runs]
    folders = {r["run_dir"] for r in results}
    assert len(folders) == 2
    for folder in folders:
        lines = (tmp_path / folder.rpartition("/")[2] / "log.jsonl").read_text().splitlines()
        records = [json.loads(line) for line in lines]  # every line whole
        assert "header" in records[0] and sum("result" in r for r in records) == 1
        assert (tmp_path / folder.rpartition("/")[2] / "summary.json").exists()


def test_time_is_not_what_separates_two_runs(tmp_path):
    """The same stem twice in one second: the second gets a suffix, never the first's folder."""
    first, second = new_folder(tmp_path, "ram-seed3-1"), new_folder(tmp_path, "ram-seed3-1")
    assert first != second and second.name == "ram-seed3-1-2"


@pytest.mark.sim
def test_two_trainings_into_one_policy_one_trains_the_other_is_refused(tmp_path):
    """The second training starts once the first holds the policy's lock (its lock file names
    it), and is refused while the first trains on: no race between their start-ups."""
    out = tmp_path / "ram.json"
    lock = tmp_path / ".ram.json.lock"
    command = [sys.executable, "tools/train.py", "--cell", "cells/ram.yaml", "--out", str(out),
               "--episodes", "40", "--max-steps", "2", "--workers", "1"]  # fmt: skip

    def start():
        return subprocess.Popen(
            command, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )

    first = start()
    deadline = time.monotonic() + 120
    while f"process {first.pid} " not in (lock.read_text() if lock.exists() else ""):
        assert first.poll() is None and time.monotonic() < deadline, "the first never locked"
        time.sleep(0.05)
    second = start()
    ends = [(p.wait(timeout=300), p.communicate()[1]) for p in (first, second)]
    assert [code for code, _ in ends] == [0, 2], ends
    refused = ends[1][1]
    assert f"the policy is being written by process {first.pid}" in refused
    assert json.loads(out.read_text())["meta"]["episodes"] == 40
