"""Running one experiment over several seeds, in parallel processes."""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import threading
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor
from types import FrameType
from typing import Any

from robotd.config import MAX_SEED
from robotd.errors import RobotdError, UsageError
from robotd.experiments.progress import Progress

SeedRun = Callable[..., dict[str, Any]]
#: how long a worker told to stop may take before the next one is told
WORKER_STOP_TIMEOUT_S = 5.0


class TerminatedError(RobotdError):
    """SIGTERM stopped the experiment (its workers with it)."""

    exit_code = 128 + signal.SIGTERM


def check_seeds(seed: int, seeds: int) -> None:
    """UsageError unless ``seed .. seed + seeds - 1`` are all seeds (checked before any runs)."""
    if seeds < 1:
        raise UsageError(f"--seeds must be at least 1, got {seeds}")
    if not 0 <= seed <= MAX_SEED:
        raise UsageError(f"--seed must be in [0, {MAX_SEED}], got {seed}")
    if seed + seeds - 1 > MAX_SEED:
        raise UsageError(f"--seed {seed} --seeds {seeds}: the seeds would run past {MAX_SEED}")


def _worker_signals() -> None:
    # A worker is stopped by its parent: Ctrl-C (sent to the whole process group) is the
    # parent's to handle, and SIGTERM, the parent's way of stopping it, ends it at once.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


@contextlib.contextmanager
def _sigterm_raises(done: Callable[[], int], total: int) -> Iterator[None]:
    """While in the block, SIGTERM raises :class:`TerminatedError` (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def stop(signum: int, frame: FrameType | None) -> None:
        raise TerminatedError(f"stopped by SIGTERM after {done()} of {total} seeds")

    previous = signal.signal(signal.SIGTERM, stop)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _stop_workers(pool: ProcessPoolExecutor) -> None:
    """Drop the seeds not started and end the running ones: nothing outlives the parent."""
    pool.shutdown(wait=False, cancel_futures=True)
    for child in multiprocessing.active_children():  # the pool's workers (public API)
        child.terminate()
    for child in multiprocessing.active_children():
        child.join(WORKER_STOP_TIMEOUT_S)
        if child.is_alive():
            child.kill()
    pool.shutdown(wait=True)


def run_seeds(run_seed: SeedRun, *, seed: int, seeds: int, workers: int | None = None,
              progress: Progress | None = None, **kwargs: Any) -> list[dict[str, Any]]:
    """``run_seed(seed=s, **kwargs)`` for ``s`` in ``seed .. seed + seeds - 1``, in order.

    ``run_seed`` must be a module-level function (it is sent to worker processes); each of its
    documents must hold its ``seed``.  One worker per core, at most one per seed.  Ctrl-C
    (KeyboardInterrupt) or SIGTERM (:class:`TerminatedError`) stops the workers too, at once:
    the seeds not finished are not run.
    """
    workers = workers or min(seeds, os.cpu_count() or 1)
    runs: list[dict[str, Any]] = []
    pool = ProcessPoolExecutor(max_workers=workers, initializer=_worker_signals)
    try:
        with _sigterm_raises(lambda: len(runs), seeds):
            futures = [pool.submit(run_seed, seed=s, **kwargs)
                       for s in range(seed, seed + seeds)]
            for future in futures:
                runs.append(future.result())
                if progress is not None:
                    progress.advance(note=f"seed {runs[-1]['seed']}")
    except BaseException:
        _stop_workers(pool)
        raise
    pool.shutdown(wait=True)
    return runs
