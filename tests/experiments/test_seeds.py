"""Running over several seeds in worker processes: every seed once, in order, with progress."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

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


_SLOW_SEEDS = '''
import os, sys, time
from pathlib import Path

from robotd.errors import RobotdError
from robotd.experiments.seeds import run_seeds

FOLDER = Path(sys.argv[1])


def slow_seed(*, seed):
    (FOLDER / f"seed-{seed}.pid").write_text(str(os.getpid()))
    time.sleep(60)
    return {"seed": seed}


if __name__ == "__main__":
    try:
        run_seeds(slow_seed, seed=1, seeds=6, workers=2)
    except RobotdError as exc:
        print(exc, file=sys.stderr)
        sys.exit(exc.exit_code)
'''


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"  # a zombie has ended


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGINT, None)])
def test_a_stopped_experiment_stops_its_workers_and_starts_no_more_seeds(
        tmp_path: Path, sig: int, code: int | None) -> None:
    script = tmp_path / "slow_seeds.py"
    script.write_text(_SLOW_SEEDS)
    proc = subprocess.Popen([sys.executable, str(script), str(tmp_path)],
                            stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while len(list(tmp_path.glob("seed-*.pid"))) < 2 and time.monotonic() < deadline:
            time.sleep(0.05)
        workers = [int(p.read_text()) for p in tmp_path.glob("seed-*.pid")]
        assert len(workers) == 2, "the two workers did not start"
        proc.send_signal(sig)
        _out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    if code is not None:
        assert proc.returncode == code and "stopped by SIGTERM after 0 of 6 seeds" in err
    else:  # Ctrl-C: KeyboardInterrupt in the parent (robotd's command line exits 130)
        assert proc.returncode != 0 and "KeyboardInterrupt" in err
    deadline = time.monotonic() + 10
    while any(_alive(pid) for pid in workers) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(_alive(pid) for pid in workers)  # no worker outlives the experiment
    assert sorted(p.name for p in tmp_path.glob("seed-*.pid")) == ["seed-1.pid", "seed-2.pid"]
