"""Cell files load, and every way a cell file can be wrong gives a located ConfigError.

Each error case writes a mutated copy of ``cells/ram.yaml`` into ``tmp_path`` (the ``assets``
folder is linked next to it, so the texture resolves) and checks that the message starts with
``<file>:<line>: `` (the line is computed from the mutated text) and names the key path, the
offending value and what is allowed. No MuJoCo.
"""

from __future__ import annotations

import dataclasses
import re
import shutil
from pathlib import Path

import pytest
import yaml

from skills.assembly import part_cells
from skills.cell import Cell, ModelError, Pose, Slot, load_cell
from skills.config import describe_schema
from skills.errors import ConfigError

CELLS = Path(__file__).resolve().parents[1] / "cells"
RAM = CELLS / "ram.yaml"
RAM_TEXT = RAM.read_text(encoding="utf-8")

# --------------------------------------------------------------------------- helpers


def _key_line(lines: list[str], dotted: str) -> tuple[int, int]:
    """Return (index, indent) of the block-style key ``dotted`` (e.g. ``uncertainty.model.x``)."""
    start, end, indent = 0, len(lines), 0
    parts = dotted.split(".")
    for depth, name in enumerate(parts):
        pattern = re.compile(rf"{' ' * indent}{re.escape(name)}:(\s|$)")
        index = next((i for i in range(start, end) if pattern.match(lines[i])), None)
        if index is None:
            raise KeyError(f"{dotted} is not a block key of ram.yaml")
        if depth == len(parts) - 1:
            return index, indent
        end = next(
            (
                j
                for j in range(index + 1, end)
                if lines[j].strip() and not lines[j].startswith(" " * (indent + 1))
            ),
            end,
        )
        start, indent = index + 1, indent + 2
    raise AssertionError("unreachable")


def line_of(text: str, dotted: str) -> int:
    """1-based line of key ``dotted`` in ``text``; the top level ('') is line 1."""
    return _key_line(text.splitlines(), dotted)[0] + 1 if dotted else 1


def set_value(dotted: str, value: str, text: str = RAM_TEXT) -> tuple[str, int]:
    """Replace the value (and comment) of key ``dotted``; return the text and the key's line."""
    lines = text.splitlines(keepends=True)
    i, indent = _key_line(lines, dotted)
    lines[i] = f"{' ' * indent}{dotted.rpartition('.')[2]}: {value}\n"
    return "".join(lines), i + 1


def drop_key(dotted: str, text: str = RAM_TEXT) -> tuple[str, int]:
    """Delete key ``dotted`` (and its block); return the text and the parent's line."""
    lines = text.splitlines(keepends=True)
    i, indent = _key_line(lines, dotted)
    j = i + 1
    while j < len(lines) and (not lines[j].strip() or lines[j].startswith(" " * (indent + 1))):
        j += 1
    del lines[i:j]
    new = "".join(lines)
    parent = dotted.rpartition(".")[0]
    return new, line_of(new, parent)


def add_line(after: str, line: str, text: str = RAM_TEXT) -> tuple[str, int]:
    """Insert ``line``, indented like key ``after``, below it; return the text and its line."""
    lines = text.splitlines(keepends=True)
    i, indent = _key_line(lines, after)
    lines.insert(i + 1, " " * indent + line + "\n")
    return "".join(lines), i + 2


def write_cell(tmp_path: Path, text: str | bytes, name: str = "ram.yaml") -> Path:
    """Write a cell file into ``tmp_path`` with ``assets`` (a copy: links are refused) next to
    it."""
    assets = tmp_path / "assets"
    if not assets.exists():
        shutil.copytree(CELLS / "assets", assets)
    path = tmp_path / name
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text, encoding="utf-8")
    return path


def expect_error(path: Path, line: int | None, *fragments: str) -> str:
    """Load ``path``; assert a ConfigError located at ``path:line`` containing ``fragments``."""
    with pytest.raises(ConfigError) as info:
        load_cell(path)
    message = str(info.value)
    where = f"{path}:{line}: " if line is not None else f"{path}: "
    assert message.startswith(where), f"expected location {where!r} in: {message}"
    for fragment in fragments:
        assert fragment in message, f"expected {fragment!r} in: {message}"
    return message


def fields_of(cls: type) -> str:
    return ", ".join(f.name for f in dataclasses.fields(cls) if not f.metadata.get("internal"))


# --------------------------------------------------------------------------- the cell files


