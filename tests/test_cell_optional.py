"""A real cell's file leaves out what only the simulator uses; the simulator still asks for it.

A real cell here is ``cells/ram.yaml`` without ``uncertainty:``, ``taught:`` and the board's
pose, texture and randomisation, written with no ``assets`` folder (it needs none). Every entry
point of the simulator refuses it with one located line before it builds anything, so none of
these tests builds a MuJoCo model (the conftest guard would fail them if one did).
"""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import yaml

from skills.assembly import part_cells
from skills.cell import (
    CameraError,
    Cell,
    GraspError,
    ModelError,
    Randomisation,
    Taught,
    Uncertainty,
    WrenchSensing,
    load_cell,
    nominal_board,
    require_simulation,
    taught_view,
)
from skills.config import describe_schema
from skills.errors import ConfigError
from tests.test_cell import (
    CELLS,
    RAM,
    RAM_TEXT,
    add_line,
    drop_key,
    expect_error,
    line_of,
    set_value,
    write_cell,
)

SIM_ONLY = ("uncertainty", "taught", "board.pose", "board.texture", "board.randomisation")
POSE_MESSAGE = (
    "board.pose is required in simulation (where the simulated board lies, base frame); a real "
    "cell gets it from the taught seat"
)
# a real cell's file lacks both: the one line names them both
BOTH_MESSAGE = (
    POSE_MESSAGE + "; board.texture is too (the PNG image the simulated camera sees on the board)"
)
TEXTURE_MESSAGE = (
    "board.texture is required in simulation (the PNG image the simulated camera sees on the "
    "board); a real camera sees the board itself"
)


def without(*keys: str, text: str = RAM_TEXT) -> str:
    """``text`` with the block keys ``keys`` deleted."""
    for key in keys:
        text, _ = drop_key(key, text)
    return text


REAL_TEXT = without(*SIM_ONLY)


def set_block(dotted: str, value: str, text: str = RAM_TEXT) -> tuple[str, int]:
    """Replace block key ``dotted`` and everything under it by ``dotted: value``; return the
    text and the key's line."""
    line = line_of(text, dotted)
    lines = without(dotted, text=text).splitlines(keepends=True)
    indent = " " * (2 * dotted.count("."))
    lines.insert(line - 1, f"{indent}{dotted.rpartition('.')[2]}: {value}\n")
    return "".join(lines), line


def add_to_end(dotted: str, line: str, text: str = RAM_TEXT) -> tuple[str, int]:
    """Append ``line`` as the last key of block ``dotted``; return the text and its line."""
    lines = text.splitlines(keepends=True)
    start = line_of(text, dotted)
    indent = " " * (2 * dotted.count(".") + 2)
    end = start
    while end < len(lines) and (not lines[end].strip() or lines[end].startswith(indent)):
        end += 1
    while not lines[end - 1].strip():  # before the blank lines that close the block
        end -= 1
    lines.insert(end, indent + line + "\n")
    return "".join(lines), end + 1


def write_real(tmp_path: Path, text: str = REAL_TEXT) -> Path:
    """Write a cell file into ``tmp_path`` alone: no assets folder beside it."""
    path = tmp_path / "real.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def located(exc: pytest.ExceptionInfo, path: Path, line: int, message: str) -> None:
    assert str(exc.value) == f"{path}:{line}: {message}"


def resolve(cell: Cell, dotted: str):
    return functools.reduce(getattr, dotted.split("."), cell)


@pytest.fixture(scope="module")
def shipped() -> Cell:
    return load_cell(RAM)


@pytest.fixture
def real(tmp_path: Path) -> tuple[Cell, Path]:
    path = write_real(tmp_path)
    return load_cell(path), path


# --------------------------------------------------------------------------- the defaults


def test_a_real_cell_file_loads_without_the_simulators_keys(real, shipped) -> None:
    cell, path = real
    assert cell.board.pose is None and cell.board.texture is None
    assert cell.taught == Taught(global_view=None, detailed_view=None, approach_height=0.005)
    # everything else is the shipped cell's, field by field
    expected = dataclasses.replace(
        shipped,
        board=dataclasses.replace(shipped.board, pose=None, texture=None),
        taught=Taught(),
        path=str(path),
    )
    assert cell == expected


DEFAULTED = [
    path
    for path, kind, _unit, _doc in describe_schema(Cell)
    if kind != "mapping"
    and path.startswith(("uncertainty.", "board.randomisation.", "taught.approach_height"))
]


