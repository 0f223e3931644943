"""The worker pool of the studies and of training: jobs in spawned processes, results in order.

Each worker builds its robot once (``initializer``) and runs job after job on it; results come
back in job order whatever finishes first, so a run depends on its seed, never on timing.
With one worker the jobs run in this process, with no pool to start.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Iterable, Iterator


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
            self._pool = ctx.Pool(self.workers, self._initializer, self._initargs)
        return self

    def imap(self, function: Callable, jobs: Iterable) -> Iterator:
        """Yield ``function(job)`` for every job, in job order, as each one is done."""
        if self._pool is None:
            return map(function, jobs)
        return self._pool.imap(function, jobs, chunksize=1)

    def __exit__(self, *exc) -> None:
        if self._pool is not None:
            self._pool.__exit__(*exc)
            self._pool = None
