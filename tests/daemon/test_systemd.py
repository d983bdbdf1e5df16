"""A test that plays systemd: NOTIFY_SOCKET, READY=1, WATCHDOG=1 at its rate, STATUS=, SIGTERM."""

from __future__ import annotations

import itertools
import os
import socket
import time
from pathlib import Path

import pytest

from robotd.persist import read_file

from daemon_helpers import clean_env, running_daemon

pytest.importorskip("systemd.daemon")


def test_ready_watchdog_status_and_sigterm(tmp_path: Path) -> None:
    path = str(tmp_path / "notify.sock")
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(path)
    sock.settimeout(0.2)
    env = clean_env()
    env["NOTIFY_SOCKET"] = path
    env["WATCHDOG_USEC"] = "1000000"  # 1 s: the daemon must ping every 0.5 s
    try:
        with running_daemon(tmp_path, env=env) as daemon:
            messages: list[tuple[float, str]] = []
            deadline = time.monotonic() + 4.0
            while time.monotonic() < deadline:
                try:
                    data = sock.recv(4096)
                except TimeoutError:
                    continue
                messages.append((time.monotonic(), data.decode()))
            texts = [m for _, m in messages]
            assert any(m.startswith("READY=1") for m in texts)
            ready_at = next(t for t, m in messages if m.startswith("READY=1"))
            pings = [t for t, m in messages if m == "WATCHDOG=1" and t > ready_at]
            # every 0.5 s for ~3.5 s after READY: 6 or 7 pings, never a gap near 1 s
            assert len(pings) >= 5
            gaps = [b - a for a, b in itertools.pairwise(pings)]
            assert max(gaps) < 0.8
            assert any(m.startswith("STATUS=task ") and "Hz" in m for m in texts)
            code, took_s = daemon.stop()
            try:
                while True:
                    texts.append(sock.recv(4096).decode())
            except TimeoutError:
                pass
            assert code == 0
            assert took_s < 2.0
            assert "STOPPING=1" in texts
            assert read_file(daemon.state_dir / "tables.rbt").header.generation >= 1
    finally:
        sock.close()
        os.unlink(path)


def test_no_watchdog_pings_when_systemd_asked_for_none(tmp_path: Path) -> None:
    path = str(tmp_path / "notify.sock")
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(path)
    sock.settimeout(0.2)
    env = clean_env()
    env["NOTIFY_SOCKET"] = path
    try:
        with running_daemon(tmp_path, env=env) as daemon:
            texts: list[str] = []
            deadline = time.monotonic() + 1.5
            while time.monotonic() < deadline:
                try:
                    texts.append(sock.recv(4096).decode())
                except TimeoutError:
                    continue
            assert any(m.startswith("READY=1") for m in texts)
            assert "WATCHDOG=1" not in texts
            assert daemon.stop()[0] == 0
    finally:
        sock.close()
