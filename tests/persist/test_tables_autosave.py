"""The autosaver: debounce and maximum interval on an injected clock, the writer thread,
futures, failures and retries, events on the caller's thread, close."""

from __future__ import annotations

import threading
import time
import weakref
from concurrent.futures import Future
from pathlib import Path
from typing import Any

import pytest

from robotd.clock import SimClock
from robotd.config import PersistConfig
from robotd.errors import TableError
from robotd.persist import Autosaver, SaveResult, TableSet, TableStore

from .tables_helpers import loaded, make_tables, snap


class FakeStore:
    """Records saves; can hold a save until released, or fail."""

    def __init__(self) -> None:
        self.saved: list[str] = []
        self.threads: set[str] = set()
        self.gate = threading.Event()
        self.gate.set()
        self.started = threading.Event()
        self.fail_with: Exception | None = None

    def save(self, tables: TableSet, *, notify: bool = True) -> SaveResult:
        self.threads.add(threading.current_thread().name)
        self.started.set()
        assert self.gate.wait(5)
        if self.fail_with is not None:
            raise self.fail_with
        self.saved.append(tables.robot_id)
        return SaveResult(path="x", generation=len(self.saved), file_bytes=1, duration_s=0.0,
                          events=[("tables_corrupt", {"message": "m"})]
                          if tables.robot_id == "odd" else [])


def _writer_threads() -> list[threading.Thread]:
    return [t for t in threading.enumerate() if t.name == "robotd-autosave"]


def _started(future: Future[SaveResult] | None) -> Future[SaveResult]:
    assert future is not None
    return future


@pytest.fixture
def clock() -> SimClock:
    return SimClock(100.0)


def _saver(store: FakeStore, clock: SimClock, **kw: Any) -> Autosaver:
    kw.setdefault("debounce_s", 5.0)
    kw.setdefault("max_interval_s", 60.0)
    return Autosaver(store, clock=clock, **kw)


def test_nothing_is_saved_while_clean(clock: SimClock) -> None:
    store = FakeStore()
    with _saver(store, clock) as saver:
        calls: list[int] = []

        def snapshot() -> TableSet:
            calls.append(1)
            return snap("x")()

        assert saver.maybe_save(1e9, snapshot) is None
        assert calls == [] and saver.due_s() is None and not saver.dirty


def test_debounce_after_the_last_change(clock: SimClock) -> None:
    store = FakeStore()
    with _saver(store, clock) as saver:
        saver.mark_dirty()          # t = 100
        clock.advance(3.0)
        saver.mark_dirty()          # t = 103: the debounce restarts
        assert saver.due_s() == 108.0
        assert saver.maybe_save(107.9, snap("snap")) is None
        future = _started(saver.maybe_save(108.0, snap("snap")))
        assert future.result(5).generation == 1
        assert store.saved == ["snap"] and not saver.dirty


def test_changes_that_keep_coming_are_saved_at_the_maximum_interval(clock: SimClock) -> None:
    store = FakeStore()
    with _saver(store, clock, debounce_s=5.0, max_interval_s=20.0) as saver:
        saved_at = []
        for tick in range(0, 450):  # 45 s of a change every tick at 10 Hz
            now_s = 100.0 + tick * 0.1
            saver.mark_dirty(now_s)
            future = saver.maybe_save(now_s, snap("snap"))
            if future is not None:
                future.result(5)
                saved_at.append(round(now_s - 100.0, 1))
        assert saved_at == [20.0, 40.1]


def test_mark_dirty_defaults_to_the_clock(clock: SimClock) -> None:
    with _saver(FakeStore(), clock) as saver:
        clock.advance(7.0)
        saver.mark_dirty()
        assert saver.due_s() == 112.0


def test_the_snapshot_is_taken_on_the_calling_thread_and_written_on_another(
        clock: SimClock) -> None:
    store = FakeStore()
    with _saver(store, clock, debounce_s=0.0) as saver:
        snapshot_threads: list[str] = []

        def snapshot() -> TableSet:
            snapshot_threads.append(threading.current_thread().name)
            return snap("snap")()

        saver.mark_dirty(0.0)
        _started(saver.maybe_save(0.0, snapshot)).result(5)
        assert snapshot_threads == [threading.current_thread().name]
        assert store.threads == {"robotd-autosave"}


def test_maybe_save_never_waits_for_a_slow_disk(clock: SimClock) -> None:
    store = FakeStore()
    store.gate.clear()  # the disk hangs
    with _saver(store, clock, debounce_s=0.0) as saver:
        saver.mark_dirty(0.0)
        first = _started(saver.maybe_save(0.0, snap("one")))
        assert store.started.wait(5)
        saver.mark_dirty(1.0)
        snapshots: list[int] = []

        def snapshot() -> TableSet:
            snapshots.append(1)
            return snap("x")()

        # While the writer is busy no new snapshot is taken; the change stays dirty.
        assert saver.maybe_save(1.0, snapshot) is None
        assert snapshots == [] and saver.dirty
        store.gate.set()
        first.result(5)
        assert saver.flush(5)
        second = _started(saver.maybe_save(2.0, snap("two")))
        assert second.result(5).generation == 2
        assert store.saved == ["one", "two"]


