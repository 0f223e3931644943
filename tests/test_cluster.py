"""Training several cells and seeds at once, a task each on a local Ray cluster started here,
makes the tables a local run makes (the studies on Ray: tests/test_studies.py)."""

from __future__ import annotations

import json
import shutil

import pytest

from tests.conftest import ROOT


def _cell_copy(folder):
    """The RAM cell in a folder of its own, so its policies are written there."""
    folder.mkdir()
    shutil.copy(ROOT / "cells" / "ram.yaml", folder / "ram.yaml")
    shutil.copytree(ROOT / "cells" / "assets", folder / "assets")
    return folder / "ram.yaml"


@pytest.mark.sim
def test_training_two_seeds_on_ray_makes_the_local_tables(tmp_path):
    import ray

    from skills.apps.commands.train import main

    teach = str(ROOT / "cells" / "teach" / "ram")
    argv = ["--episodes", "2", "--max-steps", "3", "--seed", "0", "1", "--teach", teach]
    local = _cell_copy(tmp_path / "local")
    assert main(["--cell", str(local), *argv]) == 0
    on_ray = _cell_copy(tmp_path / "ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, object_store_memory=10**8)
    try:
        assert main(["--cell", str(on_ray), *argv, "--executor", "ray"]) == 0
    finally:
        ray.shutdown()
    for seed in (0, 1):
        a = json.loads((local.parent / "policy" / f"ram-seed{seed}.json").read_text())
        b = json.loads((on_ray.parent / "policy" / f"ram-seed{seed}.json").read_text())
        assert a["q"] == b["q"] and a["made_by"] == b["made_by"]
    seeds = [
        json.loads((local.parent / "policy" / f"ram-seed{s}.json").read_text()) for s in (0, 1)
    ]
    assert seeds[0]["q"] != seeds[1]["q"]  # two seeds, two tables


def test_out_names_one_policy_file(capsys):
    from skills.apps.commands.train import main

    with pytest.raises(SystemExit):
        main(["--cell", "ram", "--seed", "0", "1", "--out", "x.json"])
    assert "--out names one policy file" in capsys.readouterr().err
