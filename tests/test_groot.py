"""Groot2: the tree as BT.CPP writes a running one, the live monitor followed by a client written
to BT.CPP's protocol (``groot2_protocol.h``), and the replay log read back."""

from __future__ import annotations

import json
import socket
import struct
import sys
import threading
import types
import xml.etree.ElementTree as ET

import msgpack
import py_trees
import pytest
import zmq
from py_trees.common import Status

from skills.apps.groot import (
    FAILURE,
    IDLE,
    RUNNING,
    SUCCESS,
    Groot2Publisher,
    ReplayLog,
    StatusTracker,
    read_replay_log,
)
from skills.errors import SkillsError
from skills.trees import load_tree, structure
from skills.trees.controls import BUILTINS
from skills.trees.export import nodes, tree_xml
from tests.conftest import ROOT
from tests.test_trees_controls import BT_CPP_TREE

CLIENT_TIMEOUT_MS = 2000
CODE = {
    Status.INVALID: IDLE,
    Status.RUNNING: RUNNING,
    Status.SUCCESS: SUCCESS,
    Status.FAILURE: FAILURE,
}


@pytest.fixture(autouse=True)
def clear_blackboard():
    py_trees.blackboard.Blackboard.clear()
    yield
    py_trees.blackboard.Blackboard.clear()


def free_port() -> int:
    """A port free here with the next one free too (the server and the publisher)."""
    for _ in range(50):
        with socket.socket() as s:
            s.bind(("", 0))
            port = s.getsockname()[1]
        if port < 65534:
            with socket.socket() as s:
                try:
                    s.bind(("", port + 1))
                except OSError:
                    continue
            return port
    raise RuntimeError("no two free ports")


class Client:
    """Groot2's side of the protocol: a ZMQ request socket and BT.CPP's 6-byte header."""

    def __init__(self, port: int):
        self.context = zmq.Context()
        self.sock = self.context.socket(zmq.REQ)
        self.sock.setsockopt(zmq.RCVTIMEO, CLIENT_TIMEOUT_MS)
        self.sock.setsockopt(zmq.LINGER, 0)
        self.sock.connect(f"tcp://127.0.0.1:{port}")
        self.next_id = 7

    def ask(self, kind: bytes, *more: bytes) -> list[bytes]:
        self.next_id += 1
        self.sock.send_multipart([struct.pack("<BBI", 2, kind[0], self.next_id), *more])
        reply = self.sock.recv_multipart()
        if reply[0] != b"error":
            protocol, echoed, request_id = struct.unpack("<BBI", reply[0][:6])
            assert (protocol, echoed, request_id) == (2, kind[0], self.next_id)
            assert len(reply[0]) == 6 + 16  # and the tree's id
        return reply

    def statuses(self) -> dict[int, int]:
        body = self.ask(b"S")[1]
        assert len(body) % 3 == 0
        return {struct.unpack_from("<H", body, i)[0]: body[i + 2] for i in range(0, len(body), 3)}

    def close(self):
        self.context.destroy(linger=0)


def decoded(status: int) -> int:
    """BT.CPP's live status with its 'idle after a result' (10 + result) read as IDLE."""
    return IDLE if status >= 10 else status


class Clock:
    def __init__(self):
        self.time = 0.0

    def state(self):
        return types.SimpleNamespace(time=self.time)

    def hold(self):
        pass


@pytest.mark.parametrize(
    "tree", ["insert.yaml", "insert.xml", "assemble.yaml", "baselines/vision_spiral.yaml"]
)
def test_the_tree_as_bt_cpp_writes_it_loads_again_as_the_same_tree(tmp_path, tree):
    root = load_tree(ROOT / "trees" / tree)
    text = tree_xml(root, "main")
    if tree != "assemble.yaml":  # its subtrees' private keys (/fill_slot-1/...) cannot be written
        first = structure(root)
        path = tmp_path / "sent.xml"
        path.write_text(text)
        py_trees.blackboard.Blackboard.clear()
        assert structure(load_tree(path)) == first
    sent = ET.fromstring(text)
    uids = [int(e.attrib["_uid"]) for e in sent.find("BehaviorTree").iter() if "_uid" in e.attrib]
    assert uids == list(range(1, len(nodes(root)) + 1))
    assert sent.find("TreeNodesModel") is not None


