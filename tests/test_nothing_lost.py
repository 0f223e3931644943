"""Nothing is lost or half-written: training killed with SIGKILL resumes to the same policy, a run
log is readable up to the moment its run was killed, and pictures are written atomically."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
EPISODES, MAX_STEPS, SEED = 24, 3, 5

# every test here runs the simulated cell, in this process or in the tools it starts
pytestmark = pytest.mark.sim


def _start(args: list[str]) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, *args],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )


def _wait_for(predicate, limit: float, proc: subprocess.Popen) -> None:
    deadline = time.monotonic() + limit
    while not predicate():
        assert proc.poll() is None, "the process ended before the moment to kill it"
        assert time.monotonic() < deadline, "the moment to kill it never came"
        time.sleep(0.02)


def test_training_killed_with_sigkill_resumes_to_the_uninterrupted_policy(ram_cell, tmp_path):
    from skills.apps import training
    from skills.rl.qtable import load_policy
    from skills.teach_data import load_teach

    out = tmp_path / "policy.json"
    checkpoint = out.with_suffix(".checkpoint.json")
    args = ["tools/train.py", "--cell", "cells/ram.yaml", "--episodes", str(EPISODES)]
    args += ["--max-steps", str(MAX_STEPS), "--seed", str(SEED), "--out", str(out)]
    proc = _start(args)

    def first_checkpoint() -> bool:
        try:
            done = json.loads(checkpoint.read_text())["episodes_done"]
            return done >= training.CHECKPOINT_EVERY
        except (FileNotFoundError, json.JSONDecodeError, KeyError):
            return False

    _wait_for(first_checkpoint, 120.0, proc)
    os.killpg(proc.pid, signal.SIGKILL)
    assert proc.wait(10.0) == -signal.SIGKILL  # killed, not finished
    assert not out.exists()
    assert first_checkpoint()  # the checkpoint is whole, not half-written
    resumed = _start(args)
    assert resumed.wait(300.0) == 0
    assert not checkpoint.exists()  # a finished run removes its checkpoint
    teach = load_teach(ram_cell)
    quiet = lambda *a: None  # noqa: E731
    whole, _, _ = training.train(
        ram_cell, teach, EPISODES, MAX_STEPS, SEED, tmp_path / "whole.json", quiet
    )
    # the policy file keeps 6 decimals (the checkpoints keep every digit)
    np.testing.assert_allclose(load_policy(out, ram_cell).q, whole.q, rtol=0, atol=5e-7)
    assert np.abs(whole.q).sum() > 0


def test_a_run_log_is_readable_up_to_the_moment_its_run_was_killed(tmp_path):
    from skills.apps.plots import read_log

    argv = ["tools/run.py", "insert", "--cell", "ram", "--quiet", "--runs", str(tmp_path)]
    proc = _start(argv)

    def logged() -> list[Path]:
        return list(tmp_path.glob("*/log.jsonl"))

    def enough() -> bool:
        logs = logged()
        return bool(logs) and logs[0].read_bytes().count(b"\n") >= 100

    _wait_for(enough, 120.0, proc)
    os.killpg(proc.pid, signal.SIGKILL)
    assert proc.wait(10.0) == -signal.SIGKILL  # killed, not finished
    text = logged()[0].read_text()
    assert '"result"' not in text  # it never got to its end
    lines = text.split("\n")
    complete = lines[:-1]  # the last piece is empty, or a line cut short by the kill
    assert len(complete) >= 100
    for line in complete:
        json.loads(line)  # every complete line is a whole record
    assert "versions" in json.loads(complete[0])["header"]  # what made the run, first
    assert len(read_log(logged()[0])) == len(complete) - 1  # every tick's record


def test_a_picture_that_fails_to_render_leaves_the_old_one_whole(tmp_path):
    from skills.files import save_figure_atomic

    class Broken:
        def savefig(self, buffer, **kwargs):
            buffer.write(b"\x89PNG half")
            raise RuntimeError("renderer crashed")

    picture = tmp_path / "wrench.png"
    picture.write_bytes(b"the old picture")
    with pytest.raises(RuntimeError):
        save_figure_atomic(Broken(), picture)
    assert picture.read_bytes() == b"the old picture"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["wrench.png"]  # no temporary left
