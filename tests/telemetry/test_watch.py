"""``robotd watch``, ``record`` and ``replay`` as real subprocesses against a publisher here."""

from __future__ import annotations

import contextlib
import json
import os
import pty
import select
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator

import msgpack
import pytest
import zmq

from robotd.clock import SimClock
from robotd.telemetry_record import RecordingReader, RecordingWriter
from robotd.telemetry_schema import TOPICS, example_fields
from robotd.watch_view import FleetView, json_line, to_jsonable

from tlm_helpers import make_publisher

PROCESS_TIMEOUT_S = 60.0  # generous: a loaded CI machine starts Python slowly


# `python -m robotd`, with SIGINT at Python's default as a foreground job has it: a shell that
# runs the suite in the background (`make test &`) starts it with SIGINT ignored, the children
# inherit that and Python keeps it, and the Ctrl-C tests below would wait for nothing.
_FOREGROUND_ROBOTD = ("import runpy, signal; "
                      "signal.signal(signal.SIGINT, signal.default_int_handler); "
                      "runpy.run_module('robotd', run_name='__main__', alter_sys=True)")


def robotd(*args: str, **kwargs) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", _FOREGROUND_ROBOTD, *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kwargs)


def publish_until_done(proc: subprocess.Popen, publishers, clock: SimClock,
                       stop_after_s: float | None = None) -> tuple[int, str, str]:
    """Publish every topic every 10 ms (one simulated tick each) until ``proc`` exits."""
    start = time.monotonic()
    try:
        while proc.poll() is None:
            if time.monotonic() - start > PROCESS_TIMEOUT_S:
                raise AssertionError("the subprocess did not finish")
            if stop_after_s is None or time.monotonic() - start < stop_after_s:
                clock.advance(0.1)
                for publisher in publishers:
                    for topic in ("health", "perception", "asm", "learn"):
                        publisher.publish(topic, example_fields(topic))
                    if int(clock.monotonic() * 10) % 7 == 0:
                        publisher.event("saved", "tables saved")
            time.sleep(0.01)
        out, err = proc.communicate(timeout=PROCESS_TIMEOUT_S)
        return proc.returncode, out, err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@pytest.fixture
def two_robots(clock):
    first = make_publisher(clock)
    second = make_publisher(clock)
    second.robot_id = "r2"
    yield first, second
    first.close()
    second.close()


def test_watch_json_decodes_every_topic(publisher, clock):
    proc = robotd("watch", publisher.endpoint, "--json", "--count", "40", "--timeout", "10")
    code, out, err = publish_until_done(proc, [publisher], clock)
    assert code == 0, err
    lines = out.splitlines()
    assert len(lines) == 40
    records = [json.loads(line) for line in lines]
    assert {r["topic"] for r in records} >= {"health", "perception", "asm", "learn"}
    for record in records:
        assert record["topic"] in TOPICS and record["msg"]["v"] == 1
        assert record["msg"]["robot"] == "r1" and isinstance(record["recv_t"], float)
    perception = next(r["msg"] for r in records if r["topic"] == "perception")
    assert set(perception["beliefs"]["box"]) == {"$b64"}  # bytes, as documented


def test_watch_shows_a_fleet_through_one_socket(two_robots, clock):
    first, second = two_robots
    proc = robotd("watch", first.endpoint, second.endpoint, "--json", "--count", "40",
                  "--timeout", "10")
    code, out, err = publish_until_done(proc, [first, second], clock)
    assert code == 0, err
    assert {json.loads(line)["msg"]["robot"] for line in out.splitlines()} == {"r1", "r2"}


def test_watch_finds_a_daemon_by_its_state_dir(two_robots, clock, tmp_path):
    # endpoints.json as a daemon writes it (with this process standing in as its pid)
    first, second = two_robots
    state = tmp_path / "state"
    state.mkdir()
    (state / "endpoints.json").write_text(json.dumps(
        {"pid": os.getpid(), "telemetry": second.endpoint, "control": "x", "robot": "r2"}))
    proc = robotd("watch", first.endpoint, "--state-dir", str(state), "--json", "--count",
                  "40", "--timeout", "10")
    code, out, err = publish_until_done(proc, [first, second], clock)
    assert code == 0, err
    assert {json.loads(line)["msg"]["robot"] for line in out.splitlines()} == {"r1", "r2"}


