"""The tick loop: HAL -> vision -> logical sensors -> ASM -> HAL, telemetry, saving, systemd.

One :class:`Daemon` per process.  Its lifecycle follows the devices' (py_trees' Behaviour):
``__init__`` only stores the configuration; :meth:`Daemon.setup` opens the tables, sockets and
devices; :meth:`Daemon.tick` is one quick, non-blocking pass of the loop; :meth:`Daemon.run`
ticks at the configured rate on the injected clock (real time, or simulated time for
``--fast``) until asked to stop; :meth:`Daemon.close` stops the wheels, saves and releases
everything (idempotent, and safe after a setup that failed half-way).

Signals only set flags, read once per tick: SIGTERM/SIGINT stop, SIGHUP reloads the config.
Saving happens on the autosaver's thread; the tick only hands it a plain-data snapshot.
"""

from __future__ import annotations

import argparse
import collections
import gc
import json
import logging
import math
import os
import signal
import time
from collections.abc import Callable, Mapping
from concurrent.futures import Future
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING, Any

from robotd.clock import Clock, RealClock, SimClock
from robotd.config import DEFAULT_CONFIG_PATH, Config, load_config, with_overrides
from robotd.endpoints_file import ENDPOINTS_NAME
from robotd.errors import ConfigError
from robotd.fault_reports import FaultReporter
from robotd.hal.base import PowerStatus
from robotd.hal.bundle import Hal, Outcome
from robotd.hal.registry import create_hal, hal_settings
from robotd.logs import dropped_records
from robotd.sdnotify import Notifier
from robotd.tickstats import TickStats

if TYPE_CHECKING:
    from robotd.asm.brain import AsmBrain
    from robotd.control import ControlServer
    from robotd.persist import Autosaver, SaveResult, TableSet, TableStore
    from robotd.pipeline import Pipeline
    from robotd.telemetry import TelemetryPublisher

log = logging.getLogger(__name__)

RATE_WINDOW_TICKS = 50  # the tick rate in health is measured over this many ticks
STATUS_INTERVAL_S = 2.0  # how often STATUS= goes to systemd
SHUTDOWN_SAVE_TIMEOUT_S = 1.5  # SIGTERM must exit within 2 s, tables saved
#: ticks in a row that may fail (an exception: a bug, a device call that broke its contract)
#: before the daemon gives up and exits 1, for systemd to restart it: 5 s at 10 Hz
MAX_FAILED_TICKS = 50
#: distinct failures (type and place) logged with their traceback; the rest are only counted
MAX_TICK_ERROR_KINDS = 32


