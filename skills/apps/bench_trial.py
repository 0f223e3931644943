"""``tools/bench.py trial``: where a study trial's time goes, per fine-insert step.

Ablation trials of the full method (the study's own start, table and step limit) are run in
this process, each stage timed where it is done: the physics and the 1 kHz control
(``robot.advance``, the frame waits included), the rendering of the RGB-D frame, the camera
model on it (depth noise, dropout, range), and the vision (the frame's checks and the PBVS
locate: features, matching, the fit). Sensing is the last three; the figure to watch is its
ratio to the physics.
"""

from __future__ import annotations

import contextlib
import time

from skills.cell import Cell

WARM_UP = 1  # trials first, not counted: compiling the loop, the renderer's first frames


class _Clock:
    """Wall time spent in wrapped callables, by stage."""

    def __init__(self):
        self.spent: dict[str, float] = {}

    def wrap(self, stage: str, function):
        self.spent.setdefault(stage, 0.0)

        def timed(*args, **kwargs):
            start = time.perf_counter()
            try:
                return function(*args, **kwargs)
            finally:
                self.spent[stage] += time.perf_counter() - start

        return timed


@contextlib.contextmanager
def _timed(obj, name: str, clock: _Clock, stage: str):
    """Time ``obj.name`` as ``stage`` while the block runs."""
    real = getattr(obj, name)
    setattr(obj, name, clock.wrap(stage, real))
    try:
        yield
    finally:
        setattr(obj, name, real)


def bench_trial(cell: Cell, trials: int = 20, seed: int = 0) -> dict:
    """Run ``trials`` full-method ablation trials; return the time per fine-insert step of
    each stage [ms], sensing over physics, and the wall time per trial [s]."""
    from skills.apps import studies
    from skills.nodes import base, residual_rl_fine_insert

    worker = studies._Worker(str(cell.path), None, "ablation", seed)
    for t in range(WARM_UP):
        worker.run(("full", "-", t))
    robot, clock = worker.robot, _Clock()
    steps = 0
    with contextlib.ExitStack() as stack:
        for obj, name, stage in (
            (robot, "advance", "physics"),
            (robot.camera, "_render", "render"),
            (robot.camera, "capture", "camera"),
            (base, "frame_problem", "checks"),
            (residual_rl_fine_insert, "locate", "locate"),
        ):
            stack.enter_context(_timed(obj, name, clock, stage))
        wall = time.perf_counter()
        for t in range(WARM_UP, WARM_UP + trials):
            steps += worker.run(("full", "-", t)).steps
        wall = time.perf_counter() - wall
    robot.close()
    s = clock.spent
    per = 1000.0 / max(steps, 1)
    physics, render = s["physics"] * per, s["render"] * per
    camera = (s["camera"] - s["render"]) * per  # the camera model on the rendered frame
    vision = (s["checks"] + s["locate"]) * per
    return {
        "trials": trials,
        "steps": steps,
        "physics_ms_per_step": round(physics, 2),
        "render_ms_per_step": round(render, 2),
        "camera_model_ms_per_step": round(camera, 2),
        "vision_ms_per_step": round(vision, 2),
        "sensing_to_physics": round((render + camera + vision) / physics, 2),
        "trial_wall_s": round(wall / trials, 3),
    }