@pytest.mark.parametrize("path", part_cells(CELLS), ids=lambda p: p.stem)
def test_cell_file_loads(path: Path) -> None:
    cell = load_cell(path)
    assert dataclasses.is_dataclass(cell) and type(cell).__dataclass_params__.frozen
    with pytest.raises(dataclasses.FrozenInstanceError):
        cell.slot.clearance = 1.0  # type: ignore[misc]
    assert cell.path == str(path)
    assert cell.slot.clearance > 0
    assert cell.controller.translational_stiffness <= 3000  # N/m, FR3 Cartesian impedance
    assert cell.controller.rotational_stiffness <= 300  # Nm/rad
    assert cell.slot.key_width < min(n.width for n in cell.part.notches)
    assert cell.part.tcp_to_edge < cell.part.total_height
    assert cell.texture_path.is_file()


def test_int_accepted_where_float_expected(tmp_path: Path) -> None:
    text, _ = set_value("press.force", "25")
    text, _ = set_value("rl.k_p", "[1, 1, 0, 0, 0, 0]", text)
    cell = load_cell(write_cell(tmp_path, text))
    assert cell.press.force == 25.0 and isinstance(cell.press.force, float)
    assert cell.rl.k_p == (1.0, 1.0, 0.0, 0.0, 0.0, 0.0)
    assert all(isinstance(k, float) for k in cell.rl.k_p)


def test_limits_are_inclusive_where_declared(tmp_path: Path) -> None:
    text, _ = set_value("controller.translational_stiffness", "3000")
    text, _ = set_value("controller.rotational_stiffness", "300", text)
    cell = load_cell(write_cell(tmp_path, text))
    assert cell.controller.translational_stiffness == 3000.0


def test_yaml_anchors(tmp_path: Path) -> None:
    text, _ = set_value(
        "taught.global_view", "&view {xyz: [0.04, 0.03, 0.0345], rpy_deg: [180, 0, 90]}"
    )
    text, _ = set_value("taught.detailed_view", "*view", text)
    cell = load_cell(write_cell(tmp_path, text))
    assert cell.taught.detailed_view == cell.taught.global_view


# --------------------------------------------------------------------------- value errors

