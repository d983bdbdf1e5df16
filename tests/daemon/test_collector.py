"""The cyclic collector around the start: off for `robotd run`'s start, on from READY=1."""

from __future__ import annotations

import gc
from pathlib import Path

import pytest

from robotd.clock import SimClock
from robotd.config import Config, with_overrides
from robotd.daemon import Daemon


def _config(tmp_path: Path) -> Config:
    return with_overrides(Config(), persist={"state_dir": str(tmp_path / "state")},
                          telemetry={"endpoint": "tcp://127.0.0.1:*"},
                          control={"endpoint": "tcp://127.0.0.1:*"})


@pytest.mark.parametrize("on_at_ready", [True, False])
def test_the_collector_is_turned_on_at_ready_only_when_asked(tmp_path: Path,
                                                             on_at_ready: bool) -> None:
    daemon = Daemon(_config(tmp_path), clock=SimClock(), collector_on_at_ready=on_at_ready)
    gc.disable()  # as robotd.cli does for `robotd run`, or as a caller of its own might
    try:
        daemon.setup()
        # `robotd run` gets it back at READY=1; a caller that turned it off keeps it off
        assert gc.isenabled() is on_at_ready
        daemon.tick()
    finally:
        daemon.close()
        gc.enable()
