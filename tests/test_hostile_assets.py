"""A cell's assets are regular PNG files inside its folder, of a sane size: nothing else is read."""

from __future__ import annotations

from skills.assembly import part_cells

import re
import shutil
import struct
import zlib
from pathlib import Path

import pytest

from skills.cell import MAX_TEXTURE_PX, load_cell
from skills.errors import ConfigError
from tests.conftest import ROOT

CELL = (ROOT / "cells" / "ram.yaml").read_text()
TEXTURE_LINE = next(i + 1 for i, line in enumerate(CELL.splitlines()) if "texture:" in line)


def _png(width: int, height: int, body: bytes | None = None) -> bytes:
    """A PNG's signature and header chunk for a ``width`` x ``height`` image, then ``body``."""
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    chunk = struct.pack(">I", len(ihdr)) + b"IHDR" + ihdr
    chunk += struct.pack(">I", zlib.crc32(b"IHDR" + ihdr))
    return b"\x89PNG\r\n\x1a\n" + chunk + (body if body is not None else b"")


def _cell(tmp_path: Path, texture: str) -> Path:
    folder = tmp_path / "cell"
    shutil.copytree(ROOT / "cells" / "assets", folder / "assets")
    path = folder / "ram.yaml"
    path.write_text(CELL.replace("texture: assets/motherboard.png", f"texture: {texture}"))
    return path


def _refused(path: Path, says: str) -> None:
    with pytest.raises(ConfigError) as info:
        load_cell(path)
    message = str(info.value)
    assert message.startswith(f"{path}:{TEXTURE_LINE}: board.texture "), message
    assert says in message and "\n" not in message


def test_a_path_out_of_the_cells_folder_is_refused(tmp_path):
    _refused(_cell(tmp_path, "../../../../etc/passwd"), "must be a path inside the cell's folder")


def test_an_absolute_path_is_refused(tmp_path):
    _refused(_cell(tmp_path, "/etc/passwd"), "must be a path inside the cell's folder")


def test_a_link_is_refused_even_to_a_good_image(tmp_path):
    path = _cell(tmp_path, "assets/board.png")
    (path.parent / "assets" / "board.png").symlink_to(path.parent / "assets" / "motherboard.png")
    _refused(path, "is a link")


def test_a_linked_folder_is_refused(tmp_path):
    path = _cell(tmp_path, "shared/motherboard.png")
    (path.parent / "shared").symlink_to(ROOT / "cells" / "assets", target_is_directory=True)
    _refused(path, "is a link")


@pytest.mark.parametrize(
    ("content", "says"),
    [
        (b"root:x:0:0:root:/root:/bin/bash\n", "must be a PNG image"),
        (_png(MAX_TEXTURE_PX + 1, 4), f"at most {MAX_TEXTURE_PX} px a side"),
        (_png(100_000, 100_000), "100000x100000 px"),
        (_png(64, 64, b"\x00\x00\x00\x04IDATjunk"), "cannot be decoded"),
    ],
    ids=["text", "too-wide", "huge", "damaged"],
)
def test_a_file_that_is_not_a_sane_png_is_refused_before_it_is_decoded(tmp_path, content, says):
    path = _cell(tmp_path, "assets/board.png")
    (path.parent / "assets" / "board.png").write_bytes(content)
    _refused(path, says)


def test_a_device_is_refused(tmp_path):
    _refused(_cell(tmp_path, "../../../../dev/zero"), "must be a path inside the cell's folder")
    path = _cell(tmp_path / "b", "assets/zero.png")
    (path.parent / "assets" / "zero.png").symlink_to("/dev/zero")
    _refused(path, "is a link")


def test_the_shipped_cells_pass():
    for cell in part_cells(ROOT / "cells"):
        assert re.search(r"texture: assets/", cell.read_text())
        load_cell(cell)
