"""The telemetry schema: what every topic's msgpack map holds, as typed dictionaries.

One source of truth for three readers: the daemon builds its payloads against these
TypedDicts (mypy checks the keys), ``docs/telemetry.md`` documents the same names, and
:func:`check_message` validates a decoded message against them at run time (the tests, and
anyone writing a consumer, use it).  Consumers must ignore keys they do not know: a minor
addition keeps ``v``; a change of meaning or type bumps :data:`SCHEMA_VERSION`.
"""

# No ``from __future__ import annotations`` here: Python 3.11 TypedDicts only see
# ``NotRequired`` in annotations that are evaluated.
import types
import typing
from collections.abc import Mapping
from typing import Any, Literal, NotRequired, TypedDict, get_args, get_origin, get_type_hints

SCHEMA_VERSION = 1

Topic = Literal["health", "perception", "asm", "learn", "event"]
TOPICS: tuple[Topic, ...] = ("health", "perception", "asm", "learn", "event")
LEVELS = ("debug", "info", "warning", "error")


class Header(TypedDict):
    """Keys every message carries."""

    v: int  # schema version
    seq: int  # per topic, +1 each message; a gap means messages were lost
    t: float  # wall clock, s since the epoch
    mono: float  # the daemon's monotonic clock, s (simulated time in --fast runs)
    robot: str  # robot id


class TelemetryStats(TypedDict):
    """The publisher's own counters, added to every ``health`` message."""

    sent: int  # messages handed to ZeroMQ
    dropped: int  # messages ZeroMQ refused (queue full) and were dropped
    events_dropped: int  # events dropped because the bounded event queue overflowed
    encode_errors: int  # payloads that could not be encoded (a bug; each is logged)


class TablesHealth(TypedDict):
    """``health.tables``: the learned tables on disk."""

    generation: int  # the newest generation on disk (0: none saved yet)
    source: str  # what they came from at the start: "file", "backup" (the current file was
    # damaged or missing), "fresh" (no usable file)
    save_failures: int  # saves failed in a row since the last good one (0: all is well)


class HealthFields(TypedDict):
    """``health``: is the loop keeping time, and are the devices well."""

    tick: int  # ticks since start
    rate_hz: float  # measured tick rate
    target_hz: float  # the configured tick rate
    overruns: int  # ticks (since start) that took longer than one period
    tick_errors: int  # ticks (since start) that raised: logged, ridden out, wheels stopped
    log_dropped: int  # log records dropped because the log writer fell behind (0 normally)
    tick_ms_p50: float  # tick duration, median over the recent window
    tick_ms_p99: float
    cpu_pct: float  # process CPU over the last interval, percent of one core
    rss_kb: int  # resident memory
    faults: dict[str, str]  # device name -> what is wrong; empty when healthy
    mode: str  # learn or run
    paused: bool
    battery_v: float | None  # None: no reading yet
    telemetry: TelemetryStats  # filled in by the publisher
    episode: NotRequired[int]
    uptime_s: NotRequired[float]
    battery_frac: NotRequired[float | None]  # 0 empty .. 1 full
    charging: NotRequired[bool]
    # the robot backend's link counters, since the daemon started (serial://: frames_rx,
    # frames_tx, bad_frames, crc_errors, retries, nacks, connects, failures, board_resets)
    link: NotRequired[dict[str, int]]
    tables: NotRequired[TablesHealth]


class Detection(TypedDict):
    """One coloured object found in the current camera frame."""

    label: str  # box, goal, charger
    bearing_deg: float  # robot frame, positive to the left
    distance_m: float
    area_px: int
    confidence: float  # 0 .. 1
    centroid_px: NotRequired[list[float]]  # [x, y]
    bbox_px: NotRequired[list[int]]  # [x, y, width, height]


class ObjectBelief(TypedDict):
    """What a logical sensor (grid Bayesian filter) believes about one object."""

    bearing_state: str  # the discrete bearing state's name, or "unknown"
    distance_band: str  # the distance band's name, or "unknown"
    bearing_deg: float | None  # most probable bearing, robot frame; None when not known
    distance_m: float | None
    certainty: float  # belief mass near the most probable bearing, 0 .. 1
    visible: bool  # detected in the last frame


class PerceptionFields(TypedDict):
    """``perception``: detections, the logical sensors' beliefs and the discrete states."""

    detections: list[Detection]
    objects: dict[str, ObjectBelief]  # label -> belief
    paper: dict[str, int | None]  # the paper's state variables (gamma, delta) -> state index
    # label -> the bearing marginal, one byte per sector from -180 deg, scaled so the peak
    # is 255: small on the wire (and cheap to encode), enough to plot
    beliefs: dict[str, bytes]
    belief_sector_deg: float  # the width of one sector of ``beliefs``
    tick: NotRequired[int]
    frame_seq: NotRequired[int | None]  # the camera frame the detections came from
    pan_deg: NotRequired[float]
    tilt_deg: NotRequired[float]


