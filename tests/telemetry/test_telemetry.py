"""The telemetry publisher: wire format, rates, events, a stalled subscriber, errors."""

from __future__ import annotations

import logging
import random
import statistics
import subprocess
import sys
import time

import msgpack
import numpy as np
import pytest
import zmq

from robotd.config import TelemetryConfig
from robotd.errors import RobotdError
from robotd.telemetry import EVENT_BURST_MAX, EVENT_QUEUE_MAX, TelemetryPublisher
from robotd.telemetry_schema import SCHEMA_VERSION, TOPICS, check_message, example_fields

from tlm_helpers import collect, drain, join, make_publisher, subscribe


def test_a_real_sub_socket_receives_every_topic_as_documented(publisher, clock, zctx):
    sub = subscribe(zctx, publisher.endpoint)
    join(publisher, clock, sub)
    sent_before = publisher.stats["sent"]
    for _ in range(30):  # 3 s of 10 Hz ticks
        clock.advance(0.1)
        for topic in TOPICS:
            if topic == "event":
                publisher.event("saved", "tables saved", data={"bytes": 1234})
            elif publisher.due(topic):
                assert publisher.publish(topic, example_fields(topic))
    received = collect(sub, publisher.stats["sent"] - sent_before)
    seen = {name for name, _ in received}
    assert seen == set(TOPICS)
    last_seq: dict[str, int] = {}
    for name, message in received:
        assert check_message(name, message, strict=True) == [], (name, message)
        assert message["v"] == SCHEMA_VERSION
        assert message["robot"] == "r1"
        assert abs(message["t"] - clock.wall()) < 60
        if name in last_seq:
            assert message["seq"] == last_seq[name] + 1, (name, message["seq"])
        last_seq[name] = message["seq"]
    assert set(last_seq) == set(TOPICS)
    health = [m for t, m in received if t == "health"]
    assert health[-1]["telemetry"]["sent"] > 0  # the publisher's own counters ride along
    sub.close()


def test_mono_is_the_clock_s_and_payload_keys_come_through(publisher, clock, zctx):
    sub = subscribe(zctx, publisher.endpoint, b"asm")
    join(publisher, clock, sub, "asm")
    clock.advance(1.0)
    assert publisher.publish("asm", {"tick": 7, "task": "push_box"})
    ((topic, message),) = collect(sub, 1)
    assert topic == "asm"
    assert message["mono"] == pytest.approx(clock.monotonic())
    assert message["tick"] == 7 and message["task"] == "push_box"
    sub.close()


@pytest.mark.parametrize("jitter", [0.0, 0.2])
def test_rate_limits_hold_at_the_configured_rates(clock, zctx, jitter):
    rates = {"health": 1.0, "perception": 5.0, "asm": 2.0, "learn": 0.5, "event": 50.0}
    publisher = make_publisher(clock, rates_hz=rates, send_hwm=10000)
    rng = random.Random(1)
    duration_s = 20.0
    start_s = clock.monotonic()
    sent: dict[str, int] = dict.fromkeys(TOPICS, 0)
    while clock.monotonic() - start_s < duration_s:
        # 10 Hz ticks, each up to `jitter` of a period early or late
        clock.advance(0.1 * (1 + rng.uniform(-jitter, jitter)))
        for topic in ("health", "perception", "asm", "learn"):
            sent[topic] += publisher.publish(topic, {"tick": 1})
    for topic in ("health", "perception", "asm", "learn"):
        expected = rates[topic] * duration_s
        # never above the limit (+1 for the message at t=0), and not far below it
        assert expected * 0.9 - 1 <= sent[topic] <= expected + 1, (topic, sent[topic])
    publisher.close()


def test_a_rate_of_zero_switches_a_topic_off(clock):
    publisher = make_publisher(clock, rates_hz={"perception": 0.0, "event": 0.0})
    for _ in range(20):
        clock.advance(0.5)
        assert not publisher.due("perception")
        assert not publisher.publish("perception", {"tick": 1})
        publisher.event("x", "not sent")
    assert publisher.stats["sent"] == 0
    assert "perception" not in publisher.snapshot()
    publisher.close()


def test_due_says_what_publish_will_do(publisher, clock):
    for _ in range(50):
        clock.advance(0.05)
        due = publisher.due("perception")
        assert publisher.publish("perception", {"tick": 1}) == due


