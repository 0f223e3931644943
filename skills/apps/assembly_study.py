"""The assembly study: the whole tree over an assembly, trial after trial, the board moved as in
the comparison study (``tools/evaluate.py --study assembly --cell cells/assembly.yaml``).

Each trial has its own seed (study seed, trial), and every trial resets the worker's robot
whole, so the table is the same for any number of workers. A trial records, per part, the
robot's verdict, the simulator's, the true peak force, the slip in the hand and the cycle time.
"""

from __future__ import annotations

import csv
import io
import sys
import time
from pathlib import Path

import numpy as np

from skills import resources
from skills.apps import studies
from skills.apps.assembly import load_slots, run_assembly
from skills.apps.metrics import wilson
from skills.apps.pool import WorkerPool
from skills.apps.studies import TRIAL_CAP
from skills.assembly import Assembly, load_assembly
from skills.files import write_atomic
from skills.robot.mujoco_assembly import assembly_robot
from skills.sim.assembly_scene import build_assembly_model

STUDY_ROW = 7  # the assembly study's place in a trial seed (after the papers' ten rows)
UNLIMITED = 1000  # the comparison study's fine insert: no step limit but the time cap


def trial_seed(seed: int, trial: int) -> list[int]:
    """The entropy of one assembly trial's generator."""
    return [seed, STUDY_ROW, 2, trial]


class _Worker:
    def __init__(self, path: str, policy: str | None, seed: int, max_steps: int | None):
        self.assembly = load_assembly(path)
        self.slots = load_slots(self.assembly, policy=policy)
        self.tree = resources.tree("assemble")
        self.seed, self.max_steps = seed, max_steps
        robot_seed = self.slots.teach[self.assembly.slots[0]].robot_seed
        model = build_assembly_model(self.assembly)
        self.robot = assembly_robot(self.assembly, robot_seed, model=model)

    def run(self, trial: int) -> dict:
        entropy = trial_seed(self.seed, trial)
        # The comparison study's rules, slot by slot: no step limit, only the time cap.
        result = run_assembly(
            self.assembly,
            self.tree,
            entropy,
            write=False,
            robot=self.robot,
            slots=self.slots,
            max_steps=self.max_steps,
            cap=TRIAL_CAP * len(self.assembly.slots),
        )
        row = {
            "trial": trial,
            "seed": "-".join(map(str, entropy)),
            "success": result.success,
            "seated": result.seated,
            "sim_s": result.sim_s,
            "over_20n_s": result.time_over_20n_s,
            "longest_over_20n_s": result.longest_over_20n_s,
            "path_m": result.path_m,
            "jerk": result.jerk,
            "phases": " ".join(f"{k}={v:.3f}" for k, v in (result.phases or {}).items()),
            "reason": "" if result.success else result.message,
        }
        for part in result.parts:
            name = part["name"]
            for key in ("success", "seated_truth", "max_contact_force_n", "slip_mm", "cycle_s"):
                row[f"{name}.{key}"] = part[key]
        return row


_WORKER: _Worker | None = None


def _init(args) -> None:
    global _WORKER
    _WORKER = _Worker(*args)


def _run(trial: int) -> dict:
    return _WORKER.run(trial)


def run_assembly_study(
    assembly: Assembly,
    trials: int,
    seed: int,
    workers: int,
    policy: str | None = None,
    max_steps: int | None = UNLIMITED,
) -> tuple[list[dict], float]:
    """Run ``trials`` assembly trials in ``workers`` processes; return the rows, in order.

    ``max_steps``: each fine insert's step limit; by default none, as the comparison study
    (each attempt is still capped in robot time); None: the cells' own (the shipped tree's
    ``tools/run.py`` run)."""
    wall = time.perf_counter()
    done: list[dict] = []
    with WorkerPool(workers, _init, ((assembly.path, policy, seed, max_steps),)) as pool:
        for row in pool.imap(_run, range(trials)):
            done.append(row)
            elapsed = time.perf_counter() - wall
            eta = elapsed / len(done) * (trials - len(done))
            sys.stderr.write(f"\r{len(done)}/{trials} trials, {elapsed:5.0f} s, ~{eta:4.0f} s left")
            sys.stderr.flush()
    sys.stderr.write("\n")
    return done, time.perf_counter() - wall


