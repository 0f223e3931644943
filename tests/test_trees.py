"""Tree files build the same py_trees tree from YAML and XML, and every way a tree file can be
wrong gives a ConfigError located at ``<file>:<line>: `` that names the valid choices.

Error cases mark the line the message must point at with ``# <-`` (YAML) or ``<!-- <- -->``
(XML); a case without a mark points at line 1. Building a tree needs no robot and no simulation.
"""

from __future__ import annotations

import enum
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import py_trees
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from skills.errors import ConfigError
from skills.nodes import NODE_TYPES
from skills.nodes.base import Number
from skills.trees import load_tree, load_xml_tree, node_types, structure
from skills.trees.check import COMPOSITES, DECORATORS
from skills.trees.model import with_model

ROOT = Path(__file__).resolve().parents[1]
TREES = sorted((ROOT / "trees").glob("*.yaml")) + sorted((ROOT / "trees").glob("*.xml"))
INSERT_YAML = ROOT / "trees" / "insert.yaml"
INSERT_XML = ROOT / "trees" / "insert.xml"
DOC = ROOT / "docs" / "trees.md"
VALID_TYPES = ", ".join(node_types())


@pytest.fixture(autouse=True)
def clear_blackboard():
    py_trees.blackboard.Blackboard.clear()
    yield
    py_trees.blackboard.Blackboard.clear()


def _write(tmp_path: Path, text: str | bytes, suffix: str = ".yaml") -> Path:
    path = tmp_path / f"tree{suffix}"
    path.write_bytes(text if isinstance(text, bytes) else text.encode("utf-8"))
    return path


def _marked_line(text: str | bytes) -> int:
    lines = text.decode("utf-8", "replace") if isinstance(text, bytes) else text
    for i, line in enumerate(lines.split("\n"), start=1):
        if "# <-" in line or "<!-- <- -->" in line:
            return i
    return 1


def _error(path: Path) -> str:
    with pytest.raises(ConfigError) as info:
        load_tree(path)
    return str(info.value)


def _structure_of(path: Path) -> tuple:
    # A tree's literals live on the global blackboard: start clean and describe it at once.
    py_trees.blackboard.Blackboard.clear()
    return structure(load_tree(path))


@pytest.mark.parametrize("path", TREES, ids=lambda p: p.name)
def test_shipped_tree_loads(path):
    root = load_tree(path)
    assert isinstance(root, py_trees.behaviour.Behaviour)
    assert len(list(root.iterate())) > 1


def test_yaml_and_xml_trees_are_equal():
    yaml_tree, xml_tree = _structure_of(INSERT_YAML), _structure_of(INSERT_XML)
    assert yaml_tree == xml_tree
    assert yaml_tree[:3] == ("Sequence", "insert", True)


def test_the_assembly_tree_is_the_same_in_yaml_and_xml(tmp_path):
    yaml_tree = _structure_of(ROOT / "trees" / "assemble.yaml")
    assert yaml_tree == _structure_of(ROOT / "trees" / "assemble.xml")
    assert yaml_tree[:2] == ("Sequence", "fill the board")
    changed = (ROOT / "trees" / "assemble.yaml").read_text().replace("slot: m2,", "slot: dimm_a,")
    assert "slot: dimm_a," in changed
    (tmp_path / "insert.yaml").write_text(INSERT_YAML.read_text())
    other = tmp_path / "assemble.yaml"
    other.write_text(changed)
    assert _structure_of(other) != yaml_tree  # the slot literal is in the comparison


@pytest.mark.parametrize(
    ("old", "new"),
    [
        pytest.param("distance: 0.008", "distance: 0.009", id="constant"),
        pytest.param('steps: "{steps2}"', 'steps: "{steps}"', id="wiring"),
        pytest.param("      pose: global_view", "      pose: seated", id="text-constant"),
        pytest.param("  name: insert\n", "  name: insert\n  memory: false\n", id="memory"),
        pytest.param("name: back off\n", "name: backing off\n", id="name"),
        pytest.param("type: Selector", "type: Sequence", id="type"),
        pytest.param('      correction: "{board_correction}"\n', "", id="missing-wire"),
    ],
)
def test_structural_comparison_is_not_vacuous(tmp_path, old, new):
    text = INSERT_YAML.read_text(encoding="utf-8")
    assert text.count(old) >= 1
    changed = _write(tmp_path, text.replace(old, new, 1))
    assert _structure_of(changed) != _structure_of(INSERT_XML)