def test_a_topic_keeps_its_rate_over_floating_point_ticks() -> None:
    # 0.1 s steps summed in floating point overshoot a full bucket by 1e-16: that is no
    # stall, and must not delay the staggered topics (5 Hz at 10 Hz ticks: every other tick).
    from robotd.telemetry import _Bucket

    for lag in (0.0, 0.5):
        bucket = _Bucket(5.0, 1.0, 0.5, lag=lag)
        t, sent = 0.0, 0
        for _ in range(500):
            t += 0.1
            if bucket.ready(t):
                bucket.take()
                sent += 1
        assert sent == 250, lag


def test_topics_are_staggered_so_a_tick_encodes_at_most_two_messages(publisher, clock):
    def worst_of(ticks: int) -> int:
        worst = 0
        for _ in range(ticks):
            clock.advance(0.1)
            worst = max(worst, sum(publisher.publish(t, example_fields(t))
                                   for t in ("health", "perception", "asm", "learn")))
        return worst

    assert worst_of(100) <= 2
    clock.advance(5.0)  # a stall (SIGSTOP, a slow disk): every bucket fills up
    worst_of(1)  # the tick after it may send everything at once ...
    assert worst_of(100) <= 2  # ... and then the stagger is back


def test_events_are_not_rate_dropped_but_queued_in_order(publisher, clock, zctx):
    sub = subscribe(zctx, publisher.endpoint, b"event")
    join(publisher, clock, sub, "event")
    clock.advance(1.0)  # a full bucket
    sent_before = publisher.stats["sent"]
    for i in range(30):
        publisher.event("step", f"event {i}")
    assert publisher.stats["sent"] - sent_before == EVENT_BURST_MAX  # one burst, the rest waits
    for _ in range(10):
        clock.advance(0.1)
        publisher.flush()
    received = collect(sub, 30)
    assert [m["message"] for _, m in received] == [f"event {i}" for i in range(30)]
    seqs = [m["seq"] for _, m in received]
    assert seqs == list(range(seqs[0], seqs[0] + 30))
    assert all(m["dropped"] == 0 for _, m in received)
    sub.close()


def test_an_event_storm_is_bounded_and_the_loss_reported(clock, zctx):
    publisher = make_publisher(clock, send_hwm=1000)  # the test reads only at the end
    sub = subscribe(zctx, publisher.endpoint, b"event")
    join(publisher, clock, sub, "event")
    clock.advance(1.0)  # a full bucket
    storm = 300
    for i in range(storm):
        publisher.event("storm", f"event {i}", level="error")
    lost = storm - EVENT_BURST_MAX - EVENT_QUEUE_MAX
    assert publisher.stats["events_dropped"] == lost
    for _ in range(60):
        clock.advance(0.1)
        publisher.flush()
    received = collect(sub, EVENT_BURST_MAX + EVENT_QUEUE_MAX)
    after_burst = received[EVENT_BURST_MAX][1]
    assert after_burst["dropped"] == lost  # the first event after the gap says how many
    assert after_burst["message"] == f"event {EVENT_BURST_MAX + lost}"
    assert received[-1][1]["message"] == f"event {storm - 1}"
    sub.close()
    publisher.close()


def test_publish_event_routes_through_the_queue_and_checks_its_fields(publisher):
    assert publisher.publish("event", {"kind": "mode", "message": "now run"})
    assert publisher.snapshot()["event"]["level"] == "info"
    with pytest.raises(ValueError, match="level"):
        publisher.event("x", "y", level="loud")
    with pytest.raises(ValueError, match="kind"):
        publisher.publish("event", {"message": "no kind"})


