"""The controls, decorators and leaves a tree file may use besides the skill's nodes.

Their names and arguments are BehaviorTree.CPP v4's built-ins (``bt_factory.cpp``), so a tree
written for BT.CPP or in Groot2 reads as it was written, each built as the py_trees node that
behaves alike. ``Selector``, ``Retry`` (``num_failures``) and a composite's ``memory`` are
py_trees' own names, kept. Every time is robot time (the clock of the arm the tree drives):
a simulation runs many times faster than the wall clock, and a real arm's controller stops
while the host does not. A BT.CPP built-in without a py_trees counterpart is refused by name,
with what to write instead (:data:`REFUSED`).
"""

from __future__ import annotations

import typing
from collections.abc import Callable

import py_trees
from py_trees.common import Status

from skills.errors import SkillsError

MANY, ONE, NONE = "many", "one", "none"  # children a node takes
# [s] a wait is over this close to its end: robot time adds up 1 ms ticks in floating point
TIME_EPS = 1e-6


class Arg(typing.NamedTuple):
    """An argument of a control or decorator: whole number or true/false, written as text."""

    type: type  # int or bool
    default: int | bool | None  # None: required
    description: str
    low: int = 0  # a whole number's least value, other than -1 where ``endless`` allows it
    endless: bool = False  # -1 is allowed (for ever, as BT.CPP writes it)


class Builtin(typing.NamedTuple):
    """One built-in node: its BT.CPP model tag, children, arguments and py_trees builder
    (``build(name, children, **args)``)."""

    model: str  # Control, Decorator, Action or Condition (Groot2's palette)
    children: str  # MANY, ONE or NONE
    args: dict[str, Arg]
    build: Callable[..., py_trees.behaviour.Behaviour]
    description: str
    # (arguments, number of children) -> why py_trees cannot do what they ask ("" if it can)
    refuse: Callable[[dict, int], str] = lambda args, count: ""


class _RobotClock:
    """What a built-in that counts robot time shares: the robot from ``tree.setup(robot=...)``
    and its clock."""

    robot = None

    def setup(self, **kwargs) -> None:
        self.robot = kwargs.get("robot")

    def now(self) -> float:
        if self.robot is None:
            raise SkillsError(
                f"{self.name}: counts robot time, but tree.setup() was not given 'robot'"
            )
        return self.robot.state().time


class RobotTimeout(_RobotClock, py_trees.decorators.Timeout):
    """BT.CPP's ``Timeout``: fail, and halt the child, once it has run ``msec`` of robot time
    (the halted node leaves the arm holding where it is, :meth:`SkillNode.terminate`)."""

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour, msec: int):
        super().__init__(name=name, child=child, duration=msec / 1000.0)

    def initialise(self) -> None:
        self.finish_time = self.now() + self.duration
        self.feedback_message = ""

    def update(self) -> Status:
        if self.decorated.status is Status.RUNNING and self.now() > self.finish_time:
            self.feedback_message = (
                f"timed out: '{self.decorated.name.rpartition('.')[2]}' still running after "
                f"{self.duration:g} s of robot time; halted, the arm holding"
            )
            self.decorated.stop(Status.INVALID)
            return Status.FAILURE
        return self.decorated.status


class RobotDelay(_RobotClock, py_trees.decorators.Decorator):
    """BT.CPP's ``Delay``: wait ``delay_msec`` of robot time, then tick the child."""

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour, delay_msec: int):
        super().__init__(name=name, child=child)
        self.delay = delay_msec / 1000.0
        self._until = 0.0

    def initialise(self) -> None:
        self._until = self.now() + self.delay

    def tick(self):
        if self.status is not Status.RUNNING:
            self.initialise()
        if self.now() < self._until - TIME_EPS:
            self.feedback_message = f"waiting {self._until - self.now():.3f} s of robot time"
            self.status = Status.RUNNING
            yield self
            return
        yield from super().tick()

    def update(self) -> Status:
        return self.decorated.status


class RobotSleep(_RobotClock, py_trees.behaviour.Behaviour):
    """BT.CPP's ``Sleep``: RUNNING for ``msec`` of robot time, then SUCCESS (the arm does what
    it was last told: a node that ended left it holding)."""

    def __init__(self, name: str, msec: int):
        super().__init__(name=name)
        self.duration = msec / 1000.0
        self._until = 0.0

    def initialise(self) -> None:
        self._until = self.now() + self.duration

    def update(self) -> Status:
        left = self._until - self.now()
        if left > TIME_EPS:
            self.feedback_message = f"sleeping: {left:.3f} s of robot time left"
            return Status.RUNNING
        self.feedback_message = f"slept {self.duration:g} s"
        return Status.SUCCESS