@pytest.mark.parametrize("key", DEFAULTED)
def test_each_default_is_the_shipped_value(real, shipped, key: str) -> None:
    assert resolve(real[0], key) == resolve(shipped, key)


def test_the_defaults_cover_every_simulation_value() -> None:
    assert len(DEFAULTED) == 4 + 4 + 6 + 1 + 2 + 1  # model, wrench, camera, grasp, board, taught


@pytest.mark.parametrize("section", ["model", "wrench", "camera"])
def test_the_robot_and_camera_defaults_are_both_shipped_cells(section: str) -> None:
    """The FR3's and the D435i's figures: the same for every part."""
    default = getattr(Uncertainty(), section)
    for path in part_cells(CELLS):
        assert getattr(load_cell(path).uncertainty, section) == default, path.stem


def test_the_default_grasp_error_is_the_rams() -> None:
    ram, ssd = load_cell(RAM), load_cell(CELLS / "ssd.yaml")
    assert GraspError() == ram.uncertainty.grasp
    assert GraspError() != ssd.uncertainty.grasp  # the SSD's tray has less end play


@pytest.mark.parametrize("path", part_cells(CELLS), ids=lambda p: p.stem)
def test_the_shipped_cells_use_no_default_but_faults(path: Path) -> None:
    """They keep their sections explicit: a changed default changes no shipped cell."""

    def leaves(node: yaml.Node, prefix: str = "") -> set[str]:
        if not isinstance(node, yaml.MappingNode):
            return {prefix}
        return set().union(
            *(leaves(v, f"{prefix}.{k.value}" if prefix else k.value) for k, v in node.value)
        )

    given = leaves(yaml.compose(path.read_text(encoding="utf-8"), Loader=yaml.SafeLoader))
    schema = {p for p, kind, _u, _d in describe_schema(Cell) if kind != "mapping"}
    missing = {p for p in schema - given if not p.startswith(NOT_DEFAULTS)}
    assert missing == set()
    # of the keys with two forms, each cell gives one form whole
    notch = {"part.notch_offset", "part.notch_width", "part.notch_depth"}
    assert notch <= given or "part.notches" in given
    assert "part.tcp_to_edge" in given or "part.grip.below_top" in given


# What a shipped cell may leave out that is not a default: one of two forms of a key (the
# notch, the hold), what is derived from the part (the contact thresholds, the centre of
# mass of an outline), and a body the part does not have.
NOT_DEFAULTS = (
    "faults.",
    "contact.",
    "part.notch",  # part.notch_* or part.notches
    "part.tcp_to_edge",
    "part.grip.",
    "part.center_of_mass.",
    "part.body.",
)


def test_a_partly_given_uncertainty_keeps_the_defaults_of_the_rest(tmp_path: Path) -> None:
    text = REAL_TEXT.replace(
        "home_q:", "uncertainty:\n  model:\n    link_mass_error: 0.2\n  grasp: {}\n\nhome_q:"
    )
    cell = load_cell(write_real(tmp_path, text))
    assert cell.uncertainty.model == ModelError(link_mass_error=0.2)
    assert cell.uncertainty.model.payload_mass_error == 0.1  # the default, kept
    assert cell.uncertainty.wrench == WrenchSensing()
    assert cell.uncertainty.camera == CameraError()
    assert cell.uncertainty.grasp == GraspError()


def test_an_empty_uncertainty_section_is_all_defaults(tmp_path: Path) -> None:
    text = REAL_TEXT.replace("home_q:", "uncertainty: {}\nhome_q:")
    assert load_cell(write_real(tmp_path, text)).uncertainty == Uncertainty()


def test_a_partly_given_randomisation_keeps_the_other_range(tmp_path: Path) -> None:
    text, _ = set_value("board.randomisation", "{xy: 0.02}")
    cell = load_cell(write_cell(tmp_path, text))
    assert cell.board.randomisation == Randomisation(xy=0.02, yaw_deg=15.0)


def test_taught_views_without_the_approach_height_get_the_default(tmp_path: Path) -> None:
    text, _ = drop_key("taught.approach_height")
    assert load_cell(write_cell(tmp_path, text)).taught.approach_height == 0.005


# --------------------------------------------------------------------------- still refused