def test_a_subscriber_that_never_reads_does_not_slow_publish(clock, zctx):
    fields = example_fields("perception")  # ~0.7 kB: the queues fill within the run
    sent = 6000  # messages

    def publish_times(stalled: bool) -> tuple[list[float], int]:
        publisher = make_publisher(clock, rates_hz={"perception": 1000.0}, send_hwm=50)
        sub = None
        if stalled:
            sub = zctx.socket(zmq.SUB)
            sub.setsockopt(zmq.LINGER, 0)
            sub.setsockopt(zmq.RCVHWM, 10)
            sub.setsockopt(zmq.RCVBUF, 4096)
            sub.setsockopt(zmq.SUBSCRIBE, b"")
            sub.connect(publisher.endpoint)
            time.sleep(0.2)  # connected and subscribed; from now on it never reads
        times = []
        for _ in range(sent):
            clock.advance(0.001)
            start = time.perf_counter()
            publisher.publish("perception", fields)
            times.append(time.perf_counter() - start)
        queued = len(drain(sub)) if sub is not None else 0
        publisher.close()
        if sub is not None:
            sub.close()
        return times, queued

    alone, _ = publish_times(stalled=False)
    stalled, queued = publish_times(stalled=True)
    # The subscriber really stalled: most of the messages were dropped (a PUB drops past its
    # HWM, silently), not queued.  What is queued is mostly the kernel's loopback buffers:
    # 1.6 MB of them held 2310 messages on one machine, so 4 MB of messages are sent.
    assert queued < sent // 2
    assert statistics.median(stalled) < 3 * statistics.median(alone) + 50e-6
    assert sorted(stalled)[-30] < 0.005  # 99th percentile: never a blocked send


def test_snapshot_keeps_the_last_message_of_every_topic(publisher, clock):
    for i in range(5):
        clock.advance(1.0)
        for topic in ("health", "perception", "asm", "learn"):
            publisher.publish(topic, {**example_fields(topic), "tick": i})
    publisher.event("saved", "done")
    snap = publisher.snapshot()
    assert set(snap) == set(TOPICS)
    assert snap["asm"]["tick"] == 4 and snap["asm"]["seq"] == publisher._seq["asm"]
    assert msgpack.unpackb(publisher.last_payloads()["event"])["message"] == "done"


def test_numpy_values_are_published_as_plain_data(publisher, clock, zctx):
    sub = subscribe(zctx, publisher.endpoint, b"perception")
    join(publisher, clock, sub, "perception")
    clock.advance(1.0)
    assert publisher.publish("perception", {"peak": np.float32(0.5), "state": np.int64(3),
                                            "belief": np.array([0.25, 0.75])})
    ((_, message),) = collect(sub, 1)
    assert message["peak"] == 0.5 and message["state"] == 3
    assert message["belief"] == [0.25, 0.75]
    sub.close()


def test_an_unencodable_payload_is_counted_and_logged_once_and_the_next_one_is_clean(
        publisher, clock, zctx, caplog):
    sub = subscribe(zctx, publisher.endpoint, b"learn")
    join(publisher, clock, sub, "learn")
    caplog.set_level(logging.WARNING, logger="robotd.telemetry")
    for _ in range(3):
        clock.advance(2.0)
        assert not publisher.publish("learn", {"table": object()})
    assert publisher.stats["encode_errors"] == 3
    assert len([r for r in caplog.records if "learn" in r.getMessage()]) == 1
    clock.advance(2.0)
    assert publisher.publish("learn", {"episode": 2})
    ((_, message),) = collect(sub, 1)
    assert message["episode"] == 2  # no leftover bytes of the failed packs
    sub.close()


def test_programming_errors_are_loud(publisher, clock):
    with pytest.raises(ValueError, match="header keys"):
        publisher.publish("asm", {"seq": 3})
    with pytest.raises(ValueError, match="unknown telemetry topic"):
        publisher.publish("gossip", {})
    unopened = TelemetryPublisher(TelemetryConfig(), robot_id="r", clock=clock)
    with pytest.raises(RuntimeError, match="not open"):
        unopened.publish("asm", {})


def test_close_is_idempotent_and_publishing_after_it_does_nothing(clock):
    publisher = make_publisher(clock)
    publisher.close()
    publisher.close()
    clock.advance(5.0)
    assert publisher.publish("health", {}) is False
    publisher.event("late", "ignored")


def test_close_with_linger_sends_the_queued_events(clock, zctx):
    publisher = make_publisher(clock)
    sub = subscribe(zctx, publisher.endpoint, b"event")
    join(publisher, clock, sub, "event")
    for i in range(EVENT_BURST_MAX + 5):
        publisher.event("stopping", f"bye {i}")
    publisher.close(linger_s=0.5)
    received = collect(sub, EVENT_BURST_MAX + 5)
    assert received[-1][1]["message"] == f"bye {EVENT_BURST_MAX + 4}"
    sub.close()