# (key path, new YAML value, fragments the message must contain); the line is the key's line.
VALUE_ERRORS = [
    # wrong type
    pytest.param(
        "slot.clearance",
        "wide",
        ["slot.clearance must be a number, got 'wide'"],
        id="string-for-number",
    ),
    pytest.param(
        "slot.clearance",
        "[0.0003, 0.0004]",
        ["slot.clearance must be a number, got a list"],
        id="list-for-number",
    ),
    pytest.param(
        "press.force",
        "{newton: 25}",
        ["press.force must be a number, got a mapping"],
        id="mapping-for-number",
    ),
    pytest.param(
        "press.force", "true", ["press.force must be a number, got True"], id="bool-for-number"
    ),
    pytest.param(
        "press.force", "", ["press.force must be a number, got None"], id="null-for-number"
    ),
    pytest.param(
        "rl.k_p", "1.0", ["rl.k_p must be a list of 6 items, got 1.0"], id="number-for-list"
    ),
    pytest.param(
        "board.size",
        "{x: 0.3}",
        ["board.size must be a list of 3 items, got a mapping"],
        id="mapping-for-list",
    ),
    pytest.param(
        "rl.k_p",
        "[1.0, 1.0, x, 0.0, 0.0, 0.0]",
        ["rl.k_p[2] must be a number, got 'x'"],
        id="list-item-not-a-number",
    ),
    pytest.param(
        "rl.k_p",
        "[[1.0], 1.0, 0.3, 0.0, 0.0, 0.0]",
        ["rl.k_p[0] must be a number, got a list"],
        id="list-item-is-a-list",
    ),
    pytest.param(
        "camera.mount",
        "0.1",
        [f"camera.mount must be a mapping with keys {fields_of(Pose)}", "got 0.1"],
        id="scalar-for-mapping",
    ),
    pytest.param(
        "taught.global_view",
        "[0.0, 0.0, 0.3]",
        ["taught.global_view must be a mapping with keys xyz, rpy_deg; got a list"],
        id="list-for-mapping",
    ),
    pytest.param(
        "camera.mount",
        "null",
        ["camera.mount must be a mapping", "got None"],
        id="null-for-mapping",
    ),
    pytest.param(
        "part.name", "42", ["part.name must be a non-empty text, got 42"], id="number-for-text"
    ),
    pytest.param(
        "part.name", '""', ["part.name must be a non-empty text, got ''"], id="empty-text"
    ),
    pytest.param(
        "part.name", "2001-13-45", ["part.name cannot be read", "'2001-13-45'"], id="invalid-date"
    ),
    pytest.param(
        "part.name",
        "!!python/name:os.system",
        ["part.name cannot be read", "python/name"],
        id="unsafe-tag",
    ),
    pytest.param(
        "press.force",
        "!!float many",
        ["press.force cannot be read", "'many'"],
        id="bad-explicit-tag",
    ),
    pytest.param(
        "camera.width",
        "640.5",
        ["camera.width must be a whole number, got 640.5"],
        id="whole-number-required",
    ),
    pytest.param(
        "rl.max_steps",
        "yes",
        ["rl.max_steps must be a whole number, got True"],
        id="bool-for-whole-number",
    ),
    pytest.param(
        "camera.height",
        "480px",
        ["camera.height must be a whole number, got '480px'"],
        id="string-for-whole-number",
    ),
    # wrong length
    pytest.param(
        "rl.k_p", "[1.0, 1.0, 0.3, 0.0, 0.0]", ["rl.k_p must have 6 items, got 5"], id="k_p-5-items"
    ),
    pytest.param(
        "controller.max_velocity",
        "[0.15]",
        ["controller.max_velocity must have 2 items, got 1"],
        id="pair-1-item",
    ),
    pytest.param("home_q", "[]", ["home_q must have 7 items, got 0"], id="home_q-empty"),
    pytest.param(
        "board.pose",
        "{xyz: [0.5, 0.0], rpy_deg: [0, 0, 0]}",
        ["board.pose.xyz must have 3 items, got 2"],
        id="flow-nested-length",
    ),
    # out of range
    pytest.param(
        "slot.clearance",
        "-0.0002",
        ["slot.clearance must be > 0 m, got -0.0002"],
        id="negative-clearance",
    ),
    pytest.param(
        "slot.clearance", "0", ["slot.clearance must be > 0 m, got 0"], id="zero-clearance"
    ),
    pytest.param(
        "controller.translational_stiffness",
        "3500.0",
        ["controller.translational_stiffness must be <= 3000 N/m, got 3500"],
        id="stiffness-above-3000",
    ),
    pytest.param(
        "controller.translational_stiffness",
        "3000.0001",
        ["must be <= 3000 N/m, got 3000.0001"],
        id="stiffness-just-above-3000",
    ),
    pytest.param(
        "controller.rotational_stiffness",
        "300.5",
        ["controller.rotational_stiffness must be <= 300 Nm/rad, got 300.5"],
        id="stiffness-above-300",
    ),
    pytest.param("press.force", ".nan", ["press.force must be a finite number, got nan"], id="nan"),
    pytest.param("press.force", ".inf", ["press.force must be a finite number, got inf"], id="inf"),
    pytest.param(
        "uncertainty.model.payload_mass_error",
        "-.inf",
        ["uncertainty.model.payload_mass_error must be a finite number, got -inf"],
        id="minus-inf",
    ),
    pytest.param(
        "slot.clearance",
        "1" + "0" * 400,
        ["slot.clearance must be a finite number"],
        id="int-too-large-for-float",
    ),
    pytest.param("camera.width", "8", ["camera.width must be >= 16 px, got 8"], id="int-below-min"),
    pytest.param(
        "uncertainty.model.payload_mass_error",
        "-1.5",
        ["uncertainty.model.payload_mass_error must be >= -1 kg, got -1.5"],
        id="below-negative-min",
    ),
    pytest.param(
        "uncertainty.model.link_mass_error",
        "0.6",
        ["uncertainty.model.link_mass_error must be <= 0.5, got 0.6"],
        id="deep-key-unitless",
    ),
    pytest.param(
        "uncertainty.grasp.translation",
        "[0.0005, -0.0001, 0.0001]",
        ["uncertainty.grasp.translation[1] must be >= 0 m, got -0.0001"],
        id="negative-grasp-error",
    ),
    pytest.param(
        "uncertainty.grasp.translation",
        "[0.01, 0.0, 0.0]",
        ["uncertainty.grasp.translation[0] must be <= 0.005 m, got 0.01"],
        id="grasp-error-too-large",
    ),
    pytest.param(
        "rl.alpha_far", "1.5", ["rl.alpha_far must be <= 1, got 1.5"], id="alpha-far-above-one"
    ),
    pytest.param(
        "rl.alpha_range", "0", ["rl.alpha_range must be > 0 m, got 0"], id="alpha-range-zero"
    ),
    pytest.param("rl.episodes", "0", ["rl.episodes must be >= 1, got 0"], id="episodes-zero"),
    pytest.param("rl.episodes", "2.5", ["rl.episodes", "2.5"], id="episodes-not-a-count"),
    # unknown / missing keys inside flow mappings
    pytest.param(
        "board.pose",
        "{xyz: [0.5, 0.0, 0.05], rpy_deg: [0, 0, 0], scale: 2}",
        ["board.pose.scale is not a known key; allowed under board.pose: xyz, rpy_deg"],
        id="unknown-key-flow-mapping",
    ),
    pytest.param(
        "board.pose",
        "{xyz: [0.5, 0.0, 0.05]}",
        ["board.pose is missing the required key 'rpy_deg'"],
        id="missing-key-flow-mapping",
    ),
    pytest.param(
        "board.randomisation",
        "{xy: 0.05, xy: 0.1, yaw_deg: 15}",
        ["board.randomisation.xy appears twice"],
        id="duplicate-key-flow-mapping",
    ),
    pytest.param(
        "franka.contact_torque",
        "[0, 20, 18, 18, 16, 14, 12]",
        ["franka.contact_torque[0] must be > 0 Nm, got 0"],
        id="reflex-threshold-zero",
    ),
    pytest.param(
        "safety.max_force",
        "200",
        ["safety.max_force must be <= 150 N, got 200"],
        id="force-limit-huge",
    ),
    pytest.param(
        "safety.workspace.low", "[0.2, 0.1]", ["safety.workspace.low must have 3 items, got 2"]
    ),
    pytest.param(
        "safety.joint_margin",
        "-0.01",
        ["safety.joint_margin must be >= 0 rad, got -0.01"],
        id="joint-margin-negative",
    ),
    pytest.param(
        "safety.joint_margin",
        "0.5",
        ["safety.joint_margin must be <= 0.25 rad, got 0.5"],
        id="joint-margin-huge",
    ),
    # missing asset
    pytest.param(
        "board.texture",
        "assets/nothing.png",
        ["board.texture names a missing asset", "nothing.png"],
        id="missing-texture",
    ),
    pytest.param(
        "board.texture", "assets", ["board.texture is not a regular file"], id="texture-is-a-folder"
    ),
]


