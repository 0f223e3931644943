"""Subtrees as BehaviorTree.CPP v4 has them, in both formats: one subtree used several times, each
use with its own scope (literal and key remaps, ``_autoremap``, private keys), subtrees used in
subtrees, subtrees from other files; and every way a subtree can be wrong, as a ConfigError
located at ``<file>:<line>: ``.

Error cases write their files into one folder and mark the line the message must point at with
``# <-`` (YAML) or ``<!-- <- -->`` (XML), in whichever file the fix belongs (no mark: line 1 of
the tree file). Building a tree needs no robot: the semantics are read off the built nodes'
ports, and an output is written as the node itself writes it (``_set_output``).
"""

from __future__ import annotations

import re
import time
from pathlib import Path

import py_trees
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from skills.errors import ConfigError
from skills.nodes import NODE_TYPES
from skills.trees import load_tree, structure
from skills.trees.build import MAX_BUILT
from tests.test_trees import _EDIT, _mutate

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "trees.md"
FAST = 2.0  # [s] a refused subtree bomb takes less


@pytest.fixture(autouse=True)
def clear_blackboard():
    py_trees.blackboard.Blackboard.clear()
    yield
    py_trees.blackboard.Blackboard.clear()


def _write(folder: Path, files: dict[str, str | None]) -> None:
    """Write ``files`` (name -> text; None: a folder) into ``folder``."""
    for name, text in files.items():
        path = folder / name
        path.parent.mkdir(parents=True, exist_ok=True)
        if text is None:
            path.mkdir()
        else:
            path.write_text(text, encoding="utf-8")


def _load(folder: Path, files: dict[str, str | None], main: str):
    py_trees.blackboard.Blackboard.clear()
    _write(folder, files)
    return load_tree(folder / main)


def _nodes(root) -> dict[str, py_trees.behaviour.Behaviour]:
    """Return the tree's nodes by base name (as messages show them: no dotted parents)."""
    return {node.name.rpartition(".")[2]: node for node in root.iterate()}


def _key(node, port: str) -> str:
    """Return the blackboard key a node's port is wired to."""
    client = node.blackboard_client
    return client.remappings[client.absolute_name(port)]


PLACE_YAML = """subtrees:
  place:
    type: Sequence
    name: place
    children:
      - type: Retreat
        name: pick
        distance: "{slot}"
      - type: ResidualRLFineInsert
        name: insert
        inserted: "{inserted}"
        steps: "{steps}"
      - type: IsInserted
        name: release
        inserted: "{inserted}"
"""
PLACE_XML = """<BehaviorTree ID="place">
  <Sequence name="place">
    <Retreat name="pick" distance="{slot}"/>
    <ResidualRLFineInsert name="insert" inserted="{inserted}" steps="{steps}"/>
    <IsInserted name="release" inserted="{inserted}"/>
  </Sequence>
</BehaviorTree>
"""

BOARD = {
    "yaml": PLACE_YAML
    + """tree:
  type: Sequence
  name: board
  children:
    - {type: SubTree, id: place, name: fill dimm_a, slot: 0.01, inserted: "{a_seated}"}
    - {type: SubTree, id: place, name: fill dimm_b, slot: 0.02}
    - {type: SubTree, id: place, name: fill dimm_c, slot: 0.03, _autoremap: true}
    - {type: IsInserted, name: a seated, inserted: "{a_seated}"}
""",
    "xml": """<root BTCPP_format="4" main_tree_to_execute="board">
<BehaviorTree ID="board">
  <Sequence name="board">
    <SubTree ID="place" name="fill dimm_a" slot="0.01" inserted="{a_seated}"/>
    <SubTree ID="place" name="fill dimm_b" slot="0.02"/>
    <SubTree ID="place" name="fill dimm_c" slot="0.03" _autoremap="true"/>
    <IsInserted name="a seated" inserted="{a_seated}"/>
  </Sequence>
</BehaviorTree>
"""
    + PLACE_XML
    + "</root>\n",
}


@pytest.fixture(params=["yaml", "xml"])
def board(request, tmp_path):
    return _nodes(
        _load(tmp_path, {f"board.{request.param}": BOARD[request.param]}, f"board.{request.param}")
    )


def test_yaml_and_xml_subtrees_build_the_same_tree(tmp_path):
    yaml_tree = structure(_load(tmp_path, {"board.yaml": BOARD["yaml"]}, "board.yaml"))
    xml_tree = structure(_load(tmp_path, {"board.xml": BOARD["xml"]}, "board.xml"))
    assert yaml_tree == xml_tree
    names = [child[1] for child in yaml_tree[3]]
    assert names == ["fill dimm_a/place", "fill dimm_b/place", "fill dimm_c/place", "a seated"]


