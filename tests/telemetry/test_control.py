"""The control socket: commands, validation, malformed input, fuzzing, snapshot, clients."""

from __future__ import annotations

import logging
import random
import socket
import threading
import time
from collections.abc import Iterator
from typing import Any

import msgpack
import pytest
import zmq
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from robotd.config import ControlConfig
from robotd.control import ControlClient, ControlError, ControlServer, Param, request
from robotd.errors import RobotdError
from robotd.telemetry_schema import TOPICS, example_fields

from tlm_helpers import collect, join, subscribe


class Serving:
    """A server polled by a background thread, as the tick would: tests talk to it freely."""

    def __init__(self, server: ControlServer, period_s: float = 0.002) -> None:
        self.server = server
        self._stop = threading.Event()
        self.poll_times: list[float] = []
        self._thread = threading.Thread(target=self._run, args=(period_s,), daemon=True)
        self._thread.start()

    def _run(self, period_s: float) -> None:
        while not self._stop.is_set():
            start = time.perf_counter()
            self.server.poll()
            self.poll_times.append(time.perf_counter() - start)
            time.sleep(period_s)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)


def _server(tmp_path, **config) -> ControlServer:
    settings_ = {"endpoint": "tcp://127.0.0.1:*", **config}
    return ControlServer(ControlConfig(**settings_), state_dir=tmp_path / "state")


@pytest.fixture
def served(tmp_path) -> Iterator[tuple[ControlServer, Serving, dict[str, Any]]]:
    server = _server(tmp_path)
    state: dict[str, Any] = {"paused": False, "mode": "learn", "saves": 0}

    def pause(fields):
        state["paused"] = True
        return {"paused": True}

    def mode(fields):
        state["mode"] = fields["mode"]
        return {"mode": fields["mode"]}

    def save(fields):
        state["saves"] += 1
        return {"path": "/var/lib/robotd/tables.rtbl"}

    server.register("status", lambda f: {"tick": 42, "mode": state["mode"]})
    server.register("pause", pause)
    server.register("resume", lambda f: {"paused": False})
    server.register("mode", mode)
    server.register("save", save)
    server.register("export", lambda f: {"file": b"\x00tables\xff" * 1000})
    server.open()
    serving = Serving(server)
    yield server, serving, state
    serving.stop()
    server.close()


def test_every_command_answers_through_the_client(served):
    server, _, state = served
    with ControlClient(server.endpoint, timeout_s=5) as client:
        assert client.call("status")["tick"] == 42
        assert client.call("pause")["paused"] is True and state["paused"]
        assert client.call("resume") == {"ok": True, "paused": False, "cmd": "resume", "id": 3}
        assert client.call("mode", mode="run")["mode"] == "run" and state["mode"] == "run"
        assert client.call("save")["path"].endswith(".rtbl") and state["saves"] == 1
        assert client.call("export")["file"] == b"\x00tables\xff" * 1000
        assert "status" in client.call("help")["commands"]


def test_a_plain_req_socket_works_too(served, zctx):
    server, _, _ = served
    req = zctx.socket(zmq.REQ)
    req.setsockopt(zmq.LINGER, 0)
    req.connect(server.endpoint)
    req.send(msgpack.packb({"cmd": "status"}))
    assert req.poll(5000)
    assert msgpack.unpackb(req.recv()) == {"ok": True, "tick": 42, "mode": "learn",
                                           "cmd": "status"}
    req.close()


@pytest.mark.parametrize(("message", "error"), [
    ({"cmd": "mode", "mode": "fly"}, "'mode' must be one of 'learn', 'run'"),
    ({"cmd": "mode", "mode": 1}, "'mode' must be a str"),
    ({"cmd": "mode"}, "'mode' needs 'mode'"),
    ({"cmd": "status", "verbose": True}, "unknown field(s) verbose for 'status'"),
    ({"cmd": "launch"}, "unknown command 'launch'"),
    ({"cmd": 7}, "'cmd' must be a string"),
    ({"command": "status"}, "'cmd' missing"),
    ({"cmd": "snapshot"}, "'snapshot' is not available on this robot"),
])
def test_invalid_requests_get_error_replies(served, message, error):
    server, _, _ = served
    reply = request(server.endpoint, message, timeout_s=5)
    assert reply["ok"] is False
    assert error in reply["error"]
    assert "\n" not in reply["error"]
    if isinstance(message.get("cmd"), str):  # the command it named is echoed, known or not
        assert reply["cmd"] == message["cmd"]