class FiredDbm(TypedDict):
    """The DBM that fired the running action pattern."""

    pf: str  # the perception filter (releasing stimulus) it fires in
    action_pattern: str
    value: float  # Eq. 2


class AsmFields(TypedDict):
    """``asm``: the two-layered action selection of the current tick."""

    sbm: dict[str, float]  # SBM name -> value (Eq. 1)
    task: str | None  # the selected SBM
    dbm: FiredDbm | None  # None: no DBM fired (nothing learned yet, or exploring)
    action_pattern: str | None  # the running action pattern
    primitive: str | None  # the primitive motor action of this tick
    exploring: NotRequired[bool]  # a pattern runs that no DBM chose
    status: NotRequired[str]  # idle, running, reached, gave_up; paused (a control pause),
    # held (the drive is faulted: docs/hal.md)
    pf: NotRequired[dict[str, float]]  # active perception filters -> value
    tick: NotRequired[int]


class LearnFields(TypedDict):
    """``learn``: progress of online learning (SPQL)."""

    mode: str  # learn or run
    learner: str  # spql, q, dyna, hand
    episodes: int  # episodes ended so far
    steps: dict[str, int]  # action pattern -> primitive steps taken
    rewards: dict[str, float]  # action pattern -> reward collected (self-generated)
    table_states: dict[str, int]  # action pattern -> states in its table
    ltm_edges: dict[str, int]  # action pattern -> edges of its long-term memory graph
    dbms: int  # DBMs in the plan
    outcomes: NotRequired[dict[str, int]]  # simulator: success/escape/timeout -> count
    patterns_fired: NotRequired[int]
    plan_failures: NotRequired[dict[str, int]]


class EventFields(TypedDict):
    """``event``: something happened (a fault, a reconnect, a save, a mode change)."""

    kind: str  # short machine word: fault, recovered, saved, mode, paused, episode, ...
    level: Literal["debug", "info", "warning", "error"]
    message: str  # one line for humans
    dropped: int  # events lost (queue overflow) just before this one
    data: NotRequired[dict[str, Any]]  # optional details (device, episode, ...)


FIELDS: dict[str, type] = {
    "health": HealthFields,
    "perception": PerceptionFields,
    "asm": AsmFields,
    "learn": LearnFields,
    "event": EventFields,
}


def check_message(topic: str, payload: object, *, strict: bool = False) -> list[str]:
    """The problems of a decoded message against the schema (empty: it conforms).

    ``strict`` also reports keys the schema does not know (consumers ignore them; the
    publisher's own tests should not produce them).
    """
    if topic not in FIELDS:
        return [f"unknown topic {topic!r}"]
    if not isinstance(payload, Mapping):
        return [f"{topic}: payload is {type(payload).__name__}, not a map"]
    problems: list[str] = []
    _check_typed_dict(Header, payload, topic, problems, strict=False)
    if payload.get("v") != SCHEMA_VERSION and "v" in payload:
        problems.append(f"{topic}.v = {payload['v']!r}: expected {SCHEMA_VERSION}")
    body = {k: v for k, v in payload.items() if k not in Header.__annotations__}
    _check_typed_dict(FIELDS[topic], body, topic, problems, strict=strict)
    return problems


def _check_typed_dict(cls: type, value: Mapping[Any, Any], path: str, problems: list[str],
                      *, strict: bool = True) -> None:
    hints = get_type_hints(cls)
    required: frozenset[str] = getattr(cls, "__required_keys__", frozenset())
    problems.extend(f"{path}: missing {key!r}" for key in sorted(required - set(value)))
    for key, item in value.items():
        if key in hints:
            _check_value(hints[key], item, f"{path}.{key}", problems)
        elif strict:
            problems.append(f"{path}: unexpected key {key!r}")


def _check_value(hint: Any, value: Any, path: str, problems: list[str]) -> None:
    origin = get_origin(hint)
    if hint is Any:
        return
    if origin in (types.UnionType, typing.Union):
        options = get_args(hint)
        if any(not _problems_of(option, value, path) for option in options):
            return
        problems.append(f"{path} = {_short(value)}: expected {_name(hint)}")
        return
    if hint is type(None):
        ok = value is None
    elif hint is bool:
        ok = isinstance(value, bool)
    elif hint is int:
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif hint is float:  # an integer is a fine float on the wire (msgpack keeps 1.0 as float)
        ok = isinstance(value, int | float) and not isinstance(value, bool)
    elif hint is str:
        ok = isinstance(value, str)
    elif hint is bytes:
        ok = isinstance(value, bytes)
    elif origin is Literal:
        ok = value in get_args(hint)
    elif origin is list:
        if not isinstance(value, list | tuple):
            ok = False
        else:
            (item_hint,) = get_args(hint)
            for i, item in enumerate(value):
                _check_value(item_hint, item, f"{path}[{i}]", problems)
            return
    elif origin is dict:
        if not isinstance(value, Mapping):
            ok = False
        else:
            key_hint, item_hint = get_args(hint)
            for key, item in value.items():
                _check_value(key_hint, key, f"{path} key", problems)
                _check_value(item_hint, item, f"{path}.{key}", problems)
            return
    elif typing.is_typeddict(hint):
        if not isinstance(value, Mapping):
            ok = False
        else:
            _check_typed_dict(hint, value, path, problems)
            return
    else:  # pragma: no cover - a schema type this checker does not know is a bug here
        raise TypeError(f"telemetry schema checker cannot check {hint!r}")
    if not ok:
        problems.append(f"{path} = {_short(value)}: expected {_name(hint)}")


