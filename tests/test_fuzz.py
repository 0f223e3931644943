"""Bad input, fuzzed: every cell or tree file gives a valid config or one error line naming the
file and the line (and the key, where there is one); the tools exit 2 with one line.

Hypothesis draws the inputs from a fixed seed (``derandomize``), so a run is reproducible.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import math
import re
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from skills.cell import load_cell
from skills.errors import ConfigError
from skills.trees import load_tree

ROOT = Path(__file__).resolve().parents[1]
RAM_TEXT = (ROOT / "cells" / "ram.yaml").read_text(encoding="utf-8")
TREE_TEXT = (ROOT / "trees" / "insert.yaml").read_text(encoding="utf-8")
XML_TEXT = (ROOT / "trees" / "insert.xml").read_text(encoding="utf-8")
FUZZ = settings(
    max_examples=200,
    database=None,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
WORK = Path(tempfile.mkdtemp(prefix="fuzz-"))
shutil.copytree(ROOT / "cells" / "assets", WORK / "assets")  # a copy: links are refused

# values a YAML author (or a broken editor) may leave after a key
NASTY = st.sampled_from(
    [
        "nan",
        ".nan",
        ".NaN",
        ".inf",
        "-.inf",
        "1e308",
        "1e999",
        "-1e999",
        "0",
        "-0.0",
        "-1",
        "''",
        '""',
        "~",
        "null",
        "true",
        "no",
        "[]",
        "{}",
        "[1, 2",
        "{a: 1",
        "0x10",
        "0o17",
        "1_000",
        "'1'",
        "!!binary aGk=",
        "!!python/object:os.system ls",
        "*nowhere",
        "&a 1",
        "- 1",
        "9" * 5000,
        "1e-400",
        "[nan, nan, nan]",
        "[1e999, 0, 0]",
        "{xyz: [0, 0]}",
        "[[1], [2]]",
        "2001-13-45",
        "12:30:00",
        "'\\u0000'",
        '"\\x07"',
        "|\n  text",
        ">",
        "? complex",
        "[0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8]",
    ]  # fmt: skip
)
SCALAR = st.one_of(
    NASTY,
    st.integers(min_value=-(10**30), max_value=10**30).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.text(max_size=20).map(json.dumps),
)


def _lines_with_values(text: str) -> list[int]:
    return [i for i, line in enumerate(text.splitlines()) if ":" in line.split("#")[0]]


def mutate(text: str, data) -> str:
    """One of: a key's value replaced, a line deleted, duplicated, re-indented, or two lines
    swapped, or a random piece of text inserted."""
    lines = text.splitlines(keepends=True)
    kind = data.draw(st.sampled_from(["value", "delete", "duplicate", "indent", "swap", "insert"]))
    i = data.draw(st.sampled_from(_lines_with_values(text)))
    if kind == "value":
        key = lines[i].split(":", 1)[0]
        lines[i] = f"{key}: {data.draw(SCALAR)}\n"
    elif kind == "delete":
        del lines[i]
    elif kind == "duplicate":
        lines.insert(i, lines[i])
    elif kind == "indent":
        lines[i] = " " * data.draw(st.integers(0, 9)) + lines[i].lstrip()
    elif kind == "swap":
        j = data.draw(st.integers(0, len(lines) - 1))
        lines[i], lines[j] = lines[j], lines[i]
    else:
        lines.insert(i, data.draw(st.text(max_size=40)) + "\n")
    return "".join(lines)


def _write(name: str, content: str | bytes) -> Path:
    path = WORK / name
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content, encoding="utf-8", errors="surrogatepass")
    return path


def expect_config_or_one_line(load, path: Path):
    """``load(path)`` returns a config, or raises ConfigError as one line at path:line."""
    try:
        return load(path)
    except ConfigError as exc:
        message = str(exc)
        assert "\n" not in message, message
        assert re.match(re.escape(str(path)) + r":\d+: \S", message), message
        return None


def nonfinite(value, where: str = "cell"):
    """Yield where a loaded config holds a NaN or an infinity."""
    if value is None or isinstance(value, (bool, str, Path)):
        return
    if isinstance(value, (int, float)):
        if not math.isfinite(value):
            yield where
    elif isinstance(value, np.ndarray):
        if value.dtype.kind in "fc" and not np.all(np.isfinite(value)):
            yield where
    elif dataclasses.is_dataclass(value):
        for field in dataclasses.fields(value):
            yield from nonfinite(getattr(value, field.name), f"{where}.{field.name}")
    elif isinstance(value, dict):
        for key, item in value.items():
            yield from nonfinite(item, f"{where}.{key}")
    elif isinstance(value, (list, tuple)):
        for i, item in enumerate(value):
            yield from nonfinite(item, f"{where}[{i}]")


BOUNDS = {"gt": lambda v, b: v > b, "ge": lambda v, b: v >= b, "lt": lambda v, b: v < b}
BOUNDS["le"] = lambda v, b: v <= b


def out_of_bounds(value, where: str = "cell"):
    """Yield where a loaded config holds a number outside its field's declared limits."""
    if not dataclasses.is_dataclass(value):
        return
    for field in dataclasses.fields(value):
        item = getattr(value, field.name)
        numbers = item if isinstance(item, (list, tuple)) else [item]
        for n in numbers:
            if isinstance(n, (int, float)) and not isinstance(n, bool):
                for kind, holds in BOUNDS.items():
                    bound = field.metadata.get(kind)
                    if bound is not None and not holds(n, bound):
                        yield f"{where}.{field.name}"
        yield from out_of_bounds(item, f"{where}.{field.name}")