FREE_SPACE_ERRORS = [
    pytest.param(
        "controller.free_space.max_velocity",
        "[2.0, 2.0]",
        ["controller.free_space.max_velocity must be within the arm's Cartesian limits "
         "[1.7, 2.5]", "got [2.0, 2.0]"],
        id="free-space-past-the-arm",
    ),
    pytest.param(
        "controller.free_space.max_jerk",
        "[0.0, 250.0]",
        ["controller.free_space.max_jerk must be > 0, got [0.0, 250.0]"],
        id="free-space-zero-jerk",
    ),
    pytest.param(
        "controller.max_acceleration",
        "[0.6, 30.0]",
        ["controller.max_acceleration must be within the arm's Cartesian limits [13.0, 25.0]"],
        id="near-board-past-the-arm",
    ),
]
VALUE_ERRORS += FREE_SPACE_ERRORS


@pytest.mark.parametrize(("key", "value", "fragments"), VALUE_ERRORS)
def test_value_error(tmp_path: Path, key: str, value: str, fragments: list[str]) -> None:
    text, line = set_value(key, value)
    expect_error(write_cell(tmp_path, text), line, *fragments)


# --------------------------------------------------------------------------- key errors

KEY_ERRORS = [
    # (mutation, fragments); each mutation returns the text and the line it is reported on
    pytest.param(
        lambda: add_line("home_q", "colour: red"),
        [f"colour is not a known key; allowed under the top level: {fields_of(Cell)}"],
        id="unknown-top-level-key",
    ),
    pytest.param(
        lambda: add_line("slot.depth", "dpeth: 0.006"),
        [f"slot.dpeth is not a known key; allowed under slot: {fields_of(Slot)}"],
        id="unknown-nested-key",
    ),
    pytest.param(
        lambda: add_line("uncertainty.model.link_mass_error", "extra: 1"),
        [
            "uncertainty.model.extra is not a known key; allowed under uncertainty.model: "
            + fields_of(ModelError)
        ],
        id="unknown-deep-key",
    ),
    pytest.param(
        lambda: add_line("camera.width", "1: x"),
        ["camera.1 is not a known key"],
        id="number-as-key",
    ),
    pytest.param(
        lambda: add_line("camera.width", "? [a, b]\n  : x"),
        ["camera.[...] is not a known key"],
        id="list-as-key",
    ),
    pytest.param(
        lambda: add_line("part.mass", "<<: {mass: 0.025}"),
        ["part.<< is not a known key"],
        id="merge-key",
    ),
    pytest.param(
        lambda: add_line("part.mass", "2001-13-45: x"),
        ["part.2001-13-45 is not a known key"],
        id="invalid-date-as-key",
    ),
    pytest.param(
        lambda: drop_key("part.mass"),
        ["part is missing the required key 'mass'"],
        id="missing-nested-key",
    ),
    pytest.param(
        lambda: drop_key("home_q"),
        ["is missing the required key 'home_q'"],
        id="missing-top-level-key",
    ),
    pytest.param(
        lambda: drop_key("press"), ["is missing the required key 'press'"], id="missing-section"
    ),
    pytest.param(
        lambda: drop_key("board.slot_pose"),
        ["board is missing the required key 'slot_pose'"],
        id="missing-slot-pose",
    ),
    pytest.param(
        lambda: drop_key("board.size"),
        ["board is missing the required key 'size'"],
        id="missing-board-size",
    ),
    pytest.param(
        lambda: add_line("camera.width", "width: 640"),
        ["camera.width appears twice"],
        id="duplicate-key",
    ),
    pytest.param(
        lambda: add_line("description", "name: ram2"),
        ["name appears twice"],
        id="duplicate-top-level-key",
    ),
]


