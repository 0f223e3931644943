"""The trees and cells shipped with the package, found wherever it is installed.

A wheel carries the project's top-level ``trees/`` and ``cells/`` as package data under
``skills/_shipped/`` (``setup.py`` copies them in at build time), read here with
:mod:`importlib.resources`. A source checkout (an editable install, or ``tools/*.py`` run from
the clone) has no copy: there the folders themselves are read.

A tool's ``--cell`` or tree argument may be a path or a shipped name: ``ram`` is
``cells/ram.yaml``, ``insert`` is ``trees/insert.yaml``, ``baselines/teach_direct`` its
baseline.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from skills.errors import ConfigError

KINDS = {"trees": (".yaml", ".xml"), "cells": (".yaml",)}


def shipped(kind: str) -> Path:
    """Return the folder of the shipped ``trees`` or ``cells``.

    Raises:
        ValueError: ``kind`` is neither.
    """
    if kind not in KINDS:
        raise ValueError(f"shipped data is 'trees' or 'cells', not '{kind}'")
    packaged = resources.files("skills") / "_shipped" / kind
    if packaged.is_dir():
        return Path(str(packaged))
    return Path(__file__).resolve().parents[1] / kind


def names(kind: str) -> list[str]:
    """Return the shipped names of ``kind`` (``ram``, ``insert``, ``baselines/teach_direct``),
    each once (``insert`` is a YAML and an XML file: the name alone gives the YAML)."""
    root = shipped(kind)
    files = (p for p in root.rglob("*") if p.suffix in KINDS[kind])
    if kind == "cells":  # a cell is a top-level YAML file; teach/ and policy/ are its data
        files = (p for p in root.glob("*.yaml"))
    return sorted({p.relative_to(root).with_suffix("").as_posix() for p in files})


def find(kind: str, name_or_path: str | Path) -> Path:
    """Return the file a tool's argument names: an existing path, or a shipped name.

    Raises:
        ConfigError: neither a file nor a shipped name; the message lists the shipped ones.
    """
    path = Path(name_or_path)
    if path.is_file():
        return path
    found = _shipped_file(kind, path.as_posix())
    if found is not None:
        return found
    what = "tree" if kind == "trees" else "cell"
    raise ConfigError(
        f"{name_or_path}: no such file, and no shipped {what} of that name; shipped: "
        f"{', '.join(names(kind))}"
    )


def _shipped_file(kind: str, name: str) -> Path | None:
    """The shipped file of that name (``insert``, ``insert.xml``, ``trees/insert.yaml``)."""
    root = shipped(kind)
    if name.startswith(f"{kind}/"):  # the clone's own path, as the README writes it
        name = name[len(kind) + 1 :]
    for suffix in ("", *KINDS[kind]):
        candidate = root / f"{name}{suffix}"
        if candidate.is_file() and (suffix or candidate.suffix in KINDS[kind]):
            return candidate
    return None


def is_installed(path: Path) -> bool:
    """Return whether ``path`` lies in the installed package's own copy of the shipped data
    (where a tool must not write: an upgrade would replace it)."""
    packaged = resources.files("skills") / "_shipped"
    if not packaged.is_dir():
        return False
    return Path(str(packaged)).resolve() in Path(path).resolve().parents


def tree(name: str) -> Path:
    """Return a shipped tree file by name (``insert``, ``baselines/teach_spiral``), never a
    file of that name in the current folder.

    Raises:
        ConfigError: no shipped tree has that name.
    """
    found = _shipped_file("trees", name)
    if found is None:
        raise ConfigError(
            f"{name}: no shipped tree of that name; shipped: {', '.join(names('trees'))}"
        )
    return found
