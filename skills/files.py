"""Writing files so that a crash never leaves half of one: temporary file, then rename."""

from __future__ import annotations

import io
import json
import os
import shutil
import tempfile
from pathlib import Path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_atomic(path: Path, data: bytes | str) -> Path:
    """Write ``data`` to ``path`` through a temporary file in the same folder, then rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data.encode() if isinstance(data, str) else data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_umask())  # as an ordinary file would be, not mkstemp's 0600
        os.replace(tmp, path)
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


def replace_folder(tmp: Path, target: Path) -> None:
    """Put the complete folder ``tmp`` in place of ``target`` (renames only; no half state).

    The old folder, if any, is renamed aside first and removed only once the new one is in place.
    """
    tmp, target = Path(tmp), Path(target)
    os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp makes it 0700
    old = None
    if target.exists():
        old = target.with_name(f".{target.name}.old")
        if old.exists():
            shutil.rmtree(old)
        os.replace(target, old)
    os.replace(tmp, target)
    if old is not None:
        shutil.rmtree(old)
