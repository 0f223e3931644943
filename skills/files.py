"""Writing files so that a crash never leaves half of one: temporary file, then rename."""

from __future__ import annotations

import contextlib
import datetime
import fcntl
import hashlib
import io
import itertools
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path

from skills.errors import BusyError


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_atomic(path: Path, data: bytes | str) -> Path:
    """Write ``data`` to ``path`` through a temporary file in the same folder, then rename.

    Raises:
        OSError: the write failed (a full disk, say); it names ``path``, and the old file, if
            any, is still there.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    except OSError as exc:
        raise OSError(exc.errno, exc.strerror, str(path)) from exc
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data.encode() if isinstance(data, str) else data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_umask())  # as an ordinary file would be, not mkstemp's 0600
        os.replace(tmp, path)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise OSError(exc.errno, exc.strerror, str(path)) from exc
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def save_figure_atomic(fig, path: Path, dpi: int = 110) -> Path:
    """Save a matplotlib figure as PNG, atomically (a crash leaves the old picture or none)."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi)
    return write_atomic(path, buffer.getvalue())


def write_json_atomic(path: Path, obj) -> Path:
    """Write ``obj`` as indented JSON, atomically."""
    return write_atomic(path, json.dumps(obj, indent=2) + "\n")


def _aside(target: Path) -> Path:
    return target.with_name(f".{target.name}.old")


def recover_folder(target: Path) -> bool:
    """Put back the old folder a replacement left aside, if it was stopped between its two
    renames (the target gone, the old one still aside); return whether it did."""
    target, old = Path(target), _aside(Path(target))
    if target.exists() or not old.is_dir():
        return False
    os.replace(old, target)
    return True


def remove_stale_temporaries(target: Path, keep: Path | None = None) -> list[Path]:
    """Remove the temporary folders ``.<name>.*`` that replacements of ``target`` stopped
    before their end left behind (not ``keep``, nor the folder aside); return them. Call it
    holding the right to write ``target`` (:func:`writing`), so no replacement is under way."""
    target = Path(target)
    removed = []
    for folder in sorted(target.parent.glob(f".{target.name}.*")):
        if folder.is_dir() and folder != keep and folder != _aside(target):
            shutil.rmtree(folder, ignore_errors=True)
            removed.append(folder)
    return removed


def replace_folder(tmp: Path, target: Path) -> None:
    """Put the complete folder ``tmp`` in place of ``target`` (renames only; no half state).

    The old folder, if any, is renamed aside first and removed only once the new one is in
    place. Stopped between the two renames, the old folder is still aside, and
    :func:`recover_folder` (which every reader and the next replacement call) puts it back.
    """
    tmp, target = Path(tmp), Path(target)
    os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp makes it 0700
    recover_folder(target)
    old = None
    if target.exists():
        old = _aside(target)
        if old.exists():
            shutil.rmtree(old)
        os.replace(target, old)
    os.replace(tmp, target)
    if old is not None:
        shutil.rmtree(old)


def new_folder(root: Path, stem: str) -> Path:
    """Create and return a folder of ``root`` named ``stem`` that no one else has: the name
    is claimed by an atomic ``mkdir``, and a name taken (two runs started in the same second)
    gets a suffix, ``stem-2``, ``stem-3``, ..."""
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    for n in itertools.count(1):
        folder = root / (stem if n == 1 else f"{stem}-{n}")
        try:
            folder.mkdir()
        except FileExistsError:
            continue
        return folder
    raise AssertionError("unreachable")  # itertools.count never ends


def _lock_path(path: Path) -> Path:
    return path.with_name(f".{path.name}.lock")


@contextlib.contextmanager
def writing(path: Path, what: str):
    """Hold the right to write ``path`` (a file or a folder) while the block runs.

    The lock is an ``flock`` on ``.<name>.lock`` beside it, which the system releases when the
    holder ends, however it ends (a killed writer leaves no stale lock). The file names the
    holder for the writer that finds it taken.

    Args:
        path: the output.
        what: what it is, for the message ("policy", "teach data", "study").

    Raises:
        BusyError: another process is writing it (the message names the process).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(_lock_path(path), "a+") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            f.seek(0)
            holder = f.read().strip() or "another process"
            raise BusyError(
                f"{path}: the {what} is being written by {holder}; wait for it to finish, or "
                "write elsewhere"
            ) from None
        f.seek(0)
        f.truncate()
        started = datetime.datetime.now().isoformat(timespec="seconds")
        f.write(f"process {os.getpid()} ({' '.join(sys.argv) or 'python'}), since {started}")
        f.flush()
        try:
            yield path
        finally:
            f.truncate(0)
            fcntl.flock(f, fcntl.LOCK_UN)


def file_digest(paths) -> str:
    """Return the SHA-256 of the files' contents, in the order given (names not included)."""
    digest = hashlib.sha256()
    for path in paths:
        with open(path, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                digest.update(block)
    return digest.hexdigest()