def test_bad_and_busy_endpoints_are_one_line_errors(clock, publisher):
    for endpoint in ("tcp://127.0.0.1", "udp://x:1", "tcp://127.0.0.1:99999", "tcp://:5"):
        bad = TelemetryPublisher(TelemetryConfig(endpoint=endpoint), robot_id="r", clock=clock)
        with pytest.raises(RobotdError, match="bad endpoint") as info:
            bad.open()
        assert "\n" not in str(info.value)
    busy = TelemetryPublisher(TelemetryConfig(endpoint=publisher.endpoint), robot_id="r",
                              clock=clock)
    with pytest.raises(RobotdError, match="cannot bind the telemetry socket"):
        busy.open()


def test_ipc_endpoints_bind_and_report_themselves(clock, tmp_path, zctx):
    endpoint = f"ipc://{tmp_path}/telemetry.sock"
    publisher = make_publisher(clock, endpoint=endpoint)
    assert publisher.endpoint == endpoint
    sub = subscribe(zctx, endpoint, b"health")
    join(publisher, clock, sub)
    assert (tmp_path / "telemetry.sock").is_socket()
    publisher.close()
    sub.close()
    # libzmq leaves the socket file behind on close: the publisher removes what it bound
    assert not (tmp_path / "telemetry.sock").exists()


def test_a_wildcard_ipc_endpoint_leaves_neither_file_nor_folder(clock, tmp_path, monkeypatch):
    monkeypatch.setenv("TMPDIR", str(tmp_path))  # where libzmq makes its folder for ipc://*
    publisher = make_publisher(clock, endpoint="ipc://*")
    assert publisher.endpoint.startswith(f"ipc://{tmp_path}/")
    assert len(list(tmp_path.iterdir())) == 1  # libzmq's folder, with the socket in it
    publisher.close()
    assert list(tmp_path.iterdir()) == []


def test_a_socket_file_bound_again_by_another_publisher_is_left_to_it(clock, tmp_path):
    endpoint = f"ipc://{tmp_path}/telemetry.sock"
    first = make_publisher(clock, endpoint=endpoint)
    second = make_publisher(clock, endpoint=endpoint)  # libzmq replaces the file
    first.close()
    assert (tmp_path / "telemetry.sock").is_socket()  # the second one's: not first's to remove
    second.close()
    assert not (tmp_path / "telemetry.sock").exists()


def test_check_message_finds_what_is_wrong():
    good = {"v": 1, "seq": 1, "t": 1.0, "mono": 2.0, "robot": "r", **example_fields("asm")}
    assert check_message("asm", good, strict=True) == []
    bad = {**good, "seq": "one", "task": 3, "sbm": {"push": "high"}, "dbm": {"pf": "x"},
           "extra": 1}
    del bad["primitive"]
    problems = check_message("asm", bad, strict=True)
    assert "asm: missing 'primitive'" in problems
    assert any(p.startswith("asm.seq") for p in problems)
    assert any(p.startswith("asm.task") for p in problems)
    assert any(p.startswith("asm.sbm.push") for p in problems)
    assert any(p.startswith("asm.dbm") for p in problems)  # a map, but not a FiredDbm
    assert "asm: unexpected key 'extra'" in problems
    assert check_message("asm", {**good, "extra": 1}) == []  # consumers ignore new keys
    assert check_message("asm", [1, 2]) == ["asm: payload is list, not a map"]
    assert check_message("gossip", {}) == ["unknown topic 'gossip'"]


def test_the_telemetry_modules_import_neither_numpy_nor_cv2():
    code = ("import sys, robotd.telemetry, robotd.control, robotd.watch, robotd.curve; "
            "bad = [m for m in ('numpy', 'cv2') if m in sys.modules]; "
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=30)


@pytest.mark.parametrize(("payload", "reason"), [
    # msgpack's reserved byte: msgpack 1.2's exception has no text (1.0, Debian's: a header)
    (b"\xc1", "not a msgpack message: (FormatError|Unknown header)"),
    (b"\x92\x01", "incomplete input"),
    (b"\x01", "payload is a int, not a map"),
])
def test_an_undecodable_payload_says_why(payload: bytes, reason: str) -> None:
    from robotd.telemetry import TelemetryError, decode_payload

    with pytest.raises(TelemetryError, match=reason):
        decode_payload(payload)
