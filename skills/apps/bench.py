"""Benchmarks of the simulated robot (not tests): loop speed in free space and in contact,
tick time, bare physics speed of the same model, RGB-D frame time."""

from __future__ import annotations

import contextlib
import ctypes
import gc
import multiprocessing
import os
import shutil
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np

from skills import resources
from skills.apps.insertion import run_insertion
from skills.apps.runner import TREE_PERIOD
from skills.cell import Cell, require_simulation
from skills.errors import RobotError
from skills.nodes.poses import taught_pose
from skills.robot.franka import FrankaRobot
from skills.robot.franka_loop import bare_loop
from skills.robot.franky_sim import FrankySim
from skills.robot.mujoco import MujocoRobot
from skills.transforms import inverse, pose_matrix
from skills.vision.features import match
from skills.vision.geometry import ransac_rigid
from skills.vision.pbvs import inlier_threshold, keyframe, locate


def check_bench_cell(cell: Cell, what: str) -> None:
    """Check that ``cell`` gives what bench ``what`` (robot, vision, franka, soak) uses: the
    simulated cell for all but franka, and the taught global view for vision.

    Raises:
        ConfigError: naming the missing key.
    """
    if what == "franka":
        return
    require_simulation(cell)
    if what == "vision":
        taught_pose("global_view", cell, None)


def _press_into_contact(robot: MujocoRobot, cell: Cell) -> None:
    """Rest the part on a slot wall, the set-point 5 mm below it: a steady ~15 N contact."""
    robot.reset_to_pose(robot.slot_pose() @ cell.ee_in_slot(0.001, dy=0.0008))
    robot.advance(0.2)
    robot.move_to(robot.slot_pose() @ cell.ee_in_slot(-0.005, dy=0.0008), speed=0.02)
    robot.advance(1.0)


def bench_robot(cell: Cell, seconds: float = 5.0, frames: int = 20, seed: int = 0) -> dict:
    """Measure the 1 kHz loop and the camera; return the figures of ``tools/bench.py robot``."""
    robot = MujocoRobot(cell, np.random.default_rng(seed))
    robot.advance(0.1)
    wall = time.perf_counter()
    for _ in range(int(seconds / TREE_PERIOD)):
        robot.advance(TREE_PERIOD)
    rtf_free = seconds / (time.perf_counter() - wall)

    _press_into_contact(robot, cell)
    m = robot.model
    start = mujoco.MjData(m)
    mujoco.mj_copyData(start, m, robot.data)
    n = int(seconds / m.opt.timestep)
    # One tick per call: the tick time, Python call included, and the torques for the replay.
    torques = np.empty((n, m.nu))
    ticks = np.empty(n)
    for i in range(n):
        t0 = time.perf_counter()
        robot.advance(0.001)
        ticks[i] = time.perf_counter() - t0
        torques[i] = robot.data.ctrl
    ticks_us = ticks * 1e6
    # As a tree runs it: 20 ms per call.
    chunks = int(seconds / TREE_PERIOD)
    contacts = 0
    wall = time.perf_counter()
    for _ in range(chunks):
        robot.advance(TREE_PERIOD)
        contacts += robot.data.ncon
    rtf_contact = chunks * TREE_PERIOD / (time.perf_counter() - wall)

    # The same model from the same state, replaying the recorded torques: physics alone.
    d = start
    bare_contacts = 0
    wall = time.perf_counter()
    for i in range(n):
        d.ctrl[:] = torques[i]
        mujoco.mj_step(m, d)
        bare_contacts += d.ncon
    bare = n / (time.perf_counter() - wall)

    robot.capture()  # first frame creates the GL context
    wall = time.perf_counter()
    for _ in range(frames):
        robot.capture()
    frame_ms = (time.perf_counter() - wall) / frames * 1e3
    robot.close()
    return {
        "realtime_factor_free": round(rtf_free, 2),
        "realtime_factor_contact": round(rtf_contact, 2),
        "tick_us_median": round(float(np.median(ticks_us)), 1),
        "tick_us_p99": round(float(np.percentile(ticks_us, 99)), 1),
        "bare_mj_step_per_s_contact": round(bare),
        "ratio_to_bare_contact": round(rtf_contact * 1000 / bare, 3),
        "rgbd_frame_ms": round(frame_ms, 1),
        "mean_contacts_controlled": round(contacts / chunks, 2),
        "mean_contacts_bare": round(bare_contacts / n, 2),
    }