def test_builtins_are_sent_by_their_bt_cpp_names(tmp_path):
    path = tmp_path / "bt.xml"
    path.write_text(BT_CPP_TREE)
    root = load_tree(path)
    sent = ET.fromstring(tree_xml(root))
    tags = [e.tag for e in sent.find("BehaviorTree").iter()][1:]
    assert tags[:8] == [
        "Sequence",
        "MoveToPose",
        "PBVSRoughLocate",
        "Timeout",
        "Sequence",
        "MoveViaRecordedTransform",
        "RetryUntilSuccessful",
        "ReactiveSequence",
    ]
    timeout = sent.find(".//Timeout")
    assert timeout.attrib["msec"] == "60000"
    assert sent.find(".//RetryUntilSuccessful").attrib["num_attempts"] == "2"


def test_the_tracker_reports_changes_and_idle_after_a_result():
    a, b = py_trees.behaviours.Success("a"), py_trees.behaviours.Running("b")
    root = py_trees.composites.Sequence("s", memory=True, children=[a, b])
    tracker = StatusTracker(root)
    root.tick_once()
    assert tracker.update() == [(1, RUNNING), (2, SUCCESS), (3, RUNNING)]
    assert tracker.update() == []
    root.stop(Status.INVALID)
    tracker.update()
    assert struct.unpack("<HBHBHB", tracker.buffer()) == (1, 11, 2, 12, 3, 11)


def test_a_client_follows_a_tree_over_the_protocol_tick_by_tick():
    clock = Clock()
    root = py_trees.composites.Sequence(
        "watched",
        memory=True,
        children=[
            BUILTINS["Sleep"].build("first", [], msec=60),
            BUILTINS["Sleep"].build("second", [], msec=60),
        ],
    )
    tree = py_trees.trees.BehaviourTree(root)
    tree.setup(robot=clock)
    py_trees.blackboard.Blackboard.set("/steps", 3)
    port = free_port()
    with Groot2Publisher(root, port, "watched") as publisher:
        client = Client(port)
        try:
            sent = ET.fromstring(client.ask(b"T")[1])
            names = {
                int(e.attrib["_uid"]): e.attrib["name"]
                for e in sent.find("BehaviorTree").iter()
                if "_uid" in e.attrib
            }
            assert names == {1: "watched", 2: "first", 3: "second"}
            assert set(client.statuses().values()) == {IDLE}
            seen = set()
            for _ in range(20):
                tree.tick()
                publisher.update()
                got = client.statuses()
                expected = {i: CODE[n.status] for i, n in enumerate(nodes(root), start=1)}
                assert {u: decoded(s) for u, s in got.items()} == expected
                seen.add(tuple(got.values()))
                if root.status is Status.SUCCESS:
                    break
                clock.time += 0.02
            assert root.status is Status.SUCCESS
            assert (RUNNING, RUNNING, IDLE) in seen and (RUNNING, SUCCESS, RUNNING) in seen
            board = msgpack.unpackb(client.ask(b"B", b"watched;ROOT")[1])
            assert board["watched"]["steps"] == 3 and board["ROOT"] == board["watched"]
            assert client.ask(b"B") == [b"error", b"must be 2 parts message"]
            assert client.ask(b"I", b"{}")[0] == b"error"  # breakpoints are not offered
            assert client.ask(b"D")[1] == b"[]"  # so there are none to list
            assert len(client.ask(b"A")) == len(client.ask(b"X")) == 1  # as Groot2 leaves
            client.sock.send_multipart([b"xy"])
            assert client.sock.recv_multipart() == [b"error", b"wrong request header"]
        finally:
            client.close()


def test_the_monitor_needs_the_groot_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "zmq", None)  # as if pyzmq were not installed
    with pytest.raises(SkillsError, match=r"groot extra.*pip install 'skills\[groot\]'"):
        Groot2Publisher(py_trees.behaviours.Success("s"), free_port())


def test_a_taken_port_is_said_so():
    port = free_port()
    taken = f"cannot listen on ports {port} and {port + 1}"
    with (
        Groot2Publisher(py_trees.behaviours.Success("s"), port),
        pytest.raises(SkillsError, match=taken),
    ):
        Groot2Publisher(py_trees.behaviours.Success("s"), port)