def test_out_of_bounds_finds_a_value_past_its_limit(ram_cell):
    slot = dataclasses.replace(ram_cell.slot, clearance=-0.0002)  # declared > 0
    assert list(out_of_bounds(dataclasses.replace(ram_cell, slot=slot))) == ["cell.slot.clearance"]
    assert list(out_of_bounds(ram_cell)) == []


def test_nonfinite_finds_a_nan_deep_in_a_cell(ram_cell):
    part = dataclasses.replace(ram_cell.part, mass=float("nan"))
    assert list(nonfinite(dataclasses.replace(ram_cell, part=part))) == ["cell.part.mass"]
    assert list(nonfinite(ram_cell)) == []


@FUZZ
@given(data=st.data())
def test_a_mutated_cell_file_loads_or_names_its_line(data):
    path = _write("ram.yaml", mutate(RAM_TEXT, data))
    cell = expect_config_or_one_line(load_cell, path)
    if cell is not None:  # what loads is a usable cell: finite, and every number in its limits
        assert list(nonfinite(cell)) == []
        assert list(out_of_bounds(cell)) == []


@FUZZ
@given(content=st.one_of(st.text(max_size=300), st.binary(max_size=300)))
def test_random_text_or_bytes_as_a_cell_file_is_one_line(content):
    path = _write("junk.yaml", content)
    try:
        load_cell(path)
    except ConfigError as exc:
        message = str(exc)
        assert "\n" not in message and re.match(re.escape(str(path)) + r":\d+: \S", message)
    else:
        pytest.fail("junk loaded as a cell")


@FUZZ
@given(data=st.data())
def test_a_mutated_tree_file_loads_or_names_its_line(data):
    path = _write("insert.yaml", mutate(TREE_TEXT, data))
    expect_config_or_one_line(load_tree, path)


@FUZZ
@given(data=st.data())
def test_a_mutated_xml_tree_loads_or_names_its_line(data):
    lines = XML_TEXT.splitlines(keepends=True)
    i = data.draw(st.integers(0, len(lines) - 1))
    kind = data.draw(st.sampled_from(["delete", "duplicate", "attribute", "insert"]))
    if kind == "delete":
        del lines[i]
    elif kind == "duplicate":
        lines.insert(i, lines[i])
    elif kind == "attribute":
        value = data.draw(SCALAR).replace('"', "")
        lines[i] = re.sub(r'="[^"]*"', lambda _: f'="{value}"', lines[i], count=1)
    else:
        lines.insert(i, data.draw(st.text(max_size=40)) + "\n")
    path = _write("insert.xml", "".join(lines))
    expect_config_or_one_line(load_tree, path)


