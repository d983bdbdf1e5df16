"""Telemetry: a ZeroMQ PUB socket that never stalls the tick, and the last value of every topic.

Every message is two frames: the topic (``health``, ``perception``, ``asm``, ``learn``,
``event``) and a msgpack map holding the :class:`~robotd.telemetry_schema.Header` keys and
the topic's fields (``docs/telemetry.md``, :mod:`robotd.telemetry_schema`).

Why it never slows the loop:

* each topic has a token-bucket rate limit (``TelemetryConfig.rates_hz``); a message that is
  not due is not even encoded, and :meth:`TelemetryPublisher.due` lets the daemon skip
  building it;
* sends are ``NOBLOCK``; ZeroMQ keeps at most ``send_hwm`` messages per subscriber and drops
  the rest, so a subscriber that stopped reading costs nothing but those queued messages;
  a send ZeroMQ refuses is counted (``telemetry.dropped`` in ``health``), never retried;
* events are not rate-dropped: they wait in a bounded queue and go out at the event rate,
  a few per tick; an overflow drops the oldest and the next event says how many were lost;
* ``LINGER`` is 0, so closing never waits for a subscriber that went away.

The topics are staggered (``asm`` and ``learn`` start half an interval after their first
``publish``) so that at the default rates no tick encodes more than two messages.
"""

from __future__ import annotations

import collections
import dataclasses
import enum
import logging
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import msgpack
import zmq

from robotd.errors import RobotdError
from robotd.telemetry_pack import make_packer
from robotd.telemetry_schema import LEVELS, SCHEMA_VERSION, TOPICS, TelemetryStats
from robotd.zmq_util import HANDSHAKE_IVL_MS, IpcFile, bind_socket

if TYPE_CHECKING:  # annotations only: ``robotd watch`` imports this module, and fast
    from robotd.clock import Clock
    from robotd.config import TelemetryConfig

log = logging.getLogger(__name__)

HEADER_KEYS = frozenset(("v", "seq", "t", "mono", "robot"))
EVENT_QUEUE_MAX = 128  # events waiting for the rate limit; beyond this the oldest are dropped
EVENT_BURST_MAX = 10  # events sent in one call at most, so a storm stays bounded per tick
MAX_EVENT_MESSAGE_CHARS = 500
# A message is due once its bucket holds 1 - SLACK tokens: a tick that comes a little early
# (jitter up to a quarter of the interval) still sends, and the long-run rate never exceeds
# the limit because the bucket goes negative by at most SLACK.
SLACK = 0.25
_INITIAL_TOKENS = {"health": 1.0, "perception": 1.0, "asm": 0.5, "learn": 0.5, "event": 1.0}


class TelemetryError(RobotdError):
    """Telemetry could not be set up, or a received message is not telemetry."""


class _Bucket:
    """A token bucket: ``rate_hz`` tokens per second, at most ``capacity``.

    ``lag`` is how far a topic is staggered behind the others (in tokens): after the bucket
    overflowed (a stall: the daemon stopped, every bucket filled) its next message takes
    ``lag`` more, so it goes back to its place instead of sending in step with the others for
    good.
    """

    __slots__ = ("capacity", "lag", "last_s", "overflowed", "rate_hz", "tokens")

    def __init__(self, rate_hz: float, capacity: float, tokens: float, lag: float = 0.0) -> None:
        self.rate_hz = rate_hz
        self.capacity = capacity
        self.lag = lag
        self.tokens = tokens
        self.overflowed = False
        self.last_s: float | None = None  # the clock starts at the first question

    def take(self) -> None:
        """One message went."""
        self.tokens -= 1.0 + (self.lag if self.overflowed else 0.0)
        self.overflowed = False

    def ready(self, now_s: float) -> bool:
        """Whether a message may go now (refills, does not take)."""
        if self.rate_hz <= 0:
            return False
        if self.last_s is None:
            self.last_s = now_s
        elapsed_s = now_s - self.last_s
        if elapsed_s > 0:
            tokens = self.tokens + elapsed_s * self.rate_hz
            if tokens > self.capacity:
                # A stall lost tokens (half a message or more), not rounding or a late tick:
                # 0.1 s steps in floating point overshoot 1.0 by 1e-16 all the time.
                if tokens - self.capacity >= 0.5:
                    self.overflowed = True
                tokens = self.capacity
            self.tokens = tokens
            self.last_s = now_s
        return self.tokens >= 1.0 - SLACK


