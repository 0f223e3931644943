"""BehaviorTree.CPP v4's built-in controls, decorators and leaves, and its explicit node forms,
in both tree formats: each builds the py_trees node that behaves alike, counts robot time, or
is refused by name with the reason; a BT.CPP-style tree seats the part in simulation."""

from __future__ import annotations

import types

import py_trees
import pytest
from py_trees.common import Status

from skills.errors import ConfigError
from skills.trees import load_tree, structure
from skills.trees.controls import BUILTINS, REFUSED, SCRIPT_ATTRIBUTES
from tests.conftest import ROOT


@pytest.fixture(autouse=True)
def clear_blackboard():
    py_trees.blackboard.Blackboard.clear()
    yield
    py_trees.blackboard.Blackboard.clear()


def _xml(body: str, tmp_path, name: str = "tree.xml"):
    path = tmp_path / name
    path.write_text(
        '<?xml version="1.0"?>\n<root BTCPP_format="4" main_tree_to_execute="t">\n'
        f'<BehaviorTree ID="t">\n{body}</BehaviorTree>\n</root>\n'
    )
    return path


def _yaml(body: str, tmp_path, name: str = "tree.yaml"):
    path = tmp_path / name
    path.write_text(f"tree:\n{body}")
    return path


def _error(path) -> str:
    with pytest.raises(ConfigError) as info:
        load_tree(path)
    return str(info.value)


class Clock:
    """A robot that only has a clock (robot time, advanced by the test) and can hold."""

    def __init__(self):
        self.time, self.holds = 0.0, 0

    def state(self):
        return types.SimpleNamespace(time=self.time)

    def hold(self):
        self.holds += 1


def _tree(root, clock):
    tree = py_trees.trees.BehaviourTree(root)
    tree.setup(robot=clock)
    return tree


# (XML, YAML, the py_trees class built, what it holds)
BUILT = [
    pytest.param(
        "<ReactiveSequence><AlwaysSuccess/><AlwaysFailure/></ReactiveSequence>",
        "  type: ReactiveSequence\n  children:\n    - {type: AlwaysSuccess}\n"
        "    - {type: AlwaysFailure}\n",
        py_trees.composites.Sequence,
        {"memory": False},
        id="ReactiveSequence",
    ),
    pytest.param(
        "<Sequence><AlwaysSuccess/></Sequence>",
        "  type: Sequence\n  children:\n    - {type: AlwaysSuccess}\n",
        py_trees.composites.Sequence,
        {"memory": True},
        id="Sequence",
    ),
    pytest.param(
        "<ReactiveFallback><AlwaysFailure/><AlwaysSuccess/></ReactiveFallback>",
        "  type: ReactiveFallback\n  children:\n    - {type: AlwaysFailure}\n"
        "    - {type: AlwaysSuccess}\n",
        py_trees.composites.Selector,
        {"memory": False},
        id="ReactiveFallback",
    ),
    pytest.param(
        "<Fallback><AlwaysFailure/></Fallback>",
        "  type: Fallback\n  children:\n    - {type: AlwaysFailure}\n",
        py_trees.composites.Selector,
        {"memory": True},
        id="Fallback",
    ),
    pytest.param(
        '<RetryUntilSuccessful num_attempts="3"><AlwaysFailure/></RetryUntilSuccessful>',
        "  type: RetryUntilSuccessful\n  num_attempts: 3\n  child: {type: AlwaysFailure}\n",
        py_trees.decorators.Retry,
        {"num_failures": 3},
        id="RetryUntilSuccessful",
    ),
    pytest.param(
        '<Repeat num_cycles="-1"><AlwaysSuccess/></Repeat>',
        "  type: Repeat\n  num_cycles: -1\n  child: {type: AlwaysSuccess}\n",
        py_trees.decorators.Repeat,
        {"num_success": -1},
        id="Repeat",
    ),
    pytest.param(
        "<ForceSuccess><AlwaysFailure/></ForceSuccess>",
        "  type: ForceSuccess\n  child: {type: AlwaysFailure}\n",
        py_trees.decorators.FailureIsSuccess,
        {},
        id="ForceSuccess",
    ),
    pytest.param(
        "<ForceFailure><AlwaysSuccess/></ForceFailure>",
        "  type: ForceFailure\n  child: {type: AlwaysSuccess}\n",
        py_trees.decorators.SuccessIsFailure,
        {},
        id="ForceFailure",
    ),
    pytest.param(
        "<Inverter><AlwaysSuccess/></Inverter>",
        "  type: Inverter\n  child: {type: AlwaysSuccess}\n",
        py_trees.decorators.Inverter,
        {},
        id="Inverter",
    ),
    pytest.param(
        "<KeepRunningUntilFailure><AlwaysSuccess/></KeepRunningUntilFailure>",
        "  type: KeepRunningUntilFailure\n  child: {type: AlwaysSuccess}\n",
        py_trees.decorators.SuccessIsRunning,
        {},
        id="KeepRunningUntilFailure",
    ),
    pytest.param(
        '<Timeout msec="250"><AlwaysSuccess/></Timeout>',
        "  type: Timeout\n  msec: 250\n  child: {type: AlwaysSuccess}\n",
        py_trees.decorators.Timeout,
        {"duration": 0.25},
        id="Timeout",
    ),
    pytest.param(
        '<Delay delay_msec="100"><AlwaysSuccess/></Delay>',
        "  type: Delay\n  delay_msec: 100\n  child: {type: AlwaysSuccess}\n",
        py_trees.decorators.Decorator,
        {"delay": 0.1},
        id="Delay",
    ),
    pytest.param(
        '<RunOnce then_skip="false"><AlwaysSuccess/></RunOnce>',
        "  type: RunOnce\n  then_skip: false\n  child: {type: AlwaysSuccess}\n",
        py_trees.decorators.OneShot,
        {},
        id="RunOnce",
    ),
    pytest.param(
        '<Parallel success_count="1"><AlwaysSuccess/><Sleep msec="10"/></Parallel>',
        "  type: Parallel\n  success_count: 1\n  children:\n    - {type: AlwaysSuccess}\n"
        "    - {type: Sleep, msec: 10}\n",
        py_trees.composites.Parallel,
        {},
        id="Parallel",
    ),
    pytest.param(
        '<Sleep msec="1500"/>',
        "  type: Sleep\n  msec: 1500\n",
        py_trees.behaviour.Behaviour,
        {"duration": 1.5},
        id="Sleep",
    ),
]


