"""Run the paper's studies on the simulated cell: ``--study ablation`` (Table I) or
``--study comparison`` (Table II); a markdown table beside the paper's figures, a CSV of every
trial, a bar chart, and with ``--json`` one JSON object as the last line."""

from __future__ import annotations

import sys
from pathlib import Path

from skills.apps.cli import ToolParser, non_negative_int, print_json, tool


@tool
def main(argv=None, prog: str | None = None) -> int:
    parser = ToolParser(prog=prog, description=__doc__)
    parser.add_argument("--study", choices=["ablation", "comparison", "assembly"], required=True)
    parser.add_argument(
        "--cell",
        type=Path,
        required=True,
        help="the cell: a YAML file or a shipped cell's name (ram, ssd, pcie; assembly for "
        "--study assembly)",
    )
    parser.add_argument("--trials", type=int, default=200, help="trials per row (and board)")
    parser.add_argument("--seed", type=non_negative_int, default=0, help="seed of the whole study")
    parser.add_argument(
        "--workers", type=int, default=2, help="processes (with --executor ray: actors)"
    )
    parser.add_argument(
        "--executor",
        choices=["local", "ray"],
        default="local",
        help="local: a pool of processes here; ray: actors on a Ray cluster (the ray extra; "
        "docs/cluster.md)",
    )
    parser.add_argument(
        "--address",
        help="--executor ray: the cluster's address (ray start --head prints it; auto: this "
        "machine's cluster); none: a local Ray started for the study",
    )
    parser.add_argument("--policy", help="policy file or 'hand-made' (default: the cell's)")
    parser.add_argument("--out", type=Path, default=Path("runs/studies"), help="output folder")
    parser.add_argument(
        "--json",
        action="store_true",
        help="print one JSON object, alone on stdout (the text for people goes to stderr)",
    )
    parser.add_argument(
        "--step-limit",
        action="store_true",
        help="assembly: each fine insert stops at its cell's rl.eval_max_steps, as tools/run.py "
        "runs the tree (default: no step limit, as the comparison study)",
    )
    parser.add_argument(
        "--replay",
        metavar="ROW:BOARD:TRIAL",
        help="run one trial of the study again, alone, as the study ran it, with a run folder "
        "and its page (the study's page lists the line for each failed trial)",
    )
    parser.add_argument(
        "--resume",
        action="store_true",
        help="go on with a study stopped part-way: the trials its CSV holds are kept, the rest "
        "run (each trial's row is written as it ends)",
    )
    parser.add_argument("--runs", type=Path, default=Path("runs"), help="--replay: run folders")
    parser.add_argument("--video", action="store_true", help="--replay: film the cell too")
    args = parser.parse_args(argv)
    if args.address and args.executor != "ray":
        parser.error("--address is for --executor ray")
    if args.study == "assembly" and (args.replay or args.video or args.resume):
        parser.error("--replay, --video and --resume are for the ablation and the comparison")
    if args.executor == "ray" and args.study == "assembly":
        parser.error("--executor ray runs the ablation and the comparison (the assembly: local)")
    if args.video and not args.replay:
        parser.error("--video films a replayed trial: give --replay ROW:BOARD:TRIAL")
    if args.trials < 1 or args.workers < 1:
        parser.error("--trials and --workers must be positive")
    if args.step_limit and args.study != "assembly":
        parser.error("--step-limit is an option of --study assembly")
    # imported once the arguments are good: --help and a bad argument answer at once,
    # without loading MuJoCo and numba
    from skills.apps.cli import load_cell_or_report, note_first_compile
    from skills.errors import SkillsError
    from skills.files import writing
    from skills.teach_data import load_teach

    if args.study == "assembly":
        return _assembly_study(args)
    cell = load_cell_or_report(args.cell)
    if cell is None:
        return 2
    try:
        load_teach(cell)
    except SkillsError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    note_first_compile()
    if args.replay:
        return _replay(args, cell)
    stem = args.out / f"{args.study}-{cell.name}-seed{args.seed}"
    try:
        with writing(stem, "study"):
            return _study(args, cell, stem)
    except SkillsError as exc:  # busy, another study's CSV, no Ray cluster
        print(f"error: {exc}", file=sys.stderr)
        return 2


