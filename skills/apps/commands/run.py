"""Run a skill tree on the simulated cell: ``tools/run.py trees/insert.yaml --cell cells/ram.yaml``.

``--robot franka --host ADDRESS`` runs it on a real Franka (or franky-sim) instead;
``--motion-only`` keeps only the tree's moves (no camera, no contact). ``--demo robot`` runs
the open-loop robot demo (above the slot, descend, press).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from skills.apps.cli import (
    GROOT_PORT,
    ToolParser,
    add_robot_options,
    check_robot_options,
    non_negative_int,
    outcome_code,
    print_json,
    tool,
)

RUN_FILES = "report.html, log.jsonl, tree.btlog, wrench.png, tree.png, summary.json"  # a run's


def port_number(text: str) -> int:
    """argparse type: a TCP port for Groot2 (and the next one)."""
    value = non_negative_int(text)
    if not 1024 <= value <= 65534:
        raise argparse.ArgumentTypeError(f"must be a port within 1024 and 65534, got {value}")
    return value


def _args(argv, prog=None):
    parser = ToolParser(prog=prog, description=__doc__)
    parser.add_argument("tree", nargs="?", type=Path, help="tree file (.yaml or .xml)")
    parser.add_argument("--demo", choices=["robot"], help="robot: the open-loop robot demo")
    parser.add_argument(
        "--cell",
        type=Path,
        help="the cell: a YAML file, or a shipped cell's name (ram, ssd, pcie, assembly); "
        "required but with --check",
    )
    parser.add_argument(
        "--check",
        action="store_true",
        help="check the tree without a robot: load it, check its blackboard keys, draw it; "
        "with --cell, also what its nodes need of the cell (exit 2 on a problem)",
    )
    parser.add_argument(
        "--seed", type=non_negative_int, default=0, help="seed of every random draw"
    )
    parser.add_argument(
        "--policy",
        help="policy file, or 'hand-made'; default: the cell's trained policy if it has one",
    )
    parser.add_argument("--fixed-board", action="store_true", help="leave the board where taught")
    parser.add_argument("--runs", type=Path, default=Path("runs"), help="where run folders go")
    parser.add_argument(
        "--teach", type=Path, help="teach data folder (default: the cell's, cells/teach/<cell>)"
    )
    parser.add_argument("--quiet", action="store_true", help="do not draw the tree as it ticks")
    parser.add_argument("--picture", type=Path, help="demo: also save a PNG of the cell")
    add_robot_options(parser, ("none", "realsense", "scene"), "none")
    parser.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="inject a fault in simulation (repeatable): camera_dropout=0.3, camera_black=1, "
        "camera_saturated=1, depth_holes=0.5, slot_occluded=true, wrench_spikes=100 [N], "
        "wrench_drift=2 [N/s]; an assembly's: empty_pocket=SLOT, dropped_part=SLOT "
        "(docs/faults.md)",
    )
    parser.add_argument(
        "--motion-only",
        action="store_true",
        help="run only the tree's motion nodes (moves through free space)",
    )
    parser.add_argument(
        "--speed",
        type=float,
        default=1.0,
        help="scale the cell's planned speeds, accelerations and jerks by this share (0.1-1): "
        "first runs on a real cell go slowly",
    )
    parser.add_argument(
        "--video",
        action="store_true",
        help="film the simulated cell from a scene camera: run.webm, in the run's report.html",
    )
    parser.add_argument(
        "--groot",
        nargs="?",
        type=port_number,
        const=GROOT_PORT,
        metavar="PORT",
        help=f"serve the running tree to Groot2's monitor (BT.CPP's protocol) on PORT "
        f"(default {GROOT_PORT}) and PORT + 1; needs the groot extra",
    )
    parser.add_argument(
        "--json",
        action="store_true",
        help="print one JSON object, alone on stdout (the text for people goes to stderr)",
    )
    args = parser.parse_args(argv)
    if args.check and (args.tree is None or args.demo):
        parser.error("--check checks a tree file: give one (and no --demo)")
    if args.cell is None and not args.check:
        parser.error("--cell is required: a cell file, or a shipped cell's name (ram, ssd, pcie)")
    if args.video and (args.robot == "franka" or args.demo):
        parser.error("--video films the simulated cell: a tree run in simulation (no --demo)")
    if args.groot is not None and args.demo:
        parser.error("--groot watches a tree; --demo runs none")
    if (args.tree is None) == (args.demo is None):
        parser.error("give a tree file or --demo robot (one of them)")
    check_robot_options(parser, args)
    if args.robot == "franka" and args.demo:
        parser.error("--demo runs in simulation only")
    if not 0.1 <= args.speed <= 1.0:
        parser.error(f"--speed must be within 0.1 and 1 (a share of the cell's), got {args.speed}")
    if args.fault and (args.robot == "franka" or args.demo):
        parser.error("--fault injects faults in a simulated run of a tree only")
    return args


@tool
def main(argv=None, prog: str | None = None) -> int:
    args = _args(argv, prog)
    # imported once the arguments are good: --help and a bad argument answer at once,
    # without loading MuJoCo and numba
    from skills.apps.cli import assembly_path, load_cell_or_report, note_first_compile

    if args.check:
        return _check(args)
    found = assembly_path(args.cell)
    if found is not None:
        return _assembly(found, args)
    cell = load_cell_or_report(args.cell)
    if cell is None:
        return 2
    if args.speed != 1.0:
        cell = slowed(cell, args.speed)
    if args.fault:
        from skills.errors import SkillsError
        from skills.sim.faults import with_faults

        try:
            cell = with_faults(cell, args.fault)
        except SkillsError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
    if args.tree is not None:
        from skills import resources
        from skills.errors import SkillsError

        try:
            args.tree = resources.find("trees", args.tree)
        except SkillsError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
    note_first_compile(real_arm=args.robot == "franka")
    if args.tree is not None and _key_warnings(args.tree):
        return 2
    if args.demo:
        return _demo(cell, args)
    if args.robot == "franka":
        return _franka(cell, args)
    return _tree(cell, args)


def _check(args) -> int:
    """``--check``: the tree checked and drawn without a robot; 2 if anything is wrong."""
    from skills import resources
    from skills.apps.cli import assembly_path, load_cell_or_report
    from skills.apps.display import tree_text
    from skills.errors import SkillsError
    from skills.trees.lint import check_file

    try:
        path = resources.find("trees", args.tree)
        root, problems, notes = check_file(path)
    except SkillsError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    found = [str(p) for p in problems]
    if args.cell is not None:
        if assembly_path(args.cell) is not None:
            found.append(f"{args.cell}: --check takes a part cell (an assembly: run it)")
        else:
            cell = load_cell_or_report(args.cell)  # an unreadable cell says why, on stderr
            found += [f"{args.cell}: not a readable cell"] if cell is None else _needs(root, cell)
    out = sys.stderr if args.json else sys.stdout
    print(tree_text(root), file=out)
    for note in notes:
        print(f"note: {note}", file=out)
    for problem in found:
        print(f"problem: {problem}", file=out)
    nodes = len(list(root.iterate()))
    verdict = f"{len(found)} problem(s)" if found else "no problems"
    print(f"{path}: {nodes} nodes; {verdict}, {len(notes)} note(s)", file=out)
    if args.json:
        report = {"tree": str(path), "ok": not found, "nodes": nodes, "problems": found}
        print_json({**report, "notes": [str(n) for n in notes]})
    return 2 if found else 0


def _key_warnings(tree) -> bool:
    """Say, before a run, where the tree reads a key no node writes (``--check``'s problems):
    the run goes on, those ports reading as if left out. True if the tree does not load."""
    from skills.errors import SkillsError
    from skills.trees.lint import check_file

    try:
        _, problems, _ = check_file(tree)
    except SkillsError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return True
    for problem in problems:
        print(f"warning: {problem}", file=sys.stderr)
    return False


def _needs(root, cell) -> list[str]:
    """What the tree's nodes need from the cell that it does not have (teach data, a policy)."""
    from skills.errors import SkillsError
    from skills.rl.qtable import choose_policy
    from skills.teach_data import load_teach

    needs = {n for node in root.iterate() for n in getattr(node, "NEEDS", ())}
    found = []
    for need, load in (
        ("teach", lambda: load_teach(cell)),
        ("policy", lambda: choose_policy(cell, None)),
    ):
        if need in needs:
            try:
                load()
            except SkillsError as exc:
                found.append(str(exc))
    return found


def slowed(cell, share: float):
    """Return the cell with its planned speeds, accelerations and jerks scaled by ``share``
    (the safety limits stay: a slow run is stopped where a fast one would be)."""
    import dataclasses

    c = cell.controller
    scaled = {
        name: tuple(v * share for v in getattr(c, name))
        for name in ("max_velocity", "max_acceleration", "max_jerk")
    }
    return dataclasses.replace(cell, controller=dataclasses.replace(c, **scaled))


def _shower(args):
    """What draws the tree as it ticks (nothing with --quiet)."""
    from skills.apps.display import tree_text

    def show(root):
        if not args.quiet:
            print(tree_text(root) + "\n", flush=True)

    return show


def _franka(cell, args) -> int:
    from skills.apps.hardware import run_on_franka
    from skills.errors import SkillsError

    show = _shower(args)

    try:
        result = run_on_franka(
            cell,
            args.tree,
            args.host,
            args.runs,
            args.policy,
            motion_only=args.motion_only,
            camera=args.camera,
            on_change=show,
            teach_dir=args.teach,
            groot=args.groot,
            on_step=_step_line,
            command=_again(args),
        )
    except SkillsError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    x, y, z = (v * 1000 for v in result.final_xyz)
    print(
        f"{result.status}: {result.message}; {result.robot_s:.1f} s of robot time in "
        f"{result.wall_s:.1f} s; tool point at ({x:.1f}, {y:.1f}, {z:.1f}) mm"
    )
    print(
        f"control loop: {result.ticks} ticks, {result.late_ticks} late; compute per tick "
        f"{result.client_us_median:.0f} us median, {result.client_us_p99:.0f} us p99; "
        f"priority {result.priority}"
    )
    print(f"run folder: {result.run_dir} ({RUN_FILES})")
    if args.json:
        from dataclasses import asdict

        print_json(asdict(result))
    return outcome_code(result.success, result.fault)


def _tree(cell, args) -> int:
    from skills.apps.insertion import run_insertion
    from skills.errors import SkillsError

    show = _shower(args)

    try:
        result = run_insertion(
            cell,
            args.tree,
            args.seed,
            args.runs,
            args.policy,
            on_change=show,
            moved=not args.fixed_board,
            teach_dir=args.teach,
            motion_only=args.motion_only,
            groot=args.groot,
            on_step=_step_line,
            video=args.video,
            command=_again(args),
        )
    except SkillsError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    dx, dy, yaw = result.board_offset
    verdict = "SEATED" if result.seated_truth else "NOT SEATED"
    if result.over_force_limit:
        verdict += (
            f", OVER THE FORCE LIMIT ({result.max_contact_force_n:.1f} N > "
            f"{cell.safety.max_force:.0f} N, safety.max_force)"
        )
    if args.motion_only:
        print(
            f"MOTION PHASES {'DONE' if result.success else 'FAILED'}: {result.message}; "
            f"{result.sim_s:.1f} s simulated in {result.wall_s:.1f} s"
        )
        print(f"run folder: {result.run_dir} ({RUN_FILES})")
        return outcome_code(result.success, result.fault)
    from skills.trees import NO_VERDICT

    says = "seated" if result.success else "not seated"
    if NO_VERDICT in result.message:
        says = "nothing (the tree has no IsInserted)"
    print(
        f"{verdict}: inserted depth {result.inserted_depth_mm:.2f} mm (seated at >= "
        f"{cell.slot.success_depth * 1000:.1f} mm); the robot says "
        f"{says}; board moved by "
        f"({dx * 1000:.1f}, {dy * 1000:.1f}) mm, {yaw:.1f} deg; {result.steps} steps, "
        f"{result.presses} presses; peak contact force {result.max_contact_force_n:.1f} N; "
        f"{result.sim_s:.1f} s simulated in {result.wall_s:.1f} s"
    )
    print(f"tree: {result.message}")
    print(f"cycle {result.cycle_s:.2f} s of robot time: " + _phase_line(result.phases))
    if result.fault:
        print(f"stopped by: {result.fault}")
    print(f"policy: {result.policy}")
    print(f"run folder: {result.run_dir} ({RUN_FILES})")
    if args.json:
        keys = (
            "success",
            "seated_truth",
            "inserted_depth_mm",
            "steps",
            "presses",
            "sim_s",
            "wall_s",
            "max_contact_force_n",
            "cycle_s",
            "time_over_20n_s",
            "longest_over_20n_s",
            "path_m",
            "jerk",
            "phases",
            "run_dir",
            "message",
            "policy",
            "fault",
            "over_force_limit",
        )
        print_json({k: getattr(result, k) for k in keys})
    return outcome_code(result.success, result.fault)


def _again(args) -> list[str]:
    """The tools/run.py line that runs this run again (on the arm: its address and camera)."""
    line = ["tools/run.py", str(args.tree), "--cell", str(args.cell)]
    if args.robot == "franka":
        line += ["--robot", "franka", "--host", args.host, "--camera", args.camera]
    else:
        line += ["--seed", str(args.seed)]
    for flag, on in (("--fixed-board", args.fixed_board), ("--motion-only", args.motion_only)):
        line += [flag] if on else []
    for option, value in (("--policy", args.policy), ("--teach", args.teach)):
        line += [option, str(value)] if value else []
    line += ["--speed", str(args.speed)] if args.speed != 1.0 else []
    return line + [x for f in args.fault for x in ("--fault", f)]


def _step_line(node: str, step: dict) -> None:
    """A fine-insert step as it starts, one terminal line."""
    s_x, s_y, _ = step["visual_error_mm"]
    which = f", attempt {step['attempt']}" if step.get("attempt", 1) > 1 else ""
    print(
        f"  {node}{which}, step {step['step']}: state {tuple(step['state'])}, action "
        f"{step['action']}, alpha {step['alpha']:.2f}, visual error ({s_x:+.2f}, {s_y:+.2f}) "
        f"mm, depth {step['depth_mm']:.2f} mm",
        flush=True,
    )


def _phase_line(phases: dict) -> str:
    """The run's robot time by phase, largest first (skills.apps.metrics.PHASES)."""
    ranked = sorted(phases.items(), key=lambda kv: -kv[1])
    return ", ".join(f"{name} {seconds:.2f}" for name, seconds in ranked)


ASSEMBLY_FAULTS = ("empty_pocket", "dropped_part")


def _assembly(path, args) -> int:
    """Run a tree over an assembly (``cells/assembly.yaml``): a result per part."""
    from skills.apps.assembly import run_assembly
    from skills.assembly import load_assembly
    from skills.errors import SkillsError

    if args.robot == "franka" or args.demo or args.motion_only or args.video:
        print(
            "error: an assembly runs in simulation, as a whole tree (no --robot franka, "
            "--demo, --motion-only or --video yet)",
            file=sys.stderr,
        )
        return 2
    try:
        assembly = load_assembly(path)
        faults = {"empty_pocket": [], "dropped_part": []}
        for setting in args.fault:
            name, _, slot = setting.partition("=")
            if name not in ASSEMBLY_FAULTS:
                raise SkillsError(
                    f"--fault {setting}: an assembly takes {' and '.join(ASSEMBLY_FAULTS)} (=SLOT)"
                )
            if slot not in assembly.slots:
                raise SkillsError(
                    f"--fault {setting}: no slot '{slot}'; slots: {', '.join(assembly.slots)}"
                )
            faults[name].append(slot)
        if len(faults["dropped_part"]) > 1:
            raise SkillsError("--fault dropped_part: one slot per run")
        if args.tree is not None:
            from skills import resources

            args.tree = resources.find("trees", args.tree)
            if _key_warnings(args.tree):
                return 2
        result = run_assembly(
            assembly,
            args.tree,
            args.seed,
            args.runs,
            args.policy,
            moved=not args.fixed_board,
            teach_dir=args.teach,
            empty=tuple(faults["empty_pocket"]),
            drop=(faults["dropped_part"] or [""])[0],
            groot=args.groot,
            command=_again(args),
            on_step=_step_line,
        )
    except SkillsError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    dx, dy, yaw = result.board_offset
    print(
        f"{'ASSEMBLED' if result.success else 'NOT ASSEMBLED'}: {result.seated} of "
        f"{len(result.parts)} parts seated; board moved by ({dx * 1000:.1f}, {dy * 1000:.1f}) "
        f"mm, {yaw:.1f} deg; {result.sim_s:.1f} s simulated in {result.wall_s:.1f} s"
    )
    for part in result.parts:
        state = "seated" if part["success"] else (part["skipped"] or "not seated")
        print(
            f"  {part['name']}: {state}; depth {part['inserted_depth_mm']:.2f} mm, cycle "
            f"{part['cycle_s']:.1f} s, peak force {part['max_contact_force_n']:.1f} N, slip "
            f"{part['slip_mm']:.2f} mm"
        )
    print(f"tree: {result.message}")
    if result.fault:
        print(f"stopped by: {result.fault}")
    print(f"run folder: {result.run_dir} (log-<slot>.jsonl, wrench-<slot>.png, tree.png)")
    if args.json:
        keys = ("success", "seated", "parts", "total_cycle_s", "run_dir", "message", "fault")
        print_json({k: getattr(result, k) for k in keys})
    return outcome_code(result.success, result.fault)


def _demo(cell, args) -> int:
    import numpy as np

    from skills.apps.demo import check_demo_cell, run_robot_demo, save_picture
    from skills.errors import ConfigError
    from skills.robot.mujoco import MujocoRobot

    try:
        check_demo_cell(cell)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    with MujocoRobot(cell, np.random.default_rng(args.seed)) as robot:
        result = run_robot_demo(
            cell, robot, log=lambda line: print(f"[{robot.state().time:6.2f} s] {line}")
        )
        if args.picture:
            print(f"picture: {save_picture(robot, args.picture)}")
    verdict = "SEATED" if result.seated_truth else "NOT SEATED"
    print(
        f"{verdict}: inserted depth {result.inserted_depth_mm:.2f} mm (seated at "
        f">= {cell.slot.success_depth * 1000:.1f} mm); robot says "
        f"{'seated' if result.seated_by_robot else 'not seated'}; press stopped on "
        f"{result.press_reason}; peak contact force {result.max_contact_force_n:.1f} N; "
        f"{result.sim_s:.1f} s simulated in {result.wall_s:.1f} s"
    )
    if args.json:
        print_json(
            {k: (round(v, 4) if isinstance(v, float) else v) for k, v in result.__dict__.items()}
        )
    return 0 if result.seated_truth else 1