class Daemon:
    """The robot's runtime: one tick loop wiring every part together."""

    def __init__(self, config: Config, *, clock: Clock | None = None,
                 max_ticks: int | None = None, notifier: Notifier | None = None,
                 config_path: str | None = None,
                 overrides: Mapping[str, Mapping[str, Any]] | None = None,
                 collector_on_at_ready: bool = False) -> None:
        self.config = config
        #: turn the cyclic collector on at READY=1 (`robotd run` starts with it off)
        self._collector_on_at_ready = collector_on_at_ready
        self.clock: Clock = clock or RealClock()
        self.max_ticks = max_ticks
        self.notifier = notifier or Notifier()
        self.config_path = config_path
        #: the command line's config keys, applied again over the file at each reload
        self.overrides: dict[str, Mapping[str, Any]] = dict(overrides or {})
        self.robot_id = config.robot.robot_id
        self.stats = TickStats()
        self.tick_count = 0
        self.paused = False
        # The drive is faulted (the board unplugged or hung): the robot holds as if paused.
        # Commands that never reach the wheels must not be learned from as if they had.
        self.held = False
        self.episode = 0
        self._episode_start_s = 0.0
        self._paused_at_s = 0.0
        self._stop_requested = False
        self._reload_requested = False
        self._closed = False
        self._ready = False
        self._rate_hz = 0.0
        self._last_watchdog_s = float("-inf")
        self._last_status_s = float("-inf")
        self._faults: dict[str, str] = {}
        self._fault_reporter = FaultReporter()
        #: ticks that raised, since the start (health.tick_errors), and in a row now
        self.tick_errors = 0
        self._failed_in_row = 0
        self._tick_error_kinds: set[str] = set()
        self._saved_changes = 0
        self._saves: list[tuple[str, Future[SaveResult]]] = []
        self._cpu = _CpuMeter()
        self._started_mono = self.clock.monotonic()  # uptime on the daemon's clock, as mono
        self._last_power: PowerStatus | None = None
        self._link_stats: dict[str, int] | None = None  # the HAL link's, at the last health
        #: the last save at shutdown failed or did not finish (the exit code says so)
        self.tables_lost = False
        self._tables_source = "fresh"  # what the tables came from at the start
        # Where the loaded tables came from (imports, merges): every save carries it on, or
        # the next import could not see that a file is merged in already.
        self._tables_history: list[dict[str, Any]] = []
        # Learners and DBM trees the tables hold and this robot does not use (a newer
        # robotd's, another config's): carried on as they are, not dropped at the next save.
        self._foreign_tables: dict[str, Any] = {}
        self._foreign_plan: dict[str, Any] = {}
        self.hal: Hal | None = None
        self.brain: AsmBrain | None = None
        self.pipeline: Pipeline | None = None
        self.store: TableStore | None = None
        self.autosaver: Autosaver | None = None
        self.telemetry: TelemetryPublisher | None = None
        self.control: ControlServer | None = None

    # --- lifecycle ----------------------------------------------------------------------------

    def setup(self) -> None:
        """Open the tables, the sockets and the devices; READY=1 once the HAL is up."""
        from robotd.asm.brain import AsmBrain
        from robotd.control import ControlServer
        from robotd.persist import Autosaver, TableStore
        from robotd.pipeline import Pipeline
        from robotd.telemetry import TelemetryPublisher

        cfg = self.config
        state_dir = Path(cfg.persist.state_dir)
        self.store = TableStore(state_dir, robot_id=self.robot_id, on_event=self._table_event)
        self.store.check_writable()
        self.store.lock()
        self.telemetry = TelemetryPublisher(cfg.telemetry, robot_id=self.robot_id,
                                            clock=self.clock)
        self.telemetry.open()
        self.control = ControlServer(cfg.control, state_dir=state_dir, telemetry=self.telemetry)
        for name, handler in self._control_handlers().items():
            self.control.register(name, handler)
        self.control.open()
        self.hal = create_hal(cfg.hal.url, hal_settings(cfg, self.clock),
                              camera_url=cfg.hal.camera_url or None)
        self.hal.open()
        self.brain = AsmBrain(cfg, mode=cfg.run.mode)
        self.brain.set_episodic(self.hal.arena is not None)
        if cfg.asm.plan == "innate" and not cfg.asm.learn_plan:
            log.warning("[asm] plan = \"innate\" has no DBMs and learn_plan = false learns "
                        "none: the robot will not act (set learn_plan = true, or another plan)")
        self.pipeline = Pipeline(cfg, self.hal, self.brain, self.stats)
        self._load_tables()
        self.autosaver = Autosaver.from_config(self.store, cfg.persist, clock=self.clock,
                                               on_event=self._table_event)
        self._write_endpoints(state_dir)
        # What is alive now (modules, the loaded tables: ~80k objects) lives as long as the
        # daemon: out of the cyclic collector's way, a full collection in the tick is ~10x
        # shorter.  (Reference counting still frees what is dropped, e.g. replaced tables.)
        gc.freeze()
        if self._collector_on_at_ready:  # `robotd run` started with it off (robotd.cli)
            gc.enable()
        self._episode_start_s = self.clock.monotonic()
        self._ready = True
        self.notifier.ready(self._status_line())
        self.telemetry.event("started", f"robotd {_version()} up on {cfg.hal.url}",
                             mode=self.brain.mode)
        log.info("robotd %s up: robot %s, hal %s, mode %s, telemetry %s, control %s",
                 _version(), self.robot_id, cfg.hal.url, self.brain.mode,
                 self.telemetry.endpoint, self.control.endpoint)

    def _load_tables(self) -> None:
        assert self.store is not None and self.brain is not None
        loaded = self.store.load(expected_signature=self.brain.signature())
        tables = loaded.tables
        self._tables_source = ("fresh" if tables is None
                               else "backup" if loaded.used_backup else "file")
        if tables is not None:
            self.brain.load_state_dict({"tables": dict(tables.tables),
                                        "plan": dict(tables.plan)})
            self._tables_history = list(tables.history)
            self._keep_foreign(tables.tables, tables.plan)
            whose = (f"robot {tables.robot_id}" if tables.robot_id
                     else f"no robot yet (this one, {self.robot_id}, from its first save)")
            log.info("loaded the tables of %s from %s", whose, loaded.path)
        elif loaded.events:  # there were files, and none was intact (each was moved aside)
            log.warning("no intact tables in %s: starting with fresh tables (the damaged "
                        "files are kept aside)", self.store.state_dir)
        self._saved_changes = self.brain.changes()

    def _keep_foreign(self, tables: Mapping[str, Any], plan: Mapping[str, Any]) -> None:
        assert self.brain is not None
        learners = {*self.brain.learned_patterns(), "plan"}
        sbms = {sbm.name for sbm in self.brain.plan.sbms}
        self._foreign_tables = {k: v for k, v in tables.items() if k not in learners}
        self._foreign_plan = {k: v for k, v in plan.items() if k not in sbms}
        unused = [*self._foreign_tables, *(f"the DBM tree of SBM {k}" for k in self._foreign_plan)]
        if unused:
            log.warning("the tables hold what this robot does not use (%s): kept as they are, "
                        "in every save", ", ".join(sorted(unused)))

    def _write_endpoints(self, state_dir: Path) -> None:
        # Where this run's sockets really are (an endpoint may ask for an ephemeral port).
        assert self.telemetry is not None and self.control is not None
        info = {"pid": os.getpid(), "telemetry": self.telemetry.endpoint,
                "control": self.control.endpoint, "robot": self.robot_id}
        tmp = state_dir / f".{ENDPOINTS_NAME}.{os.getpid()}"
        try:
            tmp.write_text(json.dumps(info) + "\n")
            tmp.replace(state_dir / ENDPOINTS_NAME)
        except OSError as exc:
            # Only a convenience for the clients on this machine: the robot runs without it.
            tmp.unlink(missing_ok=True)
            log.warning("cannot write %s (%s): clients must be given the endpoints "
                        "(telemetry %s, control %s)", state_dir / ENDPOINTS_NAME,
                        exc.strerror or exc, info["telemetry"], info["control"])

    def _remove_endpoints(self) -> None:
        # A stopped daemon has no endpoints: a client must not read a dead pid's ports.
        assert self.store is not None
        path = self.store.state_dir / ENDPOINTS_NAME
        try:
            if json.loads(path.read_text()).get("pid") == os.getpid():
                path.unlink()
        except (OSError, ValueError, AttributeError):
            pass  # not ours, or not there: leave it

    def close(self) -> None:
        """Stop the wheels, save, say goodbye and release everything.  Idempotent."""
        if self._closed:
            return
        self._closed = True
        self.notifier.stopping()
        self._stop_wheels()  # first, whatever comes next fails or takes
        if self.brain is not None and self.autosaver is not None:
            self.brain.commit_episode()
            if self.brain.changes() != self._saved_changes:
                self.autosaver.mark_dirty()
            if self.autosaver.dirty:  # the last save runs while the devices close
                self.autosaver.save_now(self._snapshot, reason="close")
        if self.hal is not None:
            # A camera blocked in its driver (unplugged) can take its 2 s to let go.
            self.hal.close()
        if self.autosaver is not None:
            if not self.autosaver.close(timeout_s=SHUTDOWN_SAVE_TIMEOUT_S):
                self.tables_lost = True
                log.error("the last save did not finish within %.1f s",
                          SHUTDOWN_SAVE_TIMEOUT_S)
            elif self.autosaver.dirty:  # it finished, and failed: the changes are not on disk
                self.tables_lost = True
                log.error("the last save failed: what was learned since the last good save "
                          "is lost")
        if self.telemetry is not None and self._ready:
            self.telemetry.event("stopped", f"robotd stopped after {self.tick_count} ticks")
        closers: list[Callable[[], object]] = []
        if self.control is not None:
            closers.append(self.control.close)
        if self.telemetry is not None:
            telemetry = self.telemetry
            # A moment for the last events (stopped, saved) to leave; LINGER is 0 otherwise.
            closers.append(lambda: telemetry.close(linger_s=0.2))
        if self.store is not None:
            closers.append(self._remove_endpoints)  # before the lock goes, with it
            closers.append(self.store.close)
        for closer in closers:
            try:
                closer()
            except Exception:
                log.exception("closing failed")
        log.info("robotd stopped after %d ticks", self.tick_count)

    # --- requests from signals and the control socket ------------------------------------------

    def request_stop(self) -> None:
        """Stop after the current tick."""
        self._stop_requested = True

    def request_reload(self) -> None:
        """Reload the config file at the next tick."""
        self._reload_requested = True

    def install_signal_handlers(self) -> None:
        """SIGTERM/SIGINT stop, SIGHUP reloads; handlers only set flags.

        A SIGINT while a stop is under way (Ctrl-C again) exits at once, with 130 and without
        the last save: the operator has decided not to wait.  The files on disk stay whole (a
        save replaces them atomically); what was learned since the last save is lost.
        SIGTERM never forces: systemd sends it once, and SIGKILL after ``TimeoutStopSec``.
        """

        def stop(signum: int, frame: FrameType | None) -> None:
            if signum == signal.SIGINT and self._stop_requested:
                os.write(2, b"robotd: interrupted while stopping: exiting at once; what was "
                            b"learned since the last save is lost\n")
                os._exit(130)
            self.request_stop()
            if signum == signal.SIGINT:
                log.info("stopping: saving the tables (Ctrl-C again to exit at once, "
                         "without saving)")

        def reload(signum: int, frame: FrameType | None) -> None:
            self.request_reload()

        signal.signal(signal.SIGTERM, stop)
        signal.signal(signal.SIGINT, stop)
        signal.signal(signal.SIGHUP, reload)

    def _control_handlers(self) -> dict[str, Callable[[dict[str, Any]], dict[str, Any]]]:
        return {
            "status": lambda req: {"ok": True, **self.status()},
            "pause": lambda req: self._set_paused(True),
            "resume": lambda req: self._set_paused(False),
            "mode": self._control_mode,
            "save": lambda req: self._control_save(),
            "export": lambda req: self._control_export(),
        }

    def _set_paused(self, paused: bool) -> dict[str, Any]:
        if not self._ready:
            return {"ok": False, "error": "the daemon is still starting"}
        now_s = self.clock.monotonic()
        if paused and not self.paused:
            self._paused_at_s = now_s
        elif self.paused and not paused:
            # The episode's clock stood still while paused: its time-out is of running time.
            self._episode_start_s += now_s - self._paused_at_s
        self.paused = paused
        if paused and self.hal is not None:
            self.hal.drive.stop()
        self._event("paused" if paused else "resumed", "by a control request")
        return {"ok": True, "paused": paused}

    def _control_mode(self, request: dict[str, Any]) -> dict[str, Any]:
        mode = request.get("mode")
        if mode not in ("learn", "run"):
            return {"ok": False, "error": "mode must be 'learn' or 'run'"}
        if self.brain is None:
            return {"ok": False, "error": "the daemon is still starting"}
        self.brain.set_mode(mode)
        self._event("mode", f"mode is now {mode}", mode=mode)
        return {"ok": True, "mode": mode}

    def _control_save(self) -> dict[str, Any]:
        if self.store is None or self.autosaver is None or self.brain is None:
            return {"ok": False, "error": "the daemon is still starting"}
        now_s = self.clock.monotonic()
        if (self.store.generation > 0 and self.autosaver.idle and not self.autosaver.dirty
                and self.autosaver.failures == 0
                and self.brain.changes() == self._saved_changes):
            # Already on disk: another generation would only wear the card.
            return {"ok": True, "saving": False, "generation": self.store.generation}
        retry_in_s = self.autosaver.retry_in_s(now_s)
        if retry_in_s > 0:
            return {"ok": False, "error": f"the last save failed; the next try is in "
                                          f"{math.ceil(retry_in_s)} s (event "
                                          "tables_save_failed)"}
        # The save runs on the writer thread; its completion is an `event` (tables_saved).
        self._start_save("control")
        return {"ok": True, "saving": True}

    def _control_export(self) -> dict[str, Any]:
        if self.store is None or self.autosaver is None:
            return {"ok": False, "error": "the daemon is still starting"}
        if not self.store.main_path.exists() and not self.store.prev_path.exists():
            # Nothing saved yet: start a save and say so; the tick never waits on the disk.
            # A failing disk is left alone until its retry, as by `save` and the autosaver.
            retry_in_s = self.autosaver.retry_in_s(self.clock.monotonic())
            if retry_in_s > 0:
                return {"ok": False, "error": f"no tables saved yet, and the last save failed; "
                                              f"the next try is in {math.ceil(retry_in_s)} s "
                                              "(event tables_save_failed)"}
            if not any(reason == "export" for reason, _ in self._saves):
                self._start_save("export")
            return {"ok": False, "error": "no tables saved yet: a save has started, ask again "
                                          "in a moment (event tables_saved)"}
        data = self.store.read_bytes()  # the current generation: whole, whatever saves run
        return {"ok": True, "file": data, "bytes": len(data)}

    # --- the tick ------------------------------------------------------------------------------

    def tick(self) -> None:
        """One pass of the loop; never blocks on a device, a socket or the disk."""
        assert self.pipeline is not None and self.control is not None
        stats = self.stats
        stats.begin_tick()
        now_s = self.clock.monotonic()
        assert self.hal is not None
        self._faults = self.hal.faults()  # once a tick: the hold below, then health, events
        self._hold_while_the_drive_is_faulted(self._faults.get("drive"))
        sensed = self.pipeline.sense_and_decide(now_s, paused=self.paused or self.held)
        # At once: the least delay from the picture to the wheels, and a pause or an episode's
        # end below stops the wheels after this command, not before it (then undone by it).
        self.pipeline.act(sensed.command)
        self._last_power = sensed.power
        self._episode_bookkeeping(now_s, sensed.outcome)
        self._maybe_autosave(now_s)
        stats.lap("learn")
        self._publish(now_s, sensed.detections)
        self.control.poll()
        stats.lap("telemetry")
        stats.end_tick()
        self.tick_count += 1

    def _hold_while_the_drive_is_faulted(self, fault: str | None) -> None:
        if (fault is not None) == self.held:
            return
        self.held = fault is not None
        if self.held:
            self._stop_wheels()
            log.warning("the drive is faulted (%s): holding, without deciding or learning, "
                        "until it recovers", fault)
        else:
            log.info("the drive is back: deciding and learning again")

    def _episode_bookkeeping(self, now_s: float, outcome: Outcome | None) -> None:
        arena = self.hal.arena if self.hal is not None else None
        if arena is None or self.paused:
            return
        if outcome is None and now_s - self._episode_start_s >= self.config.run.episode_timeout_s:
            outcome = Outcome.TIMEOUT
        if outcome is None:
            return
        assert self.brain is not None and self.hal is not None and self.pipeline is not None
        self.brain.end_episode(outcome)
        self._event("episode", f"episode {self.episode} ended: {outcome.value}",
                    episode=self.episode, outcome=outcome.value,
                    duration_s=round(now_s - self._episode_start_s, 3))
        self.episode += 1
        self.hal.drive.stop()
        arena.reset()
        self.pipeline.reset_episode()
        self._episode_start_s = self.clock.monotonic()
        if self.brain.changes() != self._saved_changes:
            self._start_save("episode")

    def _maybe_autosave(self, now_s: float) -> None:
        assert self.brain is not None and self.autosaver is not None
        changes = self.brain.changes()
        if changes != self._saved_changes:
            self.autosaver.mark_dirty(now_s)
            self._saved_changes = changes
        future = self.autosaver.maybe_save(now_s, self._snapshot)
        if future is not None:
            self._saves.append(("debounce", future))
        self._report_saves()

    def _snapshot(self) -> TableSet:
        # Plain data only: the writer thread checks and packs it (pack_tables), off the tick.
        # (Packed here, the tick paid ~3 ms more per save at 1.5k LTM edges, growing with the
        # tables, and with the writer's heap trim it bought no less growth:
        # docs/performance.md, "Growth".)
        from robotd.persist import TableSet

        assert self.brain is not None
        state = self.brain.state_dict()
        return TableSet(tables={**self._foreign_tables, **state["tables"]},
                        plan={**self._foreign_plan, **state["plan"]},
                        signature=self.brain.signature(), robot_id=self.robot_id,
                        history=self._tables_history)

    def _start_save(self, reason: str) -> None:
        if self.autosaver is None or self.brain is None:
            return
        if self.autosaver.retry_in_s(self.clock.monotonic()) > 0:
            # A failing disk is left alone until its retry: the changes stay to save.
            self.autosaver.mark_dirty()
            return
        self._saved_changes = self.brain.changes()
        self._saves.append((reason, self.autosaver.save_now(self._snapshot, reason=reason)))

    def _report_saves(self) -> None:
        """Announce finished saves (and failures) on the tick thread, where sockets live."""
        if not self._saves:
            return
        still: list[tuple[str, Future[SaveResult]]] = []
        for reason, future in self._saves:
            if not future.done():
                still.append((reason, future))
                continue
            exc = future.exception()
            if exc is not None:
                # The autosaver has logged it and sent tables_save_failed (with its retry).
                log.debug("the %s save failed: %s", reason, exc)
            else:
                result = future.result()
                self._event("tables_saved", f"generation {result.generation} saved",
                            level="debug", reason=reason, generation=result.generation,
                            bytes=result.file_bytes, duration_s=round(result.duration_s, 4))
        self._saves = still

    def _table_event(self, kind: str, detail: dict[str, Any]) -> None:
        message = str(detail.get("message", kind))  # robotd.persist has logged it already
        data = {k: v for k, v in detail.items() if k != "message"}
        self._event(kind, message, level="error" if kind == "tables_save_failed" else "warning",
                    **data)

    def _check_link(self, stats: dict[str, int]) -> None:
        """The link's counters for ``health``; a board that restarted is an event."""
        before = self._link_stats
        self._link_stats = stats
        restarts = stats.get("board_resets", 0) - (before or {}).get("board_resets", 0)
        if before is not None and restarts > 0:
            self._event("board_restarted", f"the motor board restarted ({restarts}x since the "
                        "last health message), by its uptime", level="warning",
                        board_resets=stats.get("board_resets", 0))

    def _event(self, kind: str, message: str, *, level: str = "info", **data: Any) -> None:
        if self.telemetry is not None:
            self.telemetry.event(kind, message, level=level, **data)

    def _publish(self, now_s: float, detections: list[Any] | None) -> None:
        assert self.hal is not None and self.brain is not None and self.telemetry is not None
        assert self.pipeline is not None
        tel = self.telemetry
        for report in self._fault_reporter.update(now_s, self._faults):
            if report.fault is not None:
                tel.event("fault", report.message, level="warning", device=report.device,
                          changes=report.changes)
                log.warning("fault: %s", report.message)
            else:
                tel.event("recovered", report.message, device=report.device,
                          changes=report.changes)
                log.info("recovered: %s", report.message)
        if self.hal.link_stats is not None and tel.due("health", now_s):
            self._check_link(self.hal.link_stats())
        if tel.due("health", now_s):
            tel.publish("health", self.health(), now_s)
        if tel.due("perception", now_s):
            tel.publish("perception", self.pipeline.sensors.telemetry(detections), now_s)
        if tel.due("asm", now_s) or tel.due("learn", now_s):
            fields = self.brain.telemetry()
            if self.paused or self.held:  # the wheels are stopped: say so, and why
                fields["asm"].update(status="paused" if self.paused else "held",
                                     primitive="stop")
            for topic in ("asm", "learn"):
                if tel.due(topic, now_s):
                    tel.publish(topic, fields[topic], now_s)
        self._systemd()

    def _systemd(self) -> None:
        interval = self.notifier.watchdog_interval_s
        mono = time.monotonic()  # systemd's watchdog is about real time, even in a fast run
        if interval is not None and mono - self._last_watchdog_s >= interval:
            # Only from the loop, so a hung loop lets the watchdog fire and systemd restart us.
            self._last_watchdog_s = mono
            self.notifier.watchdog()
        if mono - self._last_status_s >= STATUS_INTERVAL_S:
            self._last_status_s = mono
            self.notifier.status(self._status_line())

    # --- reporting -----------------------------------------------------------------------------

    def health(self) -> dict[str, Any]:
        """The fields of the ``health`` topic (docs/telemetry.md)."""
        summary = self.stats.stage_ms("total")  # not summary_ms(): 1.8 ms of sorting on i386
        power = self._last_power
        return {
            "tick": self.tick_count,
            "rate_hz": round(self._rate_hz, 3),
            "target_hz": self.config.tick.rate_hz,
            "overruns": self.stats.overruns,
            "tick_errors": self.tick_errors,
            "log_dropped": dropped_records(),
            "tick_ms_p50": round(summary["p50"], 4),
            "tick_ms_p99": round(summary["p99"], 4),
            "cpu_pct": round(self._cpu.percent(), 2),
            "rss_kb": _rss_kb(),
            "faults": dict(self._faults),
            "mode": self.brain.mode if self.brain else "",
            "paused": self.paused,
            "battery_v": None if power is None else round(power.voltage_v, 3),
            "battery_frac": (None if power is None or self.hal is None
                             else round(self.hal.power.charge_fraction(power), 3)),
            "charging": bool(power.charging) if power is not None else False,
            "episode": self.episode,
            "uptime_s": round(self.clock.monotonic() - self._started_mono, 1),
            **({"link": self._link_stats} if self._link_stats is not None else {}),
            **self._tables_health(),
        }

    def _tables_health(self) -> dict[str, Any]:
        """Where the tables stand: for a late joiner, who missed the events at the start."""
        if self.store is None or self.autosaver is None:
            return {}
        return {"tables": {"generation": self.store.generation, "source": self._tables_source,
                           "save_failures": self.autosaver.failures}}

    def status(self) -> dict[str, Any]:
        """The reply to the control command ``status``."""
        asm = self.brain.telemetry()["asm"] if self.brain is not None else {}
        # What every health message carries besides health() (the publisher adds its own
        # counters), and the control socket's: one reply tells whether messages are lost.
        counters: dict[str, Any] = {}
        if self.telemetry is not None:
            counters["telemetry"] = self.telemetry.stats
        if self.control is not None:
            counters["control"] = self.control.stats
        return {**self.health(), **counters, "robot": self.robot_id,
                "hal": self.config.hal.url, "version": _version(), "task": asm.get("task"),
                "action_pattern": asm.get("action_pattern")}

    def _status_line(self) -> str:
        task = None
        if self.brain is not None and self.brain.task is not None:
            task = self.brain.task.name
        paused = ", paused" if self.paused else ""
        return (f"task {task or '-'}, {self._rate_hz:.1f} Hz, "
                f"{self.stats.overruns} overruns{paused}")

    # --- the loop ------------------------------------------------------------------------------

    def run(self) -> int:
        """Tick at the configured rate until stopped (or ``max_ticks``); returns the exit code."""
        period_s = self.config.tick.period_s
        next_s = self.clock.monotonic()
        stamps: collections.deque[float] = collections.deque(maxlen=RATE_WINDOW_TICKS)
        while not self._stop_requested:
            if self.max_ticks is not None and self.tick_count >= self.max_ticks:
                break
            if self._reload_requested:
                self._reload_requested = False
                self._reload()
                period_s = self.config.tick.period_s
            if not self._guarded_tick():
                return 1
            now_s = self.clock.monotonic()
            stamps.append(now_s)
            if len(stamps) >= 2 and stamps[-1] > stamps[0]:
                self._rate_hz = (len(stamps) - 1) / (stamps[-1] - stamps[0])
            next_s += period_s
            if now_s > next_s:
                self.stats.overruns += 1
                next_s = now_s  # do not try to catch up with a burst of ticks
            self.clock.sleep_until(next_s)
        return 0

    def _guarded_tick(self) -> bool:
        """One tick; one that raises is logged, counted and ridden out with the wheels stopped.

        False once :data:`MAX_FAILED_TICKS` have failed in a row: a failure that does not clear
        is the service manager's to handle (exit 1, restart).  While ticks fail, the watchdog
        is not pinged (the tick pings it last).
        """
        try:
            self.tick()
        except Exception as exc:
            self.tick_errors += 1
            self._failed_in_row += 1
            where = _raised_at(exc)
            kind = f"{type(exc).__name__} at {where}"
            if (kind not in self._tick_error_kinds
                    and len(self._tick_error_kinds) < MAX_TICK_ERROR_KINDS):
                self._tick_error_kinds.add(kind)
                log.exception("a tick failed (%s); the wheels are stopped and the loop goes on",
                              kind)
                self._event("tick_error", f"a tick failed: {type(exc).__name__}: {exc}",
                            level="error", where=where)
            self._stop_wheels()
            if self._failed_in_row >= MAX_FAILED_TICKS:
                log.critical("%d ticks in a row failed (the last: %s): stopping",
                             self._failed_in_row, kind)
                return False
            return True
        self._failed_in_row = 0
        return True

    def _stop_wheels(self) -> None:
        if self.hal is None:
            return
        try:
            self.hal.drive.stop()
        except Exception as exc:  # the drive itself may be what fails
            log.debug("stopping the wheels after a failed tick: %s", exc)

    def _reload(self) -> None:
        if self.config_path is None:
            log.info("SIGHUP: no config file to reload")
            return
        from robotd.reload import plan_reload

        try:
            # The command line's overrides win over the file now as they did at the start.
            new = with_overrides(load_config(self.config_path), **self.overrides)
            running, kept = plan_reload(self.config, new)
        except ConfigError as exc:
            log.error("SIGHUP: keeping the old config: %s", exc)
            self._event("config", f"reload refused: {exc}", level="error")
            return
        old, self.config = self.config, running
        if self.pipeline is not None:
            self.pipeline.reconfigure(running)
        if self.telemetry is not None and running.telemetry.rates_hz != old.telemetry.rates_hz:
            self.telemetry.set_rates(running.telemetry.rates_hz)
        if self.control is not None:
            self.control.config = running.control
            self.control.reload_authorized_keys()
        logging.getLogger().setLevel(running.log.level.upper())
        if kept:
            needs = ", ".join(kept)
            log.warning("SIGHUP: reloaded %s, but %s need a restart: kept the running values",
                        self.config_path, needs)
            self._event("config", f"reloaded {self.config_path}; need a restart, kept as they "
                        f"were: {needs}", level="warning")
        else:
            self._event("config", f"reloaded {self.config_path}")
            log.info("SIGHUP: reloaded %s", self.config_path)


