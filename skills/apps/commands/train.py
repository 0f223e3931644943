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
    parser.add_argument(
        "--cell",
        type=Path,
        action="append",
        required=True,
        help="the cell: a YAML file or a shipped cell's name; give it again for more cells",
    )
    parser.add_argument(
        "--episodes",
        type=int,
        default=None,
        help="training episodes (default: the cell's rl.episodes, 500 unless it says)",
    )
    parser.add_argument("--max-steps", type=int, default=None, help="steps per episode")
    parser.add_argument(
        "--seed",
        type=non_negative_int,
        nargs="+",
        default=[0],
        help="seed of the whole run; several seeds train a table each (to choose the best of "
        "them on held-out trials), written as <cell>-seed<S>.json",
    )
    parser.add_argument(
        "--executor",
        choices=["local", "ray"],
        default="local",
        help="local: one cell and seed after another here; ray: a task each on a Ray cluster "
        "(the ray extra; docs/cluster.md)",
    )
    parser.add_argument(
        "--address", help="--executor ray: the cluster's address (none: a local Ray started here)"
    )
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
    counts = (args.episodes, args.max_steps)
    if args.workers < 1 or any(n is not None and n < 1 for n in counts):
        parser.error("--episodes, --max-steps and --workers must be positive")
    if args.out is not None and args.out.is_dir():
        parser.error(f"--out {args.out} is a folder; give the policy file's name (.json)")
    if args.out is not None and len(args.cell) * len(args.seed) > 1:
        parser.error("--out names one policy file: give one --cell and one --seed with it")
    if args.address and args.executor != "ray":
        parser.error("--address is for --executor ray")
    # imported once the arguments are good: --help and a bad argument answer at once,
    # without loading MuJoCo and numba
    from skills.apps.cli import load_cell_or_report, note_first_compile
    from skills.errors import SkillsError

    cells = [load_cell_or_report(c) for c in args.cell]
    if any(c is None for c in cells):
        return 2
    jobs = [
        (c, seed, args.out if args.out else _out(c, seed, len(args.seed) > 1))
        for c in cells
        for seed in args.seed
    ]
    note_first_compile()
    settings = (args.episodes, args.max_steps, args.fresh, args.workers, args.reward, args.teach)
    try:
        if args.executor == "ray":
            from skills.apps.training_report import train_on_ray

            summaries = train_on_ray(jobs, settings, args.address)
        else:
            summaries = [_train_one(c, seed, out, *settings) for c, seed, out in jobs]
    except SkillsError as exc:
        print(f"\nerror: {exc}", file=sys.stderr)
        return 2
    print("\n\n".join(summaries))
    return 0


def _out(cell, seed: int, several: bool) -> Path | None:
    """The policy file of one seed of several (``<cell>-seed<S>.json``), or the cell's own."""
    from skills.apps.training_report import policy_path

    path = policy_path(cell)
    return path.with_name(f"{cell.name}-seed{seed}.json") if several else None


def _train_one(cell, seed, out, episodes, max_steps, fresh, workers, reward, teach) -> str:
    from skills.apps.training_report import train_and_save

    return train_and_save(cell, episodes, max_steps, seed, out, fresh, workers, reward, teach)