def test_watch_topic_filter_and_plain_lines(publisher, clock):
    proc = robotd("watch", publisher.endpoint, "--topic", "event", "--topic", "asm",
                  "--count", "6", "--timeout", "10")
    code, out, err = publish_until_done(proc, [publisher], clock)
    assert code == 0, err
    lines = out.splitlines()
    assert len(lines) == 6
    for line in lines:
        stamp, robot, topic, rest = line.split(" ", 3)
        assert len(stamp) == 12 and stamp[2] == ":" and robot == "r1"
        assert topic in ("event", "asm"), line
        if topic == "asm":
            assert rest.startswith("task push_box dbm box_ahead->approach_box")


def test_watch_on_a_terminal_redraws_a_table_in_place(publisher, clock):
    master, slave = pty.openpty()
    proc = subprocess.Popen([sys.executable, "-m", "robotd", "watch", publisher.endpoint,
                             "--count", "30", "--timeout", "10"],
                            stdout=slave, stderr=subprocess.PIPE, text=True)
    os.close(slave)
    screen = b""
    try:
        start = time.monotonic()
        while proc.poll() is None and time.monotonic() - start < PROCESS_TIMEOUT_S:
            clock.advance(0.1)
            for topic in ("health", "asm"):
                publisher.publish(topic, example_fields(topic))
            while select.select([master], [], [], 0.01)[0]:
                try:
                    screen += os.read(master, 65536)
                except OSError:
                    break
        assert proc.wait(timeout=PROCESS_TIMEOUT_S) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.communicate()
        os.close(master)
    text = screen.decode(errors="replace")
    assert "\x1b[H" in text  # cursor home: redrawn in place, not scrolled
    assert "ROBOT" in text and "approach_box" in text and "10.0 Hz" in text


def test_watch_gives_up_after_its_timeout(tmp_path):
    start = time.monotonic()
    proc = robotd("watch", f"tcp://127.0.0.1:{free_port()}", "--timeout", "0.3")
    _out, err = proc.communicate(timeout=PROCESS_TIMEOUT_S)
    assert proc.returncode == 1
    assert err == "robotd: error: no telemetry for 0.3 s\n"
    assert time.monotonic() - start < 10


