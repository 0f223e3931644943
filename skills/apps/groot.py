"""Watching a run in Groot2: BehaviorTree.CPP's live monitor protocol, and its replay log.

Both are BT.CPP v4's own formats, so Groot2 opens them as it opens a C++ tree's:

- **Live** (:class:`Groot2Publisher`, ``tools/run.py --groot [PORT]``): BT.CPP's
  ``Groot2Publisher`` (``loggers/groot2_protocol.h``, ``groot2_publisher.cpp``). A ZMQ reply
  socket on ``PORT`` (BT.CPP's default 1667) answers multipart requests whose first part is a
  6-byte header (protocol 2, the request type, a 32-bit id); the reply's first part echoes it
  and adds the tree's 16-byte id. ``T``: the tree as XML (:func:`skills.trees.export.tree_xml`);
  ``S``: every node's status, 3 bytes each (its uid, 16 bits little-endian, and its status);
  ``B``: the blackboards named in the second part (``;``-separated), as MessagePack of
  ``{name: {key: value}}``. A publisher socket is bound on ``PORT + 1`` as BT.CPP binds one (for
  breakpoints, which are not offered: a request for a hook gets an ``error`` reply).
- **Replay** (:class:`ReplayLog`, ``tree.btlog`` in every run folder): BT.CPP's ``FileLogger2``:
  ``BTCPP4-FileLogger2``, the protocol byte 1, the tree's XML (its length first, 32 bits), the
  start time (64 bits, microseconds since the epoch), then 9 bytes a status change: its time
  since the start (48 bits, microseconds of robot time), the node's uid (16 bits), its status.

A py_trees status maps to BT.CPP's: INVALID is IDLE (0), RUNNING 1, SUCCESS 2, FAILURE 3; the
live status of a node back to IDLE after a result is 10 plus that result, as BT.CPP sends it.
Statuses are those after each tick (py_trees gives no finer record).
"""

from __future__ import annotations

import os
import struct
import threading
import time
from pathlib import Path

import numpy as np
import py_trees
from py_trees.common import Status

from skills.apps.cli import GROOT_PORT
from skills.errors import SkillsError
from skills.trees.export import nodes, tree_xml

PROTOCOL = 2  # groot2_protocol.h, kProtocolID
HEADER = struct.Struct("<BBI")  # protocol, request type, request id
FULLTREE, STATUS, BLACKBOARD = b"T", b"S", b"B"
REMOVE_ALL_HOOKS, DISABLE_ALL_HOOKS, HOOKS_DUMP = b"A", b"X", b"D"
IDLE, RUNNING, SUCCESS, FAILURE = 0, 1, 2, 3
CODES = {
    Status.INVALID: IDLE,
    Status.RUNNING: RUNNING,
    Status.SUCCESS: SUCCESS,
    Status.FAILURE: FAILURE,
}
ROOT_BLACKBOARD = "ROOT"  # BT.CPP's kRootBlackboardName
LOG_MAGIC = b"BTCPP4-FileLogger2"
LOG_PROTOCOL = 1
TRANSITION = 9  # bytes of one status change in a replay log
POLL_MS = 100  # the server thread looks for a stop this often


class StatusTracker:
    """Each node's BT.CPP status after every tick, and the changes since the last."""

    def __init__(self, root: py_trees.behaviour.Behaviour):
        self.nodes = nodes(root)
        self.uids = list(range(1, len(self.nodes) + 1))
        self.codes = [IDLE] * len(self.nodes)
        self.live = [IDLE] * len(self.nodes)  # with BT.CPP's 10 + result for IDLE after one

    def update(self) -> list[tuple[int, int]]:
        """Read the statuses now; return the changes, (uid, new status), in uid order."""
        changes = []
        for i, node in enumerate(self.nodes):
            code = CODES[node.status]
            if code != self.codes[i]:
                changes.append((self.uids[i], code))
                self.live[i] = 10 + self.codes[i] if code == IDLE else code
                self.codes[i] = code
        return changes

    def buffer(self) -> bytes:
        """The status reply: uid (16 bits, little-endian) and status (8 bits) per node."""
        return b"".join(struct.pack("<HB", u, s) for u, s in zip(self.uids, self.live, strict=True))


def _jsonable(value):
    """A blackboard value as BT.CPP's JSON exporter gives one (None where it has no JSON)."""
    if isinstance(value, (bool, int, float, str)) or value is None:
        return value
    if isinstance(value, np.ndarray) and value.dtype.kind in "biuf":
        return np.round(value, 9).tolist()
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    if hasattr(value, "value") and isinstance(value.value, str):  # an enum
        return value.value
    return None


def blackboard_json() -> dict:
    """The blackboard's keys and values (a tree's literals left out: BT.CPP keeps those on the
    nodes, not on a blackboard)."""
    storage = dict(py_trees.blackboard.Blackboard.storage)
    return {k.lstrip("/"): _jsonable(v) for k, v in storage.items() if not k.endswith("__const")}


