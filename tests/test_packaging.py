"""A non-editable install runs an insertion from another folder through the console script.

The source distribution is built from this clone, the wheel from that (as an index would
serve it), and installed, without its dependencies, into a fresh
virtual environment that borrows this one's libraries (a ``.pth`` file, with this
environment's own ``.pth`` hooks but not its editable install): the package, its shipped trees
and cells and the ``skills`` command are the wheel's alone.
"""

from __future__ import annotations

import json
import shutil
import site
import subprocess
import sys
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.sim


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> Path:
    """The ``bin`` folder of a fresh environment with the wheel of this clone installed."""
    tmp = tmp_path_factory.mktemp("install")
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    sdist = [sys.executable, "-m", "build", "--sdist", "--outdir", str(tmp / "sdist"), str(ROOT)]
    subprocess.run(sdist, check=True, capture_output=True)
    source = next((tmp / "sdist").glob("skills-*.tar.gz"))
    subprocess.run([*pip, "wheel", "--no-deps", "-w", str(tmp / "wheel"), str(source)], check=True)
    venv.create(tmp / "env", with_pip=False)
    env_python = next((tmp / "env").glob("bin/python"))
    target = Path(
        subprocess.run(
            [str(env_python), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    )
    ours = Path(site.getsitepackages()[0])
    (target / "00-libraries.pth").write_text(f"{ours}\n")  # first: the hooks below need it
    for hook in ours.glob("*.pth"):
        if not hook.name.startswith("__editable__"):
            shutil.copy(hook, target / hook.name)
    wheel = next((tmp / "wheel").glob("skills-*.whl"))
    subprocess.run(
        [*pip, "--python", str(env_python), "install", "--no-deps", str(wheel)], check=True
    )
    return env_python.parent


def _skills(bin_dir: Path, cwd: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(bin_dir / "skills"), *args], cwd=cwd, capture_output=True, text=True, timeout=600
    )


def test_the_installed_command_runs_an_insertion_from_another_folder(installed, tmp_path):
    where = subprocess.run(
        [str(installed / "python"), "-c", "import skills; print(skills.__file__)"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        check=True,
    )
    assert not where.stdout.startswith(str(ROOT))  # the wheel's copy, not this clone
    out = _skills(installed, tmp_path, "run", "insert", "--cell", "ram", "--seed", "3", "--quiet",
                  "--json", "--runs", str(tmp_path / "runs"))  # fmt: skip
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["success"] and result["seated_truth"]
    summary = json.loads((Path(result["run_dir"]) / "summary.json").read_text())
    assert summary["versions"]["skills"] and summary["versions"]["mujoco"]


def test_the_installed_command_names_what_it_ships_and_writes_nothing_into_itself(
    installed, tmp_path
):
    assert _skills(installed, tmp_path, "--help").stdout.count("\n") >= 5
    bad = _skills(installed, tmp_path, "run", "nope", "--cell", "ram")
    assert bad.returncode == 2 and "shipped: assemble, baselines/teach_direct" in bad.stderr
    train = _skills(installed, tmp_path, "train", "--cell", "ram", "--episodes", "1")
    assert train.returncode == 2 and "not to be written to" in train.stderr
