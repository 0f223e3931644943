"""One page a run and one a study, checked in a real browser (Debian's Chromium, headless: the
page loads without a console message, its screenshot is not blank, its video has a duration),
and a study's failed trial replayed alone by the line its page gives."""

from __future__ import annotations

import csv
import json
import os
import re
import shutil
import subprocess

import cv2
import numpy as np
import pytest

from tests.conftest import ROOT

# .ci/run installs Chromium and sets this: there a missing browser fails the tests
REQUIRED = os.environ.get("SKILLS_BROWSER_REQUIRED") == "1"
BROWSER_TIMEOUT = 120  # [s] a headless page load, the video's metadata included
BLANK_STD = 10.0  # grey levels: a rendered page of text, tables and pictures varies far more


def _chromium() -> str:
    found = shutil.which("chromium") or shutil.which("chromium-browser")
    if found is None:
        if REQUIRED:
            pytest.fail("Chromium is not installed (.ci/run installs Debian's chromium)")
        pytest.skip("Chromium is not installed (apt install chromium)")
    return found


def _browse(page, *extra) -> subprocess.CompletedProcess:
    args = [_chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--mute-audio"]
    args += ["--enable-logging=stderr", "--v=0", "--virtual-time-budget=10000", *extra]
    return subprocess.run(
        [*args, page.as_uri()], capture_output=True, text=True, timeout=BROWSER_TIMEOUT
    )


def check_in_browser(page, tmp_path, video: bool) -> float | None:
    """Load a page headless: no console message, a screenshot that is not blank; return the
    duration of its video [s] (None if it has none)."""
    dom = _browse(page, "--dump-dom")
    assert dom.returncode == 0, dom.stderr[-2000:]
    console = [line for line in dom.stderr.splitlines() if ":CONSOLE" in line]
    assert console == [], console
    shot = tmp_path / f"{page.stem}.png"
    done = _browse(page, f"--screenshot={shot}", "--window-size=1280,2400")
    assert done.returncode == 0 and shot.exists(), done.stderr[-2000:]
    grey = cv2.imread(str(shot), cv2.IMREAD_GRAYSCALE)
    assert grey is not None and float(np.std(grey)) > BLANK_STD
    found = re.search(r'data-video-duration="([0-9.]+)"', dom.stdout)
    assert (found is not None) == video
    return float(found.group(1)) if found else None


def self_contained(text: str) -> None:
    """Nothing loaded from elsewhere: every src a data: URI, no link to fetch."""
    sources = re.findall(r'\bsrc="([^"]*)"', text)
    assert sources and all(s.startswith("data:") for s in sources)
    assert not re.search(r'(href|src)="(https?:)?//', text)
    assert "<link" not in text


@pytest.mark.sim
def test_a_run_page_with_its_video_in_a_browser(tmp_path):
    from skills.apps.insertion import run_insertion
    from skills.cell import load_cell

    cell = load_cell(ROOT / "cells" / "ram.yaml")
    result = run_insertion(cell, ROOT / "trees" / "insert.yaml", 4, tmp_path / "runs", video=True)
    assert result.success, result.message
    run = next((tmp_path / "runs").iterdir())
    text = (run / "report.html").read_text()
    self_contained(text)
    assert 'class="verdict ok">SEATED<' in text
    steps = len(re.findall(r'alt="step \d+"', text))
    assert steps == result.steps  # each step's camera frame with its fitted features
    assert "tools/run.py" in text and "--seed 4" in text  # the command that runs it again
    assert "mujoco" in text and "Where the time went" in text
    duration = check_in_browser(run / "report.html", tmp_path, video=True)
    assert duration == pytest.approx(result.sim_s, abs=0.1)  # the film at the run's own pace


@pytest.mark.sim
def test_a_study_page_lists_its_failures_and_the_line_replays_one(tmp_path):
    from skills.apps.commands.evaluate import main

    out = tmp_path / "studies"
    argv = ["--study", "ablation", "--cell", "ram", "--trials", "1", "--out", str(out)]
    assert main([*argv, "--workers", "1"]) == 0
    page = out / "ablation-ram-seed0.html"
    text = page.read_text()
    self_contained(text)
    with open(out / "ablation-ram-seed0.csv") as f:
        trials = list(csv.DictReader(line for line in f if not line.startswith("#")))
    failed = [t for t in trials if t["success"] == "False"]
    assert failed  # vision alone, ten steps: the RAM's no_vision row fails (results.md)
    lines = re.findall(r"<code>(tools/evaluate.py [^<]*)</code>", text)
    assert len(lines) == len(failed)
    check_in_browser(page, tmp_path, video=False)

    first = failed[0]
    line = lines[0].split()
    assert line[line.index("--replay") + 1] == f"{first['row']}:{first['board']}:{first['trial']}"
    runs = tmp_path / "runs"
    code = main([*line[1:], "--runs", str(runs)])
    assert code == 1  # not seated, again
    run = next(runs.iterdir())
    summary = json.loads((run / "summary.json").read_text())
    for key in ("success", "steps", "presses", "cycle_s"):  # the same trial, the same outcome
        assert str(summary[key]) == first[key], key
    assert (run / "report.html").exists()