def test_unnamed_nodes_decorators_and_memory_agree_across_formats(tmp_path):
    yaml_path = _write(
        tmp_path,
        """tree:
  type: Fallback
  memory: false
  children:
    - type: Retry
      num_failures: 3
      child:
        type: Retreat
        distance: 0.005
    - type: Inverter
      child:
        type: IsInserted
        inserted: "{inserted}"
""",
    )
    xml_path = _write(
        tmp_path,
        """<root BTCPP_format="4">
  <BehaviorTree ID="t">
    <Fallback memory="false">
      <Retry num_failures="3"><Retreat distance="0.005"/></Retry>
      <Inverter><IsInserted inserted="{inserted}"/></Inverter>
    </Fallback>
  </BehaviorTree>
</root>
""",
        ".xml",
    )
    expected = (
        "Selector",
        "Fallback",
        False,
        (
            ("Retry", "Retry", 3, (("Retreat", "Retreat", (("distance", "=", "0.005"),)),)),
            (
                "Inverter",
                "Inverter",
                None,
                (("IsInserted", "IsInserted", (("inserted", "->", "/inserted"),)),),
            ),
        ),
    )
    assert _structure_of(yaml_path) == expected
    assert _structure_of(xml_path) == expected


@pytest.mark.parametrize(
    ("port_line", "port", "value"),
    [
        pytest.param("gain: 1", "gain", 1.0, id="whole-number-becomes-float"),
        pytest.param("tolerance: 0.0015", "tolerance", 0.0015, id="fraction"),
        pytest.param('gain: "0.5"', "gain", 0.5, id="quoted-number"),
        pytest.param("tolerance: 1e-3", "tolerance", 0.001, id="exponent"),
    ],
)
def test_number_literals(tmp_path, port_line, port, value):
    # Number ports are float | int: a YAML or XML author may write 15, 15.0 or 1.5. A step
    # count of 1.5 is accepted as written (the node stops once its steps reach it).
    path = _write(tmp_path, f"tree:\n  type: PBVSRoughLocate\n  {port_line}\n")
    root = load_tree(path)
    got = root.get_input(port)
    assert got == value and isinstance(got, float)


@pytest.mark.parametrize("text", ["true", "yes", "on", "1", "True"])
def test_bool_literals_convert_as_py_trees_does(tmp_path, text):
    path = _write(tmp_path, f"tree:\n  type: IsInserted\n  inserted: {text}\n")
    assert load_tree(path).get_input("inserted") is True


def test_literals_and_keys_wire_as_written(tmp_path):
    path = _write(
        tmp_path,
        'tree:\n  type: ResidualRLFineInsert\n  unclear: random\n  correction: "{a/b_c}"\n',
    )
    root = load_tree(path)
    assert root.get_input("unclear").value == "random"
    py_trees.blackboard.Blackboard.set("/a/b_c", np.eye(4))
    assert np.array_equal(root.get_input("correction"), np.eye(4))


def test_structure_survives_a_cleared_blackboard():
    root = load_tree(INSERT_YAML)
    py_trees.blackboard.Blackboard.clear()
    assert "'<cleared>'" in repr(structure(root))


T = "tree:\n  type: Sequence\n  name: root\n  children:\n"


def leaf(body: str) -> str:
    """Return a one-child tree whose child is ``body`` (indented by the caller)."""
    return T + body


