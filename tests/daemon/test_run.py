"""``robotd run`` as a real subprocess: fast runs, shutdown, bad input."""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

from robotd.cli import main
from robotd.persist import read_file

from daemon_helpers import clean_env, running_daemon


def run_fast(tmp_path: Path, *args: str, ticks: int = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "robotd", "run", "--hal", "sim://pbig?seed=2", "--fast",
         "--ticks", str(ticks), "--state-dir", str(tmp_path / "state"),
         "--telemetry", "tcp://127.0.0.1:*", "--control", "tcp://127.0.0.1:*", *args],
        capture_output=True, text=True, env=clean_env(), timeout=120)


def test_fast_run_exits_0_after_n_ticks_and_saves_what_it_learned(tmp_path: Path) -> None:
    result = run_fast(tmp_path, "--seed", "3", ticks=600)
    assert result.returncode == 0, result.stderr
    assert "stopped after 600 ticks" in result.stderr
    tables = read_file(tmp_path / "state" / "tables.rbt").tables
    assert {"move-to-the-position", "turn", "push", "plan"} <= set(tables.tables)
    assert set(tables.plan) == {"box-pushing", "battery-charging"}
    learned = sum(len(t["q"]) for name, t in tables.tables.items() if name != "plan")
    assert learned > 0  # 60 s of simulated learning leaves some tuples
    assert not (tmp_path / "state" / "endpoints.json").exists()  # no ports of a dead pid


def test_a_second_run_starts_from_the_saved_tables(tmp_path: Path) -> None:
    assert run_fast(tmp_path, ticks=400).returncode == 0
    first = read_file(tmp_path / "state" / "tables.rbt")
    assert run_fast(tmp_path, ticks=400).returncode == 0
    second = read_file(tmp_path / "state" / "tables.rbt")
    assert second.header.generation > first.header.generation
    before = first.tables.tables["move-to-the-position"]["counters"]
    after = second.tables.tables["move-to-the-position"]["counters"]
    assert after["n_steps"] >= before["n_steps"]


def test_the_daemons_saves_keep_where_its_tables_came_from(tmp_path: Path) -> None:
    # A robot given tables by an import: its own saves keep the import in the history, so
    # that merging the same file in again is still refused (it would count it twice).
    assert run_fast(tmp_path, ticks=200).returncode == 0
    given = tmp_path / "given.rbt"
    assert main(["tables", "export", "--state-dir", str(tmp_path / "state"), "-o",
                 str(given)]) == 0
    other = tmp_path / "other"
    assert main(["tables", "import", str(given), "--state-dir", str(other), "--mode",
                 "replace"]) == 0
    result = run_fast(tmp_path, "--state-dir", str(other), ticks=50)
    assert result.returncode == 0, result.stderr
    saved = read_file(other / "tables.rbt")
    assert saved.header.generation == 2  # the daemon saved over the import
    assert [entry["op"] for entry in saved.tables.history] == ["replace"]
    assert main(["tables", "import", str(given), "--state-dir", str(other), "--mode",
                 "merge"]) == 2


def test_learners_the_robot_does_not_use_are_carried_on_not_dropped(tmp_path: Path) -> None:
    # A newer robotd's learner, or an SBM of another config: the daemon's saves keep them.
    from robotd.persist import TableSet, write_tables_file

    assert run_fast(tmp_path, ticks=100).returncode == 0
    own = read_file(tmp_path / "state" / "tables.rbt").tables
    foreign = {**own.tables["turn"], "note": "a newer robotd's"}
    given = tmp_path / "given.rbt"
    write_tables_file(given, TableSet(tables={**own.tables, "nosuch": foreign},
                                      plan={**own.plan, "dancing": []},
                                      signature=own.signature, robot_id="r0"))
    other = tmp_path / "other"
    assert main(["tables", "import", str(given), "--state-dir", str(other), "--mode",
                 "replace"]) == 0
    result = run_fast(tmp_path, "--state-dir", str(other), ticks=100)
    assert result.returncode == 0, result.stderr
    assert "nosuch" in result.stderr and "kept as they are" in result.stderr
    saved = read_file(other / "tables.rbt")
    assert saved.header.generation == 2  # the daemon saved over the import
    assert saved.tables.tables["nosuch"] == foreign and saved.tables.plan["dancing"] == []


def test_a_corrupt_tables_file_is_moved_aside_and_the_backup_used(tmp_path: Path) -> None:
    assert run_fast(tmp_path, ticks=300).returncode == 0
    assert run_fast(tmp_path, ticks=300).returncode == 0  # now there is a .prev
    main = tmp_path / "state" / "tables.rbt"
    damaged = bytearray(main.read_bytes())
    damaged[len(damaged) // 2] ^= 0xFF
    main.write_bytes(bytes(damaged))
    result = run_fast(tmp_path, ticks=50)
    assert result.returncode == 0, result.stderr
    assert "previous generation" in result.stderr
    aside = [p for p in (tmp_path / "state").iterdir() if "corrupt" in p.name]
    assert len(aside) == 1 and aside[0].read_bytes() == bytes(damaged)


def test_an_unusable_state_dir_is_one_line_and_exit_2(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    result = subprocess.run(
        [sys.executable, "-m", "robotd", "run", "--hal", "sim://pbig", "--fast", "--ticks", "1",
         "--state-dir", str(blocker / "state")], capture_output=True, text=True,
        env=clean_env(), timeout=60)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert lines[-1].startswith("robotd: error: ") and "Traceback" not in result.stderr


def test_a_bad_hal_url_is_one_line_and_exit_2(tmp_path: Path) -> None:
    result = run_fast(tmp_path, "--hal", "sim://pbig?seed=banana", ticks=1)
    assert result.returncode == 2
    assert "seed='banana' is not an integer" in result.stderr
    assert "Traceback" not in result.stderr


def test_sigint_stops_cleanly_too(tmp_path: Path) -> None:
    with running_daemon(tmp_path) as daemon:
        code, took_s = daemon.stop(signal.SIGINT)
    assert code == 0 and took_s < 2.0


def test_a_fatal_signal_leaves_every_threads_stack_on_stderr(tmp_path: Path) -> None:
    # As a crash in C would (libzmq's assertions end in abort()): faulthandler, turned on by
    # `robotd run` itself (not by the environment: PYTHONFAULTHANDLER is removed here).
    env = clean_env()
    env.pop("PYTHONFAULTHANDLER", None)
    with running_daemon(tmp_path, env=env) as daemon:
        daemon.process.send_signal(signal.SIGABRT)
        _out, err = daemon.process.communicate(timeout=10)
    assert daemon.process.returncode == -signal.SIGABRT
    assert "Fatal Python error: Aborted" in err
    assert "Current thread" in err and "Thread 0x" in err  # every thread, the tick's first
    assert 'robotd/daemon.py", line' in err