def _study(args, cell, stem) -> int:
    from skills.apps import studies

    csv_path = stem.with_suffix(".csv")
    trials, wall = studies.run_study(
        args.study,
        cell,
        args.trials,
        args.seed,
        args.workers,
        args.policy,
        csv_path,
        args.resume,
        args.executor,
        args.address,
    )
    limit = cell.safety.max_force
    rows = studies.summarise(trials, limit)
    table = studies.markdown(args.study, rows)
    studies.write_atomic(stem.with_suffix(".md"), table)
    studies.write_json(
        stem.with_suffix(".json"), args.study, cell, args.seed, args.trials, rows, wall
    )
    studies.bar_chart(args.study, rows, stem.with_suffix(".png"), f"{cell.name}: {args.study}")
    from dataclasses import asdict

    from skills.apps.report import study_report

    failed = [
        (asdict(t), studies.replay_command(args.study, cell, args.seed, t, args.policy))
        for t in trials
        if not t.success
    ]
    title = f"{cell.name}: {args.study}, seed {args.seed}, {args.trials} trials a row"
    again = ["tools/evaluate.py", "--study", args.study, "--cell", str(cell.path), "--trials",
             str(args.trials), "--seed", str(args.seed)]  # fmt: skip
    again += ["--policy", args.policy] if args.policy else []
    study_report(stem.with_suffix(".html"), title, rows, stem.with_suffix(".png"), failed, again)
    print(table)
    print(
        f"{len(trials)} trials in {wall:.0f} s; table {stem}.md, trials {stem}.csv, "
        f"summary {stem}.json, chart {stem}.png, page {stem}.html"
    )
    print(studies.force_check(rows, limit))
    if args.json:
        print_json({"rows": rows, "wall_s": round(wall, 1)})
    return 0


def _replay(args, cell) -> int:
    """``--replay ROW:BOARD:TRIAL``: one trial again, with its run folder and page."""
    from skills.apps import studies
    from skills.errors import SkillsError

    try:
        job = studies.parse_job(args.replay, args.study)
        trial, folder = studies.replay_trial(
            args.study, cell, args.seed, job, args.runs, args.policy, args.video
        )
    except SkillsError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    verdict = "SEATED" if trial.seated_truth else "NOT SEATED"
    says = "seated" if trial.success else f"not seated ({trial.reason})"
    print(
        f"{verdict}: {args.study} trial {args.replay}, seed {args.seed}: the robot says {says}; "
        f"{trial.steps} steps, {trial.presses} presses, cycle {trial.cycle_s:.2f} s, peak "
        f"contact force {trial.max_force_n:.1f} N"
    )
    print(f"run folder: {folder} (report.html, log.jsonl, tree.btlog, wrench.png, tree.png)")
    if args.json:
        from dataclasses import asdict

        print_json({**asdict(trial), "run_dir": str(folder)})
    return 0 if trial.success else 1


def _assembly_study(args) -> int:
    """The assembly study (:mod:`skills.apps.assembly_study`)."""
    from skills import resources
    from skills.apps import assembly_study as study
    from skills.apps.assembly import load_slots
    from skills.apps.cli import assembly_path, note_first_compile
    from skills.assembly import load_assembly
    from skills.errors import BusyError, SkillsError
    from skills.files import writing

    try:
        path = assembly_path(args.cell)
        if path is None:
            raise SkillsError(
                f"{resources.find('cells', args.cell)}: --study assembly takes an assembly "
                "(cells/assembly.yaml), not a part cell"
            )
        assembly = load_assembly(path)
        load_slots(assembly, policy=args.policy)
    except SkillsError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    note_first_compile()
    suffix = "-step-limit" if args.step_limit else ""
    stem = args.out / f"assembly-{assembly.name}-seed{args.seed}{suffix}"
    try:
        with writing(stem, "study"):
            rows, wall = study.run_assembly_study(
                assembly,
                args.trials,
                args.seed,
                args.workers,
                args.policy,
                None if args.step_limit else study.UNLIMITED,
            )
            summary = study.summarise(assembly, rows)
            table = study.markdown(summary)
            study.write_atomic(stem.with_suffix(".md"), table.encode())
            study.write_csv(rows, stem.with_suffix(".csv"))
    except BusyError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(table)
    print(f"{len(rows)} trials in {wall:.0f} s; table {stem}.md, trials {stem}.csv")
    failed = [r for r in rows if not r["success"]]
    for r in failed:
        print(f"  trial {r['trial']} (seed {r['seed']}): {r['reason']}")
    if args.json:
        print_json({"rows": summary, "wall_s": round(wall, 1)})
    return 0
