"""The daemon's signal handlers: stop, and a second Ctrl-C that does not wait."""

from __future__ import annotations

import signal
from collections.abc import Iterator
from pathlib import Path

import pytest

import robotd.daemon
from robotd.clock import SimClock
from robotd.config import Config, with_overrides
from robotd.daemon import Daemon


class ExitCalledError(Exception):
    """``os._exit`` called (replaced: the test process must live on)."""


@pytest.fixture
def handlers(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> Iterator[Daemon]:
    saved = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}

    def exit_now(code: int) -> None:
        raise ExitCalledError(code)

    monkeypatch.setattr(robotd.daemon.os, "_exit", exit_now)
    config = with_overrides(Config(), persist={"state_dir": str(tmp_path / "state")})
    daemon = Daemon(config, clock=SimClock())
    daemon.install_signal_handlers()
    try:
        yield daemon
    finally:
        for sig, handler in saved.items():
            signal.signal(sig, handler)


def _deliver(sig: signal.Signals) -> None:
    handler = signal.getsignal(sig)
    assert callable(handler)
    handler(sig, None)


def test_a_second_ctrl_c_exits_at_once_with_130(handlers: Daemon,
                                                capfd: pytest.CaptureFixture[str]) -> None:
    _deliver(signal.SIGINT)
    assert handlers._stop_requested  # the first one asks for a clean stop (the last save)
    with pytest.raises(ExitCalledError) as exited:
        _deliver(signal.SIGINT)
    assert exited.value.args == (130,)
    assert "interrupted while stopping: exiting at once" in capfd.readouterr().err


def test_sigterm_never_forces(handlers: Daemon) -> None:
    for _ in range(3):  # systemd's stop, and whoever repeats it: always the clean stop
        _deliver(signal.SIGTERM)
    assert handlers._stop_requested
    with pytest.raises(ExitCalledError):  # but a Ctrl-C while it stops does not wait for it
        _deliver(signal.SIGINT)


def test_sighup_only_asks_for_a_reload(handlers: Daemon) -> None:
    _deliver(signal.SIGHUP)
    assert handlers._reload_requested and not handlers._stop_requested