@pytest.mark.parametrize(("mutate", "fragments"), KEY_ERRORS)
def test_key_error(tmp_path: Path, mutate, fragments: list[str]) -> None:
    text, line = mutate()
    expect_error(write_cell(tmp_path, text), line, *fragments)


# --------------------------------------------------------------------------- relation checks

# (key path, new value from the base cell, fragments formatted with c=base cell and v=value)
RELATION_ERRORS = [
    pytest.param(
        "slot.lead_in",
        lambda c: c.slot.wall_thickness,
        ["slot.lead_in must be < slot.wall_thickness ({c.slot.wall_thickness})", "got {v}"],
        id="lead-in-wider-than-wall",
    ),
    pytest.param(
        "part.notch_offset",
        lambda c: c.part.width / 2,
        ["part.notch_offset puts the notch off the part, got {v}"],
        id="notch-off-part",
    ),
    pytest.param(
        "slot.key_width",
        lambda c: c.part.notch_width * 1.25,
        ["slot.key_width must be < part.notch_width ({c.part.notch_width})", "got {v}"],
        id="key-wider-than-notch",
    ),
    pytest.param(
        "slot.key_height",
        lambda c: c.slot.depth + 0.0005,
        ["slot.key_height must be <= slot.depth ({c.slot.depth}), got {v}"],
        id="key-height-over-depth",
    ),
    pytest.param(
        "slot.success_depth",
        lambda c: c.slot.depth * 1.5,
        ["slot.success_depth must be <= slot.depth ({c.slot.depth}), got {v}"],
        id="success-depth-gt-depth",
    ),
    pytest.param(
        "slot.key_height",
        lambda c: min(
            c.part.notch_depth + c.slot.depth - c.slot.success_depth + 1e-4, c.slot.depth - 1e-5
        ),
        ["slot.key_height is taller than the notch allows", "got {v}"],
        id="key-taller-than-notch",
    ),
    pytest.param(
        "camera.depth_max",
        lambda c: c.camera.depth_min,
        ["camera.depth_max must be > camera.depth_min ({c.camera.depth_min}), got {v}"],
        id="depth-max-eq-min",
    ),
    pytest.param(
        "camera.depth_max",
        lambda c: c.camera.depth_min / 2,
        ["camera.depth_max must be > camera.depth_min ({c.camera.depth_min}), got {v}"],
        id="depth-max-lt-min",
    ),
    pytest.param(
        "camera.cx",
        lambda c: float(c.camera.width),
        ["camera.cx must be inside the image (< {c.camera.width} px), got {v}"],
        id="cx-outside-image",
    ),
    pytest.param(
        "camera.cy",
        lambda c: c.camera.height + 10.0,
        ["camera.cy must be inside the image (< {c.camera.height} px), got {v}"],
        id="cy-outside-image",
    ),
    pytest.param(
        "rl.initial_error",
        lambda c: list(reversed(c.rl.initial_error)),
        ["rl.initial_error must be 0 <= min <= max, got {v}"],
        id="initial-error-min-gt-max",
    ),
    pytest.param(
        "rl.initial_error",
        lambda c: [-0.001, c.rl.initial_error[1]],
        ["rl.initial_error must be 0 <= min <= max, got {v}"],
        id="initial-error-negative",
    ),
    pytest.param(
        "controller.max_velocity",
        lambda c: [c.controller.max_velocity[0], 0.0],
        ["controller.max_velocity must be > 0, got {v}"],
        id="max-velocity-zero",
    ),
    pytest.param(
        "controller.max_acceleration",
        lambda c: [-1.0, c.controller.max_acceleration[1]],
        ["controller.max_acceleration must be > 0, got {v}"],
        id="max-acceleration-negative",
    ),
    pytest.param(
        "controller.max_jerk",
        lambda c: [0.0, 0.0],
        ["controller.max_jerk must be > 0, got {v}"],
        id="max-jerk-zero",
    ),
    pytest.param(
        "board.size",
        lambda c: [*c.board.size[:2], 0.0],
        ["board.size must be > 0 m each, got {v}"],
        id="board-size-zero",
    ),
    pytest.param(
        "board.size",
        lambda c: [-c.board.size[0], *c.board.size[1:]],
        ["board.size must be > 0 m each, got {v}"],
        id="board-size-negative",
    ),
    pytest.param(
        "safety.workspace.high",
        lambda c: [c.safety.workspace.high[0], c.safety.workspace.low[1], 0.6],
        ["safety.workspace.high must be above safety.workspace.low on every axis", "axis y"],
        id="workspace-empty",
    ),
    pytest.param(
        "safety.workspace.low",
        lambda c: [*c.safety.workspace.low[:2], 0.1],
        ["safety.workspace.low must leave the tool point at taught.detailed_view inside", "0.1]"],
        id="workspace-above-the-slot",
    ),
    pytest.param(
        "safety.workspace.high",
        lambda c: [*c.safety.workspace.high[:2], 0.3],
        ["safety.workspace.high must leave the tool point at taught.global_view inside"],
        id="workspace-below-the-global-view",
    ),
    pytest.param(
        "safety.max_speed",
        lambda c: c.controller.free_space.max_velocity[0],
        ["safety.max_speed must be above controller.free_space.max_velocity (0.7 m/s)", "got {v}"],
        id="speed-limit-below-the-planned-speed",
    ),
    pytest.param(
        "franka.collision_force",
        lambda c: [10.0, *c.franka.collision_force[1:]],
        ["franka.collision_force must be above safety.max_force (60.0 N)", "got [10.0"],
        id="reflex-below-the-force-limit",
    ),
    pytest.param(
        "franka.collision_force",
        lambda c: [*c.franka.collision_force[:3], 10.0, 30.0, 30.0],
        ["franka.collision_force must be >= franka.contact_force", "got [80.0, 80.0, 80.0, 10.0"],
        id="reflex-below-contact",
    ),
    pytest.param(
        "franka.collision_torque",
        lambda c: [*c.franka.collision_torque[:6], 1.0],
        ["franka.collision_torque must be >= franka.contact_torque", "got [40.0"],
        id="torque-reflex-below-contact",
    ),
    pytest.param(
        "part.tcp_to_edge",
        lambda c: c.part.height,
        ["part.tcp_to_edge must be < part.height ({c.part.height})", "got {v}"],
        id="tcp-to-edge-ge-height",
    ),
]


