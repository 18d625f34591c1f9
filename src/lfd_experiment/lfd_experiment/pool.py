"""Many independent runs at once: in this process (one job), over a pool of worker processes on
this machine, or on a Dask cluster (a scheduler's address). Each run's outcome is its result, or
the exception it raised: one run's failure never loses the others'.

The pool's workers are forked from a server process that has imported the run's modules once
(multiprocessing's forkserver), so a worker starts in milliseconds, and none inherits the main
process's threads (the progress bar's). Nothing of Dask is imported unless a scheduler is given.
On a cluster every worker needs this workspace installed and the run directories on a
filesystem it shares with the client, at the same path.
"""

from __future__ import annotations

import multiprocessing
import time
from collections.abc import Callable, Generator, Iterator, Mapping
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any

from lfd_experiment.errors import LfdExperimentError

CONNECT_TIMEOUT = 10.0  # s to reach a Dask scheduler before giving up


class PoolError(LfdExperimentError, RuntimeError):
    """The pool cannot be used (no cores asked for, a scheduler that cannot be reached)."""


Outcome = Any  # a run's result, or the exception it raised


def timed(function: Callable[..., Any], *arguments: Any) -> tuple[Any, float, float]:
    """function(*arguments), and the wall and CPU seconds it took where it ran."""
    started, cpu = time.perf_counter(), time.process_time()
    return function(*arguments), time.perf_counter() - started, time.process_time() - cpu


Calls = Mapping[str, tuple[Callable[..., Any], tuple[Any, ...]]]  # key -> (function, arguments)


class Pool:
    """Runs function(*arguments) for every key of a mapping; (key, outcome, wall s, CPU s it
    took) as they finish (0 for a failure)."""

    def __init__(self, jobs: int, scheduler: str | None = None, preload: tuple[str, ...] = ()) -> None:
        """Raises PoolError: jobs below 1, or the scheduler cannot be reached."""
        if jobs < 1:
            raise PoolError(f"--jobs must be at least 1, got {jobs}")
        self.jobs = jobs
        self._client: Any = None  # a distributed.Client, imported only with a scheduler
        self._executor = None
        if scheduler is not None:
            self._client = _connect(scheduler)
        elif jobs > 1:
            context = multiprocessing.get_context("forkserver")
            context.set_forkserver_preload(list(preload))
            self._executor = ProcessPoolExecutor(jobs, mp_context=context)

    @property
    def where(self) -> str:
        if self._client is not None:
            return f"Dask scheduler {self._client.scheduler.address}"
        return f"{self.jobs} process{'es' if self.jobs > 1 else ''}"

    def run(self, calls: Calls) -> Generator[tuple[str, Outcome, float, float]]:
        if self._client is not None:
            yield from self._run_dask(calls)
        elif self._executor is not None:
            futures = {self._executor.submit(timed, function, *arguments): key
                       for key, (function, arguments) in calls.items()}
            try:
                for future in as_completed(futures):
                    error = future.exception()
                    yield futures[future], *((error, 0.0, 0.0) if error is not None else future.result())
            finally:
                for future in futures:
                    future.cancel()
        else:
            for key, (function, arguments) in calls.items():
                try:
                    outcome = timed(function, *arguments)
                except Exception as error:  # a run's failure is its outcome
                    outcome = (error, 0.0, 0.0)
                yield key, *outcome

    def _run_dask(self, calls: Calls) -> Iterator[tuple[str, Outcome, float, float]]:
        from distributed import as_completed as dask_completed

        futures = {self._client.submit(timed, function, *arguments, pure=False, key=f"lfd-{key}"): key
                   for key, (function, arguments) in calls.items()}
        try:
            for future in dask_completed(list(futures), loop=self._client.loop):
                if future.status == "error":
                    yield futures[future], future.exception(), 0.0, 0.0
                else:
                    yield futures[future], *future.result()
        finally:
            self._client.cancel(list(futures))

    def close(self) -> None:
        if self._executor is not None:
            self._executor.shutdown(cancel_futures=True)
        if self._client is not None:
            self._client.close()

    def __enter__(self) -> Pool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _connect(address: str):
    try:
        from distributed import Client
    except ImportError as error:
        raise PoolError(f"--scheduler needs the distributed package: {error}") from None
    try:
        return Client(address, timeout=CONNECT_TIMEOUT, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as error:
        raise PoolError(f"cannot reach the Dask scheduler at {address}: {error}") from None
