"""Helpers of the telemetry, control and watch tests (sockets on loopback only)."""

from __future__ import annotations

import time
from typing import Any

import msgpack
import zmq

from robotd.clock import SimClock
from robotd.config import TelemetryConfig
from robotd.telemetry import TelemetryPublisher
from robotd.telemetry_schema import example_fields


def make_publisher(clock: SimClock, **config: Any) -> TelemetryPublisher:
    settings: dict[str, Any] = {"endpoint": "tcp://127.0.0.1:*"}
    settings.update(config)
    publisher = TelemetryPublisher(TelemetryConfig(**settings), robot_id="r1", clock=clock)
    publisher.open()
    return publisher


def subscribe(context: zmq.Context, endpoint: str, *topics: bytes) -> zmq.Socket:
    sock = context.socket(zmq.SUB)
    sock.setsockopt(zmq.LINGER, 0)
    for topic in topics or (b"",):
        sock.setsockopt(zmq.SUBSCRIBE, topic)
    sock.connect(endpoint)
    return sock


def join(publisher: TelemetryPublisher, clock: SimClock, sub: zmq.Socket,
         topic: str = "health") -> None:
    """Publish ``topic`` until ``sub`` hears it (ZeroMQ's slow joiner), then drain ``sub``."""
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline:
        clock.advance(2.0)
        if topic == "event":
            publisher.event("join", "are you there?")
        else:
            publisher.publish(topic, example_fields(topic))
        if sub.poll(20):
            break
    else:
        raise AssertionError("the subscriber never connected")
    # Another message of the loop may still be on its way: drain until 50 ms of quiet, or a
    # test's "exactly one message" would count it.
    while drain(sub, 50):
        pass


def drain(sub: zmq.Socket, wait_ms: int = 0) -> list[tuple[str, dict]]:
    """Every message queued on ``sub`` (waiting ``wait_ms`` for the first), decoded."""
    got = []
    while sub.poll(wait_ms):
        topic, payload = sub.recv_multipart()
        got.append((topic.decode(), msgpack.unpackb(payload, raw=False)))
        wait_ms = 0
    return got


def collect(sub: zmq.Socket, count: int, timeout_s: float = 5.0) -> list[tuple[str, dict]]:
    """Exactly ``count`` messages from ``sub``, or fail after ``timeout_s``."""
    got: list[tuple[str, dict]] = []
    deadline = time.monotonic() + timeout_s
    while len(got) < count and time.monotonic() < deadline:
        got.extend(drain(sub, 50))
    assert len(got) >= count, f"got {len(got)} of {count} messages"
    return got