@pytest.fixture(scope="module")
def base() -> Cell:
    """The unmutated RAM cell, for limits that depend on other keys."""
    return load_cell(RAM)


def test_the_speed_limit_is_above_the_fastest_planned_speed(tmp_path: Path) -> None:
    # free-space moves slower than the near-board ones: the near-board speed is the fastest
    text, _ = set_value("controller.free_space.max_velocity", "[0.1, 2.0]")
    text, line = set_value("safety.max_speed", "0.12", text)
    expect_error(
        write_cell(tmp_path, text), line,
        "safety.max_speed must be above controller.max_velocity (0.15 m/s)", "got 0.12",
    )
    # no free_space at all: the near-board speed, as before it existed
    text, _ = drop_key("controller.free_space")
    text, line = set_value("safety.max_speed", "0.1", text)
    expect_error(
        write_cell(tmp_path, text, "ram2.yaml"), line,
        "safety.max_speed must be above controller.max_velocity (0.15 m/s)",
    )


@pytest.mark.parametrize(("key", "make_value", "fragments"), RELATION_ERRORS)
def test_relation_error(
    tmp_path: Path, base: Cell, key: str, make_value, fragments: list[str]
) -> None:
    value = make_value(base)
    text, line = set_value(key, repr(value))  # repr of a float or a list of floats is YAML
    expect_error(write_cell(tmp_path, text), line, *(f.format(c=base, v=value) for f in fragments))