def bench_vision(cell: Cell, frames: int = 20, seed: int = 0) -> dict:
    """Time ``locate`` on rendered frames of the global view; return ``tools/bench.py vision``.

    The current frames are taken at the taught global view moved by up to 2 cm and 5 deg, with
    the cell's depth noise and calibration error; the taught view is a keyframe made once, as a
    node does. The split times the steps of one locate one by one on the same frames.
    """
    rng = np.random.default_rng(seed)
    check_bench_cell(cell, "vision")
    view = taught_pose("global_view", cell, None)
    with MujocoRobot(cell, rng) as robot:
        robot.reset_to_pose(view)
        taught = robot.capture()
        shots = []
        for _ in range(frames):
            offset = pose_matrix(rng.uniform(-0.02, 0.02, 3), rng.uniform(-5.0, 5.0, 3))
            robot.reset_to_pose(view @ offset)
            shots.append(robot.capture())

    def ms(fn) -> tuple[float, object]:
        t0 = time.perf_counter()
        out = fn()
        return (time.perf_counter() - t0) * 1e3, out

    keyframe_ms, ref = ms(lambda: keyframe(taught))
    locate(shots[0], ref, rng)  # warm-up
    rows, errors, inliers = [], [], []
    for shot in shots:
        t_locate, located = ms(lambda shot=shot: locate(shot, ref, rng))
        t_uncached, _ = ms(lambda shot=shot: locate(shot, taught, rng))
        t_detect, now = ms(lambda shot=shot: keyframe(shot, "current"))
        t_match, pairs = ms(lambda now=now: match(now.features, ref.features))
        pairs = pairs[now.has_depth[pairs[:, 0]] & ref.has_depth[pairs[:, 1]]]
        P, Q = now.points[pairs[:, 0]], ref.points[pairs[:, 1]]
        fx = float(shot.K[0, 0])
        t_fit, _ = ms(
            lambda P=P, Q=Q, fx=fx: ransac_rigid(
                P, Q, rng, inlier_threshold(0.5 * (P[:, 2] + Q[:, 2]), fx)
            )
        )
        rows.append((t_locate, t_uncached, t_detect, t_match, t_fit))
        truth = inverse(taught.pose_ee_in_base @ taught.T_cam_ee) @ (
            shot.pose_ee_in_base @ shot.T_cam_ee
        )
        errors.append(np.linalg.norm(located.T_cstar_c[:3, 3] - truth[:3, 3]) * 1e3)
        inliers.append(located.inliers)
    t = np.array(rows)
    med = np.median(t, axis=0)
    return {
        "locate_ms_median": round(float(med[0]), 1),
        "locate_ms_p90": round(float(np.percentile(t[:, 0], 90)), 1),
        "locate_uncached_ms_median": round(float(med[1]), 1),
        "detect_ms_median": round(float(med[2]), 1),
        "match_ms_median": round(float(med[3]), 1),
        "fit_ms_median": round(float(med[4]), 1),
        "keyframe_ms": round(keyframe_ms, 1),
        "inliers_median": int(np.median(inliers)),
        "position_error_mm_median": round(float(np.median(errors)), 2),
        "position_error_mm_max": round(float(np.max(errors)), 2),
        "frames": frames,
    }