YAML_ERRORS = [
    pytest.param("", ["empty file", "tree:"], id="empty-file"),
    pytest.param("# only a comment\n", ["empty file"], id="only-comments"),
    pytest.param("- tree\n", ["a tree file must be a mapping", "got a list"], id="top-is-list"),
    pytest.param("just text\n", ["a tree file must be a mapping"], id="top-is-text"),
    pytest.param(
        "tree:\n  type: Retreat\ntrees: 1  # <-\n",
        ["unknown key 'trees'; valid: tree, description", "did you mean 'tree'"],
        id="unknown-top-key",
    ),
    pytest.param("description: x\n", ["a tree file needs 'tree:'"], id="missing-tree"),
    pytest.param(
        "description: [a]  # <-\ntree:\n  type: Retreat\n",
        ["description must be a single value, not a list"],
        id="description-not-text",
    ),
    pytest.param("tree:\n", ["a tree node must be a mapping", "got nothing"], id="tree-empty"),
    pytest.param(
        leaf("    - Retreat  # <-\n"),
        ["a tree node must be a mapping", "got 'Retreat'"],
        id="node-not-mapping",
    ),
    pytest.param(
        leaf("    - [Retreat]  # <-\n"), ["a tree node must be a mapping"], id="node-is-list"
    ),
    pytest.param(
        "tree:\n  name: x  # <-\n",
        [f"a tree node needs 'type'; valid: {VALID_TYPES}"],
        id="missing-type",
    ),
    pytest.param(
        leaf("    - type: MoveTo  # <-\n      pose: global_view\n"),
        [f"unknown node type 'MoveTo'; valid: {VALID_TYPES}", "did you mean 'MoveToPose'"],
        id="unknown-type",
    ),
    pytest.param(
        leaf("    - type: SequenceWithMemory  # <-\n"),
        ["BT.CPP's 'SequenceWithMemory' is not offered", "resumes at a failed", "use Sequence"],
        id="refused-builtin",
    ),
    pytest.param(
        leaf("    - type: Parallel  # <-\n      success_count: 2\n      children:\n"
             "        - {type: Retreat}\n        - {type: Retreat, name: b}\n"
             "        - {type: Retreat, name: c}\n"),
        ["Parallel: success_count must be -1 or 3 (all the children) or 1"],
        id="parallel-threshold-not-offered",
    ),
    pytest.param(
        leaf("    - type: [Retreat]  # <-\n"), ["type must be a single value"], id="type-is-list"
    ),
    pytest.param(
        leaf("    - type: Retreat\n      distanse: 0.01  # <-\n"),
        [
            "Retreat: unknown key 'distanse'; valid: name, distance, speed, timeout",
            "did you mean 'distance'",
        ],
        id="unknown-port",
    ),
    pytest.param(
        leaf("    - type: PBVSRoughLocate\n      name: rl\n      gains: [1]  # <-\n"),
        ["PBVSRoughLocate 'rl': unknown key 'gains'", "correction, inliers"],
        id="unknown-port-with-list-value",
    ),
    pytest.param(
        leaf("    - type: MoveToPose  # <-\n      speed: 0.1\n"),
        ["MoveToPose: missing required 'pose'", "global_view", "detailed_view", "seated"],
        id="missing-required-port",
    ),
    pytest.param(
        leaf("    - type: TeachCapture  # <-\n"),
        ["TeachCapture: missing required 'view'"],
        id="missing-required-text-port",
    ),
    pytest.param(
        leaf("    - type: InvestigativePress\n      force: abc  # <-\n"),
        ["InvestigativePress: force must be a number, got 'abc'"],
        id="number-is-text",
    ),
    pytest.param(
        leaf("    - type: InvestigativePress\n      force: true  # <-\n"),
        ["force must be a number, got 'true'"],
        id="number-is-bool",
    ),
    pytest.param(
        leaf("    - type: Retreat\n      distance: nan  # <-\n"),
        ["distance must be a finite number, got 'nan'"],
        id="number-is-nan",
    ),
    pytest.param(
        leaf("    - type: Retreat\n      timeout: 1e999  # <-\n"),
        ["timeout must be a finite number, got '1e999'"],
        id="number-is-infinite",
    ),
    pytest.param(
        leaf("    - type: IsInserted\n      inserted: maybe  # <-\n"),
        ["IsInserted: inserted must be true or false, got 'maybe'"],
        id="bool-is-text",
    ),
    pytest.param(
        leaf("    - type: IsInserted\n      depth: 5mm  # <-\n"),
        ["depth must be a number, got '5mm'"],
        id="float-is-text",
    ),
    pytest.param(
        leaf("    - type: MoveToPose\n      pose:  # <-\n"),
        ["MoveToPose: pose has no value"],
        id="value-is-null",
    ),
    pytest.param(
        leaf("    - type: MoveToPose\n      pose: ''  # <-\n"),
        ["pose has no value"],
        id="value-is-empty",
    ),
    pytest.param(
        leaf("    - type: PBVSRoughLocate\n      correction: 3  # <-\n"),
        ["PBVSRoughLocate: output 'correction' needs a blackboard key like '{correction}'"],
        id="literal-for-output",
    ),
    pytest.param(
        leaf("    - type: ResidualRLFineInsert\n      correction: eye  # <-\n"),
        ["correction takes a blackboard key like '{correction}', not a value"],
        id="literal-for-array-input",
    ),
    pytest.param(
        leaf("    - type: Retreat\n      distance: [0.01, 0.02]  # <-\n"),
        ["Retreat: distance must be a single value, not a list"],
        id="list-for-value",
    ),
    pytest.param(
        leaf("    - type: Retreat\n      distance:\n        value: 0.01  # <-\n"),
        ["distance must be a single value, not a mapping"],
        id="mapping-for-value",
    ),
    pytest.param(
        leaf("    - type: PBVSRoughLocate\n      correction: {board_correction}  # <-\n"),
        ['not a mapping; quote a blackboard key: "{board_correction}"'],
        id="unquoted-key",
    ),
    pytest.param(
        leaf('    - type: MoveToPose\n      pose: "{global view}"  # <-\n'),
        ["pose: '{global view}' is not a blackboard key", "{name}"],
        id="malformed-key",
    ),
    pytest.param(
        leaf('    - type: IsInserted\n      inserted: "{a}{b}"  # <-\n'),
        ["is not a blackboard key"],
        id="two-keys",
    ),
    pytest.param(
        leaf("    - type: MoveToPose\n      pose: a__DOT__b  # <-\n"),
        ["pose must not contain '__DOT__'"],
        id="reserved-text",
    ),
    pytest.param(
        "tree:\n  type: Sequence  # <-\n  name: root\n",
        ["Sequence 'root': needs 'children' (a list of nodes)"],
        id="children-missing",
    ),
    pytest.param(
        "tree:\n  type: Sequence\n  children: []  # <-\n",
        ["Sequence: 'children' must be a list of nodes, got an empty list"],
        id="children-empty",
    ),
    pytest.param(
        "tree:\n  type: Sequence\n  children:  # <-\n",
        ["'children' must be a list of nodes, got nothing"],
        id="children-null",
    ),
    pytest.param(
        "tree:\n  type: Sequence\n  children: Retreat  # <-\n",
        ["'children' must be a list of nodes, got 'Retreat'"],
        id="children-not-list",
    ),
    pytest.param(
        "tree:\n  type: Sequence\n  children:\n    type: Retreat  # <-\n",
        ["'children' must be a list of nodes, got a mapping"],
        id="children-is-one-node",
    ),
    pytest.param(
        "tree:\n  type: Sequence\n  child:  # <-\n    type: Retreat\n",
        ["Sequence: use 'children', not 'child'"],
        id="child-on-composite",
    ),
    pytest.param(
        "tree:\n  type: Inverter\n  children:  # <-\n    - type: Retreat\n",
        ["Inverter: use 'child', not 'children'"],
        id="children-on-decorator",
    ),
    pytest.param(
        "tree:\n  type: Inverter  # <-\n",
        ["Inverter: needs 'child' (one node)"],
        id="child-missing",
    ),
    pytest.param(
        "tree:\n  type: Inverter\n  child:\n    - type: Retreat  # <-\n",
        ["Inverter: 'child' must be one node, got a list"],
        id="child-is-list",
    ),
    pytest.param(
        "tree:\n  type: Retry  # <-\n  child:\n    type: Retreat\n",
        ["Retry: needs 'num_failures' (tries of a failing child, the first included"],
        id="retry-without-count",
    ),
    pytest.param(
        "tree:\n  type: Retry\n  num_failures: 0  # <-\n  child:\n    type: Retreat\n",
        ["Retry: num_failures must be a whole number >= 1, got '0'"],
        id="retry-zero",
    ),
    pytest.param(
        "tree:\n  type: Retry\n  num_failures: three  # <-\n  child:\n    type: Retreat\n",
        ["num_failures must be a whole number >= 1, got 'three'"],
        id="retry-text",
    ),
    pytest.param(
        "tree:\n  type: Retry\n  num_failures: 1.5  # <-\n  child:\n    type: Retreat\n",
        ["num_failures must be a whole number >= 1, got '1.5'"],
        id="retry-fraction",
    ),
    pytest.param(
        "tree:\n  type: Retry\n  num_failures: -2  # <-\n  child:\n    type: Retreat\n",
        ["num_failures must be a whole number >= 1, got '-2'"],
        id="retry-negative",
    ),
    pytest.param(
        "tree:\n  type: Sequence\n  memory: yes  # <-\n  children:\n    - type: Retreat\n",
        ["Sequence: memory must be true or false, got 'yes'"],
        id="memory-yes",
    ),
    pytest.param(
        "tree:\n  type: Selector\n  memory: [true]  # <-\n  children:\n    - type: Retreat\n",
        ["Selector: memory must be a single value, not a list"],
        id="memory-list",
    ),
    pytest.param(
        leaf("    - type: Retreat\n      name: a\n    - type: IsInserted\n      name: a  # <-\n"),
        ["two nodes named 'a' side by side; rename one"],
        id="duplicate-sibling-names",
    ),
    pytest.param(
        leaf("    - type: Retreat\n    - type: Retreat  # <-\n"),
        ["two nodes named 'Retreat' side by side"],
        id="duplicate-unnamed-siblings",
    ),
    pytest.param(
        "tree:\n  type: Sequence\n  children:\n"
        "    - type: Inverter\n      child:\n        type: Retreat\n        name: a\n"
        "    - type: Inverter\n      name: other\n      child:\n        type: Retreat\n"
        "        name: a\n"
        "    - type: Selector\n      children:\n        - type: Retreat\n"
        "          name: a  # <-\n",
        ["two nodes named 'a' under unnamed parents; rename one"],
        id="duplicate-names-under-unnamed-parents",
    ),
    pytest.param(
        "tree:\n  type: Sequence\n  pose: global_view  # <-\n  children:\n    - type: Retreat\n",
        ["Sequence: unknown key 'pose'; valid: name, memory, children"],
        id="unknown-key-on-composite",
    ),
    pytest.param(
        "tree:\n  type: Retry\n  num_failures: 2\n  memory: true  # <-\n"
        "  child:\n    type: Retreat\n",
        ["Retry: unknown key 'memory'; valid: name, num_failures, child"],
        id="unknown-key-on-decorator",
    ),
    pytest.param(
        "tree:\n  type: Inverter\n  timeout: 3  # <-\n  child:\n    type: Retreat\n",
        ["Inverter: unknown key 'timeout'; valid: name, child"],
        id="unknown-key-on-inverter",
    ),
    pytest.param(
        leaf("    - type: Retreat\n      name: ''  # <-\n"),
        ["name must not be empty"],
        id="name-empty",
    ),
    pytest.param(
        leaf("    - type: Retreat\n      name: back.off  # <-\n"),
        ["name must not contain '.', got 'back.off'"],
        id="name-with-dot",
    ),
    pytest.param(
        leaf("    - type: Retreat\n      name: [a]  # <-\n"),
        ["name must be a single value, not a list"],
        id="name-is-list",
    ),
    pytest.param(
        leaf("    - type: Retreat\n      distance: 0.01\n      distance: 0.02  # <-\n"),
        ["a tree node: 'distance' is given twice"],
        id="key-given-twice",
    ),
    pytest.param(
        "tree:\n  type: Retreat\n  type: IsInserted  # <-\n",
        ["'type' is given twice"],
        id="type-given-twice",
    ),
    pytest.param(
        "tree:\n  type: Retreat\n  ? [a]  # <-\n  : 1\n",
        ["keys must be plain names"],
        id="key-not-a-name",
    ),
    pytest.param(
        leaf("    - type: Retreat\n      distance: 0.01: 2  # <-\n"),
        ["invalid YAML"],
        id="yaml-syntax-error",
    ),
    pytest.param(
        "tree:\n\ttype: Retreat  # <-\n",
        ["invalid YAML", "'\\t'"],
        id="yaml-tab",
    ),
    pytest.param(
        "tree:\n  type: Retreat\n---  # <-\ntree:\n  type: Retreat\n",
        ["invalid YAML", "single document"],
        id="two-documents",
    ),
    pytest.param(
        b"tree:\n  type: Retreat\n  name: \xff\xfe  # <-\n",
        ["not UTF-8 text (byte 0xff)"],
        id="binary-junk",
    ),
    pytest.param(
        bytes(range(128, 256)) * 4,
        ["cannot read: not UTF-8 text"],
        id="all-bytes",
    ),
    pytest.param(
        "tree:\n  type: Retreat\n  name: bell\x07  # <-\n",
        ["invalid YAML: unacceptable character #x0007"],
        id="control-character",
    ),
]


