"""Teach data and policy files are checked whole before the arm moves: one line each."""

from __future__ import annotations

import io
import json
import shutil
import time
import zipfile

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from skills.errors import ConfigError
from skills.rl.qtable import load_policy
from skills.teach_data import load_teach, teach_folder
from tests.conftest import ROOT

POLICY = ROOT / "cells" / "policy" / "ram.json"
FUZZ = settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)


@pytest.fixture
def taught(ram_cell, tmp_path):
    folder = tmp_path / "teach"
    shutil.copytree(teach_folder(ram_cell), folder)
    return folder


def _edit_meta(folder, change):
    meta = json.loads((folder / "teach.json").read_text())
    change(meta)
    (folder / "teach.json").write_text(json.dumps(meta))


def _refused(load, says):
    start = time.perf_counter()
    with pytest.raises(ConfigError) as info:
        load()
    assert time.perf_counter() - start < 2.0
    message = str(info.value)
    assert says in message and "\n" not in message, message


def _npy(shape, dtype, payload=b"") -> bytes:
    buffer = io.BytesIO()
    header = {"descr": np.dtype(dtype).str, "fortran_order": False, "shape": shape}
    np.lib.format.write_array_header_1_0(buffer, header)
    return buffer.getvalue() + payload


def test_the_shipped_teach_data_loads(ram_cell, taught):
    assert load_teach(ram_cell, taught).cell_name == "ram"


@pytest.mark.parametrize(
    ("cut", "says"),
    [(0, "damaged image archive"), (5000, "damaged image archive")],
    ids=["empty", "truncated"],
)
def test_a_damaged_image_archive_is_one_line(ram_cell, taught, cut, says):
    path = taught / "global.npz"
    path.write_bytes(path.read_bytes()[:cut])
    _refused(lambda: load_teach(ram_cell, taught), says)


def test_a_huge_array_is_refused_from_its_header_before_decompressing(ram_cell, taught):
    with zipfile.ZipFile(taught / "detailed.npz", "w") as archive:
        archive.writestr("rgb.npy", _npy((20000, 20000, 3), np.uint8, b"\0" * 64))
        archive.writestr("depth.npy", _npy((480, 640), np.float32))
    _refused(lambda: load_teach(ram_cell, taught), "'rgb' is uint8 (20000, 20000, 3)")


def test_an_archive_with_other_arrays_is_refused(ram_cell, taught):
    with zipfile.ZipFile(taught / "detailed.npz", "w") as archive:
        archive.writestr("rgb.npy", _npy((480, 640, 3), np.uint8))
    _refused(lambda: load_teach(ram_cell, taught), "expected ['depth', 'rgb'] arrays")


def test_a_depth_image_with_nan_is_refused(ram_cell, taught):
    with np.load(taught / "global.npz") as npz:
        rgb, depth = npz["rgb"], npz["depth"].copy()
    depth[10, 10] = np.nan
    np.savez_compressed(taught / "global.npz", rgb=rgb, depth=depth)
    _refused(lambda: load_teach(ram_cell, taught), "the depth image holds NaN")


@pytest.mark.parametrize(
    ("change", "says"),
    [
        (lambda m: m.clear(), "not teach data of version"),
        (lambda m: m["global"].update(K=[[1.0]]), "global.K must be a finite 3x3 matrix"),
        (lambda m: m["global"].update(K=[[0.0] * 3] * 3), "global.K must be a camera matrix"),
        (lambda m: m.update(T_seated=[[1, 0], [0, 1]]), "T_seated must be a finite 4x4"),
        (lambda m: m["T_seated"][0].__setitem__(0, float("nan")), "T_seated must be a finite"),
        (lambda m: m["T_seated"][0].__setitem__(0, 2.0), "T_seated must be a rigid transform"),
        (lambda m: m["detailed"].update(T_cam_ee=None), "detailed.T_cam_ee must be a finite"),
        (lambda m: m.update(robot_seed=-1), "robot_seed must be a whole number >= 0"),
        (lambda m: m.update(robot_seed=1.5), "robot_seed must be a whole number >= 0"),
    ],
    ids=[
        "empty",
        "K-1x1",
        "K-zero",
        "seat-shape",
        "seat-nan",
        "seat-scaled",
        "mount-null",
        "seed-negative",
        "seed-fraction",
    ],  # fmt: skip
)
def test_a_hand_edited_teach_json_is_one_line(ram_cell, taught, change, says):
    _edit_meta(taught, change)
    _refused(lambda: load_teach(ram_cell, taught), says)