def _plain(obj: object) -> object:
    """Turn what msgpack cannot pack into plain data: numpy scalars and arrays, enums."""
    tolist = getattr(obj, "tolist", None)
    if callable(tolist):  # numpy, without importing it
        return tolist()
    if isinstance(obj, enum.Enum):
        return obj.value
    if isinstance(obj, set | frozenset):
        return sorted(obj)
    raise TypeError(f"cannot publish a {type(obj).__name__}: telemetry takes plain data")


def decode_payload(data: bytes) -> dict[str, Any]:
    """Decode frame 1 of a telemetry message; anything but a msgpack map is an error."""
    try:
        value = msgpack.unpackb(data, raw=False, strict_map_key=False)
    except Exception as exc:  # msgpack raises several types (ValueError, ExtraData, ...)
        # (some, as FormatError for a reserved byte, carry no text: name them then)
        raise TelemetryError(f"not a msgpack message: {str(exc) or type(exc).__name__}") from None
    if not isinstance(value, dict):
        raise TelemetryError(f"payload is a {type(value).__name__}, not a map")
    return value


class TelemetryPublisher:
    """The daemon's PUB socket, its rate limits, and the last message of every topic.

    ``__init__`` only stores settings; :meth:`open` binds.  ``t`` and ``mono`` come from
    ``clock`` (simulated time in ``--fast`` runs, so rates are in simulated seconds).
    """

    def __init__(self, config: TelemetryConfig, *, robot_id: str, clock: Clock,
                 context: zmq.Context[Any] | None = None) -> None:
        self.config = config
        self.robot_id = robot_id
        self._clock = clock
        self._context = context
        self._own_context = context is None
        self._sock: zmq.Socket[bytes] | None = None
        self._closed = False
        self._endpoint = ""
        self._ipc_file: IpcFile | None = None  # an ipc:// endpoint's file, removed on close
        self._pack = make_packer(default=_plain)
        self._topic_frames: dict[str, bytes] = {topic: topic.encode() for topic in TOPICS}
        self._seq: dict[str, int] = dict.fromkeys(TOPICS, 0)
        self._last: dict[str, bytes] = {}
        self._buckets: dict[str, _Bucket] = {}
        self._events: collections.deque[tuple[float, float, dict[str, Any]]] = (
            collections.deque())
        self._events_lost_unreported = 0
        self._sent = 0
        self._dropped = 0
        self._events_dropped = 0
        self._encode_errors = 0
        self._warned: set[str] = set()

    # --- lifecycle ----------------------------------------------------------------------

    def open(self) -> str:
        """Bind the PUB socket; returns the bound endpoint (an ephemeral port filled in)."""
        if self._sock is not None:
            return self._endpoint
        if self._closed:
            raise RuntimeError("telemetry publisher was closed")
        if self._context is None:
            self._context = zmq.Context(io_threads=1)
        sock = self._context.socket(zmq.PUB)
        sock.setsockopt(zmq.LINGER, 0)
        sock.setsockopt(zmq.SNDHWM, self.config.send_hwm)
        sock.setsockopt(zmq.HANDSHAKE_IVL, HANDSHAKE_IVL_MS)
        try:
            self._endpoint = bind_socket(sock, self.config.endpoint, "telemetry socket")
        except RobotdError:
            sock.close(0)
            self._release_context()
            raise
        self._ipc_file = IpcFile.of(self._endpoint, self.config.endpoint)
        self._sock = sock
        self._make_buckets()
        return self._endpoint

    def _make_buckets(self) -> None:
        for topic in TOPICS:
            rate_hz = float(self.config.rates_hz.get(topic, 0.0))
            capacity = max(1.0, min(rate_hz, float(EVENT_BURST_MAX))) if topic == "event" else 1.0
            old = self._buckets.get(topic)
            tokens = _INITIAL_TOKENS[topic] if old is None else min(old.tokens, capacity)
            bucket = _Bucket(rate_hz, capacity, tokens, lag=1.0 - _INITIAL_TOKENS[topic])
            if old is not None:
                bucket.last_s = old.last_s
            self._buckets[topic] = bucket

    def set_rates(self, rates_hz: Mapping[str, float]) -> None:
        """New per-topic rates (a config reload), from the next message on."""
        self.config = dataclasses.replace(self.config, rates_hz=dict(rates_hz))
        if self._sock is not None:
            self._make_buckets()

    @property
    def endpoint(self) -> str:
        """The endpoint bound by :meth:`open` (``tcp://127.0.0.1:41234``), "" before."""
        return self._endpoint

    def close(self, *, linger_s: float = 0.0) -> None:
        """Close the socket.  Idempotent.

        With ``linger_s > 0`` the queued events are sent first (ignoring the rate) and ZeroMQ
        gets that long to deliver them: the daemon's last words at shutdown.
        """
        if self._closed:
            return
        self._closed = True
        sock, self._sock = self._sock, None
        if sock is not None:
            if linger_s > 0:
                while self._events:
                    self._send_event(sock)
            if self._ipc_file is not None:
                self._ipc_file.remove()
                self._ipc_file = None
            sock.close(linger=int(linger_s * 1000) if linger_s > 0 else 0)
        self._release_context()

    def _release_context(self) -> None:
        if self._own_context and self._context is not None:
            self._context.term()
            self._context = None

    def __enter__(self) -> TelemetryPublisher:
        self.open()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    # --- publishing -----------------------------------------------------------------------

    def due(self, topic: str, now_s: float | None = None) -> bool:
        """Whether :meth:`publish` would send ``topic`` now: skip building its fields if not.

        ``now_s`` is the clock's monotonic time if the caller has it already (the tick does).
        """
        bucket = self._buckets.get(topic)
        if bucket is None:
            return self._unknown(topic)
        return bucket.ready(self._clock.monotonic() if now_s is None else now_s)

    def publish(self, topic: str, fields: Mapping[str, Any], now_s: float | None = None) -> bool:
        """Send one message on ``topic`` if its rate allows; True if it was handed to ZeroMQ.

        ``fields`` are the topic's keys (plain data; numpy values are converted).  A field
        named like a header key is a programming error (ValueError).  ``event`` messages are
        queued instead (see :meth:`event`).  ``now_s`` (the clock's monotonic time) becomes
        ``mono``.  After :meth:`close` this does nothing.
        """
        sock = self._require_open()
        if sock is None:
            return False
        if topic == "event":
            self._queue_event(dict(fields))
            return self._drain_events(sock, self._clock.monotonic()) > 0
        bucket = self._buckets.get(topic)
        if bucket is None:
            return self._unknown(topic)
        if now_s is None:
            now_s = self._clock.monotonic()
        if self._events:
            self._drain_events(sock, now_s)
        if not HEADER_KEYS.isdisjoint(fields):
            raise ValueError(f"telemetry fields of {topic!r} use header keys "
                             f"{sorted(HEADER_KEYS.intersection(fields))}")
        if not bucket.ready(now_s):
            return False
        bucket.take()
        seq = self._seq[topic] + 1
        self._seq[topic] = seq
        payload: dict[str, Any] = {"v": SCHEMA_VERSION, "seq": seq, "t": self._clock.wall(),
                                   "mono": now_s, "robot": self.robot_id}
        payload.update(fields)
        if topic == "health" and "telemetry" not in fields:
            payload["telemetry"] = self.stats
        return self._send(sock, topic, payload)

    def event(self, kind: str, message: str, *, level: str = "info",
              data: Mapping[str, Any] | None = None, **details: Any) -> None:
        """Queue an event and send what the event rate allows now.

        ``data`` and any keyword ``details`` (``device="camera"``) go into the event's
        ``data`` map.  Events are never dropped by the rate limit; only when more than
        :data:`EVENT_QUEUE_MAX` wait does the oldest go (counted, and reported in the next
        event's ``dropped``).
        """
        sock = self._require_open()
        if sock is None:
            return
        fields: dict[str, Any] = {"kind": kind, "level": level, "message": message}
        if data is not None or details:
            fields["data"] = {**(data or {}), **details}
        self._queue_event(fields)
        self._drain_events(sock, self._clock.monotonic())

    def flush(self) -> int:
        """Send queued events as the event rate allows (call once per tick); returns how many."""
        sock = self._sock
        if sock is None or not self._events:
            return 0
        return self._drain_events(sock, self._clock.monotonic())

    def _require_open(self) -> zmq.Socket[bytes] | None:
        """The socket; None once closed (publishing then does nothing); an error before open."""
        if self._sock is None and not self._closed:
            raise RuntimeError("telemetry publisher is not open")
        return self._sock

    def _queue_event(self, fields: dict[str, Any]) -> None:
        if self._buckets["event"].rate_hz <= 0:
            return  # events are switched off in the config
        fields.pop("dropped", None)  # the publisher's own count
        level = fields.setdefault("level", "info")
        if level not in LEVELS:
            raise ValueError(f"event level {level!r} is not one of {', '.join(LEVELS)}")
        if not isinstance(fields.get("kind"), str) or "message" not in fields:
            raise ValueError("an event needs a 'kind' (str) and a 'message'")
        if not HEADER_KEYS.isdisjoint(fields):
            raise ValueError(f"event fields use header keys "
                             f"{sorted(HEADER_KEYS.intersection(fields))}")
        message = str(fields["message"])
        if len(message) > MAX_EVENT_MESSAGE_CHARS:
            message = message[:MAX_EVENT_MESSAGE_CHARS - 3] + "..."
        fields["message"] = message
        if len(self._events) >= EVENT_QUEUE_MAX:
            self._events.popleft()
            self._events_dropped += 1
            self._events_lost_unreported += 1
        self._events.append((self._clock.wall(), self._clock.monotonic(), fields))

    def _drain_events(self, sock: zmq.Socket[bytes], now_s: float) -> int:
        bucket = self._buckets["event"]
        sent = 0
        while self._events and sent < EVENT_BURST_MAX and bucket.ready(now_s):
            bucket.take()
            self._send_event(sock)
            sent += 1
        return sent

    def _send_event(self, sock: zmq.Socket[bytes]) -> None:
        wall_s, mono_s, fields = self._events.popleft()
        seq = self._seq["event"] + 1
        self._seq["event"] = seq
        payload: dict[str, Any] = {"v": SCHEMA_VERSION, "seq": seq, "t": wall_s,
                                   "mono": mono_s, "robot": self.robot_id,
                                   "dropped": self._events_lost_unreported}
        payload.update(fields)
        self._events_lost_unreported = 0
        self._send(sock, "event", payload)

    def _send(self, sock: zmq.Socket[bytes], topic: str, payload: dict[str, Any]) -> bool:
        try:
            data = self._pack(payload)
        except (TypeError, ValueError, OverflowError) as exc:
            self._encode_errors += 1
            if topic not in self._warned:  # once per topic: a bug, not a flood in the journal
                self._warned.add(topic)
                log.warning("telemetry %s message not sent: %s", topic, exc)
            return False
        self._last[topic] = data
        try:
            sock.send(self._topic_frames[topic], zmq.NOBLOCK | zmq.SNDMORE)
            sock.send(data, zmq.NOBLOCK)
        except zmq.Again:
            self._dropped += 1
            return False
        except zmq.ZMQError as exc:
            self._dropped += 1
            if "send" not in self._warned:
                self._warned.add("send")
                log.warning("telemetry send failed: %s", exc)
            return False
        self._sent += 1
        return True

    def _unknown(self, topic: str) -> bool:
        raise ValueError(f"unknown telemetry topic {topic!r} (known: {', '.join(TOPICS)})")

    # --- observing --------------------------------------------------------------------------

    @property
    def stats(self) -> TelemetryStats:
        """The publisher's counters (also sent in every ``health`` message)."""
        return {"sent": self._sent, "dropped": self._dropped,
                "events_dropped": self._events_dropped, "encode_errors": self._encode_errors}

    def last_payloads(self) -> dict[str, bytes]:
        """The encoded payload of the last message of every topic sent so far."""
        return dict(self._last)

    def snapshot(self) -> dict[str, dict[str, Any]]:
        """The last message of every topic, decoded (the clone pattern's state for late joiners).

        Each map keeps its ``seq``: a late joiner subscribes first, then asks for the
        snapshot, and drops updates whose ``seq`` is not above the snapshot's.
        """
        return {topic: decode_payload(data) for topic, data in self._last.items()}


Telemetry = TelemetryPublisher  # the short name the daemon uses
