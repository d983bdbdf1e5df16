"""How ``robotd watch`` and ``robotd replay`` show telemetry: lines, JSON and a fleet table.

Everything here reads decoded messages defensively: a field may be missing or of the wrong
type (an older or newer daemon, another program on the endpoint), and the view shows ``?``
rather than failing.

JSON output (``--json``) is one object per message: ``{"topic", "recv_t", "msg"}``, or
``{"topic", "recv_t", "error"}`` for a message that does not decode.  msgpack values JSON
lacks are mapped: binary values become ``{"$b64": "<base64>"}``, non-finite floats ``null``,
non-string map keys their ``str()``, anything else (an extension type) ``{"$repr": ...}``.
"""

from __future__ import annotations

import base64
import json
import math
import shutil
import time
from dataclasses import field
from typing import Any

from robotd.records import record

STALE_AFTER_S = 3.0  # a robot silent this long is shown as stale


def to_jsonable(value: Any) -> Any:
    """``value`` with every part JSON can't hold mapped as the module docstring says."""
    if value is None or isinstance(value, bool | int | str):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, bytes | bytearray | memoryview):
        return {"$b64": base64.b64encode(bytes(value)).decode("ascii")}
    if isinstance(value, dict):
        return {k if isinstance(k, str) else str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple) and not hasattr(value, "_fields"):
        return [to_jsonable(v) for v in value]
    return {"$repr": repr(value)}  # e.g. a msgpack ExtType (a named tuple, not a list)


def json_line(topic: str, recv_t: float, message: dict[str, Any] | None,
              error: str | None = None) -> str:
    """One ``--json`` output line (without the newline)."""
    record: dict[str, Any] = {"topic": topic, "recv_t": recv_t}
    if error is not None:
        record["error"] = error
    else:
        record["msg"] = to_jsonable(message)
    return json.dumps(record, separators=(",", ":"), allow_nan=False)


def _get(message: dict[str, Any], key: str, kind: type | tuple[type, ...]) -> Any:
    value = message.get(key)
    if isinstance(value, bool) and kind in (int, float, (int, float)):
        return None
    return value if isinstance(value, kind) else None


def _num(value: Any, spec: str, unit: str = "") -> str:
    return "?" if value is None else f"{value:{spec}}{unit}"


def _faults(message: dict[str, Any]) -> str:
    faults = _get(message, "faults", dict)
    if faults is None:
        return "?"
    # One entry per distinct fault: a serial link's fault is every board device's fault.
    by_detail: dict[str, list[str]] = {}
    for device, detail in faults.items():
        by_detail.setdefault(str(detail), []).append(str(device))
    return "; ".join(f"{'+'.join(sorted(devices))}: {detail}"
                     for detail, devices in by_detail.items()) or "-"


def _battery(message: dict[str, Any]) -> str:
    volts = _get(message, "battery_v", (int, float))
    frac = _get(message, "battery_frac", (int, float))
    if volts is None:
        return "?"
    text = f"{volts:.2f} V"
    if frac is not None:
        text += f" {frac * 100:.0f}%"
    if message.get("charging") is True:
        text += "+"
    return text


def summary(topic: str, message: dict[str, Any]) -> str:
    """A one-line digest of one message, for plain (non-TTY) output and replay."""
    if topic == "health":
        paused = " paused" if message.get("paused") is True else ""
        rss_kb = _get(message, "rss_kb", int)
        return (f"{_num(_get(message, 'rate_hz', (int, float)), '.1f', ' Hz')} "
                f"p50 {_num(_get(message, 'tick_ms_p50', (int, float)), '.1f', ' ms')} "
                f"p99 {_num(_get(message, 'tick_ms_p99', (int, float)), '.1f', ' ms')} "
                f"overruns {_num(_get(message, 'overruns', int), 'd')} "
                f"cpu {_num(_get(message, 'cpu_pct', (int, float)), '.0f', '%')} "
                f"rss {_num(None if rss_kb is None else rss_kb / 1024, '.0f', ' MB')} "
                f"{message.get('mode', '?')}{paused} battery {_battery(message)} "
                f"faults {_faults(message)}")
    if topic == "asm":
        dbm = _get(message, "dbm", dict)
        fired = f"{dbm.get('pf', '?')}->{dbm.get('action_pattern', '?')}" if dbm else "-"
        return (f"task {message.get('task') or '-'} dbm {fired} "
                f"pattern {message.get('action_pattern') or '-'} "
                f"action {message.get('primitive') or '-'}")
    if topic == "perception":
        objects = _get(message, "objects", dict) or {}
        parts = []
        for label, belief in objects.items():
            if not isinstance(belief, dict):
                continue
            bearing = _get(belief, "bearing_deg", (int, float))
            seen = "*" if belief.get("visible") is True else ""
            where = "unknown" if bearing is None else (
                f"{belief.get('bearing_state', '?')} {bearing:+.0f}deg")
            parts.append(f"{label}{seen} {where}")
        detections = _get(message, "detections", list)
        count = "?" if detections is None else str(len(detections))
        return f"{count} detections; " + (", ".join(parts) or "no beliefs")
    if topic == "learn":
        return (f"{message.get('learner', '?')} {message.get('mode', '?')} episodes "
                f"{_num(_get(message, 'episodes', int), 'd')} "
                f"steps {_total(message, 'steps', 'd')} "
                f"reward {_total(message, 'rewards', '+.1f')} "
                f"states {_total(message, 'table_states', 'd')} "
                f"ltm {_total(message, 'ltm_edges', 'd')}")
    if topic == "event":
        dropped = _get(message, "dropped", int)
        lost = f" ({dropped} earlier events lost)" if dropped else ""
        return (f"{str(message.get('level', '?')).upper()} {message.get('kind', '?')}: "
                f"{message.get('message', '')}{lost}")
    return " ".join(f"{k}={v!r}" for k, v in message.items() if k not in ("v", "t", "mono"))


