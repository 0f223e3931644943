"""YAML -> frozen dataclasses with errors that name the file, line, key path and value.

A schema is a frozen dataclass whose fields carry their limits and unit in ``metadata``
(see :func:`spec`). :func:`parse` walks a YAML node tree composed with line marks, so every
message can point at the line an integrator has to edit.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import stat
import types
import typing
from pathlib import Path
from typing import Any

import yaml

from skills.errors import ConfigError


def spec(
    doc: str,
    unit: str = "",
    *,
    default: Any = dataclasses.MISSING,
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
    choices: tuple[str, ...] | None = None,
) -> Any:
    """Declare a schema field with its documentation, unit and allowed range.

    A field with a ``default`` may be left out of the file; in the dataclass it is keyword-only,
    so optional and required fields can stay in the order the reference lists them.
    """
    meta = {"doc": doc, "unit": unit, "gt": gt, "ge": ge, "lt": lt, "le": le, "choices": choices}
    if default is dataclasses.MISSING:
        return dataclasses.field(metadata=meta)
    return dataclasses.field(default=default, kw_only=True, metadata=meta)


class Source:
    """Where a value came from: the file and a map from key path to line."""

    def __init__(self, path: Path, lines: dict[str, int]):
        self.path = path
        self.lines = lines

    def error(self, key: str, message: str) -> ConfigError:
        """Return a ConfigError located at ``key`` (or at its nearest parent that has a line)."""
        probe = key
        while probe and probe not in self.lines:
            probe = probe.rpartition(".")[0]
        line = self.lines.get(probe, 1)
        where = f"{key} " if key else ""
        return ConfigError(f"{self.path}:{line}: {where}{message}")


MAX_FILE_BYTES = 2**20  # a cell or tree file is a few KB; this is 250 times the largest
MAX_NODES = 20_000  # YAML nodes once aliases are expanded (a cell has ~400, a tree ~150)
MAX_DEPTH = 64  # nesting of mappings and lists (a cell nests 4 deep, a tree ~8)


def read_input(path: Path, limit: int = MAX_FILE_BYTES) -> bytes:
    """Return the bytes of a cell or tree file: a regular file of at most ``limit`` bytes.

    Raises:
        ConfigError: missing, unreadable, not a regular file (a device, a pipe, a folder) or
            too large; read no further than the limit either way.
    """
    path = Path(path)
    try:
        info = os.stat(path)
        if not stat.S_ISREG(info.st_mode):
            raise ConfigError(f"{path}: cannot read: not a regular file (a device, pipe or folder)")
        if info.st_size > limit:
            raise ConfigError(
                f"{path}:1: cannot read: {info.st_size} bytes, over the {limit} a file may have"
            )
        with open(path, "rb") as f:
            data = f.read(limit + 1)
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if len(data) > limit:  # it grew while being read
        raise ConfigError(f"{path}:1: cannot read: over the {limit} bytes a file may have")
    return data


def _check_extent(node: yaml.Node, path: Path) -> None:
    """Refuse a YAML node tree that expands (aliases counted each time) past ``MAX_NODES`` or
    nests deeper than ``MAX_DEPTH``: walked without recursion, stopping at the cap, so an
    alias bomb costs no more than the cap."""
    stack = [(node, 1)]
    count = 0
    while stack:
        item, depth = stack.pop()
        count += 1
        line = item.start_mark.line + 1
        if count > MAX_NODES:
            raise ConfigError(
                f"{path}:{line}: more than {MAX_NODES} YAML values once its aliases are "
                "expanded; a cell or tree file has a few hundred"
            )
        if depth > MAX_DEPTH:
            raise ConfigError(f"{path}:{line}: nested more than {MAX_DEPTH} deep")
        if isinstance(item, yaml.MappingNode):
            stack.extend((n, depth + 1) for pair in item.value for n in pair)
        elif isinstance(item, yaml.SequenceNode):
            stack.extend((n, depth + 1) for n in item.value)


def compose(path: Path) -> tuple[yaml.Node | None, Source]:
    """Read ``path`` and compose its YAML node tree; syntax errors become ConfigError."""
    data = read_input(path)
    try:
        # universal newlines, as Path.read_text, so YAML lines are editor lines
        text = data.decode("utf-8").replace("\r\n", "\n").replace("\r", "\n")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise ConfigError(
            f"{path}:{line}: cannot read: not UTF-8 text (byte {data[exc.start]:#04x})"
        ) from None
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.reader.ReaderError as exc:  # a control character; no mark, only a position
        line = text.count("\n", 0, exc.position) + 1
        raise ConfigError(
            f"{path}:{line}: invalid YAML: unacceptable character #x{exc.character:04x}"
        ) from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = mark.line + 1 if mark else 1
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        context = getattr(exc, "context", None)
        start = getattr(exc, "context_mark", None)
        opened = context and context.startswith(("while parsing a flow", "while scanning a quoted"))
        if opened and start is not None and start.line + 1 != line:
            # e.g. an unclosed [ or {: say where it was opened, and where that showed
            context = f"{context} (line {start.line + 1})"
            line = start.line + 1
        problem = f"{context}; {problem}" if context else problem
        raise ConfigError(f"{path}:{line}: invalid YAML: {problem}") from None
    except RecursionError:
        raise ConfigError(f"{path}:1: invalid YAML: nested too deeply") from None
    if node is not None:
        _check_extent(node, path)
    return node, Source(path, {})


def _line(node: yaml.Node) -> int:
    return node.start_mark.line + 1


def _kind(node: yaml.Node) -> str:
    return "a list" if isinstance(node, yaml.SequenceNode) else "a mapping"


def _scalar(node: yaml.Node, key: str, src: Source, expected: str = "a single value") -> Any:
    if not isinstance(node, yaml.ScalarNode):
        raise src.error(key, f"must be {expected}, got {_kind(node)}")
    try:
        return _construct(node)
    except _CONSTRUCT_ERRORS as exc:
        problem = getattr(exc, "problem", None) or str(exc)
        raise src.error(key, f"cannot be read ({problem}), got {node.value!r}") from None


# What constructing a scalar can raise: a bad tag (YAMLError), an invalid date such as
# 2001-13-45, an int of more than 4300 digits or an explicit !!int/!!float tag (ValueError).
_CONSTRUCT_ERRORS = (yaml.YAMLError, ValueError, TypeError, OverflowError)


# YAML 1.1 (PyYAML) reads 1e308 as text, for want of a dot; YAML 1.2 and JSON as a number
_EXPONENT_FLOAT = re.compile(r"^[-+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)[eE][-+]?[0-9]+$")


def _construct(node: yaml.ScalarNode) -> Any:
    if (
        node.style is None
        and node.tag == "tag:yaml.org,2002:str"
        and _EXPONENT_FLOAT.match(node.value)
    ):
        return float(node.value)
    loader = yaml.SafeLoader("")
    try:
        return loader.construct_object(node, deep=True)
    finally:
        loader.dispose()


def _num(value: float) -> str:
    """Format a number exactly (``:g`` would print 3000.0001 as 3000), without a trailing .0."""
    text = repr(value)
    return text[:-2] if text.endswith(".0") else text


def _describe(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _check_number(value: Any, key: str, meta: dict, src: Source) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise src.error(key, f"must be a number, got {_describe(value)}")
    try:
        value = float(value)
    except OverflowError:
        raise src.error(key, f"must be a finite number, got {_describe(value)}") from None
    unit = f" {meta.get('unit')}" if meta.get("unit") else ""
    if not math.isfinite(value):
        raise src.error(key, f"must be a finite number, got {value}")
    for name, sign, ok in (
        ("gt", ">", lambda b: value > b),
        ("ge", ">=", lambda b: value >= b),
        ("lt", "<", lambda b: value < b),
        ("le", "<=", lambda b: value <= b),
    ):
        bound = meta.get(name)
        if bound is not None and not ok(bound):
            raise src.error(key, f"must be {sign} {_num(bound)}{unit}, got {_num(value)}")
    return value


def _convert(node: yaml.Node, hint: Any, key: str, meta: dict, src: Source) -> Any:
    origin = typing.get_origin(hint)
    if dataclasses.is_dataclass(hint):
        return _build(node, hint, key, src)
    if origin is tuple:
        args = typing.get_args(hint)
        if not isinstance(node, yaml.SequenceNode):
            n = "" if len(args) == 2 and args[1] is Ellipsis else f" of {len(args)} items"
            if isinstance(node, yaml.MappingNode):
                raise src.error(key, f"must be a list{n}, got a mapping")
            raise src.error(key, f"must be a list{n}, got {_describe(_scalar(node, key, src))}")
        if len(args) == 2 and args[1] is Ellipsis:
            if not node.value:
                raise src.error(key, "must not be empty")
            items = [(args[0], child) for child in node.value]
        else:
            if len(node.value) != len(args):
                raise src.error(key, f"must have {len(args)} items, got {len(node.value)}")
            items = list(zip(args, node.value, strict=False))
        out = []
        for i, (arg, child) in enumerate(items):
            src.lines.setdefault(f"{key}[{i}]", _line(child))
            out.append(_convert(child, arg, f"{key}[{i}]", meta, src))
        return tuple(out)
    expected = {
        float: "a number",
        int: "a whole number",
        bool: "true or false",
        str: "a non-empty text",
    }.get(hint, "a single value")
    value = _scalar(node, key, src, expected)
    if hint is float:
        return _check_number(value, key, meta, src)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise src.error(key, f"must be a whole number, got {_describe(value)}")
        return int(_check_number(value, key, meta, src))
    if hint is bool:
        if not isinstance(value, bool):
            raise src.error(key, f"must be true or false, got {_describe(value)}")
        return value
    if hint is str:
        if not isinstance(value, str) or not value:
            raise src.error(key, f"must be a non-empty text, got {_describe(value)}")
        choices = meta.get("choices")
        if choices and value not in choices:
            raise src.error(key, f"must be one of {', '.join(choices)}; got {value!r}")
        return value
    raise TypeError(f"unsupported schema type {hint!r} at {key}")


def _build(node: yaml.Node | None, cls: type, key: str, src: Source) -> Any:
    fields = {f.name: f for f in dataclasses.fields(cls) if not f.metadata.get("internal")}
    hints = typing.get_type_hints(cls)
    if node is None or (isinstance(node, yaml.ScalarNode) and node.value == "" and key == ""):
        raise src.error(key, "is empty; expected a mapping with keys: " + ", ".join(fields))
    if not isinstance(node, yaml.MappingNode):
        what = (
            _kind(node)
            if not isinstance(node, yaml.ScalarNode)
            else _describe(_scalar(node, key, src))
        )
        raise src.error(key, f"must be a mapping with keys {', '.join(fields)}; got {what}")
    given: dict[str, yaml.Node] = {}
    for key_node, value_node in node.value:
        if isinstance(key_node, yaml.ScalarNode):
            try:
                name = _construct(key_node)
            except _CONSTRUCT_ERRORS:
                name = None  # e.g. a merge key (<<) or a bad date: never a field name
            label = key_node.value
        else:
            name, label = None, "[...]" if isinstance(key_node, yaml.SequenceNode) else "{...}"
        path = f"{key}.{label}" if key else str(label)
        src.lines[path] = _line(key_node)
        if not isinstance(name, str) or name not in fields:
            raise src.error(
                path,
                f"is not a known key; allowed under {key or 'the top level'}: " + ", ".join(fields),
            )
        if name in given:
            raise src.error(path, "appears twice")
        given[name] = value_node
    values = {}
    for name, field in fields.items():
        path = f"{key}.{name}" if key else name
        if name not in given:
            if (
                field.default is dataclasses.MISSING
                and field.default_factory is dataclasses.MISSING
            ):
                raise src.error(
                    key, f"is missing the required key '{name}' ({field.metadata.get('doc', '')})"
                )
            continue
        hint = hints[name]
        if isinstance(hint, types.UnionType) or typing.get_origin(hint) is typing.Union:
            args = [a for a in typing.get_args(hint) if a is not type(None)]
            if isinstance(given[name], yaml.ScalarNode) and given[name].tag.endswith(":null"):
                values[name] = None
                continue
            hint = args[0]
        values[name] = _convert(given[name], hint, path, dict(field.metadata), src)
    return cls(**values)


def parse(path: str | Path, cls: type) -> tuple[Any, Source]:
    """Load ``path`` as an instance of the schema dataclass ``cls``.

    Raises:
        ConfigError: the file is missing, not YAML, or does not match the schema.
    """
    path = Path(path)
    node, src = compose(path)
    return _build(node, cls, "", src), src


def _optional(hint: Any) -> Any:
    """Return the type of ``X | None``'s value, X; any other hint as it is."""
    if isinstance(hint, types.UnionType) or typing.get_origin(hint) is typing.Union:
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if len(args) == 1:
            return args[0]
    return hint


