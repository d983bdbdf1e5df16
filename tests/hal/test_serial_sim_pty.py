"""``sim://pbig?link=pty``: the simulated world driven through the real serial backend."""

from __future__ import annotations

import pytest

from robotd.clock import SimClock
from robotd.errors import HalError
from robotd.hal import check
from robotd.hal.registry import HalSettings
from robotd.hal.serial_board import SerialDrive
from robotd.hal.url import HalUrl
from sim_hal.pty_robot import create_pty_robot


def test_the_world_moves_through_the_pty_and_the_camera_sees_it(settings, fast_timing,
                                                                 wait_for) -> None:
    hal = create_pty_robot(HalUrl.parse("sim://pbig?link=pty&seed=2&noise=0"), settings,
                           timing=fast_timing)
    assert isinstance(hal.drive, SerialDrive)
    with hal:
        assert hal.arena is not None
        start = hal.arena.ground_truth()["robot"]
        assert wait_for(lambda: hal.camera.latest() is not None)
        first = hal.camera.latest()
        for _ in range(30):  # about 0.6 s of driving, re-commanded as the tick does
            hal.drive.set_wheel_speeds(150.0, 150.0)
            wait_for(lambda: False, 0.02)
        hal.drive.stop()
        assert wait_for(lambda: hal.drive.odometry().left_mm > 40)
        moved = hal.arena.ground_truth()["robot"]
        assert (moved["x_m"], moved["y_m"]) != (start["x_m"], start["y_m"])
        frame = hal.camera.latest()
        assert frame.seq > first.seq and frame.image.shape == (240, 320, 3)
        assert hal.faults() == {}
        assert 6.0 < hal.power.status().voltage_v < 9.0


def test_hal_check_passes_on_it(settings, fast_timing, monkeypatch) -> None:
    monkeypatch.setattr(check, "WHEEL_TIME_S", 0.15)
    monkeypatch.setattr(check, "SETTLE_S", 0.12)
    monkeypatch.setattr(check, "CAMERA_TIME_S", 0.5)
    hal = create_pty_robot(HalUrl.parse("sim://pbig?link=pty"), settings, timing=fast_timing)
    with hal:
        results = check.Checker(hal).run()
    assert [r.name for r in results if not r.ok] == []
    assert "protocol v1" in results[0].detail


def test_it_refuses_simulated_time_and_bad_parameters(settings) -> None:
    with pytest.raises(HalError, match="drop --fast"):
        create_pty_robot(HalUrl.parse("sim://pbig?link=pty"), HalSettings(clock=SimClock()))
    with pytest.raises(HalError, match="not one of"):
        create_pty_robot(HalUrl.parse("sim://pbig?link=tcp"), settings)
    with pytest.raises(HalError, match="unknown parameter"):
        create_pty_robot(HalUrl.parse("sim://pbig?link=pty&sped=2"), settings)