@pytest.mark.parametrize(("xml", "yaml", "cls", "held"), BUILT)
def test_a_builtin_builds_its_py_trees_node_alike_from_both_formats(tmp_path, xml, yaml, cls, held):
    root = load_tree(_xml(xml + "\n", tmp_path))
    assert isinstance(root, cls)
    for attribute, value in held.items():
        assert getattr(root, attribute) == pytest.approx(value)
    from_xml = structure(root)
    py_trees.blackboard.Blackboard.clear()
    assert structure(load_tree(_yaml(yaml, tmp_path))) == from_xml


def test_every_builtin_has_a_build_case():
    cased = {p.id for p in BUILT} | {"AlwaysSuccess", "AlwaysFailure", "Selector", "Retry"}
    assert cased == set(BUILTINS)


def _tick_until_done(tree, clock, step=0.02, limit=100):
    for _ in range(limit):
        tree.tick()
        if tree.root.status is not Status.RUNNING:
            return
        clock.time += step
    raise AssertionError("still running")


def test_reactive_sequence_checks_its_condition_at_every_tick():
    flag = {"ok": True}

    class Flag(py_trees.behaviour.Behaviour):
        def update(self):
            return Status.SUCCESS if flag["ok"] else Status.FAILURE

    runner = py_trees.behaviours.Running("act")
    root = BUILTINS["ReactiveSequence"].build("r", [Flag("cond"), runner])
    tree = _tree(root, Clock())
    tree.tick()
    assert runner.status is Status.RUNNING
    flag["ok"] = False
    tree.tick()  # the condition is ticked again, fails, and the running action is halted
    assert root.status is Status.FAILURE and runner.status is Status.INVALID


