"""Calibrate the wrist camera's mount (hand-eye, eye-in-hand) from views of the cell's ChArUco
target: ``tools/calibrate.py --cell cells/ram.yaml [--write]``.

The arm visits views planned around the target (its ``calibration:`` section), finds it in
each, and solves AX = XB with each of OpenCV's methods; the best, refined on the corners'
reprojection, is the mount. ``--write`` puts it into the cell file (only the mount's numbers
change). On the simulated cell by default; ``--robot franka --host ADDRESS`` calibrates a
Franka with its wrist camera (``--camera realsense``, or ``scene`` on franky-sim).
"""

from __future__ import annotations

import sys
from pathlib import Path

from skills.apps.cli import (
    ToolParser,
    add_robot_options,
    check_robot_options,
    non_negative_int,
    positive_int,
    print_json,
    tool,
)


def _args(argv, prog):
    parser = ToolParser(prog=prog, description=__doc__)
    parser.add_argument("--cell", type=Path, required=True, help="cell YAML file")
    add_robot_options(parser, ("realsense", "scene"), "realsense")
    parser.add_argument(
        "--poses", type=positive_int, default=15, help="views of the target (at least 12)"
    )
    parser.add_argument("--write", action="store_true", help="write the mount into the cell file")
    parser.add_argument(
        "--json",
        action="store_true",
        help="print one JSON object, alone on stdout (the text for people goes to stderr)",
    )
    parser.add_argument(
        "--runs", type=Path, default=Path("runs"), help="where the calibration's folder goes"
    )
    parser.add_argument(
        "--seed", type=non_negative_int, default=0, help="sim: which simulated robot"
    )
    parser.add_argument(
        "--true-mount-offset",
        nargs=2,
        type=float,
        metavar=("MM", "DEG"),
        help="sim: the camera's true mount is this far off the cell's (directions drawn from "
        "--seed); default: the robot's drawn calibration error (uncertainty.camera)",
    )
    args = parser.parse_args(argv)
    check_robot_options(parser, args)
    if args.true_mount_offset is not None:
        if args.robot != "sim":
            parser.error("--true-mount-offset is for the simulated cell (--robot sim)")
        if min(args.true_mount_offset) < 0:
            parser.error("--true-mount-offset takes MM DEG >= 0")
    if args.poses < 12:
        parser.error(f"--poses must be at least 12 (a well-posed AX = XB), got {args.poses}")
    return args


@tool
def main(argv=None, prog: str | None = None) -> int:
    args = _args(argv, prog)
    # imported once the arguments are good: --help and a bad argument answer at once
    from skills.apps.cli import BAD_INPUT, FAULT, load_cell_or_report, refuse_installed
    from skills.errors import BusyError, RobotError, SkillsError

    say = (lambda text: print(text, file=sys.stderr, flush=True)) if args.json else print
    cell = load_cell_or_report(args.cell)
    if cell is None:
        return BAD_INPUT
    cell_path = Path(cell.path)
    try:
        if args.write:
            refuse_installed(cell_path, "a copy of the cell")
        if cell.calibration is None:
            raise SkillsError(
                f"{cell_path}: the cell has no calibration: section (the target and where it "
                "lies); see docs/setting-up.md"
            )
    except SkillsError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return BAD_INPUT
    from skills.apps import calibrate as cal
    from skills.files import writing

    try:
        truth = None
        if args.robot == "franka":
            from skills.apps.hardware import franka_with_camera

            with franka_with_camera(cell, args.host, args.camera, True) as robot:
                result = cal.calibrate(robot, cell, args.poses, say)
                if args.camera == "scene":  # franky-sim's camera is simulated: it has a truth
                    truth = robot.camera.true_mount()
        else:
            robot, truth = cal.sim_robot(cell, args.seed, args.true_mount_offset)
            with robot:
                result = cal.calibrate(robot, cell, args.poses, say)
        if args.write:
            with writing(cell_path, "cell file"):
                cal.write_mount(cell_path, result.T_cam_ee)
    except cal.MotionStoppedError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return FAULT
    except (SkillsError, RobotError, BusyError) as exc:  # nothing written, the arm holds
        print(f"error: {exc}", file=sys.stderr)
        return BAD_INPUT
    report = cal.report(cell, result, truth, written=args.write)
    folder = cal.save(args.runs, report, result)
    report["run_dir"] = str(folder)
    for line in cal.summary(report):
        say(line)
    say(f"saved: {folder} (picture: {folder / 'calibration.png'})")
    if args.json:
        print_json(report)
    return 0