def test_a_teach_json_that_is_a_list_is_one_line(ram_cell, taught):
    (taught / "teach.json").write_text("[]")
    _refused(lambda: load_teach(ram_cell, taught), "not teach data (a JSON object)")


def _policy(tmp_path, change):
    doc = json.loads(POLICY.read_text())
    change(doc)
    path = tmp_path / "p.json"
    path.write_text(json.dumps(doc))
    return path


@pytest.mark.parametrize(
    ("change", "says"),
    [
        (
            lambda d: d["q"][7].__setitem__(2, float("nan")),
            "holds 1 NaN or infinite value (first: state 7",
        ),
        (lambda d: d["q"].pop(), "table is (728, 6)"),
        (lambda d: d["encoding"].update(force_threshold=-4), "must be finite and > 0"),
        (lambda d: d.update(q="nan"), "table is (), expected (729, 6)"),
    ],
    ids=["nan", "short", "threshold", "q-text"],
)
def test_a_bad_policy_file_is_one_line(ram_cell, tmp_path, change, says):
    path = _policy(tmp_path, change)
    _refused(lambda: load_policy(path, ram_cell), says)


def test_a_policy_that_is_not_an_object_is_one_line(ram_cell, tmp_path):
    path = tmp_path / "p.json"
    path.write_text("[1, 2]")
    _refused(lambda: load_policy(path, ram_cell), "not a policy file")


VALUES = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**12), 10**12),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=8),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=5),
)


def _paths(doc, prefix=()):
    """Every path to a leaf (or a list) of a JSON document."""
    if isinstance(doc, dict):
        for key, value in doc.items():
            yield (*prefix, key)
            yield from _paths(value, (*prefix, key))
    elif isinstance(doc, list) and doc and isinstance(doc[0], list):
        for i, value in enumerate(doc[:4]):
            yield (*prefix, i)
            yield from _paths(value, (*prefix, i))


def _set(doc, path, value):
    for key in path[:-1]:
        doc = doc[key]
    doc[path[-1]] = value


@FUZZ
@given(data=st.data())
def test_a_fuzzed_teach_json_loads_whole_or_is_one_line(ram_cell, taught, data):
    meta = json.loads((teach_folder(ram_cell) / "teach.json").read_text())
    paths = list(_paths(meta))
    _set(meta, data.draw(st.sampled_from(paths)), data.draw(VALUES))
    (taught / "teach.json").write_text(json.dumps(meta))
    try:
        loaded = load_teach(ram_cell, taught)
    except ConfigError as exc:
        assert "\n" not in str(exc)
    else:  # what loads is usable: finite rigid poses, a camera matrix
        for frame in (loaded.global_frame, loaded.detailed_frame):
            assert np.all(np.isfinite(frame.K)) and frame.K[0, 0] > 0
            assert np.allclose(frame.T_cam_ee[:3, :3].T @ frame.T_cam_ee[:3, :3], np.eye(3))
        assert np.all(np.isfinite(loaded.T_seated)) and loaded.robot_seed >= 0


@FUZZ
@given(data=st.data())
def test_a_fuzzed_policy_file_loads_whole_or_is_one_line(ram_cell, tmp_path, data):
    doc = json.loads(POLICY.read_text())
    paths = [p for p in _paths(doc) if p[0] != "q"] + [("q", data.draw(st.integers(0, 728)))]
    _set(doc, data.draw(st.sampled_from(paths)), data.draw(VALUES))
    path = tmp_path / "p.json"
    path.write_text(json.dumps(doc))
    try:
        table = load_policy(path, ram_cell)
    except ConfigError as exc:
        assert "\n" not in str(exc)
    else:
        assert np.all(np.isfinite(table.q)) and table.q.shape == (729, 6)
