"""Fixtures of the telemetry, control and watch tests: loopback sockets that always close."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
import zmq

from robotd.clock import SimClock
from robotd.telemetry import TelemetryPublisher

from tlm_helpers import make_publisher


@pytest.fixture
def zctx() -> Iterator[zmq.Context]:
    context = zmq.Context()
    yield context
    context.destroy(linger=0)


@pytest.fixture
def clock() -> SimClock:
    return SimClock(start_s=100.0)


@pytest.fixture
def publisher(clock: SimClock) -> Iterator[TelemetryPublisher]:
    pub = make_publisher(clock)
    yield pub
    pub.close()