@pytest.mark.parametrize(("frames", "error"), [
    ([b"\x93\x01\x02"], "not msgpack"),  # a truncated array
    ([b"\xc1"], "not msgpack"),  # never used by msgpack
    ([b""], "not msgpack"),
    ([msgpack.packb([1, 2, 3])], "must be a map, got list"),
    ([msgpack.packb("status")], "must be a map, got str"),
    ([msgpack.packb({1: 2})], "'cmd' missing"),  # msgpack, with an int key: not a request
    ([b"", b"a", b"b"], "one msgpack frame, got 2"),
    ([b"x", b"y", b"z"], "one msgpack frame, got 3"),
    ([msgpack.packb({"cmd": "status", "id": [1]})], "'id' must be an integer"),
    ([msgpack.packb({"cmd": "status", "id": 1.5})], "'id' must be an integer"),
    ([b"\x91" * 5000], "not msgpack"),  # 5000 nested arrays: recursion, not a crash
])
def test_malformed_frames_get_error_replies(served, frames, error):
    server, _, _ = served
    with ControlClient(server.endpoint, timeout_s=5) as client:
        reply = client.request_raw(frames)
        assert reply["ok"] is False and error in reply["error"], reply
        assert client.call("status")["ok"]
    if "'id'" in error:  # a request that named its command has it echoed, even so
        assert reply["cmd"] == "status"


def test_a_request_over_the_limit_gets_an_error_and_a_huge_one_is_dropped(tmp_path):
    server = _server(tmp_path, max_request_bytes=1024)
    server.register("status", lambda f: {})
    server.open()
    serving = Serving(server)
    try:
        with ControlClient(server.endpoint, timeout_s=5) as client:
            big = msgpack.packb({"cmd": "status", "pad": "x" * 3500})
            reply = client.request_raw([big])
            assert reply == {"ok": False, "cmd": "status",
                             "error": f"request of {len(big)} bytes is over the limit of 1024"}
            # A client that matches replies by id gets its refusal back, not a time-out.
            reply = client.request({"cmd": "status", "pad": "x" * 2000})
            assert reply["ok"] is False and "over the limit of 1024" in reply["error"]
            assert reply["cmd"] == "status"
            huge = b"\x00" * (4 * 1024 + 1)  # over MAXMSGSIZE: ZeroMQ drops the connection
            with pytest.raises(ControlError, match="no reply"):
                client.request_raw([huge], timeout_s=0.5)
            assert client.call("status")["ok"]  # a new connection is served as ever
    finally:
        serving.stop()
        server.close()


def test_failing_handlers_become_error_replies_and_are_logged(tmp_path, caplog):
    server = _server(tmp_path)

    def refuse(fields):
        raise RobotdError("the tables are busy")

    def crash(fields):
        raise KeyError("oops")

    server.register("save", refuse)
    server.register("export", crash)
    server.register("status", lambda f: {"when": object()})  # not plain data
    server.register("pause", lambda f: {"ok": False, "error": "not now"})
    server.open()
    serving = Serving(server)
    caplog.set_level(logging.ERROR, logger="robotd.control")
    try:
        with ControlClient(server.endpoint, timeout_s=5) as client:
            assert client.request({"cmd": "save"})["error"] == "the tables are busy"
            assert "internal error in 'export': KeyError" in client.request(
                {"cmd": "export"})["error"]
            assert "could not be encoded" in client.request({"cmd": "status"})["error"]
            assert client.request({"cmd": "pause"})["error"] == "not now"
            with pytest.raises(ControlError, match="save: the tables are busy"):
                client.call("save")
        assert any("export" in r.getMessage() for r in caplog.records)
        assert server.stats["errors"] == 5
    finally:
        serving.stop()
        server.close()