@FUZZ
@given(content=st.one_of(st.text(max_size=300), st.binary(max_size=300)))
def test_random_text_or_bytes_as_a_tree_file_is_one_line(content):
    for name in ("junk.yaml", "junk.xml"):
        path = _write(name, content)
        expect_config_or_one_line(load_tree, path)


# --------------------------------------------------------------------------- the tools


def _tool(name: str):
    spec = importlib.util.spec_from_file_location(f"tool_{name}", ROOT / "tools" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.main


def _run(name: str, argv: list[str], capsys) -> tuple[int, list[str]]:
    try:
        code = _tool(name)(argv)
    except SystemExit as exc:  # argparse
        code = exc.code
    err = capsys.readouterr().err.strip().splitlines()
    assert not any("Traceback" in line for line in err), err
    return code, err


JUNK_CELL = settings(max_examples=15, deadline=None, derandomize=True, database=None)
CELL_TOOLS = [
    ("run", ["trees/insert.yaml", "--cell"]),
    ("teach", ["--cell"]),
    ("calibrate", ["--cell"]),
    ("train", ["--episodes", "1", "--cell"]),
    ("evaluate", ["--study", "ablation", "--trials", "1", "--cell"]),
    ("bench", ["robot", "--cell"]),
]


@JUNK_CELL
@given(content=st.one_of(st.binary(min_size=1, max_size=200), st.text(min_size=1, max_size=200)))
def test_every_tool_answers_a_junk_cell_file_with_one_line_and_exit_2(content):
    import contextlib
    import io

    path = _write("tool-junk.yaml", content)
    for name, argv in CELL_TOOLS:
        err = io.StringIO()
        with contextlib.redirect_stderr(err):
            try:
                code = _tool(name)([*argv, str(path)])
            except SystemExit as exc:
                code = exc.code
        lines = err.getvalue().strip().splitlines()
        assert code == 2, (name, lines)
        assert len(lines) == 1 and lines[0].startswith(f"error: {path}:"), (name, lines)


@pytest.mark.parametrize(
    ("name", "argv", "says"),
    [
        (
            "run",
            ["--cell", "ram", "trees/none.yaml"],
            "trees/none.yaml: no such file, and no shipped tree",
        ),
        (
            "run",
            ["trees/insert.yaml", "--cell", "cells/none.yaml"],
            "cells/none.yaml: no such file",
        ),
        ("run", ["--cell", "ram", "trees/insert.yaml", "--policy", "none.json"], "tools/train.py"),
        ("run", ["--cell", "ram", "trees/insert.yaml", "--teach", "nowhere"], "tools/teach.py"),
        ("run", ["--cell", "ram", "trees/insert.yaml", "--seed", "-1"], "must be >= 0"),
        (
            "run",
            ["--cell", "ram", "trees/insert.yaml", "--bogus"],
            "unrecognized arguments: --bogus",
        ),
        ("teach", ["--cell", "cells/ram.yaml"], "pass --force to replace it"),
        ("calibrate", ["--cell", "cells/none.yaml"], "cells/none.yaml: no such file"),
        ("calibrate", ["--cell", "cells/ram.yaml", "--poses", "11"], "at least 12"),
        ("train", ["--cell", "cells/ram.yaml", "--episodes", "0"], "episodes"),
        ("evaluate", ["--study", "nope"], "invalid choice: 'nope'"),
        ("bench", ["soak", "--trials", "0"], "must be >= 1"),
    ],
)
def test_the_tools_answer_bad_arguments_with_one_clear_line(name, argv, says, capsys, monkeypatch):
    monkeypatch.chdir(ROOT)
    code, err = _run(name, argv, capsys)
    assert code == 2, err
    assert says in err[-1], err
