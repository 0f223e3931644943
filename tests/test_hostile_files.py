"""Small hostile files cost little: bounded reads, bounded expansion, no DTDs, no devices."""

from __future__ import annotations

import shutil
import subprocess
import sys
import time

import pytest

from skills.cell import load_cell
from skills.config import MAX_DEPTH, MAX_FILE_BYTES, MAX_NODES
from skills.errors import ConfigError
from skills.trees import load_tree
from tests.conftest import ROOT

FAST = 2.0  # [s] each refusal takes less (the bombs below would take minutes and gigabytes)

LAUGHS = "a: &a [x, x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"{chr(98 + i)}: &{chr(98 + i)} [{', '.join(['*' + chr(97 + i)] * 10)}]\n" for i in range(9)
)


def _refused(load, path, says, line=None):
    start = time.perf_counter()
    with pytest.raises(ConfigError) as info:
        load(path)
    message = str(info.value)
    assert time.perf_counter() - start < FAST
    assert message.startswith(f"{path}:" + (f"{line}: " if line else "")), message
    assert says in message and "\n" not in message


@pytest.mark.parametrize("load", [load_cell, load_tree], ids=["cell", "tree"])
def test_a_yaml_alias_bomb_is_refused_at_its_cap(tmp_path, load):
    path = tmp_path / "bomb.yaml"
    path.write_text(LAUGHS + "tree: *j\n")  # 10^10 values once expanded, in 400 bytes
    _refused(load, path, f"more than {MAX_NODES} YAML values once its aliases are expanded")


def test_yaml_nested_past_the_cap_is_refused(tmp_path):
    path = tmp_path / "deep.yaml"
    path.write_text("tree: " + "[" * (MAX_DEPTH + 5) + "]" * (MAX_DEPTH + 5) + "\n")
    _refused(load_tree, path, f"nested more than {MAX_DEPTH} deep")


def test_an_xml_tree_with_a_dtd_is_refused(tmp_path):
    path = tmp_path / "entities.xml"
    entities = "".join(f'<!ENTITY e{i} "&e{i - 1};&e{i - 1};">' for i in range(1, 12))
    path.write_text(
        f'<?xml version="1.0"?>\n<!DOCTYPE root [<!ENTITY e0 "lol">{entities}]>\n'
        '<root BTCPP_format="4" main_tree_to_execute="T"><BehaviorTree ID="T">'
        '<Retreat distance="&e11;"/></BehaviorTree></root>\n'
    )
    _refused(load_tree, path, "a <!DOCTYPE> is not allowed", line=2)


def test_an_xml_tree_of_too_many_nodes_is_refused(tmp_path):
    path = tmp_path / "wide.xml"
    body = "<Retreat/>" * (MAX_NODES + 10)  # 200 KB, under the size cap
    path.write_text(
        f'<root BTCPP_format="4" main_tree_to_execute="T"><BehaviorTree ID="T"><Sequence>{body}'
        "</Sequence></BehaviorTree></root>\n"
    )
    _refused(load_tree, path, f"more than {MAX_NODES} elements")


@pytest.mark.parametrize("load", [load_cell, load_tree], ids=["cell", "tree"])
def test_a_device_is_not_read(load):
    _refused(load, "/dev/zero", "not a regular file")


@pytest.mark.parametrize("load", [load_cell, load_tree], ids=["cell", "tree"])
def test_a_file_over_the_size_cap_is_not_read(tmp_path, load):
    path = tmp_path / "big.yaml"
    path.write_text("# " + "x" * MAX_FILE_BYTES + "\n")
    _refused(load, path, f"over the {MAX_FILE_BYTES} a file may have", line=1)


def test_the_shipped_files_are_far_under_the_caps():
    for path in [*(ROOT / "cells").glob("*.yaml"), *(ROOT / "trees").rglob("*.*")]:
        assert path.stat().st_size < MAX_FILE_BYTES / 50


@pytest.mark.parametrize(
    ("value", "says"),
    [("1e1", None), ("2.5E+1", None), ("1e308", "must be <="), ("'1e1'", "must be a number")],
)
def test_a_number_with_an_exponent_is_a_number(tmp_path, value, says):
    """YAML 1.1 reads 1e1 as text; a cell reads it as YAML 1.2 and JSON do (quoted, text)."""
    cell_text = (ROOT / "cells" / "ram.yaml").read_text()
    shutil.copytree(ROOT / "cells" / "assets", tmp_path / "assets")
    path = tmp_path / "ram.yaml"
    path.write_text(cell_text.replace("  force: 25.0", f"  force: {value}", 1))
    if says is None:
        assert load_cell(path).press.force == float(value)
    else:
        with pytest.raises(ConfigError, match=says):
            load_cell(path)


BOMBS = """
import sys, time
from skills.cell import load_cell
from skills.errors import ConfigError
from skills.trees import load_tree
start = time.perf_counter()
refused = 0
for path in sys.argv[1:]:
    load = load_cell if path.endswith("cell.yaml") else load_tree
    try:
        load(path)
    except ConfigError:
        refused += 1
# VmHWM is this process's own peak (ru_maxrss keeps its parent's across fork and exec)
status = open("/proc/self/status").read()
peak = int(status.split("VmHWM:")[1].split()[0]) / 1024  # [MB]
print(refused, round(time.perf_counter() - start, 2), round(peak))
"""


def test_every_small_hostile_file_is_refused_within_10_s_and_500_mb(tmp_path):
    """In a process of their own, so the peak memory is theirs (with the package imported)."""
    files = {
        "bomb-cell.yaml": LAUGHS + "part: *j\n",
        "bomb-tree.yaml": LAUGHS + "tree: *j\n",
        "deep-tree.yaml": "tree: " + "[" * 5000 + "]" * 5000 + "\n",
        "entities-tree.xml": '<?xml version="1.0"?>\n<!DOCTYPE r [<!ENTITY a "x">]>\n<root/>\n',
        "wide-tree.xml": "<root>" + "<a/>" * (MAX_NODES + 1) + "</root>\n",
    }
    paths = []
    for name, text in files.items():
        (tmp_path / name).write_text(text)
        paths.append(str(tmp_path / name))
    paths += ["/dev/zero"]  # as a tree
    done = subprocess.run(
        [sys.executable, "-c", BOMBS, *paths], cwd=ROOT, capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0, done.stderr
    refused, seconds, peak_mb = done.stdout.split()
    assert int(refused) == len(paths)
    assert float(seconds) < 10.0 and int(peak_mb) < 500
