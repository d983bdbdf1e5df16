"""A running daemon seen from outside: every topic on a real SUB socket, control, SIGHUP."""

from __future__ import annotations

import os
import random
import signal
import time
from pathlib import Path

import msgpack
import zmq

from robotd.control import request
from robotd.telemetry_schema import SCHEMA_VERSION, check_message

from daemon_helpers import running_daemon

TOPICS = {"health", "perception", "asm", "learn", "event"}


def collect(endpoint: str, seconds: float, before_reading=None) -> list[tuple[str, dict]]:
    ctx = zmq.Context()
    sub = ctx.socket(zmq.SUB)
    sub.setsockopt(zmq.LINGER, 0)
    sub.setsockopt(zmq.SUBSCRIBE, b"")
    sub.connect(endpoint)
    time.sleep(0.3)  # the subscription reaches the publisher
    if before_reading is not None:
        before_reading()
    messages: list[tuple[str, dict]] = []
    deadline = time.monotonic() + seconds
    try:
        while time.monotonic() < deadline:
            if sub.poll(100):
                topic, payload = sub.recv_multipart()
                messages.append((topic.decode(), msgpack.unpackb(payload, raw=False)))
    finally:
        sub.close()
        ctx.term()
    return messages


def test_every_topic_arrives_with_the_documented_fields(tmp_path: Path) -> None:
    with running_daemon(tmp_path) as daemon:
        def pause_and_resume() -> None:
            request(daemon.control, {"cmd": "pause"})
            request(daemon.control, {"cmd": "resume"})

        messages = collect(daemon.telemetry, 3.0, pause_and_resume)
        assert daemon.stop()[0] == 0
    seen = {topic for topic, _ in messages}
    assert seen == TOPICS
    seqs: dict[str, list[int]] = {}
    for topic, payload in messages:
        assert payload["v"] == SCHEMA_VERSION
        assert payload["robot"]
        assert check_message(topic, payload, strict=True) == [], (topic, payload)
        seqs.setdefault(topic, []).append(payload["seq"])
    for topic, numbers in seqs.items():
        assert numbers == list(range(numbers[0], numbers[0] + len(numbers))), topic
    health = [p for t, p in messages if t == "health"]
    assert 1 <= len(health) <= 5  # 1 Hz by default over ~3 s
    assert abs(health[-1]["rate_hz"] - 10.0) < 1.5
    kinds = [p["kind"] for t, p in messages if t == "event"]
    assert "paused" in kinds and "resumed" in kinds


def test_a_subscriber_that_never_reads_does_not_slow_the_loop(tmp_path: Path) -> None:
    with running_daemon(tmp_path) as daemon:
        ctx = zmq.Context()
        stalled = ctx.socket(zmq.SUB)
        stalled.setsockopt(zmq.SUBSCRIBE, b"")
        stalled.setsockopt(zmq.RCVHWM, 1)
        stalled.setsockopt(zmq.LINGER, 0)
        stalled.connect(daemon.telemetry)
        try:
            time.sleep(4.0)
            status = request(daemon.control, {"cmd": "status"})
        finally:
            stalled.close()
            ctx.term()
        assert daemon.stop()[0] == 0
    # A send that blocked on the stalled subscriber would stop the loop; a loaded machine
    # only makes it a little late now and then.
    assert status["ok"]
    assert abs(status["rate_hz"] - 10.0) < 2.0
    assert status["overruns"] <= 5


def test_control_fuzz_does_not_stop_the_daemon(tmp_path: Path) -> None:
    rng = random.Random(7)
    with running_daemon(tmp_path) as daemon:
        ctx = zmq.Context()
        dealer = ctx.socket(zmq.DEALER)
        dealer.setsockopt(zmq.LINGER, 0)
        dealer.connect(daemon.control)
        try:
            garbage = [b"", b"\xff" * 100, msgpack.packb([1, 2, 3]), msgpack.packb({"cmd": 5}),
                       msgpack.packb({"cmd": "mode", "mode": "fly"}),
                       msgpack.packb({"cmd": "nope"}), os.urandom(70000)]
            garbage.extend(bytes(rng.getrandbits(8) for _ in range(rng.randrange(1, 64)))
                           for _ in range(150))
            for frame in garbage:
                dealer.send_multipart([b"", frame])
            before = request(daemon.control, {"cmd": "status"}, timeout_s=5.0)
            time.sleep(1.0)
            after = request(daemon.control, {"cmd": "status"}, timeout_s=5.0)
        finally:
            dealer.close()
            ctx.term()
        messages = collect(daemon.telemetry, 1.5)
        assert daemon.stop()[0] == 0
    assert before["ok"] and after["ok"]
    assert after["tick"] > before["tick"] + 5  # still ticking
    assert {t for t, _ in messages} >= {"health", "perception", "asm"}  # still publishing