def test_save_now_skips_the_debounce_and_coalesces_behind_a_busy_writer(clock: SimClock) -> None:
    store = FakeStore()
    store.gate.clear()
    with _saver(store, clock) as saver:
        saver.mark_dirty()
        running = saver.save_now(snap("a"))
        assert store.started.wait(5)
        waiting = saver.save_now(snap("b"), reason="episode")
        newest = saver.save_now(snap("c"), reason="sigterm")
        store.gate.set()
        assert running.result(5).generation == 1
        # "b" was replaced by the newer "c", which holds every change "b" held.
        assert waiting.result(5) is newest.result(5)
        assert store.saved == ["a", "c"]
        assert saver.saves == 2
        assert saver.last_result is not None and saver.last_result.generation == 2


def test_flush_times_out_on_a_hung_disk(clock: SimClock) -> None:
    store = FakeStore()
    store.gate.clear()
    saver = _saver(store, clock)
    saver.save_now(snap("a"))
    assert saver.flush(0.05) is False
    store.gate.set()
    assert saver.flush(5) is True
    saver.close()


def test_a_failed_save_stays_dirty_retries_with_backoff_and_reports(
        clock: SimClock, caplog: pytest.LogCaptureFixture) -> None:
    store = FakeStore()
    store.fail_with = TableError("tables.rbt: cannot save the tables: No space left on device")
    events = []
    caller = threading.current_thread().name
    with _saver(store, clock, debounce_s=2.0, max_interval_s=10.0,
                on_event=lambda kind, detail: events.append(
                    (kind, detail, threading.current_thread().name))) as saver:
        saver.mark_dirty(100.0)
        future = _started(saver.maybe_save(102.0, snap("a")))
        with pytest.raises(TableError, match="No space left"):
            future.result(5)
        assert saver.flush(5)
        assert saver.dirty
        # Retry no sooner than 2 s (the debounce) after the failure, then 4 s, ...
        assert saver.due_s() == 102.0
        saver.maybe_save(100.0, snap("x"))  # delivers the event; not yet due
        assert [e[0] for e in events] == ["tables_save_failed"]
        _, detail, thread = events[0]
        assert "No space left" in detail["message"] and detail["retry_in_s"] == 2.0
        assert thread == caller  # events never come from the writer thread
        _started(saver.maybe_save(102.0, snap("b"))).exception(5)
        assert saver.flush(5) and saver.due_s() == 104.0
        store.fail_with = None
        with caplog.at_level("WARNING", logger="robotd.persist"):
            _started(saver.maybe_save(104.0, snap("c"))).result(5)
            assert saver.flush(5)
        assert store.saved == ["c"] and saver.due_s() is None
        # the journal, which had only the errors, says that they ended
        assert [r.getMessage() for r in caplog.records if "saved again" in r.getMessage()
                ] == ["the tables are saved again (generation 1), after 2 failed saves"]
        saver.mark_dirty(200.0)
        assert saver.due_s() == 202.0  # the backoff is reset by a success


def test_store_events_of_a_save_reach_on_event_on_the_tick_thread(clock: SimClock) -> None:
    store = FakeStore()
    events = []
    with _saver(store, clock, on_event=lambda kind, detail: events.append(kind)) as saver:
        saver.save_now(snap("odd")).result(5)
        assert events == []
        saver.maybe_save(0.0, snap("x"))
        assert events == ["tables_corrupt"]


def test_a_failing_snapshot_keeps_the_changes_dirty(clock: SimClock) -> None:
    with _saver(FakeStore(), clock, debounce_s=0.0) as saver:
        saver.mark_dirty(5.0)

        def broken() -> TableSet:
            raise RuntimeError("learner bug")

        with pytest.raises(RuntimeError):
            saver.maybe_save(5.0, broken)
        assert saver.dirty and saver.due_s() == 5.0


def test_close_saves_what_is_dirty_and_is_idempotent(clock: SimClock) -> None:
    store = FakeStore()
    saver = _saver(store, clock)
    assert _writer_threads() == []  # no thread until there is something to write
    saver.mark_dirty()
    assert saver.close(snap("last")) is True
    assert store.saved == ["last"]
    assert _writer_threads() == []  # close stopped it
    assert saver.close(snap("again")) is True
    assert store.saved == ["last"]
    with pytest.raises(TableError, match="closed"):
        saver.save_now(snap("late"))
    assert saver.maybe_save(1e9, snap("late")) is None


