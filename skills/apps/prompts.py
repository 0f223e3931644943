"""Questions to the person at the cell, answered with a line on a text stream (stdin).

A reader thread takes the stream's lines, so the caller keeps the robot watched while it
waits (``idle``), and each question has a deadline in wall-clock time: nobody answering is an
error, not a hang. Tests pipe the answers in.
"""

from __future__ import annotations

import queue
import sys
import threading
import time
from collections.abc import Callable
from typing import TextIO

from skills.errors import SkillsError

DEFAULT_TIMEOUT = 300.0  # [s] a question unanswered this long ends the session
POLL = 0.02  # [s] between two calls of ``idle`` while waiting


class Prompts:
    """Ask a person; ``accept`` (``--yes``) answers every question with its default.

    Args:
        stream: where answers come from (default ``sys.stdin``), one line each.
        out: where questions go (default ``sys.stderr``: stdout may be a tool's JSON).
        timeout: longest wait for one answer [s].
        accept: answer every question with its default at once, asking nothing.
    """

    def __init__(
        self,
        stream: TextIO | None = None,
        out: TextIO | None = None,
        timeout: float = DEFAULT_TIMEOUT,
        accept: bool = False,
    ):
        self.stream = stream
        self.out = out
        self.timeout = timeout
        self.accept = accept
        self._lines: queue.Queue = queue.Queue()
        self._reader: threading.Thread | None = None

    def _start_reader(self) -> None:
        stream = self.stream if self.stream is not None else sys.stdin

        def read() -> None:
            try:
                for line in iter(stream.readline, ""):
                    self._lines.put(line)
            except (OSError, ValueError):  # a closed stream: as its end
                pass
            self._lines.put(None)

        self._reader = threading.Thread(target=read, name="prompt-reader", daemon=True)
        self._reader.start()

    def ask(self, question: str, idle: Callable[[], None] | None = None) -> str:
        """Print ``question`` and return the answer's line, stripped and lower-case ('' for
        Enter, and with ``accept``).

        Args:
            question: one line, what to do and which answers mean what.
            idle: called every ``POLL`` seconds while waiting (keeps the robot watched; an
                exception it raises ends the wait).

        Raises:
            SkillsError: nobody answered within the timeout, or the stream ended.
        """
        out = self.out if self.out is not None else sys.stderr
        if self.accept:
            print(f"{question} [--yes]", file=out, flush=True)
            return ""
        print(question, file=out, flush=True)
        if self._reader is None:
            self._start_reader()
        deadline = time.monotonic() + self.timeout
        while True:
            try:
                line = self._lines.get(timeout=POLL)
            except queue.Empty:
                if time.monotonic() > deadline:
                    raise SkillsError(
                        f"nobody answered within {self.timeout:.0f} s; nothing was taught and "
                        "the arm holds where it is: run again (--timeout S to wait longer)"
                    ) from None
                if idle is not None:
                    idle()
                continue
            if line is None:
                self._lines.put(None)  # every later question meets the end too
                raise SkillsError(
                    "the input ended before an answer; nothing was taught and the arm holds "
                    "where it is: answer the prompts, or pass --yes to accept the proposals"
                )
            return line.strip().lower()