def test_the_subtree_is_written_once_and_its_nodes_are_named_after_each_instance(board):
    for instance in ("fill dimm_a", "fill dimm_b", "fill dimm_c"):
        for node in ("place", "pick", "insert", "release"):
            assert f"{instance}/{node}" in board
    assert board["fill dimm_a/pick"].name == "board.fill dimm_a/place.fill dimm_a/pick"


def test_instances_read_their_own_literal(board):
    distances = [board[f"fill dimm_{x}/pick"].get_input("distance") for x in "abc"]
    assert distances == [0.01, 0.02, 0.03]


def test_private_keys_of_two_instances_do_not_collide(board):
    assert _key(board["fill dimm_a/insert"], "steps") == "/place-1/steps"
    assert _key(board["fill dimm_b/insert"], "steps") == "/place-2/steps"
    board["fill dimm_b/insert"]._set_output("inserted", True)
    assert py_trees.blackboard.Blackboard.get("/place-2/inserted") is True
    assert board["fill dimm_b/release"].get_input("inserted") is True  # its own instance
    assert board["fill dimm_a/release"].get_input("inserted") is False  # not the others
    assert board["fill dimm_c/release"].get_input("inserted") is False


def test_a_remap_to_a_parent_key_is_read_and_written_there(board):
    assert _key(board["fill dimm_a/insert"], "inserted") == "/a_seated"
    board["fill dimm_a/insert"]._set_output("inserted", True)
    assert py_trees.blackboard.Blackboard.get("/a_seated") is True
    assert board["a seated"].get_input("inserted") is True  # the tree reads what it wrote
    assert board["fill dimm_a/release"].get_input("inserted") is True
    assert board["fill dimm_b/release"].get_input("inserted") is False


def test_autoremap_shares_every_key_it_does_not_remap(board):
    insert = board["fill dimm_c/insert"]
    assert (_key(insert, "inserted"), _key(insert, "steps")) == ("/inserted", "/steps")
    insert._set_output("steps", 7)
    assert py_trees.blackboard.Blackboard.get("/steps") == 7
    assert board["fill dimm_c/pick"].get_input("distance") == 0.03  # a remap comes first


@pytest.mark.parametrize("fmt", ["yaml", "xml"])
def test_autoremap_keeps_underscore_keys_private(tmp_path, fmt):
    files = {
        "yaml": """subtrees:
  check:
    type: Sequence
    children:
      - {type: IsInserted, name: a, inserted: "{_seen}"}
      - {type: IsInserted, name: b, inserted: "{seen}"}
tree: {type: SubTree, id: check, _autoremap: true}
""",
        "xml": """<root BTCPP_format="4" main_tree_to_execute="t">
<BehaviorTree ID="t"><SubTree ID="check" _autoremap="true"/></BehaviorTree>
<BehaviorTree ID="check"><Sequence>
  <IsInserted name="a" inserted="{_seen}"/><IsInserted name="b" inserted="{seen}"/>
</Sequence></BehaviorTree>
</root>
""",
    }
    nodes = _nodes(_load(tmp_path, {f"t.{fmt}": files[fmt]}, f"t.{fmt}"))
    assert _key(nodes["check/a"], "inserted") == "/check-1/_seen"
    assert _key(nodes["check/b"], "inserted") == "/seen"


NESTED = {
    "yaml": PLACE_YAML
    + """  half:
    type: Sequence
    name: half
    children:
      - {type: SubTree, id: place, name: fill a, slot: "{first}", inserted: "{inserted}"}
      - {type: SubTree, id: place, name: fill b, slot: 0.02}
tree:
  type: Sequence
  name: board
  children:
    - {type: SubTree, id: half, name: left, first: 0.01, inserted: "{left_seated}"}
    - {type: SubTree, id: half, name: right, first: 0.03, _autoremap: true}
""",
    "xml": """<root BTCPP_format="4" main_tree_to_execute="board">
<BehaviorTree ID="board">
  <Sequence name="board">
    <SubTree ID="half" name="left" first="0.01" inserted="{left_seated}"/>
    <SubTree ID="half" name="right" first="0.03" _autoremap="true"/>
  </Sequence>
</BehaviorTree>
<BehaviorTree ID="half">
  <Sequence name="half">
    <SubTree ID="place" name="fill a" slot="{first}" inserted="{inserted}"/>
    <SubTree ID="place" name="fill b" slot="0.02"/>
  </Sequence>
</BehaviorTree>
"""
    + PLACE_XML
    + "</root>\n",
}


