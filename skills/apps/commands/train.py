"""Train the residual Q-learning policy of a cell on the simulated cell; write the policy file
next to the cell and a PNG of the learning curve. An interrupted run resumes from its
checkpoint (run the same command again)."""

from __future__ import annotations

import sys
from pathlib import Path

from skills.apps.cli import ToolParser, non_negative_int, tool


@tool
def main(argv=None, prog: str | None = None) -> int:
    parser = ToolParser(prog=prog, description=__doc__)
    parser.add_argument("--cell", type=Path, required=True, help="cell YAML file")
    parser.add_argument("--episodes", type=int, default=500, help="training episodes")
    parser.add_argument("--max-steps", type=int, default=None, help="steps per episode")
    parser.add_argument("--seed", type=non_negative_int, default=0, help="seed of the whole run")
    parser.add_argument("--out", type=Path, help="policy file (default: the cell's policy/)")
    parser.add_argument(
        "--teach",
        type=Path,
        help="the simulated cell's teach data (default: the cell's, cells/teach/<cell>); a real "
        "cell's own teach data holds its camera's images, not the simulator's",
    )
    parser.add_argument("--fresh", action="store_true", help="ignore an existing checkpoint")
    parser.add_argument(
        "--workers",
        type=int,
        default=1,
        help="processes: episodes run in batches of this many on one table snapshot",
    )
    parser.add_argument(
        "--reward",
        choices=["paper", "step-cost"],
        default="step-cost",
        help="step-cost (default): -150 |s_xy| - s/s_max per step, so every step costs; paper: "
        "1 - 150 |s_xy| - s/s_max, as printed, which pays more for a long episode than for a "
        "quick success",
    )
    args = parser.parse_args(argv)
    if args.episodes < 1 or args.workers < 1 or (args.max_steps is not None and args.max_steps < 1):
        parser.error("--episodes, --max-steps and --workers must be positive")
    if args.out is not None and args.out.is_dir():
        parser.error(f"--out {args.out} is a folder; give the policy file's name (.json)")
    # imported once the arguments are good: --help and a bad argument answer at once,
    # without loading MuJoCo and numba
    from skills.apps.cli import load_cell_or_report, note_first_compile
    from skills.apps.training_report import train_and_save
    from skills.errors import SkillsError

    cell = load_cell_or_report(args.cell)
    if cell is None:
        return 2
    note_first_compile()
    try:
        summary = train_and_save(
            cell,
            args.episodes,
            args.max_steps or cell.rl.max_steps,
            args.seed,
            args.out,
            args.fresh,
            args.workers,
            args.reward,
            args.teach,
        )
    except SkillsError as exc:
        print(f"\nerror: {exc}", file=sys.stderr)
        return 2
    print(summary)
    return 0