# --------------------------------------------------------------------------- file errors


def _with_line_of(key: str, old: str, new: str) -> tuple[str, int]:
    """Replace ``old`` by ``new`` once in the line of ``key``; return the text and that line."""
    lines = RAM_TEXT.splitlines(keepends=True)
    i = line_of(RAM_TEXT, key) - 1
    assert old in lines[i]
    lines[i] = lines[i].replace(old, new, 1)
    return "".join(lines), i + 1


def _latin1_comment(key: str) -> tuple[bytes, int]:
    """Append a comment with a Latin-1 e-acute (byte 0xe9, not UTF-8) to the line of ``key``."""
    text, line = _with_line_of(key, "\n", "  # profondeur E9\n")
    return text.encode("utf-8").replace(b"profondeur E9", b"profondeur \xe9"), line


def _last_line(text: str) -> int:
    return text.count("\n") + 1


FILE_ERRORS = [
    # (mutation returning (text or bytes, line or None), fragments)
    pytest.param(
        lambda: _with_line_of("slot.key_width", ": ", ": 0: "),
        ["invalid YAML", "mapping values are not allowed"],
        id="yaml-syntax-colon",
    ),
    pytest.param(
        lambda: _with_line_of("slot.key_width", "  key_width", "\tkey_width"),
        ["invalid YAML", "'\\t'"],
        id="yaml-syntax-tab",
    ),
    pytest.param(
        lambda: set_value("taught.detailed_view", "*nowhere"),
        ["invalid YAML", "undefined alias 'nowhere'"],
        id="yaml-undefined-alias",
    ),
    pytest.param(
        lambda: (RAM_TEXT + "---\nname: other\n", _last_line(RAM_TEXT)),
        ["invalid YAML", "single document"],
        id="yaml-two-documents",
    ),
    pytest.param(
        lambda: ("", 1),
        ["is empty; expected a mapping with keys: " + fields_of(Cell)],
        id="empty-file",
    ),
    pytest.param(lambda: ("# only a comment\n\n", 1), ["is empty"], id="comments-only"),
    pytest.param(
        lambda: ("- name: ram\n- part: {}\n", 1),
        [f"must be a mapping with keys {fields_of(Cell)}; got a list"],
        id="file-is-a-list",
    ),
    pytest.param(
        lambda: ("just some text\n", 1),
        ["must be a mapping", "got 'just some text'"],
        id="file-is-a-scalar",
    ),
    pytest.param(
        lambda: _latin1_comment("slot.depth"),
        ["cannot read: not UTF-8 text", "0xe9"],
        id="not-utf8",
    ),
    pytest.param(
        lambda: ((CELLS / "assets" / "motherboard.png").read_bytes()[:4096], 1),
        ["cannot read: not UTF-8 text", "0x89"],
        id="binary-junk-png",
    ),
    pytest.param(
        lambda: _with_line_of("camera.width", ":", ":\x00\x07"),
        ["invalid YAML: unacceptable character #x0000"],
        id="control-character",
    ),
    pytest.param(
        lambda: (RAM_TEXT + "deep: " + "[" * 800 + "]" * 800 + "\n", 1),
        ["invalid YAML: nested too deeply"],
        id="nested-too-deeply",
    ),
]


@pytest.mark.parametrize(("mutate", "fragments"), FILE_ERRORS)
def test_file_error(tmp_path: Path, mutate, fragments: list[str]) -> None:
    content, line = mutate()
    expect_error(write_cell(tmp_path, content), line, *fragments)


def test_missing_file(tmp_path: Path) -> None:
    expect_error(tmp_path / "nope.yaml", None, "no such file")


def test_folder_instead_of_file(tmp_path: Path) -> None:
    expect_error(tmp_path, None, "cannot read")


def test_windows_line_endings_keep_lines(tmp_path: Path) -> None:
    text, line = set_value("slot.clearance", "-0.0002")
    path = write_cell(tmp_path, text.replace("\n", "\r\n").encode("utf-8"))
    expect_error(path, line, "slot.clearance must be > 0 m, got -0.0002")


# --------------------------------------------------------------------------- robustness

