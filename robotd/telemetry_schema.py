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


class HealthFields(TypedDict):
    """``health``: is the loop keeping time, and are the devices well."""

    tick: int  # ticks since start
    tick_hz: float  # measured tick rate
    tick_target_hz: float
    overruns: int  # ticks (since start) that took longer than one period
    tick_ms_p50: float  # tick duration, median over the last window
    tick_ms_p99: float
    cpu_pct: float  # process CPU, percent of one core
    rss_mb: float  # resident memory
    uptime_s: float
    mode: Literal["learn", "run"]
    paused: bool
    faults: dict[str, str]  # device name -> what is wrong; empty when healthy
    battery_v: float | None
    battery_frac: float | None  # 0 empty .. 1 full
    charging: bool
    telemetry: NotRequired[TelemetryStats]  # filled in by the publisher


class Detection(TypedDict):
    """One coloured object found in the current camera frame."""

    label: str  # box, goal, charger
    bearing_deg: float  # robot frame, positive to the left
    distance_m: float
    area_px: int
    confidence: float  # 0 .. 1


class ObjectBelief(TypedDict):
    """What a logical sensor (grid Bayesian filter) believes about one object."""

    known: bool  # peak mass above the filter's known threshold
    state: int | None  # the discrete state (bearing bin, paper Fig. 7), None when not known
    bearing_deg: float | None  # most probable bearing, robot frame
    peak: float  # probability mass of the most probable state
    in_view: bool  # whether the object is detected in the current frame


class PerceptionFields(TypedDict):
    """``perception``: detections, the logical sensors' beliefs and the discrete states."""

    tick: int
    frame_seq: int | None  # the camera frame these detections came from
    pan_deg: float
    tilt_deg: float
    detections: list[Detection]
    objects: dict[str, ObjectBelief]  # label -> belief
    states: dict[str, int | None]  # internal state name (gamma, delta, ...) -> discrete value
    beliefs: NotRequired[dict[str, list[float]]]  # label -> probability of each discrete state


class AsmFields(TypedDict):
    """``asm``: the two-layered action selection of the current tick."""

    tick: int
    sbm: dict[str, float]  # SBM name -> value (Eq. 1)
    task: str | None  # the selected SBM
    dbm: dict[str, float]  # DBMs under the task -> value (Eq. 2)
    dbm_active: str | None  # the highest DBM
    pattern: str | None  # the action pattern it fires
    action: str | None  # the primitive motor action sent this tick
    wheels_mm_s: list[float]  # [left, right] as commanded


class LearnFields(TypedDict):
    """``learn``: progress of online learning (SPQL)."""

    learner: str  # spql, q, dyna, hand
    episode: int
    steps: int  # steps in the current episode
    total_steps: int
    reward: float  # the last step's self-generated reward
    episode_reward: float
    total_reward: float
    epsilon: float  # current exploration rate
    tables: dict[str, int]  # table name -> entries (q, ltm_edges, dbm, ...)
    last_outcome: NotRequired[str | None]  # simulator only: success, escape, timeout


class EventFields(TypedDict):
    """``event``: something happened (a fault, a reconnect, a save, a mode change)."""

    kind: str  # short machine word: fault, recovered, saved, mode, paused, episode, ...
    level: Literal["debug", "info", "warning", "error"]
    message: str  # one line for humans
    dropped: int  # events lost (queue overflow) just before this one
    data: NotRequired[dict[str, Any]]  # optional details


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
            "tick": 1234, "tick_hz": 9.98, "tick_target_hz": 10.0, "overruns": 2,
            "tick_ms_p50": 6.1, "tick_ms_p99": 14.8, "cpu_pct": 31.5, "rss_mb": 142.3,
            "uptime_s": 123.4, "mode": "learn", "paused": False,
            "faults": {"camera": "no frame for 1.2 s, reconnecting"},
            "battery_v": 7.82, "battery_frac": 0.76, "charging": False}
        return dict(health)
    if topic == "perception":
        bins = [0.01, 0.02, 0.03, 0.05, 0.09, 0.52, 0.12, 0.06, 0.04, 0.03, 0.03]
        perception: PerceptionFields = {
            "tick": 1234, "frame_seq": 1851, "pan_deg": 15.0, "tilt_deg": -20.0,
            "detections": [
                {"label": "box", "bearing_deg": 12.4, "distance_m": 0.83, "area_px": 412,
                 "confidence": 0.91},
                {"label": "goal", "bearing_deg": -20.3, "distance_m": 1.42, "area_px": 880,
                 "confidence": 0.84}],
            "objects": {
                "box": {"known": True, "state": 5, "bearing_deg": 12.0, "peak": 0.52,
                        "in_view": True},
                "goal": {"known": True, "state": 3, "bearing_deg": -20.0, "peak": 0.61,
                         "in_view": True},
                "charger": {"known": False, "state": None, "bearing_deg": None,
                            "peak": 0.12, "in_view": False}},
            "states": {"gamma": 5, "delta": 3, "charger": None},
            "beliefs": {"box": bins, "goal": bins[::-1], "charger": [1 / 11] * 11}}
        return dict(perception)
    if topic == "asm":
        asm: AsmFields = {
            "tick": 1234, "sbm": {"push_box": 0.82, "recharge": 0.21, "wander": 0.05},
            "task": "push_box", "dbm": {"find_box": 0.10, "approach_box": 0.64,
                                        "push_to_goal": 0.33},
            "dbm_active": "approach_box", "pattern": "approach_box", "action": "moveFFL",
            "wheels_mm_s": [150.0, 200.0]}
        return dict(asm)
    if topic == "learn":
        learn: LearnFields = {
            "learner": "spql", "episode": 17, "steps": 85, "total_steps": 10432,
            "reward": 0.0, "episode_reward": 1.5, "total_reward": 42.0, "epsilon": 0.1,
            "tables": {"q": 1386, "ltm_edges": 2210, "dbm": 6}, "last_outcome": "success"}
        return dict(learn)
    if topic == "event":
        event: EventFields = {"kind": "fault", "level": "warning",
                              "message": "camera: no frame for 1.2 s, reconnecting",
                              "dropped": 0, "data": {"device": "camera"}}
        return dict(event)
    raise ValueError(f"unknown telemetry topic {topic!r}")