class _CpuMeter:
    """Process CPU time as a percentage of one core, over the interval since the last read."""

    def __init__(self) -> None:
        self._wall = time.monotonic()
        self._cpu = time.process_time()
        self._last = 0.0

    def percent(self) -> float:
        wall, cpu = time.monotonic(), time.process_time()
        if wall - self._wall >= 0.5:  # too short an interval says nothing
            self._last = 100.0 * (cpu - self._cpu) / (wall - self._wall)
            self._wall, self._cpu = wall, cpu
        return self._last


def _rss_kb() -> int:
    try:
        with open("/proc/self/statm", "rb") as statm:
            resident_pages = int(statm.read().split()[1])
    except (OSError, ValueError, IndexError):
        return 0
    return resident_pages * (os.sysconf("SC_PAGE_SIZE") // 1024)


def _version() -> str:
    from robotd._version import __version__

    return __version__


#: ``robotd run``'s options that set a config key: (argument, section, key, option)
_RUN_OPTIONS = (("hal", "hal", "url", "--hal"), ("camera", "hal", "camera_url", "--camera"),
                ("state_dir", "persist", "state_dir", "--state-dir"),
                ("seed", "run", "seed", "--seed"), ("mode", "run", "mode", "--mode"),
                ("telemetry", "telemetry", "endpoint", "--telemetry"),
                ("control", "control", "endpoint", "--control"),
                ("robot_id", "robot", "id", "--robot-id"), ("log_level", "log", "level",
                                                            "--log-level"))


def config_for_run(args: argparse.Namespace) -> Config:
    """The config file plus the command line's overrides (a refused one names its option)."""
    config = load_config(args.config)
    overrides = command_line_overrides(args)
    try:
        return with_overrides(config, **overrides)
    except ConfigError as exc:
        text = str(exc)
        for attr, section, key, option in _RUN_OPTIONS:
            if getattr(args, attr) is not None and text.startswith(f"[{section}] {key} "):
                raise ConfigError(f"{text} (given as {option})") from None
        raise


def command_line_overrides(args: argparse.Namespace) -> dict[str, dict[str, Any]]:
    """The config keys ``robotd run``'s options set, by section.

    An option given empty (``--state-dir ""``: an unset shell variable) is passed on as it
    is, so that the config's check refuses it, rather than leaving the default in its place.
    """
    overrides: dict[str, dict[str, Any]] = {}
    if args.hal is not None:  # another robot: its own camera too, unless --camera names one
        overrides["hal"] = {"camera_url": ""}
    for attr, section, key, _option in _RUN_OPTIONS:
        value = getattr(args, attr)
        if value is not None:
            overrides.setdefault(section, {})[key] = value
    return overrides


def _raised_at(exc: BaseException) -> str:
    """``file:line`` of where ``exc`` was raised (the innermost frame of its traceback)."""
    tb = exc.__traceback__
    if tb is None:
        return "?"
    while tb.tb_next is not None:
        tb = tb.tb_next
    return f"{Path(tb.tb_frame.f_code.co_filename).name}:{tb.tb_lineno}"


def cmd_run(args: argparse.Namespace) -> int:
    """``robotd run``: the daemon."""
    from robotd.crash import enable_crash_tracebacks
    from robotd.logs import setup_logging

    if args.ticks is not None and args.ticks < 0:
        raise ConfigError(f"--ticks must not be negative, got {args.ticks}")
    enable_crash_tracebacks()
    config = config_for_run(args)
    setup_logging(config.log.level)
    clock: Clock = SimClock() if args.fast else RealClock()
    # The file SIGHUP re-reads: the one given, else the default one if that is what was read.
    config_path = args.config or (str(DEFAULT_CONFIG_PATH) if DEFAULT_CONFIG_PATH.exists()
                                  else None)
    daemon = Daemon(config, clock=clock, max_ticks=args.ticks, config_path=config_path,
                    overrides=command_line_overrides(args),
                    collector_on_at_ready=getattr(args, "collector_on_at_ready", False))
    daemon.install_signal_handlers()
    try:
        daemon.setup()
        code = daemon.run()
    finally:
        daemon.close()
    # Stopped as asked, but what it learned since its last good save is not on disk: not 0,
    # so that systemd (and whoever stopped it) can tell.
    return 1 if daemon.tables_lost and code == 0 else code