def _sequence(memory: bool):
    return lambda name, children, memory=memory: py_trees.composites.Sequence(
        name=name, memory=memory, children=children
    )


def _selector(memory: bool):
    return lambda name, children, memory=memory: py_trees.composites.Selector(
        name=name, memory=memory, children=children
    )


def _parallel(name, children, success_count: int, failure_count: int):
    policy = (
        py_trees.common.ParallelPolicy.SuccessOnOne()
        if success_count == 1 and len(children) > 1
        else py_trees.common.ParallelPolicy.SuccessOnAll(synchronise=True)
    )
    return py_trees.composites.Parallel(name=name, policy=policy, children=children)


def _refuse_parallel(args: dict, count: int) -> str:
    if args["failure_count"] != 1:
        return "failure_count must be 1: py_trees' Parallel fails as soon as one child fails"
    if args["success_count"] not in (-1, 1, count):
        return (
            f"success_count must be -1 or {count} (all the children) or 1: py_trees' Parallel "
            "succeeds when all or one of them have"
        )
    return ""


def _decorator(cls, **renamed):
    """A builder of py_trees decorator ``cls``, its arguments renamed (BT.CPP's -> py_trees')."""

    def build(name, children, **args):
        return cls(name=name, child=children[0], **{renamed.get(k, k): v for k, v in args.items()})

    return build


_MEMORY = Arg(
    bool,
    True,
    "true: a running child is ticked again from where it was (BT.CPP's Sequence, Fallback); "
    "false: every tick starts from the first child (the Reactive ones)",
)
_ATTEMPTS = "tries of a failing child, the first included (a whole number > 0)"

BUILTINS: dict[str, Builtin] = {
    "Sequence": Builtin(
        "Control",
        MANY,
        {"memory": _MEMORY},
        _sequence(True),
        "tick the children in turn while they succeed",
    ),
    "ReactiveSequence": Builtin(
        "Control",
        MANY,
        {},
        _sequence(False),
        "every tick, tick the children from the first while they succeed (a condition before "
        "a running action is checked again at each tick)",
    ),
    "Fallback": Builtin(
        "Control",
        MANY,
        {"memory": _MEMORY},
        _selector(True),
        "tick the children in turn until one succeeds",
    ),
    "Selector": Builtin(
        "Control",
        MANY,
        {"memory": _MEMORY},
        _selector(True),
        "py_trees' name of Fallback",
    ),
    "ReactiveFallback": Builtin(
        "Control",
        MANY,
        {},
        _selector(False),
        "every tick, tick the children from the first until one succeeds",
    ),
    "Parallel": Builtin(
        "Control",
        MANY,
        {
            "success_count": Arg(
                int,
                -1,
                "children that must succeed: -1 (all) or their number, or 1",
                low=1,
                endless=True,
            ),
            "failure_count": Arg(int, 1, "children whose failure fails it: 1", low=1),
        },
        _parallel,
        "tick every child each tick; fail as soon as one fails",
        _refuse_parallel,
    ),
    "Inverter": Builtin(
        "Decorator", ONE, {}, _decorator(py_trees.decorators.Inverter), "success <-> failure"
    ),
    "ForceSuccess": Builtin(
        "Decorator",
        ONE,
        {},
        _decorator(py_trees.decorators.FailureIsSuccess),
        "a child that ends, ends in success",
    ),
    "ForceFailure": Builtin(
        "Decorator",
        ONE,
        {},
        _decorator(py_trees.decorators.SuccessIsFailure),
        "a child that ends, ends in failure",
    ),
    "RetryUntilSuccessful": Builtin(
        "Decorator",
        ONE,
        {"num_attempts": Arg(int, None, _ATTEMPTS, low=1)},
        _decorator(py_trees.decorators.Retry, num_attempts="num_failures"),
        "tick a failing child again, up to num_attempts tries",
    ),
    "Retry": Builtin(
        "Decorator",
        ONE,
        {"num_failures": Arg(int, None, _ATTEMPTS, low=1)},
        _decorator(py_trees.decorators.Retry),
        "py_trees' name of RetryUntilSuccessful",
    ),
    "Repeat": Builtin(
        "Decorator",
        ONE,
        {
            "num_cycles": Arg(
                int, None, "successes before it succeeds (-1: for ever)", low=1, endless=True
            )
        },
        _decorator(py_trees.decorators.Repeat, num_cycles="num_success"),
        "tick a succeeding child again, num_cycles times; fail when it fails",
    ),
    "KeepRunningUntilFailure": Builtin(
        "Decorator",
        ONE,
        {},
        _decorator(py_trees.decorators.SuccessIsRunning),
        "tick the child again after each success; fail when it fails",
    ),
    "Timeout": Builtin(
        "Decorator",
        ONE,
        {"msec": Arg(int, None, "robot time the child may run [ms]", low=1)},
        _decorator(RobotTimeout),
        "fail, halting the child, once it has run msec of robot time",
    ),
    "Delay": Builtin(
        "Decorator",
        ONE,
        {"delay_msec": Arg(int, None, "robot time to wait first [ms]")},
        _decorator(RobotDelay),
        "wait delay_msec of robot time, then tick the child",
    ),
    "RunOnce": Builtin(
        "Decorator",
        ONE,
        {"then_skip": Arg(bool, True, "false: answer later ticks with the first result")},
        lambda name, children, then_skip: py_trees.decorators.OneShot(
            name=name, child=children[0], policy=py_trees.common.OneShotPolicy.ON_COMPLETION
        ),
        "tick the child until it ends once; then answer with that result",
        lambda args, count: (
            'py_trees has no SKIPPED status: write then_skip="false" (later '
            "ticks then answer with the first result)"
            if args["then_skip"]
            else ""
        ),
    ),
    "AlwaysSuccess": Builtin(
        "Action", NONE, {}, lambda name, children: py_trees.behaviours.Success(name), "succeed"
    ),
    "AlwaysFailure": Builtin(
        "Action", NONE, {}, lambda name, children: py_trees.behaviours.Failure(name), "fail"
    ),
    "Sleep": Builtin(
        "Action",
        NONE,
        {"msec": Arg(int, None, "robot time to wait [ms]")},
        lambda name, children, msec: RobotSleep(name, msec),
        "RUNNING for msec of robot time, then succeed",
    ),
}

