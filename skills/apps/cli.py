"""What the command-line tools share: reading a cell with one clear error line."""

from __future__ import annotations

import argparse
import functools
import json
import sys
from collections.abc import Callable
from pathlib import Path

from skills import resources
from skills.cell import Cell, load_cell
from skills.errors import ConfigError, SkillsError

# What a tool's exit code means, one thing each (README, "Exit codes").
SEATED = 0  # the robot judges the part seated (or the tool did what it was asked)
NOT_SEATED = 1  # the run ended, and the robot does not judge the part seated
BAD_INPUT = 2  # a bad argument or file: nothing moved, or nothing was written
FAULT = 3  # a safety limit or a fault of the robot or the camera stopped a motion
INTERRUPTED = 130  # Ctrl-C (what was written so far is complete)
GROOT_PORT = 1667  # BT.CPP's Groot2Publisher's default port (its publisher socket: the next)


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """--help with each option's default (where it has one and its help does not say it), and
    the description as written."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        unset = default is None or default is False or default is argparse.SUPPRESS
        if unset or "default" in text or not text:
            return text
        if isinstance(default, list) and not default:
            return text
        return f"{text} (default: %(default)s)"


_JSON_STDOUT: list = []  # where --json's one object goes while a tool runs with --json


class ToolParser(argparse.ArgumentParser):
    """Every tool's parser: defaults in --help, ``--version``, and ``--json`` writing JSON alone
    to stdout (with it, all a tool prints for people goes to stderr; :func:`print_json`)."""

    def __init__(self, prog: str | None = None, description: str | None = None, **kwargs):
        super().__init__(
            prog=prog, description=description, formatter_class=HelpFormatter, **kwargs
        )
        from skills.versions import versions

        self.add_argument("--version", action="version", version=f"%(prog)s {versions()['skills']}")

    def parse_args(self, args=None, namespace=None):
        parsed = super().parse_args(args, namespace)
        if getattr(parsed, "json", False) and not _JSON_STDOUT:
            _JSON_STDOUT.append(sys.stdout)
            sys.stdout = sys.stderr
        return parsed


def print_json(record: dict) -> None:
    """Write a tool's one JSON object to stdout (the real one, under ``--json``)."""
    out = _JSON_STDOUT[0] if _JSON_STDOUT else sys.stdout
    out.write(json.dumps(record) + "\n")
    out.flush()


def tool(main: Callable[..., int]) -> Callable[..., int]:
    """Decorate a tool's ``main``: stdout is given back when it returns (``--json``)."""

    @functools.wraps(main)
    def wrapper(*args, **kwargs) -> int:
        try:
            return main(*args, **kwargs)
        finally:
            if _JSON_STDOUT:
                sys.stdout = _JSON_STDOUT.pop()

    return wrapper


def outcome_code(success: bool, fault: str) -> int:
    """The exit code of a run: seated, stopped by a fault, or not seated."""
    if success:
        return SEATED
    return FAULT if fault else NOT_SEATED


def load_cell_or_report(path: Path | str) -> Cell | None:
    """Return the cell at ``path`` (or the shipped cell of that name, :mod:`skills.resources`),
    or print its error as one line and return None."""
    try:
        return load_cell(resources.find("cells", path))
    except SkillsError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return None


def assembly_path(path: Path | str) -> Path | None:
    """Return the file ``--cell`` names if it is an assembly (``cells/assembly.yaml``), else
    None (a part cell, or no such file: :func:`load_cell_or_report` then says why)."""
    from skills.assembly import is_assembly

    try:
        found = resources.find("cells", path)
    except SkillsError:
        return None
    return found if is_assembly(found) else None


def refuse_installed(path: Path, option: str) -> None:
    """Refuse to write ``path`` into the installed package's shipped cells.

    Raises:
        ConfigError: it would (the message says where to copy the cells, or ``option``).
    """
    if resources.is_installed(path):
        raise ConfigError(
            f"{path}: the installed package's own copy of the shipped cells, not to be written "
            f"to; copy {resources.shipped('cells')} to a folder of yours and pass --cell "
            f"there, or give {option}"
        )


def note_first_compile(real_arm: bool = False) -> None:
    """Say so when this run will first compile the 1 kHz loop (once per install): the
    simulated arm's, or (``real_arm``) the Franka backend's."""
    from skills.control import servo  # numba: loaded once a run starts, not for --help

    if real_arm:
        ready = servo.compiled.is_cached(servo.command)
    else:
        from skills.robot import mujoco_loop  # imports MuJoCo: only for the simulated arm

        ready = mujoco_loop.is_compiled()
    if not ready:
        which = "the Franka backend's" if real_arm else "the simulated arm's"
        print(
            f"compiling {which} 1 kHz loop (first run only, about 15 s)...",
            file=sys.stderr,
            flush=True,
        )


def add_robot_options(
    parser: argparse.ArgumentParser, cameras: tuple[str, ...], camera_default: str
) -> None:
    """Add the options that choose the arm and its camera, worded alike in every tool:
    ``--robot sim|franka``, ``--host``, ``--camera``."""
    parser.add_argument(
        "--robot",
        choices=["sim", "franka"],
        default="sim",
        help="sim: the simulated (MuJoCo) cell; franka: a Franka FR3 (or franky-sim) at --host",
    )
    parser.add_argument("--host", help="franka: the robot's FCI address")
    cameras_help = {
        "none": "none (only trees without vision, or --motion-only)",
        "realsense": "realsense (a RealSense D4xx on the wrist)",
        "scene": "scene (the simulated cell rendered from the arm's pose, for franky-sim)",
    }
    parser.add_argument(
        "--camera",
        choices=list(cameras),
        default=camera_default,
        help="franka: the wrist camera: " + ", ".join(cameras_help[c] for c in cameras),
    )


def check_robot_options(parser: argparse.ArgumentParser, args) -> None:
    """Refuse a ``--host`` without ``--robot franka`` and the other way round (usage error)."""
    if args.robot == "franka" and not args.host:
        parser.error("--robot franka needs --host ADDRESS (the robot's FCI address)")
    if args.host and args.robot != "franka":
        parser.error("--host is for --robot franka")


def non_negative_int(text: str) -> int:
    """argparse type: an integer >= 0 (seeds)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number, got '{text}'") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1 (counts)."""
    value = non_negative_int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got '{text}'") from None
    if not (value > 0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return value


def guarded(main: Callable[[], int]) -> int:
    """Run a tool's main: Ctrl-C, a closed pipe and file-system errors end with one line."""
    try:
        return main()
    except KeyboardInterrupt:
        print("\ninterrupted (what was written so far is complete)", file=sys.stderr)
        return INTERRUPTED
    except BrokenPipeError:
        # The reader went away (e.g. `| head`): say nothing more.
        sys.stderr.close()
        return 1
    except OSError as exc:
        print(f"error: {exc.filename or ''}: {exc.strerror or exc}", file=sys.stderr)
        return 2