def test_custom_commands_validate_their_params(served):
    server, _, _ = served
    server.register("goto", lambda f: {"to": f["x_mm"]},
                    params={"x_mm": Param((int, float)), "fast": Param((bool,), required=False)})
    with ControlClient(server.endpoint, timeout_s=5) as client:
        assert client.call("goto", x_mm=12.5)["to"] == 12.5
        assert "must be an integer or a float" in client.request(
            {"cmd": "goto", "x_mm": True})["error"]
        assert client.call("goto", x_mm=1, fast=True)["ok"]
    with pytest.raises(ValueError, match="fixed fields"):
        server.register("mode", lambda f: {}, params={})


def test_poll_serves_a_bounded_number_of_requests_per_call(tmp_path, zctx):
    server = _server(tmp_path)
    server.register("status", lambda f: {})
    server.open()
    dealer = zctx.socket(zmq.DEALER)
    dealer.setsockopt(zmq.LINGER, 0)
    dealer.connect(server.endpoint)
    for i in range(10):
        dealer.send(msgpack.packb({"cmd": "status", "id": i}))
    deadline = time.monotonic() + 5
    counts: list[int] = []
    while sum(counts) < 10 and time.monotonic() < deadline:
        n = server.poll()
        if n:
            counts.append(n)
        time.sleep(0.01)
    assert sum(counts) == 10 and max(counts) <= 4
    assert server.poll() == 0  # nothing waiting: returns at once
    dealer.close()
    server.close()


def test_a_late_joiner_gets_the_snapshot_then_newer_updates(tmp_path, publisher, clock, zctx):
    server = ControlServer(ControlConfig(endpoint="tcp://127.0.0.1:*"),
                           state_dir=tmp_path, telemetry=publisher)
    server.open()
    serving = Serving(server)
    try:
        for _ in range(3):
            clock.advance(1.0)
            for topic in ("health", "perception", "asm", "learn"):
                publisher.publish(topic, example_fields(topic))
        publisher.event("saved", "tables saved")
        # the clone pattern: subscribe first, then ask for the state
        sub = subscribe(zctx, publisher.endpoint)
        join(publisher, clock, sub)
        snapshot = request(server.endpoint, {"cmd": "snapshot"}, timeout_s=5)
        assert snapshot["ok"] and snapshot["robot"] == "r1"
        assert set(snapshot["topics"]) == set(TOPICS)
        assert snapshot["topics"]["perception"]["beliefs"]["box"] == \
            example_fields("perception")["beliefs"]["box"]
        clock.advance(1.0)
        publisher.publish("asm", example_fields("asm"))
        ((topic, update),) = collect(sub, 1)
        assert topic == "asm" and update["seq"] == snapshot["topics"]["asm"]["seq"] + 1
        sub.close()
    finally:
        serving.stop()
        server.close()


def test_a_client_never_hangs_without_a_server():
    with socket.socket() as probe:  # a port nobody listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    start = time.monotonic()
    with pytest.raises(ControlError, match="no reply from"):
        request(f"tcp://127.0.0.1:{port}", {"cmd": "status"}, timeout_s=0.3)
    assert time.monotonic() - start < 2.0


def test_bad_endpoints_are_refused_clearly(tmp_path):
    for endpoint in ("tcp://127.0.0.1", "tcp://127.0.0.1:0x10", "http://x:1"):
        with pytest.raises(RobotdError, match="bad endpoint"):
            _server(tmp_path, endpoint=endpoint).open()
        with pytest.raises(RobotdError, match="bad endpoint"):
            ControlClient(endpoint)


def test_ipc_endpoint_and_close_twice(tmp_path):
    server = _server(tmp_path, endpoint=f"ipc://{tmp_path}/control.sock")
    server.register("status", lambda f: {"via": "ipc"})
    assert server.open() == f"ipc://{tmp_path}/control.sock"
    serving = Serving(server)
    try:
        assert request(server.endpoint, {"cmd": "status"}, timeout_s=5)["via"] == "ipc"
    finally:
        serving.stop()
        server.close()
        server.close()
    assert server.poll() == 0
    # libzmq leaves the socket file behind on close: the server removes what it bound
    assert not (tmp_path / "control.sock").exists()