@pytest.mark.parametrize(("text", "fragments"), YAML_ERRORS)
def test_yaml_error(tmp_path, text, fragments):
    path = _write(tmp_path, text)
    message = _error(path)
    assert message.startswith(f"{path}:{_marked_line(text)}: "), message
    for fragment in fragments:
        assert fragment in message, message


def test_missing_file(tmp_path):
    for suffix in (".yaml", ".xml"):
        path = tmp_path / f"nothing{suffix}"
        assert _error(path) == f"{path}: no such file"


def test_directory_is_not_a_tree(tmp_path):
    folder = tmp_path / "trees.yaml"
    folder.mkdir()
    assert _error(folder).startswith(f"{folder}: cannot read")


def test_deep_nesting_is_a_config_error(tmp_path):
    depth = 600
    lines = ["tree:"]
    for i in range(depth):
        lines += [f"{'  ' * (i + 1)}type: Inverter", f"{'  ' * (i + 1)}child:"]
    lines.append(f"{'  ' * (depth + 1)}type: Retreat")
    path = _write(tmp_path, "\n".join(lines) + "\n")
    message = _error(path)
    assert message.startswith(f"{path}:") and "nested too deeply" in message


X = '<?xml version="1.0"?>\n<root BTCPP_format="4" main_tree_to_execute="t">\n'


