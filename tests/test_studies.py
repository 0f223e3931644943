"""The studies' machinery: seeds per trial, rows, the outputs (a real trial per row, short)."""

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

from skills.apps import studies
from skills.errors import ConfigError


def test_trial_seeds_are_distinct_and_depend_only_on_their_coordinates():
    seeds = {
        tuple(studies.trial_seed(0, row, board, t))
        for row in set(studies.ABLATION_ROWS + studies.COMPARISON_ROWS)
        for board in ("-", "fixed", "moved")
        for t in range(3)
    }
    assert len(seeds) == 9 * 3 * 3
    # the coordinates themselves, not the position in a job list: a trial draws the same
    # whatever the trial count, the row order or the worker that runs it
    assert studies.trial_seed(5, "full", "moved", 7) == [5, 4, 2, 7]
    assert studies.trial_seed(5, "no_vision", "-", 0) == [5, 0, 0, 0]


@pytest.mark.sim
def test_ablation_runs_every_row_and_writes_its_outputs(ram_cell, tmp_path):
    path = tmp_path / "t.csv"
    trials, wall = studies.run_study("ablation", ram_cell, 1, 0, 1, "hand-made", path)
    rows = studies.summarise(trials, ram_cell.safety.max_force)
    assert [r["name"] for r in rows] == list(studies.ABLATION_ROWS)
    assert all(r["trials"] == 1 for r in rows)
    table = studies.markdown("ablation", rows)
    assert "| full |" in table and "179" in table  # the paper's figure beside ours
    assert path.read_text().startswith("# made with: skills ")  # the versions, first
    assert path.read_text().splitlines()[1] == (
        "# study=ablation cell=ram seed=0 trials=1 policy=hand-made"
    )
    records = studies.read_csv(path)
    assert len(records) == 5 and {"success", "seated_truth", "max_force_n"} <= records[0].keys()
    assert [r["row"] for r in records] == list(studies.ABLATION_ROWS)
    doc = json.loads(
        studies.write_json(tmp_path / "t.json", "ablation", ram_cell, 0, 1, rows, 1.0).read_text()
    )
    assert doc["rows"] == rows and set(doc["versions"]) == {
        "skills",
        "mujoco",
        "py_trees",
        "numpy",
        "opencv",
    }
    assert studies.bar_chart("ablation", rows, tmp_path / "c.png", "t").stat().st_size > 5000


def test_the_summary_counts_the_trials_whose_true_force_passed_the_limit():
    def trial(row, force):
        return studies.Trial(
            row, "-", 0, "0", True, True, 3, 3, 5.0, force, 0.1, 0.1, 0.5, 5.0, "press=1.000",
            "0 0 0", "",
        )

    trials = [trial("full", 59.9), trial("full", 60.1), trial("full", 75.0), trial("no_rl", 10.0)]
    rows = studies.summarise(trials, 60.0)
    assert [(r["name"], r["over_force_limit"], r["max_force_n"]) for r in rows] == [
        ("full", 2, 75.0),
        ("no_rl", 0, 10.0),
    ]
    assert "| 75.0 | 2 |" in studies.markdown("ablation", rows)
    assert studies.force_check(rows, 60.0) == (
        "peak true contact force over the cell's safety.max_force (60 N): 2 of 4 trials "
        "(the CSV's max_force_n)"
    )
    assert studies.force_check(rows[1:], 60.0).endswith("(60 N): no trial")


def test_the_no_vision_and_no_rl_rows_turn_a_cells_schedule_off(ram_cell):
    import dataclasses

    from skills.apps.training import fine_insert_node

    assert ram_cell.rl.alpha_far is None  # the shipped cells run alpha as trained
    cell = dataclasses.replace(ram_cell, rl=dataclasses.replace(ram_cell.rl, alpha_far=0.0))
    for row, alpha in (("no_rl", 0.0), ("no_vision", 1.0)):
        node = fine_insert_node(10, **studies.ablation_literals(row))
        node.setup(robot=1, cell=cell, rng=1, teach=1, policy=1)
        far, near = np.array([0.004, 0, 0, 0, 0, 0]), np.zeros(6)
        assert node._alpha(far) == node._alpha(near) == alpha
    full = fine_insert_node(10, **studies.ablation_literals("full"))
    full.setup(robot=1, cell=cell, rng=1, teach=1, policy=1)
    assert full._alpha(np.array([0.004, 0, 0, 0, 0, 0])) == cell.rl.alpha_far
    full.setup(robot=1, cell=ram_cell, rng=1, teach=1, policy=1)
    assert full._alpha(np.array([0.004, 0, 0, 0, 0, 0])) == ram_cell.rl.alpha


ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.sim
def test_a_part_that_slips_into_the_opening_stays_under_the_force_limit(ram_cell):
    """The steps' contact brake, on the shipped table: with it taken out of the steps, 70 of
    the ablation's 200 no_rl trials (seed 0; vision alone) pass 60 N, trial 179 the most (94.6
    N, seated); braked it peaks at 32.0 N. (Before 2026-12-24, fifth, with the camera's old
    noise draws, the full row's trial 13 was the one run here: 66.6 N unbraked, 48.6 braked.)"""
    ablation = studies._Worker(str(ROOT / "cells" / "ram.yaml"), None, "ablation", 0)
    assert ablation.run(("no_rl", "-", 179)).max_force_n < ram_cell.safety.max_force