def test_timeout_halts_its_child_after_msec_of_robot_time():
    clock = Clock()
    child = py_trees.behaviours.Running("press")
    root = BUILTINS["Timeout"].build("t", [child], msec=300)
    tree = _tree(root, clock)
    tree.tick()
    clock.time = 0.30  # not yet over: at 300 ms it may still finish
    tree.tick()
    assert root.status is Status.RUNNING
    clock.time = 0.301
    tree.tick()
    assert root.status is Status.FAILURE and child.status is Status.INVALID
    assert "0.3 s of robot time" in root.feedback_message


def test_timeout_counts_robot_time_not_the_wall_clock():
    clock = Clock()
    child = py_trees.behaviours.Running("press")
    tree = _tree(BUILTINS["Timeout"].build("t", [child], msec=1), clock)
    for _ in range(50):  # any wall time passes, robot time stands still
        tree.tick()
    assert tree.root.status is Status.RUNNING


def test_delay_ticks_its_child_only_after_delay_msec():
    clock = Clock()
    child = py_trees.behaviours.Success("go")
    tree = _tree(BUILTINS["Delay"].build("d", [child], delay_msec=100), clock)
    tree.tick()
    assert tree.root.status is Status.RUNNING and child.status is Status.INVALID
    clock.time = 0.1
    tree.tick()
    assert tree.root.status is Status.SUCCESS and child.status is Status.SUCCESS


def test_sleep_runs_for_msec_of_robot_time():
    clock = Clock()
    tree = _tree(BUILTINS["Sleep"].build("s", [], msec=200), clock)
    _tick_until_done(tree, clock, step=0.05)
    assert tree.root.status is Status.SUCCESS
    assert clock.time == pytest.approx(0.2)


def test_a_robot_time_node_without_a_robot_says_so():
    root = BUILTINS["Sleep"].build("s", [], msec=200)
    root.setup()
    with pytest.raises(Exception, match="counts robot time.*'robot'"):
        root.tick_once()


def test_retry_until_successful_tries_num_attempts_times(tmp_path):
    attempts = []

    class Fails(py_trees.behaviour.Behaviour):
        def update(self):
            attempts.append(1)
            return Status.FAILURE

    root = BUILTINS["RetryUntilSuccessful"].build("r", [Fails("f")], num_attempts=3)
    clock = Clock()
    _tick_until_done(_tree(root, clock), clock)
    assert root.status is Status.FAILURE and len(attempts) == 3


@pytest.mark.parametrize("kind", sorted(REFUSED))
def test_a_bt_cpp_builtin_without_a_counterpart_is_refused_by_name(tmp_path, kind):
    message = _error(_xml(f"<{kind}><AlwaysSuccess/></{kind}>\n", tmp_path))
    assert f"tree.xml:4: BT.CPP's '{kind}' is not offered: " in message
    assert REFUSED[kind] in message


@pytest.mark.parametrize("attribute", SCRIPT_ATTRIBUTES)
def test_a_script_condition_is_refused(tmp_path, attribute):
    message = _error(_xml(f'<Retreat\n {attribute}="x &gt; 1"/>\n', tmp_path))
    assert f"tree.xml:5: Retreat: BT.CPP's '{attribute}' is not offered" in message
    assert "scripting language" in message