def xml_tree(body: str) -> str:
    return f'{X}<BehaviorTree ID="t">\n{body}</BehaviorTree>\n</root>\n'


XML_ERRORS = [
    pytest.param(
        xml_tree("<MoveTo pose='global_view'/> <!-- <- -->\n"),
        [f"unknown node type 'MoveTo'; valid: {VALID_TYPES}", "did you mean 'MoveToPose'"],
        id="unknown-tag",
    ),
    pytest.param(
        xml_tree('<Timeout duration="5"> <!-- <- -->\n<Retreat/>\n</Timeout>\n'),
        ["Timeout: unknown key 'duration'; valid: name, msec"],
        id="timeout-in-msec",
    ),
    pytest.param(
        xml_tree(
            '<IfThenElse> <!-- <- -->\n<Retreat name="a"/><Retreat name="b"/>\n</IfThenElse>\n'
        ),
        ["BT.CPP's 'IfThenElse' is not offered", "write Fallback of (Sequence"],
        id="refused-control",
    ),
    pytest.param(
        xml_tree("<Sequence>\n<Retreat>\n</Sequence> <!-- <- -->\n"),
        ["invalid XML: mismatched tag"],
        id="malformed",
    ),
    pytest.param(
        xml_tree('<Retreat distance="1" distance="2"/> <!-- <- -->\n'),
        ["invalid XML: duplicate attribute"],
        id="duplicate-attribute",
    ),
    pytest.param(
        xml_tree("<bt:Retreat/> <!-- <- -->\n"),
        ["invalid XML: unbound prefix"],
        id="unbound-prefix",
    ),
    pytest.param("", ["invalid XML: no element found"], id="empty-file"),
    pytest.param(b"\x00\x01\xff\xfe junk", ["invalid XML"], id="binary-junk"),
    pytest.param(
        '<?xml version="1.0" encoding="UT-8"?>\n<root/>\n',
        ["invalid XML", "UT-8"],
        id="unknown-encoding",
    ),
    pytest.param('<tree ID="t"/>\n', ["the top element must be <root>, got <tree>"], id="not-root"),
    pytest.param(
        X + '<Include file="other.xml"/> <!-- <- -->\n</root>\n',
        [
            "unknown element <Include> in <root>; valid: BehaviorTree, TreeNodesModel, include",
            "did you mean 'include'",
        ],
        id="py-trees-include-not-offered",
    ),
    pytest.param(
        '<root main_tree_to_execute="main"> <!-- <- -->\n'
        '<BehaviorTree ID="t"><Retreat/></BehaviorTree>\n</root>\n',
        ["main_tree_to_execute 'main' is not one of the BehaviorTree IDs; valid: t"],
        id="main-tree-missing",
    ),
    pytest.param(
        "<root> <!-- <- -->\n"
        '<BehaviorTree ID="a"><Retreat/></BehaviorTree>\n'
        '<BehaviorTree ID="b"><Retreat/></BehaviorTree>\n</root>\n',
        ["main_tree_to_execute is not given; valid: a, b"],
        id="main-tree-ambiguous",
    ),
    pytest.param(
        X + "<BehaviorTree> <!-- <- -->\n<Retreat/></BehaviorTree>\n</root>\n",
        ["a <BehaviorTree> needs an ID"],
        id="tree-without-id",
    ),
    pytest.param(
        X + '<BehaviorTree ID="t"> <!-- <- -->\n<Retreat name="a"/><Retreat name="b"/>\n'
        "</BehaviorTree>\n</root>\n",
        ["<BehaviorTree ID='t'> needs exactly one root node"],
        id="two-root-nodes",
    ),
    pytest.param(
        xml_tree('<Retreat name="x"\n    distanse="0.01"/> <!-- <- -->\n'),
        ["Retreat 'x': unknown key 'distanse'; valid: name, distance, speed, timeout"],
        id="unknown-attribute",
    ),
    pytest.param(
        xml_tree('<MoveToPose speed="0.1"/> <!-- <- -->\n'),
        ["MoveToPose: missing required 'pose'", "global_view"],
        id="missing-required-port",
    ),
    pytest.param(
        xml_tree('<PBVSRoughLocate correction="3"/> <!-- <- -->\n'),
        ["output 'correction' needs a blackboard key like '{correction}'"],
        id="literal-for-output",
    ),
    pytest.param(
        xml_tree('<Retreat\n  distance="abc"/> <!-- <- -->\n'),
        ["Retreat: distance must be a number, got 'abc'"],
        id="port-value-does-not-convert",
    ),
    pytest.param(
        xml_tree('<IsInserted inserted="maybe"/> <!-- <- -->\n'),
        ["inserted must be true or false, got 'maybe'"],
        id="bool-does-not-convert",
    ),
    pytest.param(
        xml_tree('<Retry num_failures="abc"> <!-- <- -->\n<Retreat/></Retry>\n'),
        ["Retry: num_failures must be a whole number >= 1, got 'abc'"],
        id="constructor-value-does-not-convert",
    ),
    pytest.param(
        xml_tree('<Retry num_failures="0"> <!-- <- -->\n<Retreat/></Retry>\n'),
        ["num_failures must be a whole number >= 1, got '0'"],
        id="retry-zero",
    ),
    pytest.param(
        xml_tree("<Retry> <!-- <- -->\n<Retreat/></Retry>\n"),
        ["Retry: needs 'num_failures'"],
        id="retry-without-count",
    ),
    pytest.param(
        xml_tree('<Sequence memory="maybe"> <!-- <- -->\n<Retreat/></Sequence>\n'),
        ["Sequence: memory must be true or false, got 'maybe'"],
        id="memory-bad",
    ),
    pytest.param(
        xml_tree("<Sequence/> <!-- <- -->\n"), ["Sequence: needs child nodes"], id="empty-sequence"
    ),
    pytest.param(
        xml_tree('<Inverter> <!-- <- -->\n<Retreat name="a"/><Retreat name="b"/></Inverter>\n'),
        ["Inverter: a decorator takes exactly one child, got 2"],
        id="decorator-two-children",
    ),
    pytest.param(
        xml_tree("<Retreat> <!-- <- -->\n<IsInserted/></Retreat>\n"),
        ["Retreat: a Retreat has no children"],
        id="leaf-with-child",
    ),
    pytest.param(
        xml_tree(
            '<Sequence><Retreat name="a"/>\n<IsInserted name="a"/> <!-- <- -->\n</Sequence>\n'
        ),
        ["two nodes named 'a' side by side"],
        id="duplicate-names",
    ),
    pytest.param(
        xml_tree(
            '<Sequence><Inverter><Retreat name="a"/></Inverter>\n'
            '<Retry num_failures="2"><Retreat name="a"/></Retry> <!-- <- -->\n</Sequence>\n'
        ),
        ["two nodes named 'a' under unnamed parents"],
        id="duplicate-names-under-unnamed-parents",
    ),
    pytest.param(
        xml_tree('<Retreat distance="{a}{b}"/> <!-- <- -->\n'),
        ["is not a blackboard key"],
        id="malformed-key",
    ),
    pytest.param(
        xml_tree('<Retreat name="back.off"/> <!-- <- -->\n'),
        ["name must not contain '.'"],
        id="name-with-dot",
    ),
]


