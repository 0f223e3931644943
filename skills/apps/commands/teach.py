"""Teach a part: capture the global and detailed RGB-D views at the taught poses, compute
g_x_d, and save the teach data next to the cell (with a picture of the features).

On the simulated cell by default; ``--robot franka --host ADDRESS`` teaches on a Franka with
its wrist camera (``--camera realsense``, or ``scene`` on franky-sim)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from skills.apps.cli import non_negative_int


def main(argv=None, prog: str | None = None) -> int:
    parser = argparse.ArgumentParser(prog=prog, description=__doc__)
    parser.add_argument("--cell", type=Path, required=True, help="cell YAML file")
    parser.add_argument(
        "--robot", choices=["mujoco", "franka"], default="mujoco", help="backend (default mujoco)"
    )
    parser.add_argument("--host", help="franka: the robot's FCI address")
    parser.add_argument(
        "--camera",
        choices=["realsense", "scene"],
        default="realsense",
        help="franka: the wrist camera (scene: the simulated cell rendered, for franky-sim)",
    )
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
    args = parser.parse_args(argv)
    if (args.robot == "franka") != bool(args.host):
        parser.error("--robot franka needs --host ADDRESS, and only it takes --host")
    # imported once the arguments are good: --help and a bad argument answer at once,
    # without loading MuJoCo and numba
    from skills.apps.cli import load_cell_or_report, note_first_compile, refuse_installed
    from skills.apps.teach import check_teach_cell
    from skills.errors import BusyError, RobotError, SkillsError
    from skills.teach_data import teach_folder

    cell = load_cell_or_report(args.cell)
    if cell is None:
        return 2
    folder = args.out or teach_folder(cell)
    try:
        check_teach_cell(cell, on_robot=args.robot == "franka")
        refuse_installed(folder, "--out FOLDER")
    except SkillsError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if folder.exists() and not args.force:
        print(f"error: {folder}: teach data exists; pass --force to replace it", file=sys.stderr)
        return 2
    note_first_compile(real_arm=args.robot == "franka")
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