def summarise(assembly: Assembly, rows: list[dict]) -> list[dict]:
    """One row per part, and one for the whole assembly."""
    out = []
    for slot in assembly.slots:
        ok = [r[f"{slot}.success"] for r in rows]
        truth = [r[f"{slot}.seated_truth"] for r in rows]
        force = [r[f"{slot}.max_contact_force_n"] for r in rows]
        slip = [r[f"{slot}.slip_mm"] for r in rows]
        cycle = [r[f"{slot}.cycle_s"] for r in rows if r[f"{slot}.success"]]
        limit = assembly.cells[slot].safety.max_force
        out.append(
            {
                "name": slot,
                "success": sum(ok),
                "trials": len(rows),
                "success_ci95": wilson(sum(ok), len(rows)),
                "seated_truth": sum(truth),
                "disagree": sum(a != b for a, b in zip(ok, truth, strict=True)),
                "max_force_n": round(max(force), 1),
                "over_force_limit": sum(f > limit for f in force),
                "slip_mm_mean": round(float(np.mean(slip)), 3),
                "slip_mm_max": round(float(np.max(slip)), 3),
                "cycle_s_mean": round(float(np.mean(cycle)), 2) if cycle else 0.0,
                "cycle_s_p95": round(float(np.percentile(cycle, 95)), 2) if cycle else 0.0,
            }
        )
    whole = [r["sim_s"] for r in rows]
    success = sum(r["success"] for r in rows)
    out.append(
        {
            "name": "all parts",
            "success": success,
            "trials": len(rows),
            "success_ci95": wilson(success, len(rows)),
            "cycle_s_mean": round(float(np.mean(whole)), 2),
            "cycle_s_p95": round(float(np.percentile(whole, 95)), 2),
            "over_20n_s_mean": round(float(np.mean([r["over_20n_s"] for r in rows])), 3),
            "over_20n_1s": sum(r["longest_over_20n_s"] > studies.OVER_20N_STRETCH for r in rows),
            "path_m_mean": round(float(np.mean([r["path_m"] for r in rows])), 3),
            "jerk_mean": round(float(np.mean([r["jerk"] for r in rows])), 2),
            "phase_s_mean": studies.phase_means([r["phases"] for r in rows]),
        }
    )
    return out


def markdown(rows: list[dict]) -> str:
    """The study's table."""

    def ci(r):
        low, high = r["success_ci95"]
        return f"{low * 100:.1f}-{high * 100:.1f} %"

    lines = [
        "| part | seated (robot) | 95 % CI | seated (simulator) | disagree | peak force [N] | "
        "over limit | slip mean / max [mm] | cycle mean / p95 [s] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows[:-1]:
        lines.append(
            f"| {r['name']} | {r['success']}/{r['trials']} | {ci(r)} | "
            f"{r['seated_truth']}/{r['trials']} | {r['disagree']} | {r['max_force_n']} | "
            f"{r['over_force_limit']} | {r['slip_mm_mean']} / {r['slip_mm_max']} | "
            f"{r['cycle_s_mean']} / {r['cycle_s_p95']} |"
        )
    last = rows[-1]
    lines.append(
        f"| **all parts** | **{last['success']}/{last['trials']}** | {ci(last)} | | | | | | "
        f"{last['cycle_s_mean']} / {last['cycle_s_p95']} (whole run) |"
    )
    lines += [
        "",
        f"Whole runs: over 20 N for more than 1 s in {last['over_20n_1s']} trials "
        f"({last['over_20n_s_mean']} s over 20 N a trial, mean); tool-point path "
        f"{last['path_m_mean']} m, jerk {last['jerk_mean']} m/s^3 (means).",
        "",
        "Where the robot time goes, mean seconds a trial (skills.apps.metrics.PHASES):",
        "",
        "| " + " | ".join(last["phase_s_mean"]) + " |",
        "|---" * len(last["phase_s_mean"]) + "|",
        "| " + " | ".join(f"{v:.2f}" for v in last["phase_s_mean"].values()) + " |",
    ]
    return "\n".join(lines) + "\n"


def write_csv(rows: list[dict], path: Path) -> Path:
    """Every trial, one line each."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(rows[0]), lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    write_atomic(path, buffer.getvalue().encode())
    return path