_SCRIPT = (
    "BT.CPP's scripting language is not interpreted here; a node's ports take literals and "
    "{keys}, and a node that reads a key (IsInserted, PocketWasEmpty) makes the decision"
)
# BT.CPP v4 built-ins with no py_trees counterpart, and why (what to write instead).
REFUSED = {
    "SequenceWithMemory": "it resumes at a failed child when ticked again, and py_trees' "
    "sequences start over after a failure; use Sequence",
    "SequenceStar": "BT.CPP's old name of SequenceWithMemory, which resumes at a failed child; "
    "use Sequence",
    "AsyncSequence": "it yields between children on BT.CPP's threads; use Sequence (every node "
    "here returns at once each tick)",
    "AsyncFallback": "it yields between children on BT.CPP's threads; use Fallback",
    "ParallelAll": "py_trees' Parallel fails as soon as one child fails; use Parallel",
    "IfThenElse": "py_trees has no such control; write Fallback of (Sequence of the condition "
    "and the 'then' node) and the 'else' node",
    "WhileDoElse": "py_trees has no such control; write ReactiveFallback of (ReactiveSequence "
    "of the condition and the 'do' node) and the 'else' node",
    "TryCatch": "py_trees has no such control; write Fallback of the 'try' Sequence and the "
    "'catch' node",
    "ManualSelector": "it waits for a person at a terminal; not for a cell",
    "Script": _SCRIPT,
    "ScriptCondition": _SCRIPT,
    "Precondition": _SCRIPT,
    "SetBlackboard": "a key is written by the node that knows its value (an output port)",
    "UnsetBlackboard": "a key is written by the node that knows its value (an output port)",
    **{
        f"Switch{n}": "py_trees has no switch on a key's value; write a Fallback of Sequences, "
        "each starting with the condition node"
        for n in range(2, 7)
    },
    **{
        f"Loop{t}": "py_trees has no loop over a queue of values; a Repeat of a subtree that "
        "reads its next value (as UseSlot does an assembly's slots)"
        for t in ("Int", "Bool", "Double", "String")
    },
    "WasEntryUpdated": "py_trees has no record of when a key was written",
    "SkipUnlessUpdated": "py_trees has no record of when a key was written, nor a SKIPPED status",
    "WaitValueUpdate": "py_trees has no record of when a key was written",
    "SubTreePlus": 'BT.CPP v3\'s name; write SubTree (with _autoremap="true" for its autoremap)',
}

# BT.CPP's pre- and post-conditions: scripts on any node (tree_node.h), not interpreted here.
SCRIPT_ATTRIBUTES = (
    "_failureIf",
    "_successIf",
    "_skipIf",
    "_while",
    "_onHalted",
    "_onFailure",
    "_onSuccess",
    "_post",
)
