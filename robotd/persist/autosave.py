"""Saving the tables without ever blocking the tick: debounced, on a background writer thread.

The tick thread does two cheap things: :meth:`Autosaver.mark_dirty` when learning changed
something, and :meth:`Autosaver.maybe_save` every tick.  When a save is due, ``maybe_save``
calls ``snapshot_fn`` (on the tick thread, so the learners are read between two ticks and the
snapshot is consistent) and hands the plain data to the writer thread, which encodes it and
does the I/O.  A save is due

* ``debounce_s`` after the last change (a burst of updates makes one save), or
* ``max_interval_s`` after the first unsaved change, while changes keep coming (so at most
  that much learning is lost to a power cut).

``save_now`` (end of an episode, SIGTERM, the control command ``save``) skips the debounce
and returns a :class:`~concurrent.futures.Future`; ``flush`` waits for every queued save;
``close`` saves what is dirty, flushes and stops the thread.  At most one snapshot waits
behind the one being written: a newer one replaces it (it holds every change the older one
held), so a slow disk delays saves but never piles up memory.

A failed save (disk full, I/O error) keeps the changes dirty and is retried with a growing
delay (up to ``max_interval_s``); it is reported as event ``tables_save_failed``.  Events are
delivered through ``on_event`` on the tick thread (from ``maybe_save``, ``flush`` and
``close``), never from the writer thread: telemetry sockets are not thread-safe.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from concurrent.futures import Future
from typing import TYPE_CHECKING, Any, Protocol

from robotd import heap
from robotd.clock import Clock, RealClock
from robotd.errors import TableError
from robotd.persist.format import PackedTables, TableSet
from robotd.persist.store import EventFn, SaveResult, emit_event

if TYPE_CHECKING:  # the config module costs ~25 ms to import; persist does not need it
    from robotd.config import PersistConfig

log = logging.getLogger("robotd.persist")

SnapshotFn = Callable[[], TableSet | PackedTables]
"""Returns the tables as plain data not shared with live objects (a learner's
``state_dict()`` builds fresh lists): the writer thread reads it while the tick goes on."""



class Saver(Protocol):
    """What the autosaver needs of a store (:class:`~robotd.persist.store.TableStore`)."""

    def save(self, tables: TableSet | PackedTables, *, notify: bool = True) -> SaveResult:
        """Write one generation; raise :class:`TableError` on failure."""
        ...


RETRY_MIN_S = 1.0  # the first retry after a failed save; doubles up to max_interval_s


class Autosaver:
    """Debounced background saving of one :class:`TableStore` (see the module doc).

    ``clock`` gives ``mark_dirty`` its default time and must be the clock whose
    ``monotonic()`` the tick passes to ``maybe_save``.
    """

    def __init__(self, store: Saver, *, debounce_s: float, max_interval_s: float,
                 clock: Clock | None = None, on_event: EventFn | None = None) -> None:
        if debounce_s < 0 or max_interval_s < debounce_s:
            raise ValueError("need 0 <= debounce_s <= max_interval_s")
        self.store = store
        self.debounce_s = debounce_s
        self.max_interval_s = max_interval_s
        self._clock: Clock = RealClock() if clock is None else clock
        self._on_event = on_event
        self._cond = threading.Condition()
        # Guarded by _cond:
        self._first_change_s: float | None = None  # None: nothing unsaved
        self._last_change_s = 0.0
        self._retry_after_s = float("-inf")
        self._failures = 0
        self._pending: tuple[TableSet | PackedTables, list[Future[SaveResult]]] | None = None
        self._busy = False
        self._closed = False
        self._events: list[tuple[str, dict[str, Any]]] = []
        self._thread: threading.Thread | None = None
        self.saves = 0
        self.last_result: SaveResult | None = None

    @classmethod
    def from_config(cls, store: Saver, config: PersistConfig, *,
                    clock: Clock | None = None, on_event: EventFn | None = None) -> Autosaver:
        """An autosaver with the timing of ``[persist]`` in the config."""
        return cls(store, debounce_s=config.debounce_s, max_interval_s=config.max_interval_s,
                   clock=clock, on_event=on_event)

    # --- the tick's side ---------------------------------------------------------------------

    def mark_dirty(self, now_s: float | None = None) -> None:
        """Note a change to the tables (at ``now_s``, default the clock's now)."""
        now_s = self._clock.monotonic() if now_s is None else now_s
        with self._cond:
            if self._first_change_s is None:
                self._first_change_s = now_s
            self._last_change_s = now_s

    @property
    def failures(self) -> int:
        """Saves that failed in a row since the last one that worked (0: all is well)."""
        with self._cond:
            return self._failures

    @property
    def dirty(self) -> bool:
        """Whether there are changes no save has taken a snapshot of yet."""
        with self._cond:
            return self._first_change_s is not None

    def retry_in_s(self, now_s: float) -> float:
        """How long a failing disk is left alone before the next try (0: not failing)."""
        with self._cond:
            return max(0.0, self._retry_after_s - now_s) if self._failures else 0.0

    @property
    def idle(self) -> bool:
        """No save is waiting or being written."""
        with self._cond:
            return self._pending is None and not self._busy

    def due_s(self) -> float | None:
        """When the next save is due (monotonic seconds), or ``None`` if nothing is unsaved."""
        with self._cond:
            return self._due_locked()

    def _due_locked(self) -> float | None:
        if self._first_change_s is None:
            return None
        due = min(self._last_change_s + self.debounce_s,
                  self._first_change_s + self.max_interval_s)
        return max(due, self._retry_after_s)

    def maybe_save(self, now_s: float, snapshot_fn: SnapshotFn) -> Future[SaveResult] | None:
        """Start a save if one is due and none is running; cheap when not.

        Returns the save's future, or ``None`` when nothing was started.  Also delivers the
        writer's events to ``on_event``.
        """
        self._deliver_events()
        with self._cond:
            due = self._due_locked()
            if due is None or now_s < due or self._busy or self._pending or self._closed:
                return None
            first, last = self._first_change_s, self._last_change_s
            self._first_change_s = None
        return self._snapshot_and_submit(snapshot_fn, first, last)

    def save_now(self, snapshot_fn: SnapshotFn, *, reason: str = "request",
                 ) -> Future[SaveResult]:
        """Save at once, whatever the debounce (call on the tick thread).

        ``reason`` (``episode``, ``sigterm``, ``control``...) goes to the debug log.  Wait for
        the save with the future's ``result(timeout)``.
        """
        log.debug("saving the tables now (%s)", reason)
        with self._cond:
            if self._closed:
                raise TableError("the autosaver is closed")
            first, last = self._first_change_s, self._last_change_s
            self._first_change_s = None
        return self._snapshot_and_submit(snapshot_fn, first, last)

    def _snapshot_and_submit(self, snapshot_fn: SnapshotFn, first: float | None,
                             last: float) -> Future[SaveResult]:
        try:
            snapshot = snapshot_fn()
        except BaseException:
            self._restore_dirty(first, last)
            raise
        future: Future[SaveResult] = Future()
        with self._cond:
            if self._pending is None:
                self._pending = (snapshot, [future])
            else:  # the newer snapshot holds every change the waiting one held
                self._pending = (snapshot, [*self._pending[1], future])
            self._start_thread_locked()
            self._cond.notify_all()
        return future

    def _restore_dirty(self, first: float | None, last: float) -> None:
        if first is None:
            return
        with self._cond:
            if self._first_change_s is None or first < self._first_change_s:
                self._first_change_s = first
            self._last_change_s = max(self._last_change_s, last)

    def flush(self, timeout_s: float | None = None) -> bool:
        """Wait until every started save has finished; ``False`` if ``timeout_s`` ran out."""
        with self._cond:
            idle = self._cond.wait_for(lambda: not self._busy and self._pending is None,
                                       timeout_s)
        self._deliver_events()
        return idle

    def close(self, snapshot_fn: SnapshotFn | None = None, timeout_s: float | None = 30.0,
              ) -> bool:
        """Save unsaved changes (given ``snapshot_fn``), flush, stop the thread (idempotent).

        Returns ``False`` if the last save did not finish within ``timeout_s`` (a hung disk);
        the thread is then left to finish on its own (it does not keep the process alive).
        """
        if snapshot_fn is not None and self.dirty and not self._closed:
            self.save_now(snapshot_fn, reason="close")
        idle = self.flush(timeout_s)
        with self._cond:
            self._closed = True
            self._cond.notify_all()
            thread = self._thread
        if thread is not None and idle:
            thread.join(timeout_s)
        return idle

    def __enter__(self) -> Autosaver:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def _deliver_events(self) -> None:
        with self._cond:
            events, self._events = self._events, []
        for kind, detail in events:
            emit_event(self._on_event, kind, detail)

    # --- the writer thread ---------------------------------------------------------------------

    def _start_thread_locked(self) -> None:
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="robotd-autosave",
                                            daemon=True)
            self._thread.start()

    def _run(self) -> None:
        while True:
            with self._cond:
                self._cond.wait_for(lambda: self._pending is not None or self._closed)
                if self._pending is None:
                    return  # closed and nothing left to write
                snapshot, futures = self._pending
                self._pending = None
                self._busy = True
            try:
                self._write(snapshot, futures)
            except Exception as exc:  # a bug in the bookkeeping: never a dead writer
                log.exception("the tables writer failed")
                now_s = self._clock.monotonic()
                with self._cond:
                    self._still_unsaved_locked(now_s)
                    self._busy = False
                    self._cond.notify_all()
                for future in futures:
                    if not future.done():
                        future.set_exception(TableError(f"saving the tables failed: {exc}"))
            # Otherwise the locals keep the last snapshot (a second copy of every table)
            # alive while this thread waits for the next save, possibly for good.
            del snapshot, futures
            # The save's large transients are freed now; what glibc keeps of them in the
            # middle of its heap would stay resident, a little more each save (robotd/heap.py).
            heap.release_free_memory()

    def _still_unsaved_locked(self, now_s: float) -> None:
        """A save failed: its snapshot's changes are unsaved still (unless newer ones are)."""
        if self._first_change_s is None:
            self._first_change_s = self._last_change_s = now_s

    def _write(self, snapshot: TableSet | PackedTables,
               futures: list[Future[SaveResult]]) -> None:
        result: SaveResult | None = None
        error: BaseException | None = None
        delay_s = 0.0
        try:
            result = self.store.save(snapshot, notify=False)
        except Exception as exc:  # a save failure must never kill the writer thread
            error = exc
            if not isinstance(exc, TableError):
                log.exception("unexpected error while saving the tables")
        now_s = self._clock.monotonic()
        with self._cond:
            if result is not None:
                self._events.extend(result.events)
                if self._failures:  # the journal has only the errors: say that they ended
                    log.warning("the tables are saved again (generation %d), after %d failed "
                                "save%s", result.generation, self._failures,
                                "s" if self._failures > 1 else "")
                self._failures = 0
                self._retry_after_s = float("-inf")
                self.saves += 1
                self.last_result = result
            else:
                self._failures += 1
                # Backoff from the debounce, at most max_interval_s, never under a second
                # (max_interval_s = 0, "save at once", must not retry a failing disk per tick).
                # (The exponent is capped: 2.0 ** 1024 overflows, after ~17 h of failing.)
                delay_s = max(RETRY_MIN_S, min(
                    self.max_interval_s,
                    max(RETRY_MIN_S, self.debounce_s) * 2.0 ** min(self._failures - 1, 30)))
                self._retry_after_s = now_s + delay_s
                self._still_unsaved_locked(now_s)
                self._events.append(("tables_save_failed",
                                     {"message": f"saving the tables failed: {error}; "
                                                 f"retrying in {delay_s:.0f} s at the soonest",
                                      "error": str(error), "retry_in_s": delay_s,
                                      "failures": self._failures}))
            self._busy = False
            self._cond.notify_all()
        if error is not None:  # logged outside the lock the tick takes (a stalled journal)
            log.error("saving the tables failed (%s); retrying in %.0f s at the soonest",
                      error, delay_s)
        for future in futures:
            if result is not None:
                future.set_result(result)
            else:
                assert error is not None
                future.set_exception(error)
