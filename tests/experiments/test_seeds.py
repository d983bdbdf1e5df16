"""Running over several seeds in worker processes: every seed once, in order, with progress."""

from __future__ import annotations

import os
from typing import Any

from robotd.experiments.seeds import run_seeds


def one_seed(*, seed: int, scale: int) -> dict[str, Any]:
    return {"seed": seed, "value": seed * scale, "pid": os.getpid()}


class Notes:
    def __init__(self) -> None:
        self.notes: list[str | None] = []

    def advance(self, note: str | None = None) -> None:
        self.notes.append(note)


def test_every_seed_runs_once_in_order_in_workers() -> None:
    notes = Notes()
    runs = run_seeds(one_seed, seed=3, seeds=4, workers=2, progress=notes,  # type: ignore[arg-type]
                     scale=10)
    assert [r["seed"] for r in runs] == [3, 4, 5, 6]
    assert [r["value"] for r in runs] == [30, 40, 50, 60]
    assert os.getpid() not in {r["pid"] for r in runs}  # worker processes did the work
    assert notes.notes == ["seed 3", "seed 4", "seed 5", "seed 6"]
