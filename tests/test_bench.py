"""``tools/bench.py trial``: a study trial's time per fine-insert step, by stage, in one run."""

from __future__ import annotations

import json

import pytest


@pytest.mark.sim
def test_the_trial_bench_times_each_stage_per_step(capsys):
    from skills.apps.commands.bench import main

    assert main(["trial", "--cell", "ram", "--trials", "2", "--json"]) == 0
    figures = json.loads(capsys.readouterr().out)
    assert figures["trials"] == 2 and figures["steps"] >= 2
    stages = ("physics", "render", "camera_model", "vision")
    assert all(figures[f"{s}_ms_per_step"] > 0 for s in stages)
    sensing = sum(figures[f"{s}_ms_per_step"] for s in stages[1:])
    assert figures["sensing_to_physics"] == pytest.approx(
        sensing / figures["physics_ms_per_step"], abs=0.01
    )
    assert 0 < figures["trial_wall_s"] < 30