def test_a_replay_log_reads_back(tmp_path):
    clock = Clock()
    root = py_trees.composites.Sequence(
        "r", memory=True, children=[BUILTINS["Sleep"].build("nap", [], msec=40)]
    )
    tree = py_trees.trees.BehaviourTree(root)
    tree.setup(robot=clock)
    log = ReplayLog(tmp_path / "tree.btlog", root, t0=5.0, tree_id="r")
    clock.time = 5.0
    while root.status is not Status.SUCCESS:
        tree.tick()
        log.update(clock.time)
        clock.time += 0.02
    log.close()
    xml, start, changes = read_replay_log(tmp_path / "tree.btlog")
    assert ET.fromstring(xml).find("BehaviorTree").attrib["ID"] == "r"
    assert start > 1.7e15  # microseconds since the epoch (after 2023)
    assert changes == [(0.0, 1, RUNNING), (0.0, 2, RUNNING), (0.04, 1, SUCCESS), (0.04, 2, SUCCESS)]
    with pytest.raises(FileExistsError):  # a run's log is never written twice
        ReplayLog(tmp_path / "tree.btlog", root, 0.0)


def test_a_cut_replay_log_is_refused(tmp_path):
    path = tmp_path / "x.btlog"
    path.write_bytes(
        b"BTCPP4-FileLogger2\x01" + struct.pack("<i", 3) + b"<r/" + b"\0" * 8 + b"\1\2"
    )
    with pytest.raises(SkillsError, match="cut short in a status change"):
        read_replay_log(path)
    path.write_bytes(b"not a log")
    with pytest.raises(SkillsError, match="not a BehaviorTree.CPP v4 replay log"):
        read_replay_log(path)


@pytest.mark.sim
def test_a_client_follows_a_simulated_run_live_and_its_replay_log_agrees(tmp_path):
    from skills.apps.insertion import run_insertion
    from skills.cell import load_cell

    port = free_port()
    replies: list[dict[int, int]] = []
    sent: list[bytes] = []
    snapshots: list[dict[int, int]] = []
    done = threading.Event()

    def follow():
        client = Client(port)
        try:
            while not done.is_set():
                try:
                    if not sent:
                        sent.append(client.ask(b"T")[1])
                    replies.append(client.statuses())
                except zmq.Again:  # not up yet, or already gone
                    client.close()
                    client = Client(port)
        finally:
            client.close()

    def snapshot(root):  # py_trees' own statuses, after each tick that changed one
        snapshots.append({i: CODE[n.status] for i, n in enumerate(nodes(root), start=1)})

    follower = threading.Thread(target=follow)
    follower.start()
    try:
        cell = load_cell(ROOT / "cells" / "ram.yaml")
        result = run_insertion(
            cell, ROOT / "trees" / "insert.yaml", 2, tmp_path, groot=port, on_change=snapshot
        )
    finally:
        done.set()
        follower.join()
    assert result.success, result.message
    tree = ET.fromstring(sent[0]).find("BehaviorTree")
    names = {int(e.attrib["_uid"]): e.attrib["name"] for e in tree.iter() if "_uid" in e.attrib}
    assert names[1] == "insert" and names[6] == "fine insert"
    assert len(replies) > 10
    allowed = [{u: IDLE for u in names}, *snapshots]
    for reply in replies:  # every reply is the tree as py_trees had it after some tick
        assert {u: decoded(s) for u, s in reply.items()} in allowed
    assert any(reply[6] == RUNNING for reply in replies)  # seen while the fine insert ran

    run = next(tmp_path.iterdir())
    xml, _, changes = read_replay_log(run / "tree.btlog")
    assert ET.fromstring(xml).find("BehaviorTree").find("Sequence").attrib["name"] == "insert"
    times = [t for t, _, _ in changes]
    assert times == sorted(times) and times[-1] == pytest.approx(result.sim_s, abs=0.021)
    final = {}
    for _, uid, status in changes:
        final[uid] = status
    assert {u: final.get(u, IDLE) for u in snapshots[-1]} == snapshots[-1]
    log_final = {}
    for line in (run / "log.jsonl").read_text().splitlines()[1:]:
        for name, status in json.loads(line).get("changed", {}).items():
            log_final[name.rpartition(".")[2]] = status
    by_name = {names[u]: s for u, s in final.items()}
    code = {"INVALID": IDLE, "RUNNING": RUNNING, "SUCCESS": SUCCESS, "FAILURE": FAILURE}
    assert by_name == {n: code[s] for n, s in log_final.items() if n in by_name}