@pytest.mark.parametrize(
    ("body", "line", "fragment"),
    [
        pytest.param(
            "<RunOnce><AlwaysSuccess/></RunOnce>",
            4,
            'no SKIPPED status: write then_skip="false"',
            id="run-once-skips",
        ),
        pytest.param(
            '<RetryUntilSuccessful num_attempts="-1"><AlwaysSuccess/></RetryUntilSuccessful>',
            4,
            "num_attempts must be a whole number >= 1, got '-1'",
            id="endless-retry",
        ),
        pytest.param(
            '<Parallel failure_count="2"><AlwaysSuccess/><AlwaysSuccess name="b"/></Parallel>',
            4,
            "failure_count must be 1: py_trees' Parallel fails as soon as one child fails",
            id="parallel-failures",
        ),
        pytest.param('<Timeout msec="0"><AlwaysSuccess/></Timeout>', 4, "msec must be", id="t0"),
        pytest.param("<Timeout><AlwaysSuccess/></Timeout>", 4, "needs 'msec'", id="no-msec"),
        pytest.param('<Sleep msec="1"><AlwaysSuccess/></Sleep>', 4, "has no children", id="sl"),
        pytest.param('<Delay delay_msec="x"><AlwaysSuccess/></Delay>', 4, "got 'x'", id="dx"),
        pytest.param(
            '<Action ID="IsInserted"/>',
            4,
            'IsInserted is a Condition; write <Condition ID="IsInserted">',
            id="wrong-model-tag",
        ),
        pytest.param(
            '<Control ID="Inverter"><AlwaysSuccess/></Control>',
            4,
            "Inverter is a Decorator",
            id="wrong-control",
        ),
        pytest.param('<Action name="x"/>', 4, "<Action> needs an ID", id="no-id"),
        pytest.param(
            '<Parallel>\n<Sequence><IsInserted/><Retreat/></Sequence>\n<Retreat name="b"/>'
            "</Parallel>",
            6,
            "both command the arm (Retreat and Retreat)",
            id="parallel-two-motions",
        ),
        pytest.param(
            '<Action ID="MoveTo"/>', 4, "unknown node type 'MoveTo'", id="unknown-explicit"
        ),
    ],
)
def test_a_bad_builtin_or_explicit_form_is_refused_at_its_line(tmp_path, body, line, fragment):
    message = _error(_xml(body + "\n", tmp_path))
    assert message.startswith(f"{tmp_path / 'tree.xml'}:{line}: "), message
    assert fragment in message, message


def test_a_parallel_may_check_beside_one_motion(tmp_path):
    root = load_tree(
        _xml("<Parallel><Retreat/><Inverter><IsInserted/></Inverter></Parallel>\n", tmp_path)
    )
    assert isinstance(root, py_trees.composites.Parallel)


def test_explicit_forms_build_the_same_tree(tmp_path):
    explicit = (
        '<Control ID="Sequence" name="s">\n'
        '  <Action ID="MoveToPose" name="go" pose="global_view"/>\n'
        '  <Decorator ID="Inverter">\n'
        '    <Condition ID="IsInserted" inserted="{inserted}"/>\n'
        "  </Decorator>\n"
        "</Control>\n"
    )
    plain = (
        '<Sequence name="s">\n  <MoveToPose name="go" pose="global_view"/>\n'
        '  <Inverter><IsInserted inserted="{inserted}"/></Inverter>\n</Sequence>\n'
    )
    first = structure(load_tree(_xml(explicit, tmp_path, "a.xml")))
    py_trees.blackboard.Blackboard.clear()
    assert structure(load_tree(_xml(plain, tmp_path, "b.xml"))) == first


BT_CPP_TREE = """<?xml version="1.0" encoding="UTF-8"?>
<root BTCPP_format="4" main_tree_to_execute="Main">
  <BehaviorTree ID="Main">
    <Sequence>
      <Action ID="MoveToPose" pose="global_view"/>
      <PBVSRoughLocate correction="{board_correction}"/>
      <Timeout msec="60000">
        <SubTree ID="Insert" correction="{board_correction}" inserted="{inserted}"
                 depth="{depth}"/>
      </Timeout>
      <Condition ID="IsInserted" inserted="{inserted}" depth="{depth}"/>
    </Sequence>
  </BehaviorTree>
  <BehaviorTree ID="Insert">
    <Sequence>
      <MoveViaRecordedTransform correction="{correction}"/>
      <RetryUntilSuccessful num_attempts="2">
        <ReactiveSequence>
          <AlwaysSuccess/>
          <ResidualRLFineInsert correction="{correction}" inserted="{inserted}"
                                depth="{depth}"/>
        </ReactiveSequence>
      </RetryUntilSuccessful>
    </Sequence>
  </BehaviorTree>
</root>
"""


@pytest.mark.sim
def test_a_bt_cpp_tree_with_retry_and_a_subtree_seats_the_part(tmp_path):
    from skills.apps.insertion import run_insertion
    from skills.cell import load_cell

    tree = tmp_path / "bt_cpp.xml"
    tree.write_text(BT_CPP_TREE)
    cell = load_cell(ROOT / "cells" / "ram.yaml")
    result = run_insertion(cell, tree, 3, tmp_path / "runs")
    assert result.success, result.message
    assert result.seated_truth