@pytest.mark.parametrize(("text", "fragments"), XML_ERRORS)
def test_xml_error(tmp_path, text, fragments):
    path = _write(tmp_path, text, ".xml")
    message = _error(path)
    assert message.startswith(f"{path}:{_marked_line(text)}: "), message
    for fragment in fragments:
        assert fragment in message, message


def test_parsed_nodes_log_without_raising():
    root = load_xml_tree(INSERT_XML)
    leaf_node = next(n for n in root.iterate() if isinstance(n, NODE_TYPES["Retreat"]))
    leaf_node.log_warning("a port message at run time")
    assert "a port message" in leaf_node.feedback_message


@pytest.mark.parametrize("xml", ["insert.xml", "assemble.xml"])
def test_the_shipped_tree_nodes_model_is_the_one_the_node_classes_make(xml):
    text = (ROOT / "trees" / xml).read_text(encoding="utf-8")
    assert with_model(text, Path(xml)) == text, f"run: skills model trees/{xml}"
    model = ET.fromstring(text).find("TreeNodesModel")
    listed = {
        element.attrib["ID"]: (
            element.tag,
            [p.attrib["name"] for p in element.findall("input_port")],
            [p.attrib["name"] for p in element.findall("output_port")],
        )
        for element in model
    }
    declared = {
        kind: (cls.MODEL, list(cls.input_ports()), list(cls.output_ports()))
        for kind, cls in NODE_TYPES.items()
    }
    assert listed == declared
    for port in model.iter():
        if port.tag.endswith("_port"):  # every port typed and described, as Groot2 shows it
            assert port.attrib["type"] and port.text, ET.tostring(port)


