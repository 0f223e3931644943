"""Where the comparison study's full method spent its robot time before the cycle-time work.

Runs the full row's trials (study seed 0, the seeds ``tools/evaluate.py --study comparison``
gives them) on the code of commit b4ed316, and adds up, tick by tick, the robot time each
running leaf spent in each of its stages. It reads that commit's node internals, so it runs
only there:

    git worktree add ../before b4ed316
    cd ../before && PYTHONPATH=. python ../main/docs/studies/cycle-before.py cells/ram.yaml 100 \
        ../main/docs/studies/cycle-before-ram.json
"""

from __future__ import annotations

import collections
import dataclasses
import json
import sys

import numpy as np
import py_trees
from py_trees.common import Status

from skills import resources
from skills.apps import studies
from skills.apps.runner import TREE_PERIOD
from skills.apps.trial import start_trial
from skills.trees import load_tree

STAGES = {
    "MoveToPose": "move to the global view",
    "via:approach pose": "move to the approach pose",
    "via:detailed view": "approach to the detailed view",
    "pbvs:move": "rough locate: servo steps",
    "fi:moving": "fine insert: steps",
    "fi:pressing": "fine insert: presses",
    "fi:tare": "fine insert: tare",
    "fi:sense": "fine insert: other",
}


def stage(leaf) -> str:
    """The running leaf's stage, by that commit's node internals."""
    kind = type(leaf).__name__
    if kind == "ResidualRLFineInsert":
        key = "fi:" + leaf._phase.value
    elif kind == "PBVSRoughLocate":
        key = "pbvs:" + ("move" if leaf._moving else "capture")
    elif kind == "MoveViaRecordedTransform":
        key = "via:" + leaf._leg
    else:
        key = kind
    return STAGES.get(key, key)


def main(cell_path: str, trials: int, out: str) -> None:
    worker = studies._Worker(cell_path, None, "comparison", 0)
    rl = dataclasses.replace(worker.cell.rl, eval_max_steps=1000)  # the comparison's rule
    cell = dataclasses.replace(worker.cell, rl=rl)
    robot = worker.robot
    result = {}
    for board in ("fixed", "moved"):
        total, seated, cycle = collections.Counter(), 0, []
        for trial in range(trials):
            rng = np.random.default_rng(studies.trial_seed(0, "full", board, trial))
            start_trial(robot, cell, rng, moved=board == "moved")
            py_trees.blackboard.Blackboard.clear()
            root = load_tree(resources.tree("insert"))
            tree = py_trees.trees.BehaviourTree(root)
            tree.setup(
                timeout=py_trees.common.Duration.INFINITE, robot=robot, cell=cell, rng=rng,
                teach=worker.teach, policy=worker.table,
            )
            t0 = robot.state().time
            while robot.state().time - t0 < studies.TRIAL_CAP:
                tree.tick()
                if root.status in (Status.SUCCESS, Status.FAILURE):
                    break
                for leaf in root.iterate():
                    if leaf.status is Status.RUNNING and not leaf.children:
                        total[stage(leaf)] += TREE_PERIOD
                robot.advance(TREE_PERIOD)
            cycle.append(robot.state().time - t0)
            seated += root.status is Status.SUCCESS and robot.truth().seated(cell)
        ranked = sorted(total.items(), key=lambda kv: -kv[1])
        result[board] = {
            "success": seated,
            "trials": trials,
            "cycle_s_mean": round(float(np.mean(cycle)), 2),
            "cycle_s_p95": round(float(np.percentile(cycle, 95)), 2),
            "phases": {k: round(v / trials, 2) for k, v in ranked},
        }
        print(board, result[board], flush=True)
    with open(out, "w") as f:
        json.dump(result, f, indent=1)


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]), sys.argv[3])