@pytest.mark.parametrize("fmt", ["yaml", "xml"])
def test_a_subtree_used_in_a_subtree(tmp_path, fmt):
    nodes = _nodes(_load(tmp_path, {f"t.{fmt}": NESTED[fmt]}, f"t.{fmt}"))
    # a literal passed down two levels, through the middle subtree's {first}
    assert nodes["left/fill a/pick"].get_input("distance") == 0.01
    assert nodes["right/fill a/pick"].get_input("distance") == 0.03
    assert nodes["left/fill b/pick"].get_input("distance") == 0.02
    # a key passed down two levels, or shared by _autoremap, or private at each level
    assert _key(nodes["left/fill a/insert"], "inserted") == "/left_seated"
    assert _key(nodes["right/fill a/insert"], "inserted") == "/inserted"
    assert _key(nodes["left/fill b/insert"], "inserted") == "/half-1/place-2/inserted"
    assert _key(nodes["right/fill b/insert"], "inserted") == "/half-2/place-4/inserted"
    assert _key(nodes["left/fill a/insert"], "steps") == "/half-1/place-1/steps"


def test_nested_subtrees_are_the_same_tree_in_both_formats(tmp_path):
    yaml_tree = structure(_load(tmp_path, {"t.yaml": NESTED["yaml"]}, "t.yaml"))
    xml_tree = structure(_load(tmp_path, {"t.xml": NESTED["xml"]}, "t.xml"))
    assert yaml_tree == xml_tree


def test_an_instance_is_named_after_its_subtree_by_default(tmp_path):
    text = PLACE_YAML + "tree: {type: SubTree, id: place, slot: 0.01}\n"
    nodes = _nodes(_load(tmp_path, {"t.yaml": text}, "t.yaml"))
    assert nodes["place/pick"].name == "place/place.place/pick"


FROM_FILES = {
    "yaml": {
        "t.yaml": """subtrees:
  place: {file: parts/place.yaml}
tree:
  type: Sequence
  name: board
  children:
    - {type: SubTree, id: place, name: a, slot: 0.01}
    - {type: SubTree, id: grip, name: b, force: 0.05}
""",
        "parts/place.yaml": """description: one part
subtrees:
  grip: {file: grip.yaml}
tree:
  type: Sequence
  name: place
  children:
    - {type: Retreat, name: pick, distance: "{slot}"}
    - {type: SubTree, id: grip, force: 0.02}
""",
        "parts/grip.yaml": 'tree: {type: Retreat, name: close, distance: "{force}"}\n',
    },
    "xml": {
        "t.xml": """<root BTCPP_format="4" main_tree_to_execute="t">
<include path="parts/place.xml"/>
<BehaviorTree ID="t">
  <Sequence name="board">
    <SubTree ID="place" name="a" slot="0.01"/>
    <SubTree ID="grip" name="b" force="0.05"/>
  </Sequence>
</BehaviorTree>
</root>
""",
        "parts/place.xml": """<root BTCPP_format="4">
<include path="grip.xml"/>
<BehaviorTree ID="place">
  <Sequence name="place">
    <Retreat name="pick" distance="{slot}"/>
    <SubTree ID="grip" force="0.02"/>
  </Sequence>
</BehaviorTree>
</root>
""",
        "parts/grip.xml": """<root BTCPP_format="4">
<BehaviorTree ID="grip"><Retreat name="close" distance="{force}"/></BehaviorTree>
</root>
""",
    },
}


def test_subtrees_from_other_files_with_their_own_subtrees(tmp_path):
    yaml_root = _load(tmp_path / "y", FROM_FILES["yaml"], "t.yaml")
    nodes = _nodes(yaml_root)
    assert nodes["a/grip/close"].get_input("distance") == 0.02
    assert nodes["b/close"].get_input("distance") == 0.05
    yaml_tree = structure(yaml_root)
    assert yaml_tree == structure(_load(tmp_path / "x", FROM_FILES["xml"], "t.xml"))


@pytest.mark.parametrize("fmt", ["yaml", "xml"])
def test_a_file_two_files_use_is_read_once(tmp_path, fmt):
    files = {
        "yaml": {
            "t.yaml": "subtrees:\n  a: {file: a.yaml}\n  b: {file: b.yaml}\n"
            "tree: {type: SubTree, id: a}\n",
            "a.yaml": "subtrees:\n  c: {file: c.yaml}\ntree: {type: SubTree, id: c}\n",
            "b.yaml": "subtrees:\n  c2: {file: c.yaml}\ntree: {type: SubTree, id: c}\n",
            "c.yaml": "subtrees:\n  spare: {type: Retreat}\ntree: {type: Retreat}\n",
        },
        "xml": {
            "t.xml": '<root main_tree_to_execute="t"><include path="a.xml"/>'
            '<include path="b.xml"/><BehaviorTree ID="t"><SubTree ID="a"/></BehaviorTree></root>',
            "a.xml": '<root><include path="c.xml"/><BehaviorTree ID="a"><SubTree ID="c"/>'
            "</BehaviorTree></root>",
            "b.xml": '<root><include path="c.xml"/><BehaviorTree ID="b"><SubTree ID="c"/>'
            "</BehaviorTree></root>",
            "c.xml": '<root><BehaviorTree ID="c"><Retreat/></BehaviorTree></root>',
        },
    }
    root = _load(tmp_path, files[fmt], f"t.{fmt}")
    assert isinstance(root, NODE_TYPES["Retreat"])