def test_sighup_reloads_a_valid_config_and_keeps_the_old_one_otherwise(tmp_path: Path) -> None:
    config = tmp_path / "robotd.toml"
    config.write_text("[log]\nlevel = \"info\"\n")
    with running_daemon(tmp_path, config=config) as daemon:
        config.write_text("[tick]\nrate_hz = \"fast\"\n")
        daemon.process.send_signal(signal.SIGHUP)
        time.sleep(0.5)
        assert request(daemon.control, {"cmd": "status"})["target_hz"] == 10.0
        config.write_text("[tick]\nrate_hz = 5\n")
        daemon.process.send_signal(signal.SIGHUP)
        time.sleep(1.5)
        status = request(daemon.control, {"cmd": "status"})
        code, _ = daemon.stop()
        _, err = daemon.process.communicate()
    assert code == 0
    assert status["target_hz"] == 5.0
    assert "keeping the old config" in err and "expected a number" in err
    assert "reloaded" in err


def test_save_and_export_over_the_control_socket(tmp_path: Path) -> None:
    with running_daemon(tmp_path) as daemon:
        # Before the first save, export starts one and says so at once (the tick never
        # waits on the disk); asked again a moment later, it has the file.
        first = request(daemon.control, {"cmd": "export"}, timeout_s=10.0)
        deadline = time.monotonic() + 10.0
        exported = first
        while not exported["ok"] and time.monotonic() < deadline:
            time.sleep(0.2)
            exported = request(daemon.control, {"cmd": "export"}, timeout_s=10.0)
        saved = request(daemon.control, {"cmd": "save"})
        time.sleep(0.5)
        assert daemon.stop()[0] == 0
    assert first["ok"] or "a save has started" in first["error"]
    assert saved["ok"]
    assert exported["ok"] and exported["file"][:4] == (daemon.state_dir / "tables.rbt"
                                                       ).read_bytes()[:4]


def test_sighup_applies_colour_ranges_and_rates_and_names_what_needs_a_restart(
        tmp_path: Path) -> None:
    config = tmp_path / "robotd.toml"
    config.write_text("[log]\nlevel = \"info\"\n")
    blind = "".join(f"[vision.objects.{label}]\nhue_min = 0\nhue_max = 179\nsat_min = 255\n"
                    f"val_min = 255\nmin_area_px = 100000\n" for label in
                    ("box", "goal", "charger"))
    with running_daemon(tmp_path, config=config) as daemon:
        before = [m for t, m in collect(daemon.telemetry, 3.0) if t == "perception"]
        config.write_text(blind + "[telemetry]\nrates_hz = {health = 1.0, perception = 2.0, "
                          "asm = 0.0, learn = 0.0, event = 20.0}\n"
                          "[filter]\nbearing_state_edges_deg = [10.0, 30.0]\n")
        daemon.process.send_signal(signal.SIGHUP)
        time.sleep(1.0)
        after = collect(daemon.telemetry, 3.0)
        assert daemon.stop()[0] == 0
        _, err = daemon.process.communicate()
    assert any(m["detections"] for m in before)  # the default ranges see the box and goal
    perception = [m for t, m in after if t == "perception"]
    assert perception and not any(m["detections"] for m in perception)  # the new ranges
    assert len(perception) <= 8  # 2 Hz now, not 5 Hz
    assert not [t for t, _ in after if t == "asm"]  # rate 0: off
    assert "need a restart" in err and "[filter] bearing_state_edges_deg" in err


def test_a_paused_robot_says_so_on_the_asm_topic(tmp_path: Path) -> None:
    with running_daemon(tmp_path) as daemon:
        running = [m for t, m in collect(daemon.telemetry, 1.5) if t == "asm"]
        assert request(daemon.control, {"cmd": "pause"})["ok"]
        paused = [m for t, m in collect(daemon.telemetry, 2.0) if t == "asm"]
        assert daemon.stop()[0] == 0
    assert running and all(m["status"] != "paused" for m in running)
    assert paused and all(m["status"] == "paused" and m["primitive"] == "stop"
                          for m in paused)