def test_with_a_real_store(tmp_path: Path, clock: SimClock) -> None:
    store = TableStore(tmp_path)
    config = PersistConfig(state_dir=str(tmp_path), debounce_s=1.0, max_interval_s=5.0)
    with Autosaver.from_config(store, config, clock=clock) as saver:
        saver.mark_dirty()
        clock.advance(1.0)
        result = _started(saver.maybe_save(clock.monotonic(), lambda: make_tables(4))).result(5)
        assert result.generation == 1 and result.file_bytes > 1000
        saver.mark_dirty()
        saver.close(lambda: make_tables(5))
    assert loaded(store.load()).header.generation == 2


def _freed(ref: weakref.ref[TableSet], timeout_s: float = 5.0) -> bool:
    # The future resolves inside the writer's _write, just before its caller drops the
    # snapshot: give the thread a moment to get there.
    deadline = time.monotonic() + timeout_s
    while ref() is not None:
        if time.monotonic() > deadline:
            return False
        time.sleep(0.005)
    return True


def test_the_writer_keeps_no_snapshot_once_it_is_written(clock: SimClock) -> None:
    store = FakeStore()
    refs: list[weakref.ref[TableSet]] = []

    def snapshot() -> TableSet:
        tables = snap("snap")()
        refs.append(weakref.ref(tables))
        return tables

    with _saver(store, clock) as saver:
        saver.save_now(snapshot).result(5)
        assert saver.flush(5)
        # A copy of every table held until the next save (the writer thread's locals) would
        # double the tables' memory between saves.
        assert _freed(refs[0])
        assert _writer_threads()  # still running, waiting for the next save
        saver.mark_dirty()
        saver.save_now(snapshot).result(5)
        assert _freed(refs[1])
    assert store.saved == ["snap", "snap"]


def test_the_writer_gives_the_heap_back_after_each_save_with_the_snapshot_gone(
        clock: SimClock, monkeypatch: pytest.MonkeyPatch) -> None:
    store = FakeStore()
    refs: list[weakref.ref[TableSet]] = []
    trims: list[bool] = []  # per trim: was the snapshot already freed?
    trimmed = threading.Event()

    def snapshot() -> TableSet:
        tables = snap("snap")()
        refs.append(weakref.ref(tables))
        return tables

    def release() -> bool:
        trims.append(refs[-1]() is None)
        trimmed.set()
        return True

    monkeypatch.setattr("robotd.heap.release_free_memory", release)
    with _saver(store, clock) as saver:
        for expected in (1, 2):
            trimmed.clear()
            saver.mark_dirty()
            saver.save_now(snapshot).result(5)
            assert trimmed.wait(5)
            assert len(trims) == expected
        store.fail_with = TableError("disk full")  # a failed save's transients are freed too
        trimmed.clear()
        saver.mark_dirty()
        with pytest.raises(TableError):
            saver.save_now(snapshot).result(5)
        assert trimmed.wait(5)
    # (the failed one's snapshot lives on in its future's traceback until that is dropped)
    assert len(trims) == 3 and trims[:2] == [True, True]


def test_invalid_timing_is_refused(clock: SimClock) -> None:
    with pytest.raises(ValueError):
        Autosaver(FakeStore(), debounce_s=10.0, max_interval_s=5.0, clock=clock)


def test_days_of_failing_saves_never_stop_the_writer(clock: SimClock) -> None:
    store = FakeStore()
    store.fail_with = TableError("tables.rbt: cannot save the tables: Read-only file system")
    with _saver(store, clock, debounce_s=2.0, max_interval_s=60.0) as saver:
        for _ in range(1100):  # 2 ** 1024 overflowed a float at the 1025th
            saver.mark_dirty()
            with pytest.raises(TableError):
                saver.save_now(snap("x")).result(5)
        assert saver.failures == 1100 and _writer_threads()
        store.fail_with = None
        saver.save_now(snap("ok")).result(5)
        assert store.saved == ["ok"] and saver.failures == 0


def test_a_bug_in_the_writers_bookkeeping_fails_the_save_not_the_writer(
        clock: SimClock, monkeypatch: pytest.MonkeyPatch) -> None:
    store = FakeStore()
    with _saver(store, clock) as saver:
        real = saver._write
        calls = []

        def broken_once(snapshot: TableSet, futures: list[Future[SaveResult]]) -> None:
            calls.append(1)
            if len(calls) == 1:
                raise RuntimeError("a bug")
            real(snapshot, futures)

        monkeypatch.setattr(saver, "_write", broken_once)
        saver.mark_dirty()
        with pytest.raises(TableError, match="a bug"):
            saver.save_now(snap("a")).result(5)
        assert saver.flush(5) and saver.dirty  # the changes are still to save
        saver.save_now(snap("b")).result(5)
        assert store.saved == ["b"]