REFUSED = [
    pytest.param(
        lambda: add_line("uncertainty.model.link_mass_error", "friction: 1"),
        ["uncertainty.model.friction is not a known key; allowed under uncertainty.model: "],
        id="unknown-key-in-defaulted-section",
    ),
    pytest.param(
        lambda: add_to_end("uncertainty", "rotation: [0, 0, 0]"),
        ["uncertainty.rotation is not a known key; allowed under uncertainty: model, wrench"],
        id="unknown-uncertainty-section",
    ),
    pytest.param(
        lambda: add_line("taught.approach_height", "seated_view: {}"),
        [
            "taught.seated_view is not a known key; allowed under taught: global_view, "
            "detailed_view, approach_height"
        ],
        id="unknown-taught-key",
    ),
    pytest.param(
        lambda: add_line("board.randomisation", "poses: 3"),
        ["board.poses is not a known key; allowed under board: size, pose, slot_pose"],
        id="unknown-board-key",
    ),
    pytest.param(
        lambda: set_block("uncertainty", ""),
        ["uncertainty must be a mapping with keys model, wrench, camera, grasp; got None"],
        id="empty-uncertainty-is-not-a-section",
    ),
    pytest.param(
        lambda: set_block("taught", "[]"),
        ["taught must be a mapping with keys global_view, detailed_view, approach_height"],
        id="taught-a-list",
    ),
    pytest.param(
        lambda: set_value("board.randomisation", "{xy: -0.01}"),
        ["board.randomisation.xy must be >= 0 m, got -0.01"],
        id="partly-given-still-in-range",
    ),
    pytest.param(
        lambda: set_value("board.pose", "{xyz: [0.5, 0.0, 0.05]}"),
        ["board.pose is missing the required key 'rpy_deg'"],
        id="a-given-pose-is-whole",
    ),
    pytest.param(
        lambda: set_value("taught.approach_height", "0"),
        ["taught.approach_height must be > 0 m, got 0"],
        id="approach-height-zero",
    ),
]


@pytest.mark.parametrize(("mutate", "fragments"), REFUSED)
def test_refused(tmp_path: Path, mutate, fragments: list[str]) -> None:
    text, line = mutate()
    expect_error(write_cell(tmp_path, text), line, *fragments)


def test_a_given_texture_is_still_checked_on_a_real_cell(tmp_path: Path) -> None:
    text = REAL_TEXT.replace("  slot_pose:", "  texture: assets/motherboard.png\n  slot_pose:")
    path = write_real(tmp_path, text)  # no assets folder
    expect_error(path, line_of(text, "board.texture"), "board.texture names a missing asset")


def test_a_given_detailed_view_is_checked_without_a_board_pose(tmp_path: Path) -> None:
    view = "{xyz: [0.06, 0.03, 0.0345], rpy_deg: [180, 0, 90]}"
    text = REAL_TEXT.replace("home_q:", f"taught:\n  detailed_view: {view}\nhome_q:")
    expect_error(
        write_real(tmp_path, text),
        line_of(text, "taught.detailed_view"),
        "taught.detailed_view must hold the part's edge over the slot",
    )


def test_the_seat_is_checked_against_the_workspace_with_no_taught_views(tmp_path: Path) -> None:
    text = without("taught")
    text, line = set_value("safety.workspace.low", "[0.25, -0.35, 0.1]", text)
    expect_error(
        write_cell(tmp_path, text),
        line,
        "safety.workspace.low must leave the tool point at board.slot_pose inside the workspace",
    )


def test_without_a_board_pose_the_workspace_is_not_checked_against_poses(tmp_path: Path) -> None:
    """Taught poses are in the board frame: with no board pose there is no base-frame point to
    check (the teach tools' poses are checked when they are taught)."""
    text, _ = set_value("safety.workspace.low", "[0.25, -0.35, 0.5]", without("board.pose"))
    cell = load_cell(write_cell(tmp_path, text))
    assert cell.safety.workspace.low == (0.25, -0.35, 0.5)
    assert cell.taught.global_view is not None


# --------------------------------------------------------------------------- the simulator asks