# --- fuzzing ---------------------------------------------------------------------------------

_plain = st.recursive(
    st.none() | st.booleans() | st.integers(-2**63, 2**64 - 1) | st.floats()
    | st.text(max_size=20) | st.binary(max_size=20)
    | st.sampled_from(["status", "mode", "learn", "run", "cmd", "id", "pause"]),
    lambda children: st.lists(children, max_size=4)
    | st.dictionaries(st.sampled_from(["cmd", "mode", "id", "x"]) | st.text(max_size=5),
                      children, max_size=4),
    max_leaves=12)
_frames = st.lists(st.binary(max_size=64), min_size=0, max_size=4) | st.builds(
    lambda v: [msgpack.packb(v)], _plain)


@pytest.fixture(scope="module")
def fuzz_target(tmp_path_factory):
    server = ControlServer(ControlConfig(endpoint="tcp://127.0.0.1:*", max_request_bytes=256),
                           state_dir=tmp_path_factory.mktemp("state"))
    def did(name: str):
        return lambda fields: {"did": name}

    for name in ("status", "pause", "resume", "mode", "save", "export"):
        server.register(name, did(name))
    server.open()
    context = zmq.Context()
    dealer = context.socket(zmq.DEALER)
    dealer.setsockopt(zmq.LINGER, 0)
    dealer.connect(server.endpoint)
    yield server, dealer
    dealer.close()
    context.term()
    server.close()


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                  HealthCheck.function_scoped_fixture])
@given(frames=_frames)
def test_fuzzed_requests_always_get_a_map_reply_and_never_raise(fuzz_target, frames):
    server, dealer = fuzz_target
    if frames == []:
        return  # ZeroMQ cannot send a message of no frames
    dealer.send_multipart(frames)
    reply = None
    deadline = time.monotonic() + 2
    while reply is None and time.monotonic() < deadline:
        start = time.perf_counter()
        server.poll()  # must not raise, whatever arrived
        # ... nor wait on the socket: a poll is microseconds; 0.5 s leaves room for a time
        # slice lost on a loaded machine (0.116 s seen once in CI with 3 processes on 2 cores)
        # and still catches any receive timeout or blocking read.
        assert time.perf_counter() - start < 0.5
        if dealer.poll(5):
            reply = dealer.recv_multipart()
    assert reply is not None, frames
    body = reply[1:] if len(reply) > 1 and reply[0] == b"" else reply
    decoded = msgpack.unpackb(body[-1])
    assert isinstance(decoded, dict) and isinstance(decoded["ok"], bool)
    if not decoded["ok"]:
        assert isinstance(decoded["error"], str) and decoded["error"]


def test_the_loop_keeps_ticking_and_publishing_while_fuzzed(tmp_path, publisher, clock, zctx):
    """A daemon-like loop: fuzzers on TCP and ZeroMQ while it polls and publishes."""
    server = _server(tmp_path)
    server.register("status", lambda f: {"tick": ticks})
    server.open()
    port = int(server.endpoint.rsplit(":", 1)[1])
    sub = subscribe(zctx, publisher.endpoint, b"health")
    join(publisher, clock, sub)
    stop = threading.Event()
    rng = random.Random(7)

    def raw_tcp_garbage():
        while not stop.is_set():
            try:
                with socket.create_connection(("127.0.0.1", port), timeout=1) as conn:
                    conn.sendall(rng.randbytes(rng.randint(1, 2000)))
            except OSError:
                pass
            time.sleep(0.005)

    def zmq_garbage():
        dealer = zctx.socket(zmq.DEALER)
        dealer.setsockopt(zmq.LINGER, 0)
        dealer.connect(server.endpoint)
        while not stop.is_set():
            dealer.send_multipart([rng.randbytes(rng.randint(0, 300))
                                   for _ in range(rng.randint(1, 3))])
            while dealer.poll(0):
                dealer.recv_multipart()
            time.sleep(0.001)
        dealer.close()

    fuzzers = [threading.Thread(target=raw_tcp_garbage), threading.Thread(target=zmq_garbage)]
    for thread in fuzzers:
        thread.start()
    ticks = 0
    published = 0
    worst_poll_s = 0.0
    try:
        end = time.monotonic() + 1.5
        while time.monotonic() < end:
            start = time.perf_counter()
            server.poll()
            worst_poll_s = max(worst_poll_s, time.perf_counter() - start)
            clock.advance(1.0)
            published += publisher.publish("health", example_fields("health"))
            ticks += 1
            time.sleep(0.01)
    finally:
        stop.set()
        for thread in fuzzers:
            thread.join(timeout=5)
    assert server.stats["errors"] > 50  # the fuzzers got through to the dispatcher
    assert published == ticks > 50
    assert len(collect(sub, published)) == published
    assert worst_poll_s < 0.1
    serving = Serving(server)
    try:
        assert request(server.endpoint, {"cmd": "status"}, timeout_s=5)["tick"] == ticks
    finally:
        serving.stop()
        server.close()
        sub.close()