def bench_franka(cell: Cell, host: str | None, seconds: float = 10.0) -> dict:
    """Hold still on the Franka at ``host`` for ``seconds`` of wall time; return the loop's
    rate, its compute time per tick (readOnce returned to writeOnce done), the share of late
    ticks (more than 2 ms after the one before) and how far the tool point drifted.

    Without ``host``, franky-sim is started on a free loopback address for the measurement,
    and a second session that computes nothing measures how late the server's own ticks come
    (``server_late_ticks_ratio``): the share of late ticks the client cannot be blamed for.
    """
    with contextlib.ExitStack() as stack:
        server = None
        if host is None:
            server = stack.enter_context(FrankySim())
            host = server.host
        figures = _hold_on_franka(cell, host, seconds)
        figures["server"] = f"franky-sim at {host}, {server.priority}" if server else host
        if server is not None:  # a real arm is not left floating on zero torque
            ticks, late, gap = _bare_loop(host, seconds)
            figures["server_late_ticks_ratio"] = round(late / ticks, 5)
            figures["server_max_gap_ms"] = round(gap * 1000, 2)
    return figures


def _bare_loop(host: str, seconds: float) -> tuple[int, int, float]:

    ctx = multiprocessing.get_context("spawn")
    mine, theirs = ctx.Pipe()
    process = ctx.Process(target=bare_loop, args=(host, seconds, theirs), daemon=True)
    process.start()
    try:
        if not mine.poll(seconds + 30.0):
            raise RobotError(f"the bare loop against {host} did not report")
        kind, result = mine.recv()
    except EOFError:
        raise RobotError(
            f"the bare loop against {host} ended (exit code {process.exitcode})"
        ) from None
    finally:
        process.join(5.0)
        if process.is_alive():
            process.kill()
    if kind != "ok":
        raise RobotError(result)
    return result


def _hold_on_franka(cell: Cell, host: str, seconds: float) -> dict:

    with FrankaRobot(cell, host) as robot:
        robot.advance(0.2)  # settle on the first set-point
        p0 = robot.state().pose_ee_in_base[:3, 3].copy()
        before = robot.timing()
        since = before["ticks"] + 1
        wall = time.perf_counter()
        while time.perf_counter() - wall < seconds and not robot.fault:
            robot.advance(0.1)
        wall = time.perf_counter() - wall
        timing = robot.timing(since)
        drift = float(np.linalg.norm(robot.state().pose_ee_in_base[:3, 3] - p0))
        fault = robot.fault
        priority = robot.priority
    ticks = timing["window"]  # the last ~two minutes, if the hold was longer
    return {
        "loop_hz": round((timing["ticks"] - before["ticks"]) / wall, 1),
        "client_us_median": round(timing["client_us_median"], 1),
        "client_us_p99": round(timing["client_us_p99"], 1),
        "late_ticks_ratio": round(timing["late"] / max(ticks, 1), 5),
        "max_gap_ms": round(timing["max_gap_ms"], 2),
        "busy_ticks": timing["busy"] - before["busy"],
        "hold_drift_mm": round(drift * 1000, 3),
        "ticks": ticks,
        "priority": priority,
        "fault": fault,
    }