def _total(message: dict[str, Any], key: str, spec: str) -> str:
    """The sum over a per-pattern map (steps, rewards, table sizes), ``?`` if absent."""
    values = _get(message, key, dict)
    if values is None:
        return "?"
    numbers = [v for v in values.values() if isinstance(v, int | float)
               and not isinstance(v, bool)]
    return _num(sum(numbers), spec)


_CONTROL = dict.fromkeys([*range(32), 127], "?")


def _printable(text: str) -> str:
    """``text`` with control characters (a newline, an escape sequence) made harmless."""
    return text.translate(_CONTROL)


def plain_line(topic: str, recv_t: float, message: dict[str, Any]) -> str:
    """``HH:MM:SS.mmm ROBOT TOPIC digest``: one line per message."""
    try:
        stamp = (time.strftime("%H:%M:%S", time.localtime(recv_t))
                 + f".{int(recv_t % 1 * 1000):03d}")
    except (OverflowError, OSError, ValueError):  # a recording's time no clock can show
        stamp = f"t={recv_t!r}"
    return _printable(f"{stamp} {message.get('robot', '?')} {topic} {summary(topic, message)}")


@record
class _RobotState:
    last_rx_s: float = 0.0
    latest: dict[str, dict[str, Any]] = field(default_factory=dict)
    last_seq: dict[str, int] = field(default_factory=dict)
    lost: int = 0
    messages: int = 0


class FleetView:
    """The live table of ``robotd watch`` on a terminal: one row per robot."""

    COLUMNS = ("ROBOT", "AGE", "RATE", "TASK", "PATTERN", "ACTION", "BATTERY", "MODE",
               "LOST", "FAULTS", "LAST EVENT")

    def __init__(self) -> None:
        self.robots: dict[str, _RobotState] = {}
        self.messages = 0
        self.malformed = 0

    def update(self, topic: str, message: dict[str, Any], now_s: float) -> None:
        """Take one decoded message received at monotonic ``now_s``."""
        robot = str(message.get("robot", "?"))
        state = self.robots.setdefault(robot, _RobotState())
        state.last_rx_s = now_s
        state.latest[topic] = message
        state.messages += 1
        self.messages += 1
        seq = _get(message, "seq", int)
        if seq is not None:
            last = state.last_seq.get(topic)
            if last is not None and seq <= last:
                # The daemon restarted (its sequences start again): what the row shows of the
                # old run (its last event, "stopped", say) is not the robot's state any more.
                state.latest = {topic: message}
                state.last_seq = {}
            elif last is not None and seq > last + 1:
                state.lost += seq - last - 1
            state.last_seq[topic] = seq

    def rows(self, now_s: float) -> list[tuple[str, ...]]:
        """The table's rows, robots sorted by id."""
        rows: list[tuple[str, ...]] = []
        for robot, state in sorted(self.robots.items()):
            health = state.latest.get("health", {})
            asm = state.latest.get("asm", {})
            event = state.latest.get("event")
            age_s = now_s - state.last_rx_s
            mode = str(health.get("mode", "?")) + (" paused" if health.get("paused") else "")
            rows.append(tuple(_printable(cell) for cell in (
                robot,
                f"{age_s:.1f}s" + (" STALE" if age_s > STALE_AFTER_S else ""),
                _num(_get(health, "rate_hz", (int, float)), ".1f", " Hz"),
                str(asm.get("task") or "-"),
                str(asm.get("action_pattern") or "-"),
                str(asm.get("primitive") or "-"),
                _battery(health) if health else "?",
                mode,
                str(state.lost),
                _faults(health) if health else "?",
                f"{event.get('kind', '?')}: {event.get('message', '')}" if event else "-",
            )))
        return rows

    def render(self, now_s: float, *, width: int | None = None) -> str:
        """The whole screen as text, each line cut to the terminal's width."""
        width = width or shutil.get_terminal_size((120, 24)).columns
        rows = [self.COLUMNS, *self.rows(now_s)]
        widths = [max(len(row[i]) for row in rows) for i in range(len(self.COLUMNS) - 1)]
        lines = [f"robotd watch: {len(self.robots)} robot(s), {self.messages} messages"
                 + (f", {self.malformed} malformed" if self.malformed else "")]
        for row in rows:
            cells = [cell.ljust(w) for cell, w in zip(row, widths, strict=False)] + [row[-1]]
            lines.append("  ".join(cells)[:width])
        if not self.robots:
            lines.append("(waiting for telemetry...)")
        return "\n".join(lines)
