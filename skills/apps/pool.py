"""The worker pool of the studies and of training: jobs in spawned processes, results in order.

Each worker builds its robot once (``initializer``) and runs job after job on it; results come
back in job order whatever finishes first, so a run depends on its seed, never on timing.
With one worker the jobs run in this process, with no pool to start.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
from collections.abc import Callable, Iterable, Iterator

from skills.errors import SkillsError

# A pool runs one worker per core, each on one thread: OpenBLAS's own threads, which one
# product of the RANSAC's (768 x 3 by 3 x N) is big enough to start, spun beside the other
# worker's, and two workers ran their trials 1.8x slower than one (1.05x single-threaded;
# measured on this 2-core machine). A variable the user set is left as it is.
SINGLE_THREADED = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


class WorkerPool:
    """``workers`` processes, each set up once by ``initializer(*initargs)``.

    Use as a context manager; :meth:`imap` runs ``function`` on every job.
    """

    def __init__(self, workers: int, initializer: Callable, initargs: tuple):
        self.workers = workers
        self._initializer, self._initargs = initializer, initargs
        self._pool = None

    def __enter__(self) -> WorkerPool:
        if self.workers <= 1:
            self._initializer(*self._initargs)
        else:
            ctx = multiprocessing.get_context("spawn")  # no fork of a process with threads
            with contextlib.ExitStack() as stack:
                # the workers' libraries read the environment as they load
                stack.enter_context(single_threaded())
                self._pool = stack.enter_context(
                    ctx.Pool(self.workers, self._initializer, self._initargs)
                )
                self._held = stack.pop_all()  # the pool, then the environment, at __exit__
        return self

    def imap(self, function: Callable, jobs: Iterable) -> Iterator:
        """Yield ``function(job)`` for every job, in job order, as each one is done."""
        if self._pool is None:
            return map(function, jobs)
        return self._pool.imap(function, jobs, chunksize=1)

    def __exit__(self, *exc) -> None:
        if self._pool is not None:
            self._pool = None
            self._held.__exit__(*exc)


class RayPool:
    """The same on a Ray cluster: ``workers`` long-lived actors, each set up once by
    ``initializer(*initargs)`` (the compile, the model, the teach data loaded once), the
    jobs handed to whichever is free, the results given back in job order.

    Args:
        address: the cluster's (``ray start --head`` prints it; ``auto``: the one this machine
            is part of); None starts a local one here, unless this process has one already.

    Raises:
        SkillsError: Ray is not installed (the ``ray`` extra), or the cluster cannot be
            reached.
    """

    def __init__(self, workers: int, initializer: Callable, initargs: tuple, address=None):
        self.workers, self.address = workers, address
        self._initializer, self._initargs = initializer, initargs
        self._actors: list = []

    def __enter__(self) -> RayPool:
        self._cluster = ray_cluster(self.address)
        ray = self._cluster.__enter__()
        actor = ray.remote(num_cpus=1)(_Actor)
        self._actors = [
            actor.remote(self._initializer, self._initargs) for _ in range(self.workers)
        ]
        return self

    def imap(self, function: Callable, jobs: Iterable) -> Iterator:
        """Yield ``function(job)`` for every job, in job order, as each one is done."""
        from ray.util import ActorPool

        pool = ActorPool(self._actors)
        return pool.map(lambda actor, job: actor.run.remote(function, job), list(jobs))

    def __exit__(self, *exc) -> None:
        ray = _ray()
        for actor in self._actors:
            ray.kill(actor)
        self._actors = []
        self._cluster.__exit__(*exc)


@contextlib.contextmanager
def ray_cluster(address: str | None = None):
    """Connect to the Ray cluster at ``address`` (None: start a local one) unless this process
    is connected already; yield the ``ray`` module; disconnect if it connected.

    Raises:
        SkillsError: Ray is not installed, or the cluster cannot be reached.
    """
    ray = _ray()
    started = False
    if not ray.is_initialized():
        env = {"MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}  # every node renders headless
        env.update({k: os.environ.get(k, v) for k, v in SINGLE_THREADED.items()})
        try:
            ray.init(
                address=address,
                runtime_env={"env_vars": env},
                log_to_driver=False,
                include_dashboard=False,
            )
        except (ConnectionError, RuntimeError, ValueError) as exc:
            raise SkillsError(f"--executor ray: no Ray cluster at {address}: {exc}") from None
        started = True
    try:
        yield ray
    finally:
        if started:
            ray.shutdown()


@contextlib.contextmanager
def single_threaded():
    """Set ``SINGLE_THREADED``'s variables not set already while the block runs (the
    processes it starts inherit them), then put the environment back."""
    added = {k: v for k, v in SINGLE_THREADED.items() if k not in os.environ}
    os.environ.update(added)
    try:
        yield
    finally:
        for k in added:
            os.environ.pop(k, None)


class _Actor:
    """One Ray worker: set up once, then job after job."""

    def __init__(self, initializer: Callable, initargs: tuple):
        initializer(*initargs)

    def run(self, function: Callable, job):
        return function(job)


def _ray():
    try:
        import ray
    except ImportError:
        raise SkillsError(
            "--executor ray needs Ray: pip install 'skills[ray]' (on every node of the cluster)"
        ) from None
    return ray


def worker_pool(executor: str, workers: int, initializer: Callable, initargs: tuple, address=None):
    """The pool an ``--executor`` names: ``local`` (processes here) or ``ray``."""
    if executor == "ray":
        return RayPool(workers, initializer, initargs, address)
    return WorkerPool(workers, initializer, initargs)
