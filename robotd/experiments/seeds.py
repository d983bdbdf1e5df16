"""Running one experiment over several seeds, in parallel processes."""

from __future__ import annotations

import os
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from typing import Any

from robotd.config import MAX_SEED
from robotd.errors import UsageError
from robotd.experiments.progress import Progress

SeedRun = Callable[..., dict[str, Any]]


def check_seeds(seed: int, seeds: int) -> None:
    """UsageError unless ``seed .. seed + seeds - 1`` are all seeds (checked before any runs)."""
    if seeds < 1:
        raise UsageError(f"--seeds must be at least 1, got {seeds}")
    if not 0 <= seed <= MAX_SEED:
        raise UsageError(f"--seed must be in [0, {MAX_SEED}], got {seed}")
    if seed + seeds - 1 > MAX_SEED:
        raise UsageError(f"--seed {seed} --seeds {seeds}: the seeds would run past {MAX_SEED}")


def run_seeds(run_seed: SeedRun, *, seed: int, seeds: int, workers: int | None = None,
              progress: Progress | None = None, **kwargs: Any) -> list[dict[str, Any]]:
    """``run_seed(seed=s, **kwargs)`` for ``s`` in ``seed .. seed + seeds - 1``, in order.

    ``run_seed`` must be a module-level function (it is sent to worker processes); each of its
    documents must hold its ``seed``.  One worker per core, at most one per seed.
    """
    workers = workers or min(seeds, os.cpu_count() or 1)
    runs: list[dict[str, Any]] = []
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = [pool.submit(run_seed, seed=s, **kwargs) for s in range(seed, seed + seeds)]
        for future in futures:
            runs.append(future.result())
            if progress is not None:
                progress.advance(note=f"seed {runs[-1]['seed']}")
    return runs