def _doc_block(language: str) -> str:
    blocks = re.findall(rf"```{language}\n(.*?)```", DOC.read_text(encoding="utf-8"), re.S)
    (block,) = [b for b in blocks if "SubTree" in b]
    return block


def test_the_docs_subtree_examples_are_the_same_tree(tmp_path):
    yaml_root = _load(tmp_path, {"t.yaml": _doc_block("yaml")}, "t.yaml")
    yaml_tree = structure(yaml_root)
    assert yaml_tree == structure(_load(tmp_path, {"t.xml": _doc_block("xml")}, "t.xml"))
    nodes = _nodes(yaml_root)  # as the section says
    assert _key(nodes["slot a/fine insert"], "steps") == "/seat-1/steps"
    assert _key(nodes["slot b/fine insert"], "steps") == "/seat-2/steps"
    assert _key(nodes["slot c/fine insert"], "steps") == "/steps"
    assert nodes["slot a/back off"].name == "board.slot a/seat.slot a/back off"


def test_a_subtree_bomb_is_refused_at_the_node_cap(tmp_path):
    levels = 8  # each uses the next ten times: 10^8 nodes once expanded, in 2 KB
    text = "subtrees:\n"
    for i in range(levels):
        uses = "".join(f"      - {{type: SubTree, id: s{i + 1}, name: u{j}}}\n" for j in range(10))
        text += f"  s{i}:\n    type: Sequence\n    children:\n{uses}"
    text += f"  s{levels}: {{type: Retreat}}\ntree:\n  type: SubTree  # <-\n  id: s0\n"
    path = tmp_path / "bomb.yaml"
    path.write_text(text)
    start = time.perf_counter()
    with pytest.raises(ConfigError) as info:
        load_tree(path)
    assert time.perf_counter() - start < FAST
    line = _mark(text)
    assert str(info.value).startswith(f"{path}:{line}: the tree expands to more than {MAX_BUILT}")


def test_unused_subtrees_do_not_multiply_the_cost(tmp_path):
    # s1 expands to 4111 nodes; each of 100 unused uses of it would check them again
    leaves = "".join(f"      - {{type: Retreat, name: r{j}}}\n" for j in range(40))
    text = "subtrees:\n"
    for i in (1, 2):
        uses = "".join(f"      - {{type: SubTree, id: s{i + 1}, name: u{j}}}\n" for j in range(10))
        text += f"  s{i}:\n    type: Sequence\n    children:\n{uses}"
    text += f"  s3:\n    type: Sequence\n    children:\n{leaves}"
    text += "  u0: {type: SubTree, id: s1}  # <-\n"
    text += "".join(f"  u{i}: {{type: SubTree, id: s1}}\n" for i in range(1, 100))
    path = tmp_path / "many.yaml"
    path.write_text(text + "tree: {type: Retreat}\n")
    start = time.perf_counter()
    with pytest.raises(ConfigError) as info:
        load_tree(path)
    assert time.perf_counter() - start < FAST
    assert str(info.value).startswith(f"{path}:{_mark(text)}: the tree expands to more than")


def _mark(text: str) -> int:
    for i, line in enumerate(text.split("\n"), start=1):
        if "# <-" in line or "<!-- <- -->" in line:
            return i
    return 0


def _located(files: dict[str, str | None], main: str) -> tuple[str, int]:
    """Return the file (name) and line the message must point at."""
    for name, text in files.items():
        if text is not None and _mark(text):
            return name, _mark(text)
    return main, 1


def _use(line: str) -> str:
    """Return a tree file: the place subtree, and a tree using it as ``line`` says."""
    return PLACE_YAML + "tree:\n  type: SubTree\n" + line