def _sim_entry_points():
    """Every way into the simulator, each called on ``cell`` (and a scratch folder)."""
    from skills import resources
    from skills.apps import bench, demo, insertion, studies, teach, training, trial
    from skills.robot.mujoco import MujocoRobot, taught_robot
    from skills.sim.scene import build_model, build_spec

    tree = resources.tree("insert")
    rng = np.random.default_rng(0)
    return {
        "require_simulation": lambda c, d: require_simulation(c),
        "build_spec": lambda c, d: build_spec(c),
        "build_model": lambda c, d: build_model(c, faults=True),
        "MujocoRobot": lambda c, d: MujocoRobot(c, rng),
        "taught_robot": lambda c, d: taught_robot(c, 0),
        "draw_board_pose": lambda c, d: trial.draw_board_pose(c, rng),
        "start_trial": lambda c, d: trial.start_trial(None, c, rng, moved=False),
        "run_insertion": lambda c, d: insertion.run_insertion(c, tree, 0, d),
        "run_study": lambda c, d: studies.run_study("ablation", c, 1, 0, 1),
        "train": lambda c, d: training.train(c, None, 1, 1, 0, d / "checkpoint.json"),
        "teach_in_simulation": lambda c, d: teach.teach_in_simulation(c, 0, d / "teach", False),
        "demo": lambda c, d: demo.run_robot_demo(c, None),
        "bench_robot": lambda c, d: bench.check_bench_cell(c, "robot"),
        "bench_vision": lambda c, d: bench.bench_vision(c),
        "texture_path": lambda c, d: c.texture_path,
    }


SIM_ENTRY_POINTS = [
    "require_simulation",
    "build_spec",
    "build_model",
    "MujocoRobot",
    "taught_robot",
    "draw_board_pose",
    "start_trial",
    "run_insertion",
    "run_study",
    "train",
    "teach_in_simulation",
    "demo",
    "bench_robot",
    "bench_vision",
]


@pytest.mark.parametrize("entry", SIM_ENTRY_POINTS)
def test_the_simulator_asks_for_the_board_pose_at_the_board_line(real, tmp_path, entry) -> None:
    cell, path = real
    scratch = tmp_path / "out"
    scratch.mkdir()
    with pytest.raises(ConfigError) as exc:
        _sim_entry_points()[entry](cell, scratch)
    located(exc, path, line_of(REAL_TEXT, "board"), BOTH_MESSAGE)
    assert list(scratch.iterdir()) == []  # refused before anything was written


@pytest.mark.parametrize("entry", [*SIM_ENTRY_POINTS, "texture_path"])
def test_the_simulator_asks_for_the_texture_at_the_board_line(tmp_path, entry) -> None:
    text = without("board.texture")
    path = write_cell(tmp_path, text)
    with pytest.raises(ConfigError) as exc:
        _sim_entry_points()[entry](load_cell(path), tmp_path)
    located(exc, path, line_of(text, "board"), TEXTURE_MESSAGE)


def test_a_pose_given_as_null_is_asked_for_at_its_own_line(tmp_path: Path) -> None:
    text, line = set_value("board.pose", "null")
    path = write_cell(tmp_path, text)
    with pytest.raises(ConfigError) as exc:
        require_simulation(load_cell(path))
    located(exc, path, line, POSE_MESSAGE)


def test_a_cell_made_in_code_names_its_file_without_a_line(real) -> None:
    cell = dataclasses.replace(real[0], source=None)
    with pytest.raises(ConfigError) as exc:
        require_simulation(cell)
    assert str(exc.value) == f"{cell.path}: {BOTH_MESSAGE}"


def test_the_parse_kept_for_errors_takes_no_part_in_equality(real, shipped) -> None:
    cell = real[0]
    assert cell.source is not None and "board" in cell.source.lines
    assert dataclasses.replace(cell, source=None) == cell
    assert "source" not in repr(cell)


def test_a_simulation_cell_passes(shipped) -> None:
    require_simulation(shipped)
    assert shipped.texture_path == CELLS / "assets" / "motherboard.png"


# --------------------------------------------------------------------------- taught views


def _teach_hint(path: Path, key: str) -> str:
    return (
        f"{key} is not given and there is no teach data: teach the cell by guiding the arm "
        f"(tools/teach.py --cell {path} --guide), or give {key} in the cell"
    )


@pytest.mark.parametrize("view", ["global_view", "detailed_view"])
def test_a_taught_view_asked_for_with_none_given(real, view: str) -> None:
    from skills.nodes.poses import taught_pose

    cell, path = real
    with pytest.raises(ConfigError) as exc:
        taught_pose(view, cell, None)
    located(exc, path, 1, _teach_hint(path, f"taught.{view}"))  # no taught: section: line 1


def test_a_view_missing_from_a_given_taught_section_is_asked_for_there(tmp_path: Path) -> None:
    text, _ = drop_key("taught.global_view")
    path = write_cell(tmp_path, text)
    with pytest.raises(ConfigError) as exc:
        taught_view(load_cell(path), "global_view")
    located(exc, path, line_of(text, "taught"), _teach_hint(path, "taught.global_view"))


