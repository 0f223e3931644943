"""Teach a part: capture the global and detailed RGB-D views at the taught poses, compute
g_x_d, and save the teach data next to the cell (with a picture of the features).

On the simulated cell by default; ``--robot franka --host ADDRESS`` teaches on a Franka with
its wrist camera (``--camera realsense``, or ``scene`` on franky-sim). ``--guide`` teaches by
guiding: the arm goes compliant, the part is guided into its slot by hand (in simulation, by a
scripted hand) and Enter records the seat; the views are derived from it, shown and confirmed
(``--yes`` accepts them)."""

from __future__ import annotations

import sys
from pathlib import Path

from skills.apps.cli import (
    ToolParser,
    add_robot_options,
    check_robot_options,
    non_negative_int,
    positive_float,
    print_json,
    tool,
)

DEFAULT_TIMEOUT = 300.0  # [s] an unanswered prompt ends the guided teach (skills.apps.prompts)


@tool
def main(argv=None, prog: str | None = None) -> int:
    parser = ToolParser(prog=prog, description=__doc__)
    parser.add_argument("--cell", type=Path, required=True, help="cell YAML file")
    add_robot_options(parser, ("realsense", "scene"), "realsense")
    parser.add_argument(
        "--seed",
        type=non_negative_int,
        default=0,
        help="which simulated robot (its calibration errors)",
    )
    parser.add_argument("--force", action="store_true", help="replace existing teach data")
    parser.add_argument(
        "--out", type=Path, help="where to write the teach data (default: the cell's teach folder)"
    )
    parser.add_argument(
        "--guide",
        action="store_true",
        help="teach by guiding: the arm compliant, the part guided into its slot by hand, Enter "
        "records the seat, the views are derived from it and confirmed",
    )
    parser.add_argument("--yes", action="store_true", help="guide: accept every proposal")
    parser.add_argument(
        "--timeout",
        type=positive_float,
        help=f"guide: longest wait for an answer [s] (default {DEFAULT_TIMEOUT:.0f})",
    )
    parser.add_argument(
        "--json",
        action="store_true",
        help="guide: print one JSON object, alone on stdout (the text for people goes to stderr)",
    )
    args = parser.parse_args(argv)
    check_robot_options(parser, args)
    if not args.guide and (args.yes or args.json or args.timeout is not None):
        parser.error("--yes, --timeout and --json are options of --guide")
    # imported once the arguments are good: --help and a bad argument answer at once,
    # without loading MuJoCo and numba
    from skills.apps.cli import (
        assembly_path,
        load_cell_or_report,
        note_first_compile,
        refuse_installed,
    )
    from skills.apps.teach import check_teach_cell
    from skills.cell import require_simulation
    from skills.errors import BusyError, RobotError, SkillsError
    from skills.teach_data import teach_folder

    found = assembly_path(args.cell)
    if found is not None:
        return _assembly(found, args)
    cell = load_cell_or_report(args.cell)
    if cell is None:
        return 2
    folder = args.out or teach_folder(cell)
    try:
        if not args.guide:
            check_teach_cell(cell, on_robot=args.robot == "franka")
        elif args.robot != "franka":  # a guided teach derives its views: it needs none given
            require_simulation(cell)
        refuse_installed(folder, "--out FOLDER")
    except SkillsError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    problem = _folder_problem(folder, args.force)
    if problem:
        print(f"error: {folder}: {problem}", file=sys.stderr)
        return 2
    note_first_compile(real_arm=args.robot == "franka")
    if args.guide:
        return _guide(cell, folder, args)
    try:
        from skills.apps.teach import teach_in_simulation, teach_on_franka
        from skills.files import writing

        with writing(folder, "teach data"):
            if args.robot == "franka":
                saved, summary = teach_on_franka(cell, args.host, args.camera, folder, args.force)
            else:
                saved, summary = teach_in_simulation(cell, args.seed, folder, args.force)
    except (RobotError, BusyError) as exc:  # nothing taught: as for a missing file
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except SkillsError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    print(summary)
    print(f"saved: {saved} (picture: {saved / 'features.png'})")
    return 0


def _assembly(path: Path, args) -> int:
    """Teach an assembly in simulation: every slot (with the part in the hand and the slots
    before it filled) and the tray's pick poses."""
    from skills.apps.assembly import teach_assembly_in_simulation, teach_root
    from skills.apps.cli import refuse_installed
    from skills.assembly import load_assembly
    from skills.errors import BusyError, SkillsError
    from skills.files import writing

    if args.robot == "franka" or args.guide:
        print(
            "error: an assembly is taught in simulation here; on a Franka, teach each slot "
            "by guiding (tools/teach.py --guide) with its part cell",
            file=sys.stderr,
        )
        return 2
    try:
        assembly = load_assembly(path)
        folder = args.out or teach_root(assembly)
        refuse_installed(folder, "--out FOLDER")
        with writing(folder, "teach data"):
            saved, summary = teach_assembly_in_simulation(assembly, args.seed, folder, args.force)
    except (BusyError, SkillsError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(summary)
    print(f"saved: {saved} (a folder per slot, and tray.json)")
    return 0


def _folder_problem(folder: Path, force: bool) -> str:
    """Why teach data may not be written to ``folder`` ('' if it may): a new or empty folder
    takes it; one with teach data needs ``--force``; one with anything else is never replaced
    (it would be lost)."""
    if not folder.exists():
        return ""
    if not folder.is_dir():
        return "is a file, not a folder; give a new or empty folder with --out"
    if not any(folder.iterdir()):
        return ""
    if not (folder / "teach.json").exists():
        return (
            "holds files that are not teach data, which teaching would replace; give a new "
            "or empty folder with --out"
        )
    return "" if force else "teach data exists; pass --force to replace it"


def _guide(cell, folder: Path, args) -> int:
    """Teach by guiding; exit 2 with one line on a bad seat, a timeout or a fault (nothing
    written, the arm holding), 130 on Ctrl-C."""
    from skills.apps.cli import BAD_INPUT, INTERRUPTED
    from skills.apps.guided_teach import guide_in_simulation, guide_on_franka
    from skills.apps.prompts import Prompts
    from skills.errors import SkillsError
    from skills.files import writing
    from skills.transforms import pose_record

    out = sys.stderr if args.json else sys.stdout

    def say(line: str) -> None:
        print(line, file=out, flush=True)

    timeout = DEFAULT_TIMEOUT if args.timeout is None else args.timeout
    prompts = Prompts(timeout=timeout, accept=args.yes)
    try:
        with writing(folder, "teach data"):
            if args.robot == "franka":
                result = guide_on_franka(
                    cell, args.host, args.camera, folder, args.force, prompts, say
                )
            else:
                result = guide_in_simulation(cell, args.seed, folder, args.force, prompts, say)
    except KeyboardInterrupt:
        print("\ninterrupted: nothing taught; the arm holds where it is", file=sys.stderr)
        return INTERRUPTED
    except SkillsError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return BAD_INPUT
    say(result.summary)
    if result.seat_error_mm is not None:
        say(f"seat error against the simulator's seated part: {result.seat_error_mm:.3f} mm")
    say(f"saved: {result.folder} (picture: {result.folder / 'features.png'})")
    if args.json:
        error = result.seat_error_mm
        record = {
            "seat_error_mm": None if error is None else round(error, 4),
            "global_view": pose_record(result.T_global),
            "detailed_view": pose_record(result.T_detailed),
            "seat": pose_record(result.T_seat),
            "teach_dir": str(result.folder),
        }
        print_json(record)
    return 0