@pytest.mark.parametrize(("args", "error"), [
    (["watch", "tcp://127.0.0.1"], "bad endpoint 'tcp://127.0.0.1'"),
    (["watch", "tcp://*:5555"], "connect needs a host"),
    (["watch", "--topic", "gossip"], "unknown topic 'gossip'"),
    (["watch", "--count", "0"], "--count must be at least 1"),
    (["watch", "--timeout", "-1"], "--timeout must be positive"),
    (["record", "x.rtlm", "udp://a:1"], "bad endpoint"),
    (["replay", "missing.rtlm"], "cannot open missing.rtlm"),
    (["replay", "/dev/null"], "not a robotd telemetry recording"),
    (["replay", "/dev/null", "--speed", "2"], "--speed is the time scale of --publish"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, args, error):
    proc = robotd(*args, cwd=tmp_path)
    _out, err = proc.communicate(timeout=PROCESS_TIMEOUT_S)
    assert proc.returncode == 2, err
    assert err.startswith("robotd: error: ") and error in err
    assert err.count("\n") == 1


def test_record_then_replay_gives_back_every_message(publisher, clock, tmp_path):
    path = tmp_path / "run.rtlm"
    proc = robotd("record", str(path), publisher.endpoint, "--count", "25")
    code, _, err = publish_until_done(proc, [publisher], clock)
    assert code == 0, err
    assert "recorded 25 messages" in err
    with RecordingReader(path) as reader:
        recorded = list(reader)
    assert len(recorded) == 25
    assert all(msgpack.unpackb(r.payload)["robot"] == "r1" for r in recorded)
    rel = [r.rel_s for r in recorded]
    assert rel == sorted(rel)

    replay = robotd("replay", str(path), "--json")
    out, err = replay.communicate(timeout=PROCESS_TIMEOUT_S)
    assert replay.returncode == 0, err
    lines = [json.loads(line) for line in out.splitlines()]
    assert [(x["topic"], x["msg"]["seq"]) for x in lines] == [
        (r.topic, msgpack.unpackb(r.payload)["seq"]) for r in recorded]

    plain = robotd("replay", str(path))
    out, err = plain.communicate(timeout=PROCESS_TIMEOUT_S)
    assert plain.returncode == 0 and len(out.splitlines()) == 25


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_ends_record_cleanly_and_everything_is_flushed(publisher, clock, tmp_path,
                                                                signum):
    path = tmp_path / "run.rtlm"
    proc = robotd("record", str(path), publisher.endpoint)
    start = time.monotonic()
    try:
        while time.monotonic() - start < PROCESS_TIMEOUT_S:
            clock.advance(0.1)
            publisher.publish("asm", example_fields("asm"))
            time.sleep(0.01)
            if path.exists() and path.stat().st_size > 0 and time.monotonic() - start > 1.0:
                break
        sent = publisher.stats["sent"]
        time.sleep(0.2)  # let the last ones arrive
        proc.send_signal(signum)
        _out, err = proc.communicate(timeout=PROCESS_TIMEOUT_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    count = int(err.split("recorded ")[1].split(" ")[0])
    with RecordingReader(path) as reader:
        assert len(list(reader)) == count
    assert 0 < count <= sent


def test_record_keeps_an_existing_file_unless_forced(tmp_path, publisher, clock):
    path = tmp_path / "run.rtlm"
    path.write_bytes(b"precious")
    proc = robotd("record", str(path), publisher.endpoint, "--count", "1")
    _out, err = proc.communicate(timeout=PROCESS_TIMEOUT_S)
    assert proc.returncode == 2 and "exists (use --force" in err
    assert path.read_bytes() == b"precious"
    proc = robotd("record", str(path), publisher.endpoint, "--count", "1", "--force")
    code, _, err = publish_until_done(proc, [publisher], clock)
    assert code == 0, err


@contextlib.contextmanager
def replaying(zctx: zmq.Context, path, endpoint: str, *args: str
              ) -> Iterator[tuple[subprocess.Popen, zmq.Socket]]:
    """`robotd replay PATH --publish ENDPOINT`, and a SUB socket on it; both ended after."""
    proc = robotd("replay", str(path), "--publish", endpoint, *args)
    sub = zctx.socket(zmq.SUB)
    sub.setsockopt(zmq.LINGER, 0)
    sub.setsockopt(zmq.SUBSCRIBE, b"")
    sub.connect(endpoint)
    try:
        yield proc, sub
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        sub.close()


def test_replay_of_a_damaged_recording_prints_what_is_good_then_fails(tmp_path):
    path = tmp_path / "run.rtlm"
    with RecordingWriter(path, endpoints=[], created_t=0.0) as writer:
        for i in range(5):
            writer.write(1.0 + i, float(i), "asm", msgpack.packb({"robot": "r1", "seq": i}))
    data = bytearray(path.read_bytes())
    data[-3] ^= 0xFF
    path.write_bytes(bytes(data))
    proc = robotd("replay", str(path), "--json")
    out, err = proc.communicate(timeout=PROCESS_TIMEOUT_S)
    assert proc.returncode == 2
    assert [json.loads(x)["msg"]["seq"] for x in out.splitlines()] == [0, 1, 2, 3]
    assert "corrupt record" in err and "after 4 messages" in err and err.count("\n") == 1


def test_replay_republishes_with_the_original_timing_scaled(tmp_path, zctx):
    path = tmp_path / "run.rtlm"
    with RecordingWriter(path, endpoints=[], created_t=0.0) as writer:
        for i in range(10):
            writer.write(1.0 + i, i * 0.1, "health", msgpack.packb({"robot": "r9", "seq": i}))
    arrivals: list[tuple[float, int]] = []
    with replaying(zctx, path, f"tcp://127.0.0.1:{free_port()}", "--speed", "2") as (proc, sub):
        deadline = time.monotonic() + PROCESS_TIMEOUT_S
        while len(arrivals) < 10 and time.monotonic() < deadline:
            if sub.poll(100):
                _topic, payload = sub.recv_multipart()
                arrivals.append((time.monotonic(), msgpack.unpackb(payload)["seq"]))
        _out, err = proc.communicate(timeout=PROCESS_TIMEOUT_S)
    assert proc.returncode == 0, err
    assert [seq for _, seq in arrivals] == list(range(10))
    span_s = arrivals[-1][0] - arrivals[0][0]
    assert 0.3 < span_s < 1.2  # 0.9 s of recording at twice the speed: 0.45 s


def test_replay_on_ipc_removes_its_socket_file(tmp_path, zctx):
    path = tmp_path / "run.rtlm"
    with RecordingWriter(path, endpoints=[], created_t=0.0) as writer:
        writer.write(1.0, 0.0, "health", msgpack.packb({"robot": "r9", "seq": 1}))
    socket_file = tmp_path / "replay.sock"
    with replaying(zctx, path, f"ipc://{socket_file}") as (proc, sub):
        assert sub.poll(int(PROCESS_TIMEOUT_S * 1000)), "nothing replayed"
        assert msgpack.unpackb(sub.recv_multipart()[1])["seq"] == 1
        _out, err = proc.communicate(timeout=PROCESS_TIMEOUT_S)
    assert proc.returncode == 0, err
    assert not socket_file.exists()  # libzmq leaves it behind: the replay removes it


def test_json_mapping_and_the_fleet_table():
    assert to_jsonable({"b": b"\x00\x01", "nan": float("nan"), 3: (1, 2.5)}) == {
        "b": {"$b64": "AAE="}, "nan": None, "3": [1, 2.5]}
    assert to_jsonable(msgpack.ExtType(5, b"x")) == {"$repr": "ExtType(code=5, data=b'x')"}
    assert json.loads(json_line("asm", 1.5, None, "not msgpack")) == {
        "topic": "asm", "recv_t": 1.5, "error": "not msgpack"}
    view = FleetView()
    for seq in (1, 2, 5):  # seq 3 and 4 never arrived
        view.update("asm", {"robot": "r1", "seq": seq, **example_fields("asm")}, now_s=10.0)
    view.update("health", {"robot": "r1", "seq": 1, **example_fields("health")}, now_s=10.0)
    view.update("event", {"robot": "r2", "seq": 1, **example_fields("event")}, now_s=5.0)
    rows = {row[0]: row for row in view.rows(now_s=10.5)}
    assert rows["r1"][2:6] == ("10.0 Hz", "push_box", "approach_box", "moveFFL")
    assert rows["r1"][6] == "7.82 V 76%" and rows["r1"][8] == "2"  # two messages lost
    assert rows["r2"][1] == "5.5s STALE" and rows["r2"][-1].startswith("fault: camera")
    screen = view.render(now_s=10.5, width=60)
    assert all(len(line) <= 60 for line in screen.splitlines())
    # health.faults names each device; the view says a shared fault once
    link = "serial: no reply for 0.5 s (reconnecting)"
    view.update("health", {"robot": "r1", "seq": 2, **example_fields("health"),
                           "faults": {"power": link, "drive": link, "camera": "gone"}},
                now_s=10.6)
    assert "drive+power: " + link + "; camera: gone" in view.rows(now_s=10.6)[0]


def test_ctrl_c_ends_watch_cleanly(publisher, clock):
    proc = robotd("watch", publisher.endpoint)
    try:
        start = time.monotonic()
        while time.monotonic() - start < 1.0:  # it is running and receiving
            clock.advance(0.1)
            publisher.publish("asm", example_fields("asm"))
            time.sleep(0.01)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=PROCESS_TIMEOUT_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    assert err == "" and " asm task push_box" in out


def test_the_fleet_table_forgets_a_restarted_daemons_old_run_and_cleans_control_chars():
    view = FleetView()
    for seq in (40, 41):
        view.update("asm", {"robot": "r1", "seq": seq, **example_fields("asm")}, now_s=1.0)
        view.update("health", {"robot": "r1", "seq": seq, **example_fields("health")}, now_s=1.0)
    view.update("event", {"robot": "r1", "seq": 9, **example_fields("event"),
                          "kind": "stopped", "message": "robotd stopped\n\x1b[2J"}, now_s=1.0)
    row = view.rows(now_s=1.0)[0]
    assert row[-1] == "stopped: robotd stopped??[2J"  # one line, no escape sequence
    view.update("health", {"robot": "r1", "seq": 1, **example_fields("health")}, now_s=2.0)
    assert view.rows(now_s=2.0)[0][-1] == "-"  # restarted: the old run's last event is gone
    view.update("health", {"robot": "r1", "seq": 2, **example_fields("health")}, now_s=3.0)
    view.update("asm", {"robot": "r1", "seq": 0, **example_fields("asm")}, now_s=3.0)
    row = view.rows(now_s=3.0)[0]
    assert row[3] == "push_box" and row[8] == "0"  # nothing counted lost across the restart


def test_a_plain_line_shows_a_time_no_clock_can_show_as_a_number() -> None:
    from robotd.watch_view import plain_line

    for recv_t in (1e300, float("nan"), -1e30):
        line = plain_line("health", recv_t, {"robot": "r1"})
        assert line.startswith(f"t={recv_t!r} r1 health")
