"""``tools/run.py TREE --check``: a tree checked without a robot. Keys read that no node writes
(a misspelt key, an output port left out) and keys read as another type are problems, found at
their file:line with the close match; keys written that no node reads are notes."""

from __future__ import annotations

import json
import shutil

import py_trees
import pytest

from skills.apps.commands.run import main
from skills.trees.lint import check_file
from tests.conftest import ROOT

TYPO = """\
tree:
  type: Sequence
  name: insert
  children:
    - type: MoveToPose
      pose: global_view
    - type: PBVSRoughLocate
      correction: "{board_correction}"
    - type: MoveViaRecordedTransform
      correction: "{board_corection}"
    - type: ResidualRLFineInsert
      correction: "{board_correction}"
      depth: "{depth}"
      steps: "{stepz}"
    - type: IsInserted
      inserted: "{inserted}"
      depth: "{depth}"
"""


@pytest.fixture(autouse=True)
def clear_blackboard():
    py_trees.blackboard.Blackboard.clear()
    yield
    py_trees.blackboard.Blackboard.clear()


@pytest.mark.parametrize(
    "tree", sorted(p.relative_to(ROOT) for p in (ROOT / "trees").rglob("*.*ml")), ids=str
)
def test_every_shipped_tree_passes_the_check(tree):
    _, problems, _ = check_file(ROOT / tree)
    assert problems == []


def test_the_check_finds_the_misspelt_key_and_the_output_left_out(tmp_path):
    path = tmp_path / "typo.yaml"
    path.write_text(TYPO)
    _, problems, notes = check_file(path)
    assert [(p.line, p.message.split(" is ")[0]) for p in problems] == [
        (10, "key 'board_corection'"),
        (16, "key 'inserted'"),
    ]
    assert "did you mean 'board_correction'?" in problems[0].message
    assert "read by MoveViaRecordedTransform (port 'correction') but no node writes it" in str(
        problems[0]
    )
    assert str(problems[0]).startswith(f"{path}:10: ")
    assert [(n.line, n.message.split(" is ")[0]) for n in notes] == [(14, "key 'stepz'")]
    assert "did you mean 'steps'" not in notes[0].message  # nothing like it is read


def test_a_key_read_as_another_type_is_a_problem(tmp_path):
    path = tmp_path / "t.xml"
    path.write_text(
        '<root BTCPP_format="4"><BehaviorTree ID="t"><Sequence>\n'
        '<ResidualRLFineInsert inserted="{flag}" depth="{d}"/>\n'
        '<IsInserted inserted="{d}" depth="{d}"/>\n'
        "</Sequence></BehaviorTree></root>\n"
    )
    _, problems, _ = check_file(path)
    assert [p.line for p in problems] == [3]
    assert "read by IsInserted (port 'inserted') as bool" in problems[0].message
    assert f"writes it as float ({path}:2)" in problems[0].message


def test_a_subtree_port_is_reported_once_for_all_its_instances(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(
        "subtrees:\n  check:\n    type: IsInserted\n    inserted: '{verdict}'\n"
        "tree:\n  type: Sequence\n  children:\n"
        "    - {type: SubTree, id: check, name: a}\n    - {type: SubTree, id: check, name: b}\n"
    )
    _, problems, _ = check_file(path)
    assert [(p.line, "'verdict'" in p.message) for p in problems] == [(4, True)]


def test_check_prints_the_tree_and_exits_2_on_a_problem(tmp_path, capsys):
    path = tmp_path / "typo.yaml"
    path.write_text(TYPO)
    assert main([str(path), "--check"]) == 2
    out = capsys.readouterr().out
    assert "[-] insert (Sequence)\n    [-] MoveToPose (MoveToPose)" in out
    assert f"problem: {path}:10: key 'board_corection'" in out
    assert f"note: {path}:14: key 'stepz'" in out
    assert out.rstrip().endswith("6 nodes; 2 problem(s), 1 note(s)")


def test_check_json_is_json_alone_on_stdout(capsys):
    assert main([str(ROOT / "trees" / "insert.xml"), "--check", "--json"]) == 0
    captured = capsys.readouterr()
    report = json.loads(captured.out)
    assert report == {
        "tree": str(ROOT / "trees" / "insert.xml"),
        "ok": True,
        "nodes": 10,
        "problems": [],
        "notes": [],
    }
    assert "(Fallback)" in captured.err  # the drawing, by BT.CPP's names


def test_check_with_a_cell_says_what_its_nodes_lack(tmp_path, capsys):
    cell = tmp_path / "cell.yaml"
    cell.write_text((ROOT / "cells" / "ram.yaml").read_text().replace("name: ram", "name: fresh"))
    shutil.copytree(ROOT / "cells" / "assets", tmp_path / "assets")  # a cell's own files
    assert main([str(ROOT / "trees" / "insert.yaml"), "--check", "--cell", str(cell)]) == 2
    out = capsys.readouterr().out
    assert "problem: " in out and "tools/teach.py" in out


def test_check_of_a_tree_that_does_not_load_is_one_error_line(tmp_path, capsys):
    path = tmp_path / "bad.yaml"
    path.write_text("tree:\n  type: Sequense\n")
    assert main([str(path), "--check"]) == 2
    assert capsys.readouterr().err.startswith(f"error: {path}:2: unknown node type 'Sequense'")


def test_a_run_without_cell_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["trees/insert.yaml"])
    assert exit_.value.code == 2
    assert "--cell is required" in capsys.readouterr().err
