"""The tick loop: HAL -> vision -> logical sensors -> ASM -> HAL, telemetry, saving, systemd.

One :class:`Daemon` per process.  Its lifecycle follows the devices' (py_trees' Behaviour):
``__init__`` only stores the configuration; :meth:`Daemon.setup` opens the devices, sockets and
tables; :meth:`Daemon.tick` is one quick, non-blocking pass of the loop; :meth:`Daemon.run`
ticks at the configured rate on the injected clock (real time, or simulated time for
``--fast``) until asked to stop; :meth:`Daemon.close` stops the wheels, saves and releases
everything (idempotent).

Signals only set flags, read once per tick: SIGTERM/SIGINT stop, SIGHUP reloads the config.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import time
from collections.abc import Callable
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING, Any

from robotd.clock import Clock, RealClock, SimClock
from robotd.config import Config, load_config, with_overrides
from robotd.errors import ConfigError, RobotdError
from robotd.hal.bundle import Hal, Outcome
from robotd.hal.registry import create_hal, hal_settings
from robotd.pipeline import Pipeline
from robotd.sdnotify import Notifier
from robotd.tickstats import TickStats

if TYPE_CHECKING:
    from robotd.asm.types import Brain

log = logging.getLogger(__name__)


class Daemon:
    """The robot's runtime: one tick loop wiring every part together."""

    def __init__(self, config: Config, *, clock: Clock | None = None,
                 max_ticks: int | None = None, notifier: Notifier | None = None,
                 config_path: str | None = None) -> None:
        self.config = config
        self.clock: Clock = clock or RealClock()
        self.max_ticks = max_ticks
        self.notifier = notifier or Notifier()
        self.config_path = config_path
        self.robot_id = config.robot.robot_id
        self.stats = TickStats()
        self.tick_count = 0
        self.paused = False
        self.episode = 0
        self._episode_start_s = 0.0
        self._stop_requested = False
        self._reload_requested = False
        self._closed = False
        self._is_setup = False
        self._last_frame_seq = -1
        self._last_watchdog_s = float("-inf")
        self._last_status_s = float("-inf")
        self._faults: dict[str, str] = {}
        self.hal: Hal | None = None
        self.brain: Brain | None = None

    # --- lifecycle ----------------------------------------------------------------------------

    def setup(self) -> None:
        """Open the tables, the devices and the sockets; READY=1 once the HAL is up."""
        cfg = self.config
        state_dir = Path(cfg.persist.state_dir)
        self._setup_store(state_dir)
        self.hal = create_hal(cfg.hal.url, hal_settings(cfg, self.clock),
                              camera_url=cfg.hal.camera_url or None)
        self.hal.open()
        self.brain = self._build_brain()
        self.pipeline = Pipeline(cfg, self.hal, self.brain, self.stats)
        self._load_tables()
        self._setup_telemetry()
        self._write_endpoints(state_dir)
        self._episode_start_s = self.clock.monotonic()
        self._is_setup = True
        self.notifier.ready(self._status_line())
        log.info("robotd %s up: robot %s, hal %s, mode %s", self._version(), self.robot_id,
                 cfg.hal.url, self.brain.mode)

    def _setup_store(self, state_dir: Path) -> None:
        from robotd.persist import Autosaver, TableStore

        self.store = TableStore(state_dir, robot_id=self.robot_id, on_event=self._on_store_event)
        self.store.check_writable()
        self.autosaver = Autosaver(self.store, debounce_s=self.config.persist.debounce_s,
                                   max_interval_s=self.config.persist.max_interval_s)

    def _build_brain(self) -> Brain:
        from robotd.asm.factory import build_brain

        return build_brain(self.config, mode=self.config.run.mode)

    def _load_tables(self) -> None:
        assert self.brain is not None
        snapshot = self.store.load(expected_signature=self.brain.signature())
        if snapshot is not None:
            self.brain.load_state_dict(snapshot.body)
            log.info("loaded tables from %s (saved %s)", snapshot.path, snapshot.saved_iso)
        self._saved_changes = self.brain.changes()

    def _setup_telemetry(self) -> None:
        from robotd.control import ControlServer
        from robotd.telemetry import Telemetry

        self.telemetry = Telemetry(self.config.telemetry, robot_id=self.robot_id,
                                   clock=self.clock)
        self.telemetry.open()
        self.control = ControlServer(self.config.control,
                                     state_dir=Path(self.config.persist.state_dir))
        for name, handler in self._control_handlers().items():
            self.control.register(name, handler)
        self.control.open()

    def _write_endpoints(self, state_dir: Path) -> None:
        # Where this run's sockets really are (an endpoint may ask for an ephemeral port).
        info = {"pid": os.getpid(), "telemetry": self.telemetry.endpoint,
                "control": self.control.endpoint, "robot": self.robot_id}
        tmp = state_dir / f".endpoints.json.{os.getpid()}"
        tmp.write_text(json.dumps(info) + "\n")
        tmp.replace(state_dir / "endpoints.json")

    def close(self) -> None:
        """Stop the wheels, save, say goodbye and release everything.  Idempotent."""
        if self._closed:
            return
        self._closed = True
        self.notifier.stopping()
        if self.hal is not None:
            self.hal.close()  # stops the wheels first
        if self._is_setup:
            try:
                self._save_now(reason="shutdown", wait=True)
            except RobotdError as exc:
                log.error("could not save the tables at shutdown: %s", exc)
            self.autosaver.close()
            self.control.close()
            self.telemetry.close()
        log.info("robotd stopped after %d ticks", self.tick_count)

    # --- requests from signals and the control socket ------------------------------------------

    def request_stop(self) -> None:
        """Stop after the current tick."""
        self._stop_requested = True

    def request_reload(self) -> None:
        """Reload the config file at the next tick."""
        self._reload_requested = True

    def install_signal_handlers(self) -> None:
        """SIGTERM/SIGINT stop, SIGHUP reloads; handlers only set flags."""

        def stop(signum: int, frame: FrameType | None) -> None:
            self.request_stop()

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
            "snapshot": lambda req: {"ok": True, "topics": self.telemetry.snapshot()},
        }

    def _set_paused(self, paused: bool) -> dict[str, Any]:
        self.paused = paused
        if paused and self.hal is not None:
            self.hal.drive.stop()
        self.telemetry.event("paused" if paused else "resumed", "by control request")
        return {"ok": True, "paused": paused}

    def _control_mode(self, request: dict[str, Any]) -> dict[str, Any]:
        mode = request.get("mode")
        if mode not in ("learn", "run"):
            return {"ok": False, "error": "mode must be 'learn' or 'run'"}
        assert self.brain is not None
        self.brain.set_mode(mode)
        self.telemetry.event("mode", f"mode is now {mode}")
        return {"ok": True, "mode": mode}

    def _control_save(self) -> dict[str, Any]:
        try:
            path = self._save_now(reason="control", wait=True)
        except RobotdError as exc:
            return {"ok": False, "error": str(exc)}
        return {"ok": True, "path": str(path)}

    def _control_export(self) -> dict[str, Any]:
        try:
            self._save_now(reason="export", wait=True)
            data = self.store.read_bytes()
        except RobotdError as exc:
            return {"ok": False, "error": str(exc)}
        return {"ok": True, "file": data}

    # --- the tick ------------------------------------------------------------------------------

    def tick(self) -> None:
        """One pass of the loop; never blocks on a device, a socket or the disk."""
        stats = self.stats
        stats.begin_tick()
        now_s = self.clock.monotonic()
        sensed = self.pipeline.sense_and_decide(now_s, paused=self.paused)
        self._episode_bookkeeping(now_s, sensed.outcome)
        self._maybe_autosave(now_s)
        stats.lap("learn")
        self._publish(now_s, sensed.detections)
        self.control.poll()
        stats.lap("telemetry")
        self.pipeline.act(sensed.command)
        stats.end_tick()
        self.tick_count += 1

    def _episode_bookkeeping(self, now_s: float, outcome: Outcome | None) -> None:
        arena = self.hal.arena if self.hal is not None else None
        if arena is None:
            return
        if outcome is None and now_s - self._episode_start_s >= self.config.run.episode_timeout_s:
            outcome = Outcome.TIMEOUT
        if outcome is None:
            return
        assert self.brain is not None and self.hal is not None
        self.brain.end_episode(outcome)
        self.telemetry.event("episode", f"episode {self.episode} ended: {outcome.value}",
                             episode=self.episode, outcome=outcome.value,
                             duration_s=now_s - self._episode_start_s)
        self.episode += 1
        self.hal.drive.stop()
        arena.reset()
        self.pipeline.reset_episode()
        self._episode_start_s = self.clock.monotonic()
        if self.brain.changes() != self._saved_changes:
            self._save_now(reason="episode", wait=False)

    def _maybe_autosave(self, now_s: float) -> None:
        assert self.brain is not None
        changes = self.brain.changes()
        if changes != self._saved_changes:
            self.autosaver.mark_dirty(now_s)
            self._saved_changes = changes
        self.autosaver.maybe_save(now_s, self._snapshot)

    def _snapshot(self) -> tuple[dict[str, Any], dict[str, Any]]:
        assert self.brain is not None
        return self.brain.state_dict(), self.brain.signature()

    def _save_now(self, *, reason: str, wait: bool) -> Path:
        assert self.brain is not None
        self._saved_changes = self.brain.changes()
        return self.autosaver.save_now(self._snapshot, wait=wait, reason=reason)

    def _on_store_event(self, kind: str, detail: str) -> None:
        log.warning("tables: %s: %s", kind, detail)
        if self._is_setup:
            self.telemetry.event(kind, detail, level="warning")
        else:
            self._pending_events.append((kind, detail))

    _pending_events: list[tuple[str, str]] = []

    def _publish(self, now_s: float, detections: list[Any] | None) -> None:
        assert self.hal is not None and self.brain is not None
        tel = self.telemetry
        faults = self.hal.faults()
        if faults != self._faults:
            for name, detail in faults.items():
                if self._faults.get(name) != detail:
                    tel.event("fault", f"{name}: {detail}", level="warning", device=name)
            for name in set(self._faults) - set(faults):
                tel.event("recovered", f"{name} is healthy again", device=name)
            self._faults = faults
        if tel.due("health", now_s):
            tel.publish("health", self.health())
        if tel.due("perception", now_s):
            tel.publish("perception", self.pipeline.sensors.telemetry(detections))
        fields = self.brain.telemetry()
        for topic in ("asm", "learn"):
            if topic in fields and tel.due(topic, now_s):
                tel.publish(topic, fields[topic])
        self._systemd(now_s)

    def _systemd(self, now_s: float) -> None:
        interval = self.notifier.watchdog_interval_s
        mono = time.monotonic()  # the watchdog is about real time even in a fast run
        if interval is not None and mono - self._last_watchdog_s >= interval:
            self._last_watchdog_s = mono
            self.notifier.watchdog()
        if mono - self._last_status_s >= 2.0:
            self._last_status_s = mono
            self.notifier.status(self._status_line())

    # --- reporting -----------------------------------------------------------------------------

    def tick_rate_hz(self) -> float:
        """The recent tick rate (1 / median period), from the loop's own timing."""
        return self._rate_hz

    _rate_hz = 0.0

    def health(self) -> dict[str, Any]:
        """The fields of the ``health`` topic."""
        summary = self.stats.summary_ms()["total"]
        return {
            "tick": self.tick_count,
            "rate_hz": round(self._rate_hz, 3),
            "target_hz": self.config.tick.rate_hz,
            "overruns": self.stats.overruns,
            "tick_ms_p50": round(summary["p50"], 4),
            "tick_ms_p99": round(summary["p99"], 4),
            "faults": dict(self._faults),
            "mode": self.brain.mode if self.brain else "",
            "paused": self.paused,
            "episode": self.episode,
            "rss_kb": _rss_kb(),
        }

    def status(self) -> dict[str, Any]:
        """The reply to the control command ``status``."""
        return {**self.health(), "robot": self.robot_id, "hal": self.config.hal.url,
                "version": self._version()}

    def _status_line(self) -> str:
        task = ""
        if self.brain is not None:
            task = str(self.brain.telemetry().get("asm", {}).get("task", ""))
        return f"task {task or '-'}, {self._rate_hz:.1f} Hz, {self.stats.overruns} overruns"

    @staticmethod
    def _version() -> str:
        from robotd._version import __version__

        return __version__

    # --- the loop ------------------------------------------------------------------------------

    def run(self) -> int:
        """Tick at the configured rate until stopped (or ``max_ticks``); returns the exit code."""
        period_s = self.config.tick.period_s
        next_s = self.clock.monotonic()
        last_tick_s = next_s
        while not self._stop_requested:
            if self.max_ticks is not None and self.tick_count >= self.max_ticks:
                break
            if self._reload_requested:
                self._reload_requested = False
                self._reload()
            self.tick()
            now_s = self.clock.monotonic()
            period_seen = now_s - last_tick_s
            last_tick_s = now_s
            if period_seen > 0:
                # An exponential average is enough for a health figure and costs nothing.
                rate = 1.0 / period_seen
                self._rate_hz = rate if self._rate_hz == 0 else 0.9 * self._rate_hz + 0.1 * rate
            next_s += period_s
            if now_s > next_s:
                self.stats.overruns += 1
                next_s = now_s  # do not try to catch up with a burst of ticks
            self.clock.sleep_until(next_s)
        return 0

    def _reload(self) -> None:
        if self.config_path is None:
            log.info("SIGHUP: no config file to reload")
            return
        try:
            new = load_config(self.config_path)
        except ConfigError as exc:
            log.error("SIGHUP: keeping the old config: %s", exc)
            self.telemetry.event("config", f"reload refused: {exc}", level="error")
            return
        # What can change at run time: rates, tick, colours, log level; the rest needs a restart.
        self.config = with_overrides(new, persist={"state_dir": self.config.persist.state_dir},
                                     hal={"url": self.config.hal.url,
                                          "camera_url": self.config.hal.camera_url})
        logging.getLogger().setLevel(self.config.log.level.upper())
        self.telemetry.event("config", f"reloaded {self.config_path}")
        log.info("SIGHUP: reloaded %s", self.config_path)