def describe_schema(cls: type, prefix: str = "") -> list[tuple[str, str, str, str]]:
    """Return (key path, type, unit and limits, doc) for every field of a schema, depth first.

    A section that may be left out reads ``optional`` in the unit column; a value that may be
    left out gives its default there.
    """
    rows = []
    hints = typing.get_type_hints(cls)
    for field in dataclasses.fields(cls):
        if field.metadata.get("internal"):
            continue
        path = f"{prefix}{field.name}"
        hint = hints[field.name]
        if dataclasses.is_dataclass(_optional(hint)):
            note = "" if field.default is dataclasses.MISSING else "optional"
            rows.append((path, "mapping", note, field.metadata.get("doc", "")))
            rows.extend(describe_schema(_optional(hint), path + "."))
            continue
        meta = field.metadata
        limits = [
            f"{s} {meta[k]:g}"
            for k, s in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<="))
            if meta.get(k) is not None
        ]
        if meta.get("choices"):
            limits.append("one of " + ", ".join(meta["choices"]))
        unit = " ".join([meta.get("unit", "")] + limits).strip()
        if field.default is None:
            unit = f"{unit}; optional".strip("; ")
        elif field.default is not dataclasses.MISSING:
            default = list(field.default) if isinstance(field.default, tuple) else field.default
            unit = f"{unit}; default {default}".strip("; ")
        name = getattr(hint, "__name__", str(hint)).replace("typing.", "")
        if isinstance(hint, types.UnionType):  # float | None: a value, or null for none
            args = [a for a in typing.get_args(hint) if a is not type(None)]
            name = " or ".join(a.__name__ for a in args) + " or null"
        rows.append((path, str(name), unit, meta.get("doc", "")))
    return rows