class Groot2Publisher:
    """Serve a running tree to Groot2 (BT.CPP's monitor protocol) from a thread of its own.

    Call :meth:`update` after every tick, :meth:`close` at the end (or use it as a context).

    Raises:
        SkillsError: pyzmq or msgpack is not installed (``pip install skills[groot]``), or
            the port is taken.
    """

    def __init__(
        self,
        root: py_trees.behaviour.Behaviour,
        port: int = GROOT_PORT,
        tree_id: str = "MainTree",
    ):
        try:
            import msgpack
            import zmq
        except ImportError as exc:
            raise SkillsError(
                f"--groot needs the groot extra ({exc.name} is not installed): "
                "pip install 'skills[groot]' (pyzmq and msgpack)"
            ) from None
        self._zmq, self._msgpack = zmq, msgpack
        self.tracker = StatusTracker(root)
        self.tree_id = tree_id
        self.xml = tree_xml(root, tree_id).encode("utf-8")
        self.uuid = os.urandom(16)
        self._lock = threading.Lock()
        self._status = self.tracker.buffer()
        self._blackboard: dict = {}
        self._stop = threading.Event()
        self._context = zmq.Context()
        self._server = self._context.socket(zmq.REP)
        self._publisher = self._context.socket(zmq.PUB)
        for sock in (self._server, self._publisher):
            sock.setsockopt(zmq.LINGER, 0)
        try:
            self._server.bind(f"tcp://*:{port}")
            self._publisher.bind(f"tcp://*:{port + 1}")
        except zmq.ZMQError as exc:
            self._context.destroy(linger=0)
            raise SkillsError(
                f"--groot: cannot listen on ports {port} and {port + 1}: {exc} (another run or "
                "a BT.CPP executor there? give another port: --groot PORT)"
            ) from None
        self.port = port
        self._thread = threading.Thread(target=self._serve, name="groot2", daemon=True)
        self._thread.start()

    def update(self) -> list[tuple[int, int]]:
        """Take the statuses and the blackboard after a tick; return the status changes."""
        changes = self.tracker.update()
        board = blackboard_json()
        with self._lock:
            self._status = self.tracker.buffer()
            self._blackboard = board
        return changes

    def _reply(self, parts: list[bytes]) -> list[bytes]:
        if len(parts[0]) != HEADER.size:
            return [b"error", b"wrong request header"]
        _, kind, request_id = HEADER.unpack(parts[0])
        head = HEADER.pack(PROTOCOL, kind, request_id) + self.uuid
        kind = bytes([kind])
        if kind == FULLTREE:
            return [head, self.xml]
        if kind == STATUS:
            with self._lock:
                return [head, self._status]
        if kind == BLACKBOARD:
            if len(parts) != 2:
                return [b"error", b"must be 2 parts message"]
            with self._lock:
                board = self._blackboard
            names = [n for n in parts[1].decode("utf-8", "replace").split(";") if n]
            dump = {n: board for n in names if n in (self.tree_id, ROOT_BLACKBOARD, "")}
            return [head, self._msgpack.packb(dump)]
        if kind in (REMOVE_ALL_HOOKS, DISABLE_ALL_HOOKS):  # Groot2 says so before it leaves
            return [head]
        if kind == HOOKS_DUMP:
            return [head, b"[]"]  # no breakpoints: none to list
        return [b"error", b"Request not recognized (breakpoints and recording are not offered)"]

    def _serve(self) -> None:
        zmq = self._zmq
        poller = zmq.Poller()
        poller.register(self._server, zmq.POLLIN)
        while not self._stop.is_set():
            try:
                if not poller.poll(POLL_MS):
                    continue
                parts = self._server.recv_multipart()
                self._server.send_multipart(self._reply(parts))
            except zmq.ZMQError:
                break

    def close(self) -> None:
        """Stop serving and free the ports."""
        self._stop.set()
        self._thread.join(timeout=2 * POLL_MS / 1000)
        self._context.destroy(linger=0)

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class ReplayLog:
    """Write BT.CPP's ``FileLogger2`` replay log of a run (``.btlog``), a tick at a time; the
    times are the robot's, from the first tick."""

    def __init__(
        self, path: Path, root: py_trees.behaviour.Behaviour, t0: float, tree_id: str = "MainTree"
    ):
        self.path = Path(path)
        self.tracker = StatusTracker(root)
        self.t0 = t0
        xml = tree_xml(root, tree_id).encode("utf-8")
        self._f = open(self.path, "xb")  # noqa: SIM115 (open for the whole run)
        start = int(time.time() * 1e6)
        self._f.write(LOG_MAGIC + bytes([LOG_PROTOCOL]) + struct.pack("<i", len(xml)) + xml)
        self._f.write(struct.pack("<q", start))
        self._f.flush()

    def update(self, t: float) -> None:
        """Append the status changes of the tick that ended at robot time ``t`` [s]."""
        usec = max(0, round((t - self.t0) * 1e6))
        for uid, status in self.tracker.update():
            self._f.write(usec.to_bytes(6, "little") + struct.pack("<HB", uid, status))
        self._f.flush()

    def close(self) -> None:
        self._f.close()


def read_replay_log(path: Path) -> tuple[str, int, list[tuple[float, int, int]]]:
    """Read a ``.btlog``: (tree XML, start [us since the epoch], [(t [s], uid, status)]).

    Raises:
        SkillsError: not a BT.CPP v4 replay log, or cut short.
    """
    data = Path(path).read_bytes()
    head = len(LOG_MAGIC) + 1
    if data[: len(LOG_MAGIC)] != LOG_MAGIC or len(data) < head + 4:
        raise SkillsError(f"{path}: not a BehaviorTree.CPP v4 replay log (no {LOG_MAGIC.decode()})")
    (size,) = struct.unpack_from("<i", data, head)
    at = head + 4 + size
    if len(data) < at + 8:
        raise SkillsError(f"{path}: cut short in its header")
    xml = data[head + 4 : at].decode("utf-8")
    (start,) = struct.unpack_from("<q", data, at)
    body = data[at + 8 :]
    if len(body) % TRANSITION:
        raise SkillsError(
            f"{path}: cut short in a status change ({len(body) % TRANSITION} bytes over)"
        )
    changes = []
    for i in range(0, len(body), TRANSITION):
        usec = int.from_bytes(body[i : i + 6], "little")
        uid, status = struct.unpack_from("<HB", body, i + 6)
        changes.append((usec / 1e6, uid, status))
    return xml, start, changes