JUNK = ["", "[", "{a: 1}", "!!binary x", ".nan", "2001-13-45"]


@pytest.mark.parametrize("n", range(len(JUNK)), ids=lambda n: repr(JUNK[n]))
def test_junk_value_gives_config_error(tmp_path: Path, n: int) -> None:
    """Put ``JUNK[n]`` on every third key line: ConfigError (or a valid cell), never a crash.

    Over the table every key line gets two different junk values; a whole sweep would take
    seconds.
    """
    lines = RAM_TEXT.splitlines(keepends=True)
    keyed = [i for i, s in enumerate(lines) if re.match(r"\s*\w+:", s)]
    path = write_cell(tmp_path, "")
    for i in keyed[n % 3 :: 3]:
        key = lines[i].split(":")[0]
        path.write_text(
            "".join([*lines[:i], f"{key}: {JUNK[n]}\n", *lines[i + 1 :]]), encoding="utf-8"
        )
        try:
            load_cell(path)
        except ConfigError as exc:
            assert str(exc).startswith(f"{path}:"), str(exc)


# --------------------------------------------------------------------------- schema docs


def _leaf_paths(node: yaml.Node, prefix: str = "") -> set[str]:
    if not isinstance(node, yaml.MappingNode):
        return {prefix}
    out: set[str] = set()
    for key, value in node.value:
        out |= _leaf_paths(value, f"{prefix}.{key.value}" if prefix else key.value)
    return out


def test_describe_schema_lists_every_key_of_ram() -> None:
    rows = {path: (kind, doc) for path, kind, _unit, doc in describe_schema(Cell)}
    leaves = _leaf_paths(yaml.compose(RAM_TEXT, Loader=yaml.SafeLoader))
    assert leaves, "no keys found in ram.yaml"
    assert leaves - rows.keys() == set(), "keys of ram.yaml that the generated docs miss"
    for leaf in leaves:
        kind, doc = rows[leaf]
        assert kind != "mapping" and doc, f"{leaf} has no documentation"


@pytest.mark.parametrize(
    ("old", "new", "fragment"),
    [
        (
            "slot_pose: {xyz: [0.04,",
            "slot_pose: {xyz: [0.06,",
            "taught.detailed_view must hold the part's edge over the slot",
        ),
        (
            "detailed_view: {xyz: [0.04, 0.03, 0.0345], rpy_deg: [180, 0, 90]}",
            "detailed_view: {xyz: [0.04, 0.03, 0.0345], rpy_deg: [176, 0, 90]}",
            "taught.detailed_view must point the EE's z down the slot's axis",
        ),
    ],
    ids=["view-beside-the-slot", "view-tilted"],
)
def test_detailed_view_must_be_over_the_slot(tmp_path: Path, old, new, fragment) -> None:
    text = RAM_TEXT
    assert old in text
    line = next(i for i, t in enumerate(text.splitlines(), 1) if "detailed_view:" in t)
    expect_error(write_cell(tmp_path, text.replace(old, new)), line, fragment)


def test_home_pose_within_the_joint_limits(tmp_path: Path) -> None:
    text = RAM_TEXT
    line = next(i for i, t in enumerate(text.splitlines(), 1) if t.startswith("home_q"))
    old = text.splitlines()[line - 1]
    new = "home_q: [0.0, -3.0, 0.0, -2.2, 0.0, 1.9, 0.785]"
    expect_error(write_cell(tmp_path, text.replace(old, new)), line, "home_q joint 2 must be")


def test_home_pose_inside_the_joint_margin(tmp_path: Path) -> None:
    text = RAM_TEXT
    line = next(i for i, t in enumerate(text.splitlines(), 1) if t.startswith("home_q"))
    old = text.splitlines()[line - 1]
    new = "home_q: [0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 3.01]"  # the FR3's joint 7 ends at 3.0159
    expect_error(
        write_cell(tmp_path, text.replace(old, new)),
        line,
        "home_q joint 7 must be within [-3.0159, 3.0159] rad (the FR3's) less "
        "safety.joint_margin (0.02 rad), got 3.01",
    )


def test_a_jam_at_or_past_the_seat_is_refused(tmp_path: Path) -> None:
    text = RAM_TEXT.rstrip("\n") + "\nfaults:\n  jammed_part: 0.005\n"
    expect_error(
        write_cell(tmp_path, text),
        text.count("\n"),
        "faults.jammed_part must be less than slot.success_depth (0.005 m) to stop the part "
        "short of its seat, got 0.005",
    )
