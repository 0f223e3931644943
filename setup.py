"""Build hook: the wheel carries the project's top-level ``trees/`` and ``cells/`` as package
data under ``skills/_shipped/`` (read by :mod:`skills.resources`). The folders stay where
they are in the source tree; an editable install reads them there."""

from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

SHIPPED = ("trees", "cells")
SUFFIXES = {".yaml", ".xml", ".json", ".npz", ".png"}  # trees, cells, teach data, tables


class BuildWithShipped(build_py):
    """build_py, then copy the shipped folders into the built package."""

    def run(self):
        super().run()
        if getattr(self, "editable_mode", False):
            return
        for folder in SHIPPED:
            if not any(Path(folder).rglob("*.yaml")):
                raise SystemExit(
                    f"{Path(folder).resolve()}: no shipped {folder} to build the package with "
                    "(a source distribution made without MANIFEST.in?)"
                )
            for source in sorted(Path(folder).rglob("*")):
                if (
                    source.is_file()
                    and source.suffix in SUFFIXES
                    and ".checkpoint" not in source.name
                ):
                    target = Path(self.build_lib, "skills", "_shipped", source)
                    self.mkpath(str(target.parent))
                    self.copy_file(str(source), str(target))


setup(cmdclass={"build_py": BuildWithShipped})