def test_an_idle_tcp_connection_is_dropped_after_the_handshake_interval(tmp_path) -> None:
    from robotd.zmq_util import HANDSHAKE_IVL_MS

    server = _server(tmp_path)
    server.open()
    try:
        host, port = server.endpoint.removeprefix("tcp://").rsplit(":", 1)
        idle = socket.create_connection((host, int(port)), timeout=10)
        idle.settimeout(0.05)
        started = time.monotonic()
        closed = False
        while time.monotonic() - started < HANDSHAKE_IVL_MS / 1000 + 5:
            server.poll()  # the daemon ticks on
            try:
                data = idle.recv(4096)  # ZeroMQ's greeting, then the end
            except TimeoutError:
                continue
            if data == b"":
                closed = True
                break
        assert closed, "an idle connection kept its descriptor (ZeroMQ's default: 30 s)"
        assert time.monotonic() - started < HANDSHAKE_IVL_MS / 1000 + 4
        idle.close()
    finally:
        server.close()


def test_a_client_flipping_in_a_loop_writes_a_bounded_number_of_info_lines(served, caplog):
    from robotd.control import _MAX_CHANGE_LINES

    server, _, _ = served
    with caplog.at_level(logging.INFO, logger="robotd.control"), \
            ControlClient(server.endpoint, timeout_s=5) as client:
        for _ in range(_MAX_CHANGE_LINES):
            client.call("pause")
            client.call("resume")
    lines = [r.getMessage() for r in caplog.records if r.levelno == logging.INFO
             and r.getMessage().startswith("control: ")]
    assert lines == ["control: pause", "control: resume"] * (_MAX_CHANGE_LINES // 2)


def test_each_change_of_mode_is_logged_though_the_same_request_in_a_loop_is_not(served, caplog):
    server, _, _ = served
    with caplog.at_level(logging.INFO, logger="robotd.control"), \
            ControlClient(server.endpoint, timeout_s=5) as client:
        for _ in range(10):
            client.call("mode", mode="run")
        client.call("mode", mode="learn")  # a change within the interval: the log must say so
        client.call("mode", mode="run")  # and back: the journal ends in the robot's mode
    lines = [r.getMessage() for r in caplog.records if r.levelno == logging.INFO
             and r.getMessage().startswith("control: ")]
    assert lines == ["control: mode {'mode': 'run'}", "control: mode {'mode': 'learn'}",
                     "control: mode {'mode': 'run'} (and 9 more since it was last logged)"]


def test_what_one_client_can_make_the_daemon_hold_is_bounded(tmp_path):
    import zmq

    server = _server(tmp_path)  # the default 64 KiB request limit
    server.open()
    try:
        sock = server._sock
        assert sock is not None
        queued = sock.getsockopt(zmq.RCVHWM) * sock.getsockopt(zmq.MAXMSGSIZE)
        assert sock.getsockopt(zmq.MAXMSGSIZE) > server.config.max_request_bytes
        assert queued <= 1024 * 1024  # requests waiting for one client, at most 1 MiB
    finally:
        server.close()