YAML_ERRORS = [
    pytest.param(
        {"t.yaml": _use("  name: a\n  id: plase  # <-\n")},
        ["SubTree 'a': unknown subtree 'plase'; valid: place", "(did you mean 'place'?)"],
        id="unknown-id",
    ),
    pytest.param(
        {"t.yaml": "tree:\n  type: SubTree\n  id: place  # <-\n"},
        ["SubTree: unknown subtree 'place' (this tree defines no subtrees)"],
        id="unknown-id-and-no-subtrees",
    ),
    pytest.param(
        {"t.yaml": PLACE_YAML + "tree:\n  type: SubTree  # <-\n  name: a\n  slot: 0.01\n"},
        ["SubTree 'a': needs 'id' (the subtree to use); valid: place"],
        id="missing-id",
    ),
    pytest.param(
        {"t.yaml": _use("  id: place\n  slott: 0.01  # <-\n")},
        [
            "SubTree: 'slott' is not a key subtree 'place' uses; it uses slot, inserted, steps",
            "(did you mean 'slot'?)",
        ],
        id="remap-of-a-key-the-subtree-does-not-use",
    ),
    pytest.param(
        {
            "t.yaml": "subtrees:\n  r: {type: Retreat}\ntree:\n  type: SubTree\n  id: r\n"
            "  distance: 1  # <-\n"
        },
        ["SubTree: 'distance' is not a key subtree 'r' uses; it uses no keys"],
        id="remap-of-a-subtree-using-no-keys",
    ),
    pytest.param(
        {
            "t.yaml": "subtrees:\n  r: {type: IsInserted, inserted: '{_seen}'}\n"
            "tree:\n  type: SubTree\n  id: r\n  _seen: true  # <-\n"
        },
        ["SubTree: '_seen' is not a key subtree 'r' uses (a key starting with _ stays private)"],
        id="remap-of-a-private-key",
    ),
    pytest.param(
        {"t.yaml": _use("  id: place\n  _autoremap: maybe  # <-\n")},
        ["SubTree: _autoremap must be true or false, got 'maybe'"],
        id="autoremap-not-a-bool",
    ),
    pytest.param(
        {"t.yaml": _use("  id: place\n  _autoremap: [true]  # <-\n")},
        ["SubTree: _autoremap must be a single value, not a list"],
        id="autoremap-a-list",
    ),
    pytest.param(
        {"t.yaml": _use("  id: place\n  slot: abc  # <-\n")},
        ["SubTree: slot, read by Retreat 'pick' as distance, must be a number, got 'abc'"],
        id="literal-remap-does-not-convert",
    ),
    pytest.param(
        {"t.yaml": _use("  id: place\n  steps: 3  # <-\n")},
        [
            "SubTree: steps is the value '3', but ResidualRLFineInsert 'insert' writes it "
            "(output 'steps'); remap it to a blackboard key like '{steps}'"
        ],
        id="literal-remap-of-an-output",
    ),
    pytest.param(
        {
            "t.yaml": "subtrees:\n  r: {type: ResidualRLFineInsert, correction: '{c}'}\n"
            "tree:\n  type: SubTree\n  id: r\n  c: eye  # <-\n"
        },
        [
            "SubTree: c, read by ResidualRLFineInsert as correction, takes a blackboard key "
            "like '{correction}', not a value"
        ],
        id="literal-remap-of-an-array-port",
    ),
    pytest.param(
        {"t.yaml": _use('  id: place\n  slot: "{a b}"  # <-\n')},
        ["SubTree: slot: '{a b}' is not a blackboard key"],
        id="remap-to-a-malformed-key",
    ),
    pytest.param(
        {"t.yaml": _use("  id: place\n  slot:  # <-\n")},
        ["SubTree: slot has no value"],
        id="remap-to-nothing",
    ),
    pytest.param(
        {"t.yaml": _use("  id: place\n  children:  # <-\n    - type: Retreat\n")},
        ["SubTree: a SubTree has no children (its subtree is its nodes)"],
        id="subtree-with-children",
    ),
    pytest.param(
        {
            "t.yaml": PLACE_YAML + "tree:\n  type: Sequence\n  children:\n"
            "    - {type: SubTree, id: place}\n    - {type: SubTree, id: place}  # <-\n"
        },
        ["two nodes named 'place' side by side; rename one"],
        id="two-instances-of-one-name",
    ),
    pytest.param(
        {"t.yaml": "subtrees:\n  a.b: {type: Retreat}\ntree:\n  type: SubTree  # <-\n  id: a.b\n"},
        ["name must not contain '.', got 'a.b'"],
        id="instance-named-after-an-id-with-a-dot",
    ),
    pytest.param(
        {
            "t.yaml": "subtrees:\n  place: {file: nope.yaml}  # <-\n"
            "tree: {type: SubTree, id: place}\n"
        },
        ["subtrees: place: file 'nope.yaml' does not exist ({dir}/nope.yaml)"],
        id="file-does-not-exist",
    ),
    pytest.param(
        {
            "t.yaml": "subtrees:\n  place: {file: cell.yaml}  # <-\n"
            "tree: {type: SubTree, id: place}\n",
            "cell.yaml": "name: ram\n",
        },
        [
            "subtrees: place: 'cell.yaml' is not a tree file: {dir}/cell.yaml:1: unknown key "
            "'name'; valid: tree, description, subtrees"
        ],
        id="file-not-a-tree-file",
    ),
    pytest.param(
        {
            "t.yaml": "subtrees:\n  place: {file: bad.yaml}  # <-\n"
            "tree: {type: SubTree, id: place}\n",
            "bad.yaml": "tree: [\n",
        },
        ["'bad.yaml' is not a tree file: {dir}/bad.yaml:2: invalid YAML"],
        id="file-not-yaml",
    ),
    pytest.param(
        {
            "t.yaml": "subtrees:\n  place: {file: empty.yaml}  # <-\n"
            "tree: {type: SubTree, id: place}\n",
            "empty.yaml": "",
        },
        ["'empty.yaml' is not a tree file: {dir}/empty.yaml:1: empty file"],
        id="file-empty",
    ),
    pytest.param(
        {
            "t.yaml": "subtrees:\n  place: {file: parts}  # <-\ntree: {type: SubTree, id: place}\n",
            "parts": None,
        },
        ["'parts' is not a tree file: {dir}/parts: cannot read: not a regular file"],
        id="file-is-a-folder",
    ),
    pytest.param(
        {"t.yaml": "subtrees:\n  place: {file: p.xml}  # <-\ntree: {type: SubTree, id: place}\n"},
        ["subtrees: place: 'p.xml' is XML; a YAML tree's subtrees are YAML files"],
        id="file-is-xml",
    ),
    pytest.param(
        {
            "t.yaml": "subtrees:\n  place:\n    file: a.yaml\n    name: b  # <-\n"
            "tree: {type: SubTree, id: place}\n"
        },
        ["subtrees: place: unknown key 'name'; valid: file"],
        id="file-with-other-keys",
    ),
    pytest.param(
        {"t.yaml": "subtrees:\n  place: 3  # <-\ntree: {type: SubTree, id: place}\n"},
        ["subtrees: place must be a tree node (with 'type') or {file: other.yaml}, got '3'"],
        id="entry-is-text",
    ),
    pytest.param(
        {"t.yaml": "subtrees:\n  place: [Retreat]  # <-\ntree: {type: SubTree, id: place}\n"},
        ["subtrees: place must be a tree node (with 'type') or {file: other.yaml}, got a list"],
        id="entry-is-a-list",
    ),
    pytest.param(
        {"t.yaml": "subtrees:\n  place: {name: x}  # <-\ntree: {type: SubTree, id: place}\n"},
        ["got a mapping without 'type' or 'file'"],
        id="entry-is-neither",
    ),
    pytest.param(
        {"t.yaml": "subtrees:\n  place:  # <-\ntree: {type: SubTree, id: place}\n"},
        ["subtrees: place must be a tree node", "got nothing"],
        id="entry-is-empty",
    ),
    pytest.param(
        {"t.yaml": "subtrees: [place]  # <-\ntree: {type: Retreat}\n"},
        ["subtrees must be a mapping of keys to values, got a list"],
        id="subtrees-not-a-mapping",
    ),
    pytest.param(
        {"t.yaml": "subtrees:\n  '': {type: Retreat}  # <-\ntree: {type: Retreat}\n"},
        ["subtrees: a subtree's name must not be empty"],
        id="subtree-without-a-name",
    ),
    pytest.param(
        {
            "t.yaml": "subtrees:\n  place:\n    type: Sequence\n    children:\n"
            "      - type: Retreat\n      - type: SubTree  # <-\n        id: place\n"
            "tree: {type: SubTree, id: place}\n"
        },
        ["SubTree: subtree 'place' uses itself (place -> place); a subtree cannot hold itself"],
        id="recursion",
    ),
    pytest.param(
        {
            "t.yaml": "subtrees:\n  a: {type: SubTree, id: b}\n  b:\n    type: Inverter\n"
            "    child:\n      type: SubTree  # <-\n      id: a\ntree: {type: SubTree, id: a}\n"
        },
        ["subtree 'a' uses itself (a -> b -> a)"],
        id="recursion-through-another",
    ),
    pytest.param(
        {
            "t.yaml": "subtrees:\n  spare:\n    type: Inverter\n    child:\n"
            "      type: SubTree  # <-\n      id: spare\ntree: {type: Retreat}\n"
        },
        ["subtree 'spare' uses itself (spare -> spare)"],
        id="recursion-in-an-unused-subtree",
    ),
    pytest.param(
        {
            "t.yaml": "subtrees:\n  place: {file: place.yaml}\ntree: {type: SubTree, id: place}\n",
            "place.yaml": "tree:\n  type: Inverter\n  child:\n    type: SubTree  # <-\n"
            "    id: place\n",
        },
        ["subtree 'place' uses itself (place -> place)"],
        id="recursion-through-a-file",
    ),
    pytest.param(
        {
            "t.yaml": "subtrees:\n  grip: {type: Retreat}\n  place: {file: place.yaml}\n"
            "tree: {type: SubTree, id: place}\n",
            "place.yaml": "subtrees:\n  grip: {type: Retreat}  # <-\n"
            "tree: {type: SubTree, id: grip}\n",
        },
        ["subtree 'grip' is defined twice, here and at {dir}/t.yaml:2; rename one"],
        id="defined-twice",
    ),
    pytest.param(
        {"t.yaml": "subtrees:\n  spare: {type: MoveTo}  # <-\ntree: {type: Retreat}\n"},
        ["unknown node type 'MoveTo'", "(did you mean 'MoveToPose'?)"],
        id="unused-subtree-is-checked",
    ),
    pytest.param(
        {
            "t.yaml": "subtrees:\n  place: {file: place.yaml}\ntree: {type: SubTree, id: place}\n",
            "place.yaml": "tree:\n  type: Retreat\n  distanse: 1  # <-\n",
        },
        ["Retreat: unknown key 'distanse'"],
        id="error-inside-a-file-points-into-it",
    ),
]


