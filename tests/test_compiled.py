"""numba's cache follows every file a compiled loop runs, not only the caller's own."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

from skills.control import compiled, servo
from skills.robot import mujoco_loop
from tests.conftest import ROOT

CALLER = """
from numba import njit
from loopdemo import law

@njit(cache=True)
def run(x):
    return law.command(x)
"""
LAW = """
from numba import njit

@njit(cache=True)
def command(x):
    return x + {offset}
"""
MAIN = """
import sys
from loopdemo import law, loop
from skills.control import compiled
flushed = compiled.refresh("demo", [law, loop])
print(loop.run(1.0), flushed, compiled.is_cached(loop.run))
"""


def _run(tmp_path) -> list[str]:
    env = {
        **os.environ,
        "NUMBA_CACHE_DIR": str(tmp_path / "cache"),
        "PYTHONPATH": f"{tmp_path}:{ROOT}",
    }
    out = subprocess.run([sys.executable, "-c", MAIN], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    return out.stdout.split()


def test_a_change_in_a_called_file_recompiles_its_caller(tmp_path):
    package = tmp_path / "loopdemo"
    package.mkdir()
    (package / "__init__.py").write_text("")
    (package / "loop.py").write_text(textwrap.dedent(CALLER))
    (package / "law.py").write_text(textwrap.dedent(LAW.format(offset=1.0)))
    assert _run(tmp_path) == ["2.0", "True", "True"]  # first time: checked, then compiled
    assert _run(tmp_path) == ["2.0", "False", "True"]  # unchanged: the cache serves it
    (package / "law.py").write_text(textwrap.dedent(LAW.format(offset=100.0)))
    # numba alone would serve the caller's stale code (2.0): the law changed in another file
    assert _run(tmp_path) == ["101.0", "True", "True"]


def test_the_loops_check_every_file_they_are_compiled_from():
    names = {m.__name__ for m in servo.law_modules()}
    assert names == {f"skills.control.{n}" for n in servo.LAW_MODULES}
    used = {f.__module__ for f in compiled._cached([*servo.law_modules(), mujoco_loop])}
    assert {"skills.control.servo", "skills.control.limits", "skills.robot.mujoco_loop"} <= used