_JUNK = [
    "",
    "~",
    "{",
    "}",
    "[",
    "- ",
    ": ",
    "'",
    '"',
    "&a ",
    "*a",
    "!!int ",
    "\t",
    "{x}",
    "{a b}",
    "nan",
    "-1",
    "0",
    "1e999",
    "yes",
    "type: Retry",
    "children:",
    "child:",
    "memory: false",
    "num_failures: 0",
]
_SCALARS = st.one_of(
    st.sampled_from(_JUNK),
    st.integers(-(10**6), 10**6).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.text(max_size=8),
)
_BYTES = st.one_of(_SCALARS.map(lambda s: s.encode("utf-8")), st.binary(min_size=1, max_size=4))
_EDIT = st.tuples(
    st.sampled_from(["delete", "duplicate", "swap-lines", "swap-values", "value", "insert"]),
    st.integers(0, 10**6),
    st.integers(0, 10**6),
    _BYTES,
)
_VALUE = re.compile(rb"^(\s*-?\s*[\w ]+:)( *)(.*?)(\r?\n?)$|^(.*?=\")([^\"]*)(\".*\n?)$", re.S)


def _value(line: bytes) -> tuple[bytes, bytes, bytes] | None:
    """Split a ``key: value`` (YAML) or ``attr="value"`` (XML) line around its value."""
    match = _VALUE.match(line)
    if not match:
        return None
    if match.group(1) is not None:
        return match.group(1) + match.group(2), match.group(3), match.group(4)
    return match.group(5), match.group(6), match.group(7)


def _mutate(lines: list[bytes], edit) -> list[bytes]:
    op, i, j, junk = edit
    if not lines:
        return [junk]
    i, j = i % len(lines), j % len(lines)
    if op == "delete":
        return lines[:i] + lines[i + 1 :]
    if op == "duplicate":
        return lines[: i + 1] + [lines[j]] + lines[i + 1 :]
    if op == "swap-lines":
        lines = list(lines)
        lines[i], lines[j] = lines[j], lines[i]
        return lines
    if op == "insert":
        at = j % (len(lines[i]) + 1)
        return lines[:i] + [lines[i][:at] + junk + lines[i][at:]] + lines[i + 1 :]
    a, b = _value(lines[i]), _value(lines[j])
    if a is None or (op == "swap-values" and b is None):
        return lines
    lines = list(lines)
    if op == "swap-values":
        lines[i], lines[j] = a[0] + b[1] + a[2], b[0] + a[1] + b[2]
    else:
        lines[i] = a[0] + junk + a[2]
    return lines


