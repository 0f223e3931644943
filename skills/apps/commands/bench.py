"""Benchmarks (not tests). ``robot``: the simulated arm's 1 kHz loop and camera. ``vision``:
the time of a PBVS locate (ORB, matching, RANSAC) on rendered frames. ``franka``: the Franka
backend's torque loop against a robot or franky-sim at ``--host`` (rate, compute per tick,
late ticks, hold drift). ``soak``: many insertions in one process (memory growth, success, the
same seed first and last)."""

from __future__ import annotations

import sys
from pathlib import Path

from skills.apps.cli import ToolParser, positive_float, positive_int, print_json, tool

DEFAULT_CELL = "cells/ram.yaml"


@tool
def main(argv=None, prog: str | None = None) -> int:
    parser = ToolParser(prog=prog, description=__doc__)
    parser.add_argument(
        "what",
        choices=["robot", "vision", "franka", "soak", "trial"],
        help="robot: loop speed, tick time, RGB-D frame time; vision: locate time per frame; "
        "franka: the real backend's loop timing at --host; soak: --trials insertions in one "
        "process; trial: where a study trial's time goes, per fine-insert step (20 trials, or "
        "--trials)",
    )
    parser.add_argument(
        "--trials",
        type=positive_int,
        default=1000,
        help="soak: insertions; trial: ablation trials (there 20 unless given)",
    )
    parser.add_argument(
        "--host",
        help="franka: the robot's (or franky-sim's) address; default: start franky-sim here",
    )
    parser.add_argument(
        "--cell",
        type=Path,
        help=f"the cell: a YAML file or a shipped cell's name (default: {DEFAULT_CELL}, said "
        "when taken)",
    )
    parser.add_argument(
        "--seconds",
        type=positive_float,
        default=None,
        help="seconds per measurement (robot: simulated, default 5; franka: wall, default 10)",
    )
    parser.add_argument(
        "--json",
        action="store_true",
        help="print one JSON object, alone on stdout (the text for people goes to stderr)",
    )
    args = parser.parse_args(argv)
    if args.cell is None:
        args.cell = Path(DEFAULT_CELL)
        print(f"bench: on {DEFAULT_CELL} (the default; --cell for another)", file=sys.stderr)
    if args.host and args.what != "franka":
        parser.error("only franka takes --host")
    # imported once the arguments are good: --help and a bad argument answer at once,
    # without loading MuJoCo and numba
    from skills.apps.bench import bench_franka, bench_robot, bench_vision, check_bench_cell
    from skills.apps.cli import assembly_path, load_cell_or_report, note_first_compile

    found = assembly_path(args.cell)
    if found is not None:
        return _assembly_soak(found, args)
    cell = load_cell_or_report(args.cell)
    if cell is None:
        return 2
    from skills.errors import ConfigError

    try:
        check_bench_cell(cell, args.what)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    note_first_compile(real_arm=args.what == "franka")
    if args.what == "vision":
        figures = bench_vision(cell)
    elif args.what == "trial":
        from skills.apps.bench_trial import bench_trial

        figures = bench_trial(cell, trials=args.trials if args.trials != 1000 else 20)
    elif args.what == "soak":
        from skills.apps.bench import bench_soak

        def progress(done, total, success, wall):
            print(
                f"\r{done}/{total} insertions, {success} seated, {wall:.0f} s",
                end="",
                file=sys.stderr,
                flush=True,
            )

        from skills.errors import SkillsError

        try:
            figures = bench_soak(cell, args.trials, progress=progress)
        except SkillsError as exc:  # no teach data or policy for the cell
            print(f"\nerror: {exc}", file=sys.stderr)
            return 2
        print(file=sys.stderr)
    elif args.what == "franka":
        from skills.errors import RobotError

        try:
            figures = bench_franka(cell, args.host, seconds=args.seconds or 10.0)
        except RobotError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
    else:
        figures = bench_robot(cell, seconds=args.seconds or 5.0)
    return _report(figures, args.json)


def _assembly_soak(path, args) -> int:
    """``soak`` of an assembly: ``--trials`` assemblies in one process (default 20)."""
    from skills.apps.bench import bench_assembly_soak
    from skills.assembly import load_assembly
    from skills.errors import SkillsError

    if args.what != "soak":
        print("error: an assembly has only the soak benchmark", file=sys.stderr)
        return 2
    trials = args.trials if args.trials != 1000 else 20

    def progress(done, total, success, wall):
        print(
            f"\r{done}/{total} assemblies, {success} whole, {wall:.0f} s",
            end="",
            file=sys.stderr,
            flush=True,
        )

    try:
        figures = bench_assembly_soak(load_assembly(path), trials, progress=progress)
    except SkillsError as exc:
        print(f"\nerror: {exc}", file=sys.stderr)
        return 2
    print(file=sys.stderr)
    return _report(figures, args.json)


def _report(figures: dict, as_json: bool) -> int:
    """Print the figures, a line per figure (and one JSON object last with ``--json``)."""
    from skills.versions import versions, versions_line

    for key, value in figures.items():
        print(f"{key:32s} {value}")
    print(f"{'made with':32s} {versions_line()}")
    if as_json:
        print_json({**figures, "versions": versions()})
    return 0