def _problems_of(hint: Any, value: Any, path: str) -> list[str]:
    found: list[str] = []
    _check_value(hint, value, path, found)
    return found


def _name(hint: Any) -> str:
    if isinstance(hint, type) and not typing.is_typeddict(hint):
        return "null" if hint is type(None) else hint.__name__
    return str(hint).replace("typing.", "").replace("robotd.telemetry_schema.", "")


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def example_fields(topic: str) -> dict[str, Any]:
    """Realistic fields of one ``topic`` message (docs, tests and the benchmark use them)."""
    if topic == "health":
        health: HealthFields = {
            "tick": 1234, "rate_hz": 9.98, "target_hz": 10.0, "overruns": 2, "tick_errors": 0,
            "log_dropped": 0,
            "tick_ms_p50": 6.1, "tick_ms_p99": 14.8, "cpu_pct": 31.5, "rss_kb": 145612,
            "faults": {"camera": "no frame for 1.2 s, reconnecting"}, "mode": "learn",
            "paused": False, "battery_v": 7.82, "episode": 17, "uptime_s": 123.4,
            "battery_frac": 0.76, "charging": False,
            "telemetry": {"sent": 1201, "dropped": 0, "events_dropped": 0,
                          "encode_errors": 0}}
        return dict(health)
    if topic == "perception":
        sectors = bytes(min(255, max(0, 255 - 9 * abs(i - 40))) for i in range(72))
        perception: PerceptionFields = {
            "detections": [
                {"label": "box", "bearing_deg": 12.412, "distance_m": 0.8312,
                 "area_px": 412, "confidence": 0.91, "centroid_px": [143.5, 171.25],
                 "bbox_px": [131, 160, 25, 23]},
                {"label": "goal", "bearing_deg": -20.31, "distance_m": 1.4207,
                 "area_px": 880, "confidence": 0.84, "centroid_px": [221.0, 98.5],
                 "bbox_px": [200, 85, 42, 27]}],
            "objects": {
                "box": {"bearing_state": "front_left", "distance_band": "near",
                        "bearing_deg": 12.0, "distance_m": 0.83, "certainty": 0.82,
                        "visible": True},
                "goal": {"bearing_state": "right", "distance_band": "far",
                         "bearing_deg": -20.0, "distance_m": 1.42, "certainty": 0.61,
                         "visible": True},
                "charger": {"bearing_state": "unknown", "distance_band": "unknown",
                            "bearing_deg": None, "distance_m": None, "certainty": 0.12,
                            "visible": False}},
            "paper": {"gamma": 6, "delta": 3},
            "beliefs": {"box": sectors, "goal": sectors[::-1], "charger": bytes(72)},
            "belief_sector_deg": 5.0}
        return dict(perception)
    if topic == "asm":
        asm: AsmFields = {
            "sbm": {"push_box": 0.82, "recharge": 0.21, "wander": 0.05},
            "task": "push_box",
            "dbm": {"pf": "box_ahead", "action_pattern": "approach_box", "value": 0.64},
            "action_pattern": "approach_box", "primitive": "moveFFL", "exploring": False,
            "status": "running", "pf": {"box_ahead": 1.0, "goal_seen": 0.6}}
        return dict(asm)
    if topic == "learn":
        learn: LearnFields = {
            "mode": "learn", "learner": "spql", "episodes": 17,
            "steps": {"approach_box": 5210, "push_to_goal": 3022},
            "rewards": {"approach_box": 31.0, "push_to_goal": 11.0},
            "table_states": {"approach_box": 96, "push_to_goal": 121},
            "ltm_edges": {"approach_box": 410, "push_to_goal": 388}, "dbms": 6,
            "outcomes": {"success": 9, "escape": 5, "timeout": 3}, "patterns_fired": 240}
        return dict(learn)
    if topic == "event":
        event: EventFields = {"kind": "fault", "level": "warning",
                              "message": "camera: no frame for 1.2 s, reconnecting",
                              "dropped": 0, "data": {"device": "camera"}}
        return dict(event)
    raise ValueError(f"unknown telemetry topic {topic!r}")