def test_the_seat_with_no_board_pose_and_no_teach_data(real) -> None:
    from skills.nodes.poses import taught_pose

    cell, path = real
    with pytest.raises(ConfigError) as exc:
        taught_pose("seated", cell, None)
    located(exc, path, line_of(REAL_TEXT, "board"), _teach_hint(path, "board.pose"))
    with pytest.raises(ConfigError):
        nominal_board(cell)


def test_teach_data_gives_the_poses_a_real_cell_leaves_out(real) -> None:
    from skills.nodes.poses import POSE_NAMES, taught_pose

    poses = {name: np.diag([1.0, 1.0, 1.0, 1.0]) * (i + 2) for i, name in enumerate(POSE_NAMES)}
    teach = SimpleNamespace(
        T_global=poses["global_view"], T_detailed=poses["detailed_view"], T_seated=poses["seated"]
    )
    for name in POSE_NAMES:
        np.testing.assert_array_equal(taught_pose(name, real[0], teach), poses[name])


def test_move_to_pose_fails_with_the_teach_hint(real) -> None:
    """The node ends in FAILURE carrying the message, as for any pose it cannot reach."""
    import py_trees
    from py_trees.common import Status
    from py_trees.ports import CONST_PREFIX

    from skills.nodes import MoveToPose

    cell, path = real
    node = MoveToPose(name="go")
    node.setup_ports(port_remappings={"pose": f"/{CONST_PREFIX}global_view"})
    node.setup(robot=SimpleNamespace(hold=lambda: None), cell=cell)
    try:
        node.tick_once()
    finally:
        py_trees.blackboard.Blackboard.clear()
    assert node.status is Status.FAILURE
    assert node.feedback_message.endswith(_teach_hint(path, "taught.global_view"))


@pytest.fixture
def sim_cell_untaught(tmp_path: Path) -> tuple[Cell, Path]:
    """A simulation cell (board pose and texture given) with no taught: section."""
    path = write_cell(tmp_path, without("taught"))
    return load_cell(path), path


def _untaught_calls():
    """The tools that use the cell's taught views when there is no teach data yet."""
    from skills.apps import bench, demo, teach

    return {
        "teach_in_simulation": (
            lambda c, d: teach.teach_in_simulation(c, 0, d, False),
            "global_view",
        ),
        "teach_on_franka": (  # refused before it connects
            lambda c, d: teach.teach_on_franka(c, "192.0.2.1", "realsense", d, False),
            "global_view",
        ),
        "demo": (lambda c, d: demo.run_robot_demo(c, None), "detailed_view"),
        "bench_vision": (lambda c, d: bench.bench_vision(c), "global_view"),
    }


@pytest.mark.parametrize("tool", ["teach_in_simulation", "teach_on_franka", "demo", "bench_vision"])
def test_a_tool_with_no_teach_data_asks_for_the_taught_view(sim_cell_untaught, tool) -> None:
    cell, path = sim_cell_untaught
    call, view = _untaught_calls()[tool]
    with pytest.raises(ConfigError) as exc:
        call(cell, path.parent / "teach")
    located(exc, path, 1, _teach_hint(path, f"taught.{view}"))
    assert not (path.parent / "teach").exists()


# --------------------------------------------------------------------------- the tools


@pytest.mark.parametrize(
    ("command", "argv"),
    [
        ("run", ["--demo", "robot"]),
        ("run", ["insert"]),
        ("teach", []),
        ("bench", ["robot"]),
        ("bench", ["vision"]),
        ("bench", ["soak", "--trials", "1"]),
    ],
    ids=["run-demo", "run-tree", "teach", "bench-robot", "bench-vision", "bench-soak"],
)
def test_a_tool_refuses_a_real_cell_in_simulation_with_one_line(real, capsys, command, argv):
    import importlib

    cell, path = real
    main = importlib.import_module(f"skills.apps.commands.{command}").main
    assert main([*argv, "--cell", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == f"error: {path}:{line_of(REAL_TEXT, 'board')}: {BOTH_MESSAGE}"
    assert sorted(p.name for p in path.parent.iterdir()) == [path.name]  # nothing written


def test_teaching_a_real_cell_on_the_arm_asks_for_the_views_before_connecting(real, capsys):
    from skills.apps.commands.teach import main

    cell, path = real
    assert main(["--cell", str(path), "--robot", "franka", "--host", "192.0.2.1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == f"error: {path}:1: {_teach_hint(path, 'taught.global_view')}"