def _rss_kb() -> int:
    try:
        with open("/proc/self/statm", "rb") as statm:
            resident_pages = int(statm.read().split()[1])
    except (OSError, ValueError, IndexError):
        return 0
    return resident_pages * (os.sysconf("SC_PAGE_SIZE") // 1024)


def config_for_run(args: argparse.Namespace) -> Config:
    """The config file plus the command line's overrides."""
    config = load_config(args.config)
    overrides: dict[str, dict[str, Any]] = {}
    if args.hal:
        overrides.setdefault("hal", {})["url"] = args.hal
    if args.camera:
        overrides.setdefault("hal", {})["camera_url"] = args.camera
    if args.state_dir:
        overrides.setdefault("persist", {})["state_dir"] = args.state_dir
    if args.seed is not None:
        overrides.setdefault("run", {})["seed"] = args.seed
    if args.mode:
        overrides.setdefault("run", {})["mode"] = args.mode
    if args.telemetry:
        overrides.setdefault("telemetry", {})["endpoint"] = args.telemetry
    if args.control:
        overrides.setdefault("control", {})["endpoint"] = args.control
    if args.robot_id:
        overrides.setdefault("robot", {})["id"] = args.robot_id
    if args.log_level:
        overrides.setdefault("log", {})["level"] = args.log_level
    return with_overrides(config, **overrides)


def cmd_run(args: argparse.Namespace) -> int:
    """``robotd run``: the daemon."""
    from robotd.logs import setup_logging

    if args.ticks is not None and args.ticks < 0:
        raise ConfigError(f"--ticks must not be negative, got {args.ticks}")
    config = config_for_run(args)
    setup_logging(config.log.level)
    clock: Clock = SimClock() if args.fast else RealClock()
    daemon = Daemon(config, clock=clock, max_ticks=args.ticks, config_path=args.config)
    daemon.install_signal_handlers()
    try:
        daemon.setup()
        return daemon.run()
    finally:
        daemon.close()