@pytest.mark.sim
@pytest.mark.xfail(strict=True, reason="known: a press sliding down the lead-in chatters")
def test_a_press_that_slides_the_part_down_the_lead_in_stays_under_the_force_limit(ram_cell):
    """Trial 13 of the ablation's full row (seed 0): the card rests on the lead-in's slope
    0.55 mm across the slot; the press's push slides it down and across in 70 ms, and the
    contact chatters at 100 Hz, 1 ms strikes of 40-64 N (63.7 N). The steps' contact brake is
    not in a press (with it taken out of the steps this trial peaks at 64.0 N, and no other of
    the full row's 200 passes 60 N). Strict: passing means the chatter is cured."""
    ablation = studies._Worker(str(ROOT / "cells" / "ram.yaml"), None, "ablation", 0)
    assert ablation.run(("full", "-", 13)).max_force_n < ram_cell.safety.max_force


def _study_argv(out, *more):
    return [sys.executable, "tools/evaluate.py", "--study", "ablation", "--cell", "ram",
            "--trials", "1", "--workers", "1", "--out", str(out), *more]  # fmt: skip


@pytest.mark.sim
def test_a_study_killed_and_resumed_writes_the_same_csv_byte_for_byte(tmp_path):
    whole = tmp_path / "whole"
    subprocess.run(_study_argv(whole), cwd=ROOT, check=True, capture_output=True, timeout=600)
    expected = (whole / "ablation-ram-seed0.csv").read_bytes()
    assert expected.count(b"\n") == 3 + 5  # two comments, the columns, five trials

    out = tmp_path / "killed"
    csv_path = out / "ablation-ram-seed0.csv"
    proc = subprocess.Popen(
        _study_argv(out), cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        start_new_session=True,  # its pool's workers with it, for the kill
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline:  # two trials written: kill it mid-study
            if csv_path.exists() and csv_path.read_bytes().count(b"\n") >= 3 + 2:
                break
            time.sleep(0.05)
        os.killpg(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
    written = csv_path.read_bytes()
    assert written != expected and expected.startswith(written[: written.rfind(b"\n") + 1])
    subprocess.run(
        _study_argv(out, "--resume"), cwd=ROOT, check=True, capture_output=True, timeout=600
    )
    assert csv_path.read_bytes() == expected
    assert (out / "ablation-ram-seed0.md").exists()


def test_resuming_another_studys_csv_is_refused(ram_cell, tmp_path):
    path = tmp_path / "t.csv"
    log = studies.TrialLog(path, "ablation", ram_cell, 0, 1, None)
    log.open(studies.study_jobs("ablation", 1), resume=False)
    log.close()
    other = studies.TrialLog(path, "ablation", ram_cell, 1, 1, None)  # another seed
    with pytest.raises(ConfigError, match="not the CSV of this study as it runs now"):
        other.open(studies.study_jobs("ablation", 1), resume=True)


def test_a_trial_reads_back_from_its_row_as_it_was(ram_cell, tmp_path):
    trial = studies.Trial(
        "full", "moved", 3, "0-4-2-3", True, True, 4, 3, 7.512, 33.25, 0.118, 0.05, 1.0213,
        1.5, "move=1.900 press=1.700", "0.1 -0.2 0.0", 'a "quoted", reason',
    )  # fmt: skip
    jobs = [("full", "moved", 3)]
    log = studies.TrialLog(tmp_path / "t.csv", "comparison", ram_cell, 0, 4, None)
    log.open(jobs, resume=False)
    log.append(trial)
    log.close()
    again = studies.TrialLog(tmp_path / "t.csv", "comparison", ram_cell, 0, 4, None)
    assert again.open(jobs, resume=True) == [trial]
    again.close()


@pytest.mark.sim
def test_a_study_on_a_local_ray_cluster_writes_the_local_pools_csv(ram_cell, tmp_path):
    import ray

    ray.init(
        num_cpus=2, include_dashboard=False, log_to_driver=False, object_store_memory=10**8
    )  # a local cluster of two CPUs, started here
    try:
        on_ray, _ = studies.run_study(
            "ablation", ram_cell, 1, 0, 2, csv_path=tmp_path / "ray.csv", executor="ray"
        )
    finally:
        ray.shutdown()
    local, _ = studies.run_study("ablation", ram_cell, 1, 0, 2, csv_path=tmp_path / "local.csv")
    assert on_ray == local  # trial for trial
    assert (tmp_path / "ray.csv").read_bytes() == (tmp_path / "local.csv").read_bytes()


def test_ray_missing_is_said_so(monkeypatch):
    from skills.apps.pool import RayPool
    from skills.errors import SkillsError

    monkeypatch.setitem(sys.modules, "ray", None)
    with pytest.raises(SkillsError, match=r"pip install 'skills\[ray\]'"), RayPool(2, print, ()):
        pass
