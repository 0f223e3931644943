"""numba's cache of the compiled loops, kept true to every source file they run.

numba keys a cached function on its own file alone: a function that calls one in another file
(the simulated arm's ``run`` calls the servo law, which calls the limits, the impedance and
the trajectory) keeps running the old callee after that file changes. :func:`refresh` checks a
digest of all the files a loop is compiled from, stored beside numba's cache, and on any
change empties the cache of every compiled function in them, so the next call compiles anew.
"""

from __future__ import annotations

import contextlib
import hashlib
import inspect
from pathlib import Path

from skills.files import write_atomic

DIGEST_FILE = "skills-compiled-{entry}.sha256"


def _cached(modules) -> list:
    """The numba functions of ``modules`` that keep an on-disk cache."""
    found = []
    for module in modules:
        for value in vars(module).values():
            cache = getattr(getattr(value, "_cache", None), "_cache_file", None)
            if cache is not None and getattr(value, "__module__", None) == module.__name__:
                found.append(value)
    return found


def sources_digest(modules) -> str:
    """Return the SHA-256 of the modules' source files, in the order given."""
    digest = hashlib.sha256()
    for module in modules:
        digest.update(Path(inspect.getfile(module)).read_bytes())
    return digest.hexdigest()


def refresh(entry: str, modules) -> bool:
    """Empty the cache of every compiled function of ``modules`` if any of their source files
    changed since ``entry`` (a loop's name) last checked; return whether it did."""
    functions = _cached(modules)
    if not functions:  # numba's cache is off (or nothing is compiled with cache=True)
        return False
    folder = Path(functions[0]._cache._cache_path)
    stored = folder / DIGEST_FILE.format(entry=entry)
    digest = sources_digest(modules)
    try:
        if stored.read_text().strip() == digest:
            return False
    except OSError:
        pass  # never checked, or unreadable: check now
    for function in functions:
        function._cache.flush()
    # a read-only install: it compiles in memory and checks again next time
    with contextlib.suppress(OSError):
        write_atomic(stored, digest + "\n")
    return True


def is_cached(function) -> bool:
    """Return whether numba's cache holds a compiled ``function`` for its current source (if
    not, its first call compiles it, ~15 s)."""
    try:
        return bool(function._cache._cache_file._load_index())
    except (AttributeError, OSError):  # another numba layout: say nothing rather than guess
        return True
