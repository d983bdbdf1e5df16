"""Device faults reach telemetry: an ``event`` when one starts and ends, and ``health.faults``."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import msgpack
import zmq

from robotd.clock import SimClock
from robotd.config import Config, with_overrides
from robotd.daemon import Daemon


def _daemon(tmp_path: Path, *, health_hz: float = 10.0, max_ticks: int | None = None) -> Daemon:
    """An in-process daemon on simulated time, loopback ephemeral ports, its own state."""
    config = with_overrides(Config(), persist={"state_dir": str(tmp_path / "state")},
                            telemetry={"endpoint": "tcp://127.0.0.1:*",
                                       "rates_hz": {**Config().telemetry.rates_hz,
                                                    "health": health_hz}},
                            control={"endpoint": "tcp://127.0.0.1:*"})
    return Daemon(config, clock=SimClock(), max_ticks=max_ticks)


def _tick(daemon: Daemon, ticks: int, each: Callable[[int], None] = lambda i: None) -> None:
    """``ticks`` ticks 0.1 s of simulated time apart, calling ``each(i)`` before tick i."""
    for i in range(ticks):
        each(i)
        daemon.tick()
        daemon.clock.sleep_until(daemon.clock.monotonic() + 0.1)  # type: ignore[attr-defined]


@contextmanager
def _listening(daemon: Daemon) -> Iterator[list[tuple[str, dict[str, Any]]]]:
    """Set the daemon up with a SUB socket on its telemetry; the list fills at the end."""
    ctx = zmq.Context()
    sub = ctx.socket(zmq.SUB)
    sub.setsockopt(zmq.LINGER, 0)
    sub.setsockopt(zmq.SUBSCRIBE, b"")
    messages: list[tuple[str, dict[str, Any]]] = []
    try:
        daemon.setup()
        assert daemon.telemetry is not None and daemon.hal is not None
        sub.connect(daemon.telemetry.endpoint)
        time.sleep(0.3)  # the subscription reaches the publisher
        yield messages
        while sub.poll(200):
            topic, payload = sub.recv_multipart()
            messages.append((topic.decode(), msgpack.unpackb(payload, raw=False)))
    finally:
        daemon.close()
        sub.close()
        ctx.term()


def test_a_fault_and_its_recovery_are_events_and_show_in_health(tmp_path: Path) -> None:
    daemon = _daemon(tmp_path)
    fault = {"drive": "serial: no reply for 0.5 s (reconnecting)",
             "power": "serial: no reply for 0.5 s (reconnecting)"}
    with _listening(daemon) as messages:
        assert daemon.hal is not None
        daemon.hal.faults = lambda: dict(fault)  # type: ignore[method-assign]
        _tick(daemon, 5)
        daemon.hal.faults = lambda: {}  # type: ignore[method-assign]
        _tick(daemon, 5)
    events = [p for t, p in messages if t == "event"]
    faults = [e for e in events if e["kind"] == "fault"]
    assert {e["data"]["device"] for e in faults} == {"drive", "power"}
    assert sum(e["kind"] == "recovered" for e in events) == 2
    healths = [p["faults"] for t, p in messages if t == "health"]
    # device -> what is wrong, each device its own key (a link fault is every board device's)
    assert {"drive": fault["drive"], "power": fault["power"]} in healths
    assert healths[-1] == {}


def test_the_robot_holds_without_learning_while_its_drive_is_faulted(tmp_path: Path) -> None:
    # An unplugged or hung board: commands never reach the wheels, so none is learned from.
    daemon = _daemon(tmp_path)
    lost = {"drive": "serial: no reply for 0.5 s (reconnecting)"}
    with _listening(daemon) as messages:
        assert daemon.hal is not None and daemon.brain is not None
        _tick(daemon, 30)
        before = daemon.brain.changes()
        stopped: list[tuple[float, float]] = []
        daemon.hal.drive.set_wheel_speeds = (  # type: ignore[method-assign]
            lambda left, right: stopped.append((left, right)))
        daemon.hal.drive.stop = lambda: stopped.append((0.0, 0.0))  # type: ignore[method-assign]
        daemon.hal.faults = lambda: dict(lost)  # type: ignore[method-assign]
        _tick(daemon, 20)
        assert daemon.held and daemon.brain.changes() == before  # no decision, no learning
        assert stopped == [(0.0, 0.0)]  # the wheels stopped once, and no command after
        daemon.hal.faults = lambda: {}  # type: ignore[method-assign]
        _tick(daemon, 20)
        assert not daemon.held and stopped[-1] != (0.0, 0.0)  # commands again
    held = [p for t, p in messages if t == "asm" and p.get("status") == "held"]
    assert held and all(p["primitive"] == "stop" for p in held)


def test_the_link_counters_are_in_health_and_a_board_restart_is_an_event(tmp_path: Path) -> None:
    daemon = _daemon(tmp_path)
    stats = {"frames_rx": 10, "crc_errors": 0, "board_resets": 0}

    def step(i: int) -> None:
        stats["frames_rx"] += 5
        if i == 5:
            stats["board_resets"] += 1  # the board's uptime went back
            stats["crc_errors"] += 2

    with _listening(daemon) as messages:
        assert daemon.hal is not None
        assert daemon.hal.link_stats is None  # the simulator has no link
        assert "link" not in daemon.health()
        # where the tables stand, for whoever missed the events at the start
        assert daemon.health()["tables"] == {"generation": 0, "source": "fresh",
                                             "save_failures": 0}
        daemon.hal.link_stats = lambda: dict(stats)
        _tick(daemon, 10, step)
    links = [p["link"] for t, p in messages if t == "health" and "link" in p]
    assert links and links[-1]["board_resets"] == 1 and links[-1]["crc_errors"] == 2
    assert links[-1]["frames_rx"] > links[0]["frames_rx"]
    restarts = [p for t, p in messages if t == "event" and p["kind"] == "board_restarted"]
    assert len(restarts) == 1 and restarts[0]["level"] == "warning"
    assert restarts[0]["data"]["board_resets"] == 1


def test_a_failed_last_save_is_not_a_clean_exit(tmp_path: Path, monkeypatch) -> None:
    from robotd import daemon as daemon_module
    from robotd.errors import TableError

    daemon = _daemon(tmp_path, health_hz=Config().telemetry.rates_hz["health"], max_ticks=50)
    daemon.setup()
    assert daemon.store is not None
    daemon.run()

    def disk_full(*args: object, **kwargs: object) -> None:
        raise TableError("tables.rbt: cannot save the tables: No space left on device")

    monkeypatch.setattr(daemon.store, "save", disk_full)
    daemon.close()
    assert daemon.tables_lost  # it learned in 50 ticks, and the save at the stop failed

    # ... and `robotd run` exits 1 then, not 0.
    class Stopped:
        def __init__(self, *args: object, **kwargs: object) -> None:
            self.tables_lost = True

        def install_signal_handlers(self) -> None:
            pass

        def setup(self) -> None:
            pass

        def run(self) -> int:
            return 0

        def close(self) -> None:
            pass

    monkeypatch.setattr(daemon_module, "Daemon", Stopped)
    import robotd.logs

    monkeypatch.setattr(robotd.logs, "setup_logging", lambda level: None)  # pytest's logging
    from robotd.cli import main

    empty = tmp_path / "empty.toml"
    empty.write_text("")
    assert main(["run", "--fast", "--config", str(empty), "--state-dir",
                 str(tmp_path / "s2")]) == 1


def test_a_tick_that_raises_is_counted_and_ridden_out_with_the_wheels_stopped(
        tmp_path: Path) -> None:
    daemon = _daemon(tmp_path, max_ticks=30)
    with _listening(daemon) as messages:
        assert daemon.pipeline is not None and daemon.hal is not None
        real = daemon.pipeline.sense_and_decide
        calls = []
        stops = []
        real_stop = daemon.hal.drive.stop

        def flaky(now_s: float, **kwargs: Any) -> Any:
            calls.append(now_s)
            if len(calls) in (5, 6, 7, 20):  # one kind of failure, four times
                raise ZeroDivisionError("a bug")
            return real(now_s, **kwargs)

        def stop() -> None:
            stops.append(1)
            real_stop()

        daemon.pipeline.sense_and_decide = flaky  # type: ignore[method-assign]
        daemon.hal.drive.stop = stop  # type: ignore[method-assign]
        assert daemon.run() == 0  # 30 good ticks, and the 4 failed ones between them
        assert daemon.tick_count == 30 and len(calls) == 34
        assert daemon.tick_errors == 4 and len(stops) >= 4
        assert daemon.health()["tick_errors"] == 4
    errors = [p for t, p in messages if t == "event" and p["kind"] == "tick_error"]
    assert len(errors) == 1  # one kind: one event, one traceback in the log
    assert "ZeroDivisionError: a bug" in errors[0]["message"]
    assert errors[0]["data"]["where"].startswith("test_faults.py:")


def test_ticks_failing_in_a_row_end_the_run_with_exit_1(tmp_path: Path) -> None:
    from robotd.daemon import MAX_FAILED_TICKS

    daemon = _daemon(tmp_path, max_ticks=10 * MAX_FAILED_TICKS)
    try:
        daemon.setup()
        assert daemon.pipeline is not None

        def broken(now_s: float, **kwargs: Any) -> Any:
            raise RuntimeError("always")

        daemon.pipeline.sense_and_decide = broken  # type: ignore[method-assign]
        assert daemon.run() == 1
        assert daemon.tick_errors == MAX_FAILED_TICKS
    finally:
        daemon.close()


def test_the_last_save_runs_while_the_devices_close(tmp_path: Path) -> None:
    daemon = _daemon(tmp_path)
    daemon.setup()
    assert daemon.hal is not None and daemon.store is not None and daemon.autosaver is not None
    _tick(daemon, 3)
    daemon.autosaver.mark_dirty()
    real_close, real_save = daemon.hal.close, daemon.store.save

    def slow_close() -> None:  # a camera blocked in its driver
        time.sleep(0.8)
        real_close()

    def slow_save(*args: Any, **kwargs: Any) -> Any:  # a slow card
        time.sleep(0.8)
        return real_save(*args, **kwargs)

    daemon.hal.close = slow_close  # type: ignore[method-assign]
    daemon.store.save = slow_save  # type: ignore[method-assign]
    started = time.monotonic()
    daemon.close()
    took_s = time.monotonic() - started
    assert not daemon.tables_lost and (tmp_path / "state" / "tables.rbt").exists()
    assert took_s < 1.4, took_s  # one after the other would be 1.6 s and more


def test_save_requests_write_only_what_is_new_and_leave_a_failing_disk_alone(
        tmp_path: Path, monkeypatch) -> None:
    from robotd.errors import TableError

    daemon = _daemon(tmp_path, max_ticks=20)
    daemon.setup()
    try:
        assert daemon.store is not None and daemon.autosaver is not None
        daemon.run()  # learned something: the first save writes a generation
        first = daemon._control_save()
        assert first == {"ok": True, "saving": True}
        assert daemon.autosaver.flush(5)
        generation = daemon.store.generation
        assert generation >= 1
        daemon._report_saves()
        # Nothing learned since: no new file, whatever a client asks.
        for _ in range(5):
            assert daemon._control_save() == {"ok": True, "saving": False,
                                              "generation": generation}
        assert daemon.store.generation == generation

        def disk_full(*args: object, **kwargs: object) -> None:
            raise TableError("tables.rbt: cannot save the tables: No space left on device")

        monkeypatch.setattr(daemon.store, "save", disk_full)
        daemon.autosaver.mark_dirty()
        assert daemon._control_save()["saving"] is True
        assert daemon.autosaver.flush(5) and daemon.autosaver.failures == 1
        refused = daemon._control_save()  # within the retry delay: left alone
        assert refused["ok"] is False and "next try is in" in refused["error"]
        assert daemon.autosaver.failures == 1
    finally:
        monkeypatch.undo()
        daemon.close()


def test_a_pause_stops_the_wheels_for_good_even_mid_tick(tmp_path: Path) -> None:
    daemon = _daemon(tmp_path)
    daemon.setup()
    try:
        assert daemon.hal is not None and daemon.control is not None
        sent: list[tuple[float, float]] = []
        drive = daemon.hal.drive
        real_set = drive._set_wheel_speeds

        def spy(left: float, right: float) -> None:
            sent.append((left, right))
            real_set(left, right)

        drive._set_wheel_speeds = spy  # type: ignore[method-assign]
        control = daemon.control
        real_poll = control.poll

        def pause_request() -> None:  # a `pause` arriving in this tick's control poll
            daemon._set_paused(True)
            control.poll = real_poll  # type: ignore[method-assign]

        _tick(daemon, 20)
        assert any(s != (0.0, 0.0) for s in sent)  # it was driving
        control.poll = pause_request  # type: ignore[method-assign]
        _tick(daemon, 10)
        assert sent[-1] == (0.0, 0.0)  # the stop was the last word, not the tick's command
    finally:
        daemon.close()


def test_an_export_before_any_save_leaves_a_failing_disk_alone(tmp_path: Path,
                                                                monkeypatch) -> None:
    from robotd.errors import TableError

    daemon = _daemon(tmp_path, max_ticks=20)
    daemon.setup()
    try:
        assert daemon.store is not None and daemon.autosaver is not None

        def disk_full(*args: object, **kwargs: object) -> None:
            raise TableError("tables.rbt: cannot save the tables: No space left on device")

        monkeypatch.setattr(daemon.store, "save", disk_full)
        daemon.run()
        first = daemon._control_export()  # nothing on disk: a save starts
        assert first["ok"] is False and "a save has started" in first["error"]
        assert daemon.autosaver.flush(5) and daemon.autosaver.failures >= 1
        failures = daemon.autosaver.failures
        daemon._report_saves()
        again = daemon._control_export()  # within the retry delay: says so, starts nothing
        assert again["ok"] is False and "the next try is in" in again["error"]
        assert daemon.autosaver.flush(5) and daemon.autosaver.failures == failures
    finally:
        monkeypatch.undo()
        daemon.close()


def test_time_spent_paused_does_not_count_against_the_episode_time_out(tmp_path: Path) -> None:
    config = with_overrides(Config(), persist={"state_dir": str(tmp_path / "state")},
                            telemetry={"endpoint": "tcp://127.0.0.1:*"},
                            control={"endpoint": "tcp://127.0.0.1:*"},
                            run={"episode_timeout_s": 6.0})
    daemon = Daemon(config, clock=SimClock())
    daemon.setup()
    try:
        _tick(daemon, 10)  # 1 s into the episode
        assert daemon._set_paused(True)["ok"]
        _tick(daemon, 80)  # 8 s paused
        assert daemon._set_paused(False)["ok"]
        _tick(daemon, 30)  # 3 s more: 4 s of running time, within the 6 s
        assert daemon.episode == 0
        _tick(daemon, 30)  # 7 s of running time: timed out
        assert daemon.episode == 1
    finally:
        daemon.close()


def test_a_daemon_that_cannot_write_its_endpoints_file_runs_without_it(
        tmp_path: Path, monkeypatch, caplog) -> None:
    import errno

    real_write_text = Path.write_text

    def full(self: Path, *args: Any, **kwargs: Any) -> int:
        if self.name.startswith(".endpoints.json"):
            real_write_text(self, "{")  # a part written, then the disk is full
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_write_text(self, *args, **kwargs)

    monkeypatch.setattr(Path, "write_text", full)
    daemon = _daemon(tmp_path, max_ticks=3)
    with caplog.at_level("WARNING", logger="robotd.daemon"):
        daemon.setup()
    try:
        _tick(daemon, 3)
        assert daemon.tick_count == 3
        state = tmp_path / "state"
        assert not list(state.glob("*endpoints*")) and not list(state.glob(".endpoints*"))
        assert any("cannot write" in r.getMessage() and "No space left" in r.getMessage()
                   for r in caplog.records)
    finally:
        daemon.close()