def _expect(tmp_path: Path, files: dict[str, str | None], main: str, fragments: list[str]):
    _write(tmp_path, files)
    with pytest.raises(ConfigError) as info:
        load_tree(tmp_path / main)
    message = str(info.value)
    name, line = _located(files, main)
    assert message.startswith(f"{tmp_path / name}:{line}: "), message
    for fragment in fragments:
        assert fragment.replace("{dir}", str(tmp_path)) in message, message
    assert "\n" not in message


@pytest.mark.parametrize(("files", "fragments"), YAML_ERRORS)
def test_yaml_subtree_error(tmp_path, files, fragments):
    _expect(tmp_path, files, "t.yaml", fragments)


def _root(tree: str, *others: str, main: str = "t") -> str:
    body = "".join(others)
    return f'<root BTCPP_format="4" main_tree_to_execute="{main}">\n{tree}{body}</root>\n'


def _main(body: str) -> str:
    return f'<BehaviorTree ID="t">\n{body}</BehaviorTree>\n'


XML_ERRORS = [
    pytest.param(
        {"t.xml": _root(_main('<SubTree ID="plase"/> <!-- <- -->\n'), PLACE_XML)},
        ["SubTree: unknown subtree 'plase'; valid: t, place", "(did you mean 'place'?)"],
        id="unknown-id",
    ),
    pytest.param(
        {"t.xml": _root(_main('<SubTree name="a" slot="0.01"/> <!-- <- -->\n'), PLACE_XML)},
        ["SubTree 'a': needs 'ID' (the subtree to use); valid: t, place"],
        id="missing-id",
    ),
    pytest.param(
        {"t.xml": _root(_main('<SubTree ID="place"\n  slott="0.01"/> <!-- <- -->\n'), PLACE_XML)},
        ["SubTree: 'slott' is not a key subtree 'place' uses; it uses slot, inserted, steps"],
        id="remap-of-a-key-the-subtree-does-not-use",
    ),
    pytest.param(
        {"t.xml": _root(_main('<SubTree ID="place" _autoremap="yes"/> <!-- <- -->\n'), PLACE_XML)},
        ["SubTree: _autoremap must be true or false, got 'yes'"],
        id="autoremap-not-a-bool",
    ),
    pytest.param(
        {"t.xml": _root(_main('<SubTree ID="place" slot="abc"/> <!-- <- -->\n'), PLACE_XML)},
        ["SubTree: slot, read by Retreat 'pick' as distance, must be a number, got 'abc'"],
        id="literal-remap-does-not-convert",
    ),
    pytest.param(
        {
            "t.xml": _root(
                _main('<SubTree ID="place"> <!-- <- -->\n<Retreat/></SubTree>\n'), PLACE_XML
            )
        },
        ["SubTree: a SubTree has no children"],
        id="subtree-with-children",
    ),
    pytest.param(
        {"t.xml": _root('<include path="nope.xml"/> <!-- <- -->\n', _main("<Retreat/>\n"))},
        ["<include path=\"nope.xml\">: file 'nope.xml' does not exist ({dir}/nope.xml)"],
        id="include-does-not-exist",
    ),
    pytest.param(
        {
            "t.xml": _root('<include path="cell.yaml"/> <!-- <- -->\n', _main("<Retreat/>\n")),
            "cell.yaml": "name: ram\n",
        },
        ["'cell.yaml' is not a tree file: {dir}/cell.yaml:1: invalid XML"],
        id="include-not-xml",
    ),
    pytest.param(
        {
            "t.xml": _root('<include path="o.xml"/> <!-- <- -->\n', _main("<Retreat/>\n")),
            "o.xml": '<tree ID="o"/>\n',
        },
        ["'o.xml' is not a tree file: {dir}/o.xml:1: the top element must be <root>, got <tree>"],
        id="include-not-a-tree-file",
    ),
    pytest.param(
        {"t.xml": _root("<include/> <!-- <- -->\n", _main("<Retreat/>\n"))},
        ["<include> takes a path (an XML tree file, relative to this one) only"],
        id="include-without-path",
    ),
    pytest.param(
        {"t.xml": _root('<include file="o.xml"/> <!-- <- -->\n', _main("<Retreat/>\n"))},
        ["unknown attribute 'file' on <include>; valid: path"],
        id="include-with-file",
    ),
    pytest.param(
        {
            "t.xml": _root(
                _main('<SubTree ID="place"/>\n'),
                '<BehaviorTree ID="place">\n<Inverter>\n<SubTree ID="place"/> <!-- <- -->\n'
                "</Inverter>\n</BehaviorTree>\n",
            )
        },
        ["SubTree: subtree 'place' uses itself (place -> place); a subtree cannot hold itself"],
        id="recursion",
    ),
    pytest.param(
        {
            "t.xml": _root(
                _main('<SubTree ID="place"/>\n'),
                '<BehaviorTree ID="place">\n<SubTree ID="t"/> <!-- <- -->\n</BehaviorTree>\n',
            )
        },
        ["subtree 't' uses itself (t -> place -> t)"],
        id="recursion-through-the-main-tree",
    ),
    pytest.param(
        {
            "t.xml": _root('<include path="o.xml"/>\n', _main('<SubTree ID="grip"/>\n')),
            "o.xml": '<root>\n<BehaviorTree ID="grip">\n<SubTree ID="t"/> <!-- <- -->\n'
            "</BehaviorTree>\n</root>\n",
        },
        ["subtree 't' uses itself (t -> grip -> t)"],
        id="recursion-through-an-include",
    ),
    pytest.param(
        {
            "t.xml": _root(
                _main("<Retreat/>\n"), PLACE_XML, PLACE_XML.replace('">', '"> <!-- <- -->', 1)
            )
        },
        ["subtree 'place' is defined twice, here and at {dir}/t.xml:5; rename one"],
        id="defined-twice",
    ),
    pytest.param(
        {
            "t.xml": _root(_main("<Retreat/>\n"), '<include path="o.xml"/>\n'),
            "o.xml": '<root>\n<BehaviorTree ID="t"> <!-- <- -->\n<Retreat/></BehaviorTree>\n'
            "</root>\n",
        },
        ["subtree 't' is defined twice"],
        id="defined-twice-through-an-include",
    ),
    pytest.param(
        {
            "t.xml": _root(
                _main("<Retreat/>\n"),
                '<BehaviorTree ID="p"\n  slot="1"> <!-- <- -->\n<Retreat/></BehaviorTree>\n',
            )
        },
        ["unknown attribute 'slot' on <BehaviorTree>; valid: ID"],
        id="behavior-tree-with-ports",
    ),
    pytest.param(
        {
            "t.xml": _root(
                _main("<Retreat/>\n"),
                '<BehaviorTree ID="spare">\n<MoveTo/> <!-- <- -->\n</BehaviorTree>\n',
            )
        },
        ["unknown node type 'MoveTo'"],
        id="unused-tree-is-checked",
    ),
]


@pytest.mark.parametrize(("files", "fragments"), XML_ERRORS)
def test_xml_subtree_error(tmp_path, files, fragments):
    _expect(tmp_path, files, "t.xml", fragments)


@pytest.mark.parametrize("fmt", ["yaml", "xml"])
@settings(
    max_examples=100,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(edits=st.lists(_EDIT, min_size=1, max_size=4))
def test_a_mutated_subtree_file_loads_or_fails_with_a_located_config_error(tmp_path, fmt, edits):
    lines = NESTED[fmt].encode("utf-8").splitlines(keepends=True)
    for edit in edits:
        lines = _mutate(lines, edit)
    data = b"".join(lines)
    path = tmp_path / f"t.{fmt}"
    path.write_bytes(data)
    py_trees.blackboard.Blackboard.clear()
    try:
        root = load_tree(path)
    except ConfigError as exc:
        match = re.match(rf"{re.escape(str(path))}:(\d+): \S", str(exc))
        assert match, str(exc)
        assert 1 <= int(match.group(1)) <= data.count(b"\n") + 1, str(exc)
    else:
        assert isinstance(root, py_trees.behaviour.Behaviour)
