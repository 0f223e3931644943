"""A run's exit code says one thing: seated, not seated, bad input, fault, interrupted."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from skills.apps import cli
from tests.conftest import ROOT

RUN = [sys.executable, "tools/run.py", "--cell", "cells/ram.yaml", "--quiet", "--json"]


def test_the_codes_are_distinct_and_a_fault_is_not_a_plain_miss():
    codes = (cli.SEATED, cli.NOT_SEATED, cli.BAD_INPUT, cli.FAULT, cli.INTERRUPTED)
    assert len(set(codes)) == 5
    assert cli.outcome_code(True, "force limit: ...") == cli.SEATED
    assert cli.outcome_code(False, "") == cli.NOT_SEATED
    assert cli.outcome_code(False, "force limit: ...") == cli.FAULT


def _run(tmp_path, *args):
    done = subprocess.run(
        [*RUN, "--runs", str(tmp_path / "runs"), *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    # with --json, stdout is the JSON object alone (the text for people is on stderr)
    return done, json.loads(done.stdout) if done.stdout.strip() else None


@pytest.mark.sim
def test_a_tree_without_is_inserted_gives_no_verdict(tmp_path):
    tree = tmp_path / "look.yaml"
    tree.write_text("tree:\n  type: MoveToPose\n  pose: global_view\n")
    done, result = _run(tmp_path, str(tree))
    assert done.returncode == cli.NOT_SEATED and not result["success"]
    assert "the robot says nothing (the tree has no IsInserted)" in done.stderr
    assert "no IsInserted node" in result["message"]


@pytest.mark.sim
def test_a_motion_stopped_by_a_safety_limit_exits_as_a_fault(tmp_path):
    done, result = _run(tmp_path, "trees/insert.yaml", "--fault", "wrench_spikes=100")
    assert done.returncode == cli.FAULT, done.stdout
    assert result["fault"].startswith("force limit: the estimated contact force reached")
    assert "stopped by: force limit" in done.stderr