@pytest.mark.parametrize("original", [INSERT_YAML, INSERT_XML], ids=lambda p: p.name)
@settings(
    max_examples=150,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(edits=st.lists(_EDIT, min_size=1, max_size=4))
def test_mutated_tree_loads_or_fails_with_a_located_config_error(tmp_path, original, edits):
    lines = original.read_bytes().splitlines(keepends=True)
    for edit in edits:
        lines = _mutate(lines, edit)
    data = b"".join(lines)
    path = _write(tmp_path, data, original.suffix)
    py_trees.blackboard.Blackboard.clear()
    try:
        root = load_tree(path)
    except ConfigError as exc:
        match = re.match(rf"{re.escape(str(path))}:(\d+): \S", str(exc))
        assert match, str(exc)
        assert 1 <= int(match.group(1)) <= data.count(b"\n") + 1, str(exc)
    else:
        assert isinstance(root, py_trees.behaviour.Behaviour)


def _doc_type(t) -> str:
    if t is Number:
        return "number"
    if isinstance(t, type) and issubclass(t, enum.Enum):
        return "one of " + ", ".join(m.name for m in t)
    return {float: "float", int: "int", bool: "bool", str: "text", np.ndarray: "array"}.get(
        t, t.__name__
    )


def _doc_rows() -> dict[tuple[str, str], list[str]]:
    rows = {}
    for line in DOC.read_text(encoding="utf-8").splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 6 and cells[0].startswith("`") and cells[0].strip("`") in NODE_TYPES:
            rows[cells[0].strip("`"), cells[1].strip("`")] = cells[2:]
    return rows


def test_doc_lists_every_port_of_every_node_type():
    rows = _doc_rows()
    expected = set()
    for kind, cls in NODE_TYPES.items():
        for direction, ports in (("in", cls.input_ports()), ("out", cls.output_ports())):
            for port, info in ports.items():
                expected.add((kind, port))
                assert (kind, port) in rows, f"docs/trees.md has no row for {kind}.{port}"
                doc_direction, doc_type, default, description = rows[kind, port]
                assert (doc_direction, doc_type) == (direction, _doc_type(info.data_type))
                if direction == "in" and info.has_default:
                    value = info.default_value
                    if isinstance(value, enum.Enum):
                        value = value.name
                    plain = isinstance(value, (bool, str))
                    text = str(value).lower() if plain else f"{value:g}"
                    assert default == text, f"{kind}.{port}: default {text}"
                elif direction == "in" and info.required:
                    assert default == "required", f"{kind}.{port}"
                else:
                    assert default and default != "required", f"{kind}.{port}"
                assert description, f"{kind}.{port}: no description"
    assert set(rows) == expected, "docs/trees.md lists ports the nodes do not declare"


def test_doc_names_every_node_type():
    text = DOC.read_text(encoding="utf-8")
    for kind in [*COMPOSITES, *DECORATORS, *NODE_TYPES]:
        assert f"`{kind}`" in text, kind


def _doc_blocks(language: str) -> list[str]:
    text = DOC.read_text(encoding="utf-8")
    return re.findall(rf"```{language}\n(.*?)```", text, re.S)


@pytest.mark.parametrize("language,suffix", [("yaml", ".yaml"), ("xml", ".xml")])
def test_doc_examples_load(tmp_path, language, suffix):
    blocks = [b for b in _doc_blocks(language) if "tree:" in b or "<BehaviorTree" in b]
    assert blocks
    for block in blocks:
        py_trees.blackboard.Blackboard.clear()
        assert load_tree(_write(tmp_path, block, suffix))


def test_the_model_command_prints_writes_and_checks_the_model(tmp_path, capsys):
    from skills.apps.commands.model import main

    assert main([]) == 0
    printed = capsys.readouterr().out
    assert printed.startswith("<TreeNodesModel>") and '<Condition ID="IsInserted">' in printed
    path = tmp_path / "t.xml"
    bare = INSERT_XML.read_text(encoding="utf-8")
    bare = bare[: bare.index("  <TreeNodesModel>")] + "</root>\n"
    path.write_text(bare, encoding="utf-8")
    assert main(["--check", str(path)]) == 1
    assert path.read_text(encoding="utf-8") == bare  # --check writes nothing
    assert "run: skills model" in capsys.readouterr().err
    assert main([str(path)]) == 0
    assert main(["--check", str(path)]) == 0
    py_trees.blackboard.Blackboard.clear()
    assert structure(load_tree(path)) == _structure_of(INSERT_XML)


def test_the_model_command_refuses_a_file_that_is_not_a_tree(tmp_path, capsys):
    from skills.apps.commands.model import main

    path = tmp_path / "t.xml"
    path.write_text("<notroot/>\n", encoding="utf-8")
    assert main([str(path)]) == 2
    assert f"error: {path}: " in capsys.readouterr().err
