"""The static check of a tree file (``tools/run.py TREE --check``): what loading it does not
refuse, but a run would get wrong.

A port wired to a key nothing writes reads as if it were left out, so a misspelt key, or a
writer's output port left out, falls back silently (an ``IsInserted`` then says "not seated"). A
key written and never read is the other half of the same typo. Both are reported where the
file says them, with the keys that are there; so is a key written as one type and read as
another. (Unknown types and ports, bad literals and literals outside a node's range are load
errors already.)
"""

from __future__ import annotations

import difflib
import typing
from pathlib import Path

import py_trees

from skills.trees.build import KeyUse
from skills.trees.yaml_tree import load_tree

# Keys the run itself reads once the tree has ended (skills.apps.runner.attempt_counts: the
# summary's steps and presses, both fine-insert attempts): written, they are read.
READ_BY_THE_RUN = ("steps", "steps2", "presses", "presses2")


class Problem(typing.NamedTuple):
    """One thing wrong, where the file says it."""

    file: Path
    line: int
    message: str

    def __str__(self) -> str:
        return f"{self.file}:{self.line}: {self.message}"


def check_file(path: Path) -> tuple[py_trees.behaviour.Behaviour, list[Problem], list[Problem]]:
    """Load a tree file and check its keys; return the tree, its problems (a key read that no
    node writes, a key read as another type than it is written) and its notes (a key written
    that no node reads: harmless, an output for the log and Groot2, but maybe a typo).

    Raises:
        ConfigError: the file does not load (as :func:`load_tree`).
    """
    py_trees.blackboard.Blackboard.clear()
    uses: list[KeyUse] = []
    root = load_tree(path, uses)
    problems, notes = key_problems(uses)
    return root, problems, notes


def _where(use: KeyUse) -> str:
    return f"{use.node} (port '{use.port}')"


def _type_name(t) -> str:
    args = typing.get_args(t) or (t,)
    return " or ".join(getattr(a, "__name__", str(a)) for a in args)


def _fits(written, read) -> bool:
    """Whether a value of type ``written`` is one a port of type ``read`` takes."""
    return set(typing.get_args(written) or (written,)) <= set(typing.get_args(read) or (read,))


def key_problems(uses: list[KeyUse]) -> tuple[list[Problem], list[Problem]]:
    """Return (problems, notes) of the tree's keys: read and never written, or read as another
    type than written (problems); written and never read (notes). A port inside a subtree is
    reported once, for all its instances."""
    writers = {u.key: u for u in uses if u.writes}
    readers = {u.key: u for u in uses if not u.writes}
    written = sorted({u.written for u in writers.values()})
    read = sorted({u.written for u in readers.values()})
    problems, notes, seen = [], [], set()
    for use in uses:
        at = (use.file.path, use.line, use.port)
        if at in seen:
            continue
        if use.writes and use.key not in readers and use.key not in READ_BY_THE_RUN:
            seen.add(at)
            notes.append(
                Problem(
                    use.file.path,
                    use.line,
                    f"key '{use.written}' is written by {_where(use)} and no node reads it"
                    + _hint(use.written, read, ""),
                )
            )
        elif not use.writes and use.key not in writers:
            seen.add(at)
            problems.append(
                Problem(
                    use.file.path,
                    use.line,
                    f"key '{use.written}' is read by {_where(use)} but no node writes it: the "
                    f"port reads as if left out (its default or the cell's)"
                    + _hint(use.written, written, "written"),
                )
            )
        elif not use.writes and not _fits(writers[use.key].data_type, use.data_type):
            seen.add(at)
            w = writers[use.key]
            problems.append(
                Problem(
                    use.file.path,
                    use.line,
                    f"key '{use.written}' is read by {_where(use)} as "
                    f"{_type_name(use.data_type)}, but {_where(w)} writes it as "
                    f"{_type_name(w.data_type)} ({w.file.path}:{w.line})",
                )
            )
    order = lambda p: (str(p.file), p.line)  # noqa: E731
    return sorted(problems, key=order), sorted(notes, key=order)


def _hint(key: str, others: list[str], done: str) -> str:
    """The keys on the other side (``done``: what was done with them; "" lists none) and the
    closest to ``key``."""
    close = difflib.get_close_matches(key, others, n=1)
    mean = f" (did you mean '{close[0]}'?)" if close else ""
    if not done:
        return mean
    if not others:
        return f" (no key is {done})"
    return f"; keys {done}: {', '.join(others)}{mean}"