def _rss_mb() -> float:
    """This process's resident memory now [MB] (Linux), after a garbage collection and after
    the C allocator has handed its free pages back (glibc ``malloc_trim``, where there is one):
    the memory in use, not what the allocator happens to keep."""
    gc.collect()
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    with open("/proc/self/statm") as f:
        pages = int(f.read().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 1e6


def bench_soak(cell: Cell, trials: int = 1000, tree: Path | None = None, progress=None):
    """Run ``trials`` insertions one after the other in this process, as tools/run.py runs one
    (a fresh simulated cell, the tree, a run folder with its log and plots), and return the
    figures of ``tools/bench.py soak``.

    The first and the last trial use seed 0; the others seeds 1, 2, ...: the same seed must
    give the same result at the end of the shift as at its start. Memory is read after every
    trial (:func:`_rss_mb`); it rises over the first ~10 (imports, compiled code, caches). The
    growth is the median of the last 50 readings less the median of readings 10-59, and the
    slope is a straight line fitted to readings 10 onwards, per 1000 trials. Run folders are
    removed once read, so the disk does not fill.
    """
    tree_path = Path(tree) if tree is not None else resources.tree("insert")
    wall = time.perf_counter()
    results, rss = _shift(lambda seed, runs: run_insertion(cell, tree_path, seed, runs), trials, progress)
    first, last = results[0], results[-1]

    def outcome(r):
        return (r.success, r.seated_truth, r.inserted_depth_mm, r.steps, r.presses, r.sim_s)

    early = rss[10:60] or rss
    return {
        "trials": len(results),
        "success": sum(r.success for r in results),
        "seated_truth": sum(r.seated_truth for r in results),
        # the two windows must not overlap: below 110 trials there is no growth figure
        "rss_growth_mb": (
            round(float(np.median(rss[-50:]) - np.median(early)), 1) if len(rss) >= 110 else None
        ),
        "rss_slope_mb_per_1000": (
            round(float(np.polyfit(np.arange(10, len(rss)), rss[10:], 1)[0]) * 1000, 1)
            if len(rss) >= 110
            else None
        ),
        "rss_mb": round(rss[-1], 1),
        "rss_max_mb": round(max(rss), 1),
        "wall_s": round(time.perf_counter() - wall, 1),
        "first_equals_last": outcome(first) == outcome(last),
        "first": list(outcome(first)),
        "last": list(outcome(last)),
    }


def _shift(run, trials: int, progress) -> tuple[list, list[float]]:
    """Run ``run(seed, runs_folder)`` ``trials`` times in this process, seed 0 first and last,
    each run's folder removed once read; return the results and the memory after each [MB]."""
    seeds = [0, *range(1, trials - 1), 0] if trials > 1 else [0]
    results, rss = [], []
    wall = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="soak-") as runs:
        for i, seed in enumerate(seeds):
            r = run(seed, Path(runs))
            shutil.rmtree(r.run_dir, ignore_errors=True)
            results.append(r)
            rss.append(_rss_mb())
            if progress is not None:
                done = sum(x.success for x in results)
                progress(i + 1, len(seeds), done, time.perf_counter() - wall)
    return results, rss


ASSEMBLY_WARM_UP = 5  # runs before memory settles (imports, compiled code, caches)


def bench_assembly_soak(assembly, trials: int = 20, progress=None) -> dict:
    """Run ``trials`` assemblies one after the other in this process, each as tools/run.py runs
    one (a fresh simulated cell, trees/assemble.yaml, a run folder), and return the figures of
    ``tools/bench.py soak --cell cells/assembly.yaml``: the first and the last use seed 0, the
    growth is the memory after the last run less that after run ``ASSEMBLY_WARM_UP``."""
    from skills.apps.assembly import run_assembly

    tree = resources.tree("assemble")
    wall = time.perf_counter()
    results, rss = _shift(lambda seed, runs: run_assembly(assembly, tree, seed, runs), trials, progress)

    def outcome(r):
        return (r.success, r.seated, r.total_cycle_s, r.sim_s)

    return {
        "trials": len(results),
        "success": sum(r.success for r in results),
        "parts_seated": sum(r.seated for r in results),
        "rss_growth_mb": (
            round(rss[-1] - rss[ASSEMBLY_WARM_UP - 1], 1) if len(rss) > ASSEMBLY_WARM_UP else None
        ),
        "rss_mb": round(rss[-1], 1),
        "rss_max_mb": round(max(rss), 1),
        "wall_s": round(time.perf_counter() - wall, 1),
        "first_equals_last": outcome(results[0]) == outcome(results[-1]),
        "first": list(outcome(results[0])),
        "last": list(outcome(results[-1])),
    }
