"""``robotd ctl``: one request to a running daemon from the command line."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from robotd.cli import main
from robotd.clock import SimClock
from robotd.config import Config, with_overrides
from robotd.daemon import Daemon


@pytest.fixture
def running(tmp_path: Path) -> Iterator[tuple[Daemon, Path]]:
    """A real daemon on simulated time, ticked by a thread as its loop would."""
    state = tmp_path / "state"
    config = with_overrides(Config(), persist={"state_dir": str(state)},
                            telemetry={"endpoint": "tcp://127.0.0.1:*"},
                            control={"endpoint": "tcp://127.0.0.1:*"})
    daemon = Daemon(config, clock=SimClock())
    daemon.setup()
    stop = threading.Event()

    def loop() -> None:
        while not stop.is_set():
            daemon.tick()
            daemon.clock.sleep_until(daemon.clock.monotonic() + 0.1)  # type: ignore[attr-defined]
            time.sleep(0.002)

    thread = threading.Thread(target=loop, daemon=True)
    thread.start()
    try:
        yield daemon, state
    finally:
        stop.set()
        thread.join(timeout=10)
        daemon.close()


def ctl(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    code = main(["ctl", *args])
    out, err = capsys.readouterr()
    return code, out, err


def test_status_pause_mode_and_resume_reach_the_daemon(running, capsys) -> None:
    daemon, state = running
    code, out, _ = ctl(capsys, "--state-dir", str(state), "status")
    assert code == 0
    lines = dict(line.split(None, 1) for line in out.splitlines())
    assert lines["mode"] == "learn" and lines["paused"] == "False"
    assert ctl(capsys, "--state-dir", str(state), "pause")[:2] == (0, "paused True\n")
    assert daemon.paused
    assert ctl(capsys, "--state-dir", str(state), "mode", "run")[0] == 0
    code, out, _ = ctl(capsys, "--state-dir", str(state), "--json", "status")
    status = json.loads(out)
    assert code == 0 and status["mode"] == "run" and status["paused"] is True
    # the counters a health message carries, and the control socket's own
    assert {"sent", "dropped", "events_dropped", "encode_errors"} <= set(status["telemetry"])
    assert status["control"]["requests"] >= 4 and status["control"]["errors"] == 0
    assert status["control"]["replies_dropped"] == 0
    assert ctl(capsys, "--state-dir", str(state), "resume")[0] == 0
    assert not daemon.paused
    # the options may follow the request too, and one given before it is kept
    code, out, _ = ctl(capsys, "mode", "learn", "--state-dir", str(state), "--json")
    assert code == 0 and json.loads(out)["mode"] == "learn"
    code, out, _ = ctl(capsys, "--json", "status", "--state-dir", str(state))
    assert code == 0 and json.loads(out)["mode"] == "learn"


def test_export_writes_the_daemons_tables_and_keeps_an_existing_file(
        running, capsys, tmp_path: Path) -> None:
    from robotd.persist.format import read_header

    _daemon, state = running
    assert ctl(capsys, "--state-dir", str(state), "save")[0] == 0
    target = tmp_path / "copy.rbt"
    deadline = time.monotonic() + 20
    while True:  # the save runs on the writer thread: export answers once one is on disk
        code, out, err = ctl(capsys, "--state-dir", str(state), "export", "-o", str(target))
        if code == 0 or time.monotonic() > deadline:
            break
        assert "ask again in a moment" in err
        time.sleep(0.2)
    assert code == 0, err
    assert out.startswith(f"wrote {target} (")
    assert read_header(target.read_bytes(), "copy").generation >= 1
    before = target.read_bytes()
    code, _, err = ctl(capsys, "--state-dir", str(state), "export", "-o", str(target))
    assert code == 2 and "exists" in err and target.read_bytes() == before
    assert ctl(capsys, "--state-dir", str(state), "export", "-o", str(target), "--force")[0] == 0


def test_export_to_standard_output(running, capsysbinary, tmp_path: Path,
                                   monkeypatch: pytest.MonkeyPatch) -> None:
    from robotd.persist.format import decode

    _daemon, state = running
    monkeypatch.chdir(tmp_path)
    assert main(["ctl", "--state-dir", str(state), "save"]) == 0
    capsysbinary.readouterr()
    deadline = time.monotonic() + 20
    while True:  # the save runs on the writer thread: export answers once one is on disk
        code = main(["ctl", "--state-dir", str(state), "export", "-o", "-"])
        out, err = capsysbinary.readouterr()
        if code == 0 or time.monotonic() > deadline:
            break
        time.sleep(0.2)
    # the tables are standard output (as with tables export), the report goes to stderr
    assert code == 0 and err.startswith(b"wrote standard output ("), err
    assert decode(out, "stdout").header.generation >= 1
    assert not (tmp_path / "-").exists()  # not a file named "-"


def test_no_daemon_is_one_line_and_exit_2(capsys, tmp_path: Path) -> None:
    code, _, err = ctl(capsys, "--state-dir", str(tmp_path), "status")
    assert code == 2 and "endpoints.json: not there" in err
    # left by a daemon that was killed: its pid has ended (a child reaped here stands in)
    ended = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                           capture_output=True, text=True, check=True)
    (tmp_path / "endpoints.json").write_text(json.dumps(
        {"pid": int(ended.stdout), "control": "tcp://127.0.0.1:9", "telemetry": "x"}))
    code, _, err = ctl(capsys, "--state-dir", str(tmp_path), "--timeout", "30", "status")
    assert code == 2 and f"names pid {int(ended.stdout)}, which has ended" in err
    code, _, err = ctl(capsys, "--endpoint", "tcp://127.0.0.1:9", "--timeout", "0.3", "status")
    assert code == 2 and "no reply from tcp://127.0.0.1:9 within 0.3 s" in err
    assert "Traceback" not in err
    code, _, err = ctl(capsys, "--endpoint", "tcp://127.0.0.1:9", "--server-key", "k", "status")
    assert code == 2 and "both --server-key and --client-key" in err
