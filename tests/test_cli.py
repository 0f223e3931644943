"""One command-line vocabulary: every tool shows its defaults in --help, answers --version,
takes --robot sim|franka, needs --cell (or says the default it takes), and writes --json's
object alone on stdout; a run over the cell's force limit says so."""

from __future__ import annotations

import importlib
import json

import pytest

from skills.apps.cli import print_json, tool
from skills.versions import versions

TOOLS = ["run", "teach", "calibrate", "train", "evaluate", "bench", "model"]


def _main(name):
    return importlib.import_module(f"skills.apps.commands.{name}").main


@pytest.mark.parametrize("name", TOOLS)
def test_every_tool_answers_version(name, capsys):
    with pytest.raises(SystemExit) as done:
        _main(name)(["--version"], prog=f"skills {name}")
    assert done.value.code == 0
    assert capsys.readouterr().out.strip() == f"skills {name} {versions()['skills']}"


@pytest.mark.parametrize(
    ("name", "shown"),
    [
        ("run", "(default: 0)"),  # --seed
        ("teach", "(default: realsense)"),  # --camera
        ("calibrate", "(default: 15)"),  # --poses
        ("train", "(default: local)"),  # --executor (--episodes: the cell's)
        ("evaluate", "(default: 200)"),  # --trials
        ("bench", "(default: 1000)"),  # --trials
    ],
)
def test_every_tool_shows_its_defaults_in_help(name, shown, capsys):
    with pytest.raises(SystemExit):
        _main(name)(["--help"], prog=f"skills {name}")
    text = capsys.readouterr().out
    assert shown in text
    assert "(default: None)" not in text and "(default: False)" not in text


@pytest.mark.parametrize("name", ["run", "teach", "calibrate"])
def test_one_robot_vocabulary(name, capsys):
    args = ["--cell", "ram", "--robot", "mujoco"] + (["insert"] if name == "run" else [])
    with pytest.raises(SystemExit) as done:
        _main(name)(args, prog=f"skills {name}")
    assert done.value.code == 2
    assert "invalid choice: 'mujoco' (choose from 'sim', 'franka')" in capsys.readouterr().err


@pytest.mark.parametrize("name", ["run", "evaluate", "train", "teach", "calibrate"])
def test_a_tool_that_runs_a_cell_needs_it_named(name, capsys):
    args = {"run": ["insert"], "evaluate": ["--study", "ablation"]}.get(name, [])
    with pytest.raises(SystemExit) as done:
        _main(name)(args, prog=f"skills {name}")
    assert done.value.code == 2
    assert "--cell" in capsys.readouterr().err


def test_a_tool_with_json_writes_it_alone_on_stdout(capsys):
    @tool
    def main(argv):
        from skills.apps.cli import ToolParser

        parser = ToolParser(prog="t")
        parser.add_argument("--json", action="store_true")
        args = parser.parse_args(argv)
        print("for people")
        print_json({"ok": args.json})
        return 0

    assert main(["--json"]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out) == {"ok": True}
    assert captured.err == "for people\n"
    assert main([]) == 0  # and without it, stdout is stdout again
    captured = capsys.readouterr()
    assert captured.out == 'for people\n{"ok": false}\n' and captured.err == ""


def test_a_run_over_the_force_limit_says_so_in_its_verdict_and_summary(monkeypatch, capsys):
    import dataclasses

    from skills.apps import insertion
    from skills.apps.commands import run

    result = insertion.InsertionResult(
        True,
        True,
        5.6,
        3,
        3,
        7.5,
        1.2,
        63.9,
        "insert: done",
        7.5,
        0.0,
        0.0,
        0.9,
        0.1,
        {"move": 2.0},
        (0.0, 0.0, 0.0),
        "table",
        "runs/x",
        "",
        True,
    )
    monkeypatch.setattr(insertion, "run_insertion", lambda *a, **k: result)
    assert run.main(["insert", "--cell", "ram", "--quiet", "--json"]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out)["over_force_limit"] is True
    assert "SEATED, OVER THE FORCE LIMIT (63.9 N > 60 N, safety.max_force)" in captured.err
    monkeypatch.setattr(
        insertion,
        "run_insertion",
        lambda *a, **k: dataclasses.replace(result, over_force_limit=False),
    )
    assert run.main(["insert", "--cell", "ram", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("SEATED: inserted depth") and "FORCE LIMIT" not in out


@pytest.mark.parametrize(
    ("name", "argv", "says"),
    [
        ("run", ["insert", "--cell", "ram", "--video", "--robot", "franka", "--host", "h"],
         "--video films the simulated cell"),
        ("run", ["--demo", "robot", "--cell", "ram", "--video"], "--video films the simulated"),
        ("evaluate", ["--study", "ablation", "--cell", "ram", "--video"],
         "--video films a replayed trial"),
        ("evaluate", ["--study", "assembly", "--cell", "assembly", "--replay", "full:-:1"],
         "are for the ablation and the comparison"),
    ],
)  # fmt: skip
def test_video_is_for_a_simulated_run(name, argv, says, capsys):
    with pytest.raises(SystemExit) as done:
        _main(name)(argv, prog=f"skills {name}")
    assert done.value.code == 2 and says in capsys.readouterr().err


@pytest.mark.parametrize("text", ["full", "full:fixed:1", "nope:-:1", "full:-:x", "full:-:-1"])
def test_a_replayed_trial_is_named_row_board_trial(text):
    from skills.apps.studies import parse_job
    from skills.errors import ConfigError

    with pytest.raises(ConfigError, match=r"--replay .*: a trial is ROW:BOARD:TRIAL.*no_rl"):
        parse_job(text, "ablation")
    assert parse_job("no_rl:-:7", "ablation") == ("no_rl", "-", 7)
    assert parse_job("full:moved:0", "comparison") == ("full", "moved", 0)


def test_the_line_that_runs_a_run_again_keeps_its_options():
    from skills.apps.commands.run import _again, _args

    argv = ["insert", "--cell", "ram", "--robot", "franka", "--host", "10.0.0.2", "--speed", "0.2",
            "--motion-only", "--camera", "realsense"]  # fmt: skip
    line = _again(_args(argv))
    assert line[:3] == ["tools/run.py", "insert", "--cell"]
    for part in (["--robot", "franka"], ["--host", "10.0.0.2"], ["--speed", "0.2"],
                 ["--camera", "realsense"], ["--motion-only"]):  # fmt: skip
        assert " ".join(part) in " ".join(line)
    sim = _again(_args(["insert", "--cell", "ram", "--seed", "7", "--fault", "wrench_spikes=50"]))
    assert sim == ["tools/run.py", "insert", "--cell", "ram", "--seed", "7", "--fault",
                   "wrench_spikes=50"]  # fmt: skip
