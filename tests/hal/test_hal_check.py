"""``robotd hal check``: one line per check, exit 1 on a failure, on the emulator and sim://."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from robotd import cli
from robotd.hal import check
from sim_hal.firmware import KinematicPlant
from sim_hal.pty_link import PtyBoard


@pytest.fixture
def quick(monkeypatch) -> None:
    # The real check turns each wheel 0.3 s per direction and films for 1 s: shortened here
    # (the thresholds are relative to what was commanded, so they still apply).
    monkeypatch.setattr(check, "WHEEL_TIME_S", 0.15)
    monkeypatch.setattr(check, "SETTLE_S", 0.12)
    monkeypatch.setattr(check, "CAMERA_TIME_S", 0.5)


@pytest.fixture
def video(tmp_path) -> str:
    path = tmp_path / "cam.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"MJPG"), 15.0, (320, 240))
    for index in range(30):
        writer.write(np.full((240, 320, 3), index * 5, np.uint8))
    writer.release()
    return f"file://{path}?loop=1"


class LeftWheelStuck(KinematicPlant):
    """A robot whose left motor is unplugged."""

    def set_wheel_speeds(self, left_mm_s: float, right_mm_s: float) -> None:
        super().set_wheel_speeds(0.0, right_mm_s)


def test_all_checks_pass_on_the_emulator(quick, video, capsys) -> None:
    with PtyBoard(KinematicPlant(servo_deg_s=2000.0)) as board:
        code = cli.main(["hal", "check", "--hal", f"serial://{board.path}", "--camera", video])
    lines = capsys.readouterr().out.splitlines()
    assert code == 0, lines
    names = [line[6:17].strip() for line in lines[:-1]]
    assert names == ["open body", "open camera", "ping", "status", "pantilt", "wheel left",
                     "wheel right", "camera"]
    assert all(line.startswith("PASS  ") for line in lines[:-1])
    assert "protocol v1" in lines[2] and "board watchdog 300 ms" in lines[2]
    assert lines[-1] == "all checks passed: 8/8"


def test_a_stuck_wheel_fails_its_check_and_the_exit_code(quick, video, capsys) -> None:
    with PtyBoard(LeftWheelStuck(servo_deg_s=2000.0)) as board:
        code = cli.main(["hal", "check", "--hal", f"serial://{board.path}", "--camera", video,
                         "--json"])
    report = json.loads(capsys.readouterr().out)
    assert code == 1 and report["ok"] is False
    by_name = {c["name"]: c for c in report["checks"]}
    assert not by_name["wheel left"]["ok"]
    assert "did not turn" in by_name["wheel left"]["detail"]
    assert by_name["wheel right"]["ok"] and by_name["camera"]["ok"]
    assert by_name["wheel right"]["data"]["forward_mm"] > 5


def test_on_the_simulator_with_json(quick, capsys) -> None:
    code = cli.main(["hal", "check", "--hal", "sim://pbig?seed=1", "--json"])
    report = json.loads(capsys.readouterr().out)
    assert code == 0, report
    assert report["hal"] == "sim://pbig?seed=1"
    assert [c["name"] for c in report["checks"]][-1] == "camera"
    camera = report["checks"][-1]
    assert camera["data"]["size"] == "320x240"
    assert 10.0 <= camera["data"]["fps"] <= 20.0


def test_a_missing_board_still_checks_the_camera(quick, tmp_path, video, capsys) -> None:
    code = cli.main(["hal", "check", "--hal", f"serial://{tmp_path}/ttyGONE", "--camera", video])
    lines = capsys.readouterr().out.splitlines()
    assert code == 1
    assert lines[0].startswith("FAIL  open body") and "No such file or directory" in lines[0]
    assert lines[1].startswith("PASS  open camera")
    assert lines[2].startswith("PASS  camera")
    assert lines[-1] == "FAILED: 2/3"


def test_a_board_that_never_answers_fails_the_head_too(quick, video, capsys) -> None:
    # The serial backend reports the commanded angles while it has no status: that must not
    # pass for a head that moved.
    import os
    import threading

    controller, device = os.openpty()
    stop = threading.Event()

    def swallow() -> None:  # read everything, answer nothing
        while not stop.is_set():
            try:
                os.read(controller, 4096)
            except OSError:
                return

    reader = threading.Thread(target=swallow, daemon=True)
    reader.start()
    try:
        code = cli.main(["hal", "check", "--hal", f"serial://{os.ttyname(device)}",
                         "--camera", video, "--json"])
    finally:
        stop.set()
        os.close(device)
        os.close(controller)
        reader.join(timeout=2)
    report = json.loads(capsys.readouterr().out)
    by_name = {c["name"]: c for c in report["checks"]}
    assert code == 1
    assert not by_name["ping"]["ok"]
    assert not by_name["pantilt"]["ok"]
    assert "no measured angles" in by_name["pantilt"]["detail"]


def test_a_bad_url_is_a_one_line_usage_error(capsys) -> None:
    code = cli.main(["hal", "check", "--hal", "serial:///dev/ttyUSB0?baud=7"])
    captured = capsys.readouterr()
    assert code == 2
    assert captured.out == ""
    assert captured.err.count("\n") == 1 and "baud=7" in captured.err
