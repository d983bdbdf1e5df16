"""The sim:// backend honours the HAL contracts: lifecycle, validation, timing."""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import pytest

from robotd.clock import RealClock, SimClock
from robotd.errors import HalError
from robotd.hal import DeviceClosedError, Hal, HalSettings, Outcome, create_camera, create_hal
from robotd.hal.url import HalUrl
from sim_hal.backend import session_params
from sim_hal.world import SceneState


def _hal(url: str = "sim://pbig?seed=3&start=1", clock: SimClock | None = None,
         **settings: object) -> tuple[Hal, SimClock]:
    clock = clock or SimClock()
    return create_hal(url, HalSettings(clock=clock, **settings)), clock  # type: ignore[arg-type]


def test_building_touches_nothing_and_open_close_is_idempotent() -> None:
    hal, _ = _hal()
    assert hal.arena is not None
    for device in hal.devices():
        assert not device.is_open
    with pytest.raises(DeviceClosedError):
        hal.camera.latest()
    hal.open()
    hal.open()  # opening an open device does nothing
    assert all(d.is_open for d in hal.devices())
    hal.close()
    hal.close()
    assert not any(d.is_open for d in hal.devices())
    with pytest.raises(DeviceClosedError):
        hal.drive.odometry()
    hal.drive.stop()  # safe on a closed drive


def test_import_of_the_backend_does_not_load_opencv() -> None:
    code = ("import sys, sim_hal.backend, robotd.hal; "
            "from robotd.hal import create_hal, HalSettings; from robotd.clock import SimClock; "
            "h = create_hal('sim://pbig', HalSettings(clock=SimClock())); "
            "h.drive.open(); h.drive.set_wheel_speeds(1, 1); h.drive.close(); "
            "assert 'cv2' not in sys.modules, 'cv2 imported'")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


@pytest.mark.parametrize(("url", "message"), [
    ("sim://pbig?sede=3", "unknown parameter"),
    ("sim://pbig?seed=-1", "seed=-1 is outside"),
    ("sim://pbig?seed=abc", "not an integer"),
    ("sim://pbig?start=3", "start=3"),
    ("sim://pbig?noise=100", "noise=100"),
    ("sim://pbig?lighting=nan", "lighting=nan"),
    ("sim://pbig?slip=yes", "not a number"),
    ("sim://pbig?battery=1.2", "battery=1.2"),
    ("sim://pbig?physics_hz=10", "physics_hz=10"),
    ("sim://pbig?seed=1&seed=2", "given twice"),
    ("sim://maze", "unknown simulated world"),
    ("sim://pbig/level2", "unknown simulated world"),
])
def test_bad_urls_are_one_line_hal_errors(url: str, message: str) -> None:
    with pytest.raises(HalError, match=message) as info:
        create_hal(url, HalSettings(clock=SimClock()))
    assert "\n" not in str(info.value)
    with pytest.raises(HalError, match=message):
        create_camera(url, HalSettings(clock=SimClock()))


def test_link_pty_goes_to_the_emulated_board_and_refuses_simulated_time() -> None:
    with pytest.raises(HalError, match="cannot run on simulated time"):
        create_hal("sim://pbig?link=pty", HalSettings(clock=SimClock()))
    with pytest.raises(HalError, match="link='usb'"):
        create_hal("sim://pbig?link=usb", HalSettings(clock=RealClock()))


def test_bad_settings_are_hal_errors() -> None:
    with pytest.raises(HalError, match="fps"):
        create_hal("sim://pbig", HalSettings(clock=SimClock(), camera_fps=0.0))
    with pytest.raises(HalError, match="per substep"):
        create_hal("sim://pbig?physics_hz=20", HalSettings(clock=SimClock(),
                                                           max_speed_mm_s=1000.0))


def test_the_drive_watchdog_stops_the_wheels_300_ms_after_the_last_command() -> None:
    hal, clock = _hal("sim://pbig?slip=0&start=1")
    with hal:
        hal.drive.set_wheel_speeds(200.0, 200.0)
        clock.advance(0.29)
        moved = hal.drive.odometry().left_mm
        clock.advance(0.02)  # past 300 ms: the board stops the motors (they ramp down)
        stopped_at = hal.drive.odometry().left_mm
        clock.advance(1.0)
        assert hal.drive.odometry().left_mm == pytest.approx(stopped_at, abs=25.0)
        clock.advance(1.0)
        final = hal.drive.odometry().left_mm
        clock.advance(1.0)
        assert hal.drive.odometry().left_mm == final  # standing still
        assert moved > 0
        # Commands every 0.2 s keep it going.
        for _ in range(10):
            hal.drive.set_wheel_speeds(200.0, 200.0)
            clock.advance(0.2)
        assert hal.drive.odometry().left_mm - final == pytest.approx(200.0 * 2.0, rel=0.1)


def test_odometry_is_cumulative_from_open_across_arena_resets() -> None:
    hal, clock = _hal("sim://pbig?slip=0")
    assert hal.arena is not None
    with hal:
        hal.drive.set_wheel_speeds(100.0, 100.0)
        clock.advance(0.25)
        before = hal.drive.odometry()
        hal.arena.reset(seed=1)
        after = hal.drive.odometry()
        assert (after.left_mm, after.right_mm) == (before.left_mm, before.right_mm)
        assert after.stamp_s == pytest.approx(0.25)
        hal.drive.set_wheel_speeds(100.0, 100.0)
        clock.advance(0.1)
        assert hal.drive.odometry().left_mm > before.left_mm


def test_frames_come_at_the_camera_rate_rendered_only_when_asked(
        monkeypatch: pytest.MonkeyPatch) -> None:
    hal, clock = _hal(camera_fps=15.0, camera_width_px=80, camera_height_px=60)
    with hal:
        renders: list[SceneState] = []
        renderer = hal.camera._renderer  # type: ignore[attr-defined]
        original = renderer.render

        def counting_render(scene: SceneState) -> object:
            renders.append(scene)
            return original(scene)

        monkeypatch.setattr(renderer, "render", counting_render)
        assert hal.camera.latest() is None  # no exposure yet
        clock.advance(1 / 15)
        frame = hal.camera.latest()
        assert frame is not None
        assert (frame.seq, frame.image.shape) == (1, (60, 80, 3))
        assert frame.stamp_s == pytest.approx(1 / 15)
        assert hal.camera.latest() is frame  # not due yet: the same frame, not re-rendered
        clock.advance(1.0)  # 15 exposures pass unread: one render, the newest; 14 dropped
        frame = hal.camera.latest()
        assert frame is not None
        assert frame.seq == 16
        assert frame.stamp_s == pytest.approx(16 / 15)
        assert len(renders) == 2
        # The frame shows the world at its stamp, not at the time it was read.
        assert renders[-1].time_s == pytest.approx(16 / 15, abs=0.011)


def test_a_frame_shows_the_instant_of_its_stamp_when_read_late() -> None:
    hal, clock = _hal("sim://pbig?slip=0&noise=0", camera_width_px=80, camera_height_px=60)
    with hal:
        clock.advance(1 / 15)
        hal.pantilt.set_angles(90.0, -20.0)  # the head swings away right after the exposure
        clock.advance(0.05)  # 10 degrees later, before the next exposure
        late = hal.camera.latest()
        renderer = hal.camera._renderer  # type: ignore[attr-defined]
        now_view = renderer.render(hal.camera._session.world.scene()).copy()  # type: ignore
    prompt_hal, clock2 = _hal("sim://pbig?slip=0&noise=0", camera_width_px=80,
                              camera_height_px=60)
    with prompt_hal:
        clock2.advance(1 / 15)
        prompt = prompt_hal.camera.latest()
    assert late is not None and prompt is not None
    assert late.seq == prompt.seq == 1
    assert np.array_equal(late.image, prompt.image)
    assert not np.array_equal(late.image, now_view)


def test_head_power_and_arena_through_the_devices() -> None:
    hal, clock = _hal("sim://pbig?battery=0.5")
    assert hal.arena is not None
    with hal:
        assert hal.pantilt.set_angles(200.0, 0.0) == (90.0, 0.0)  # the contract clamps
        clock.advance(0.2)
        pan, _ = hal.pantilt.angles()
        assert 0.0 < pan < 90.0  # the servo slews
        status = hal.power.status()
        assert 6.0 < status.voltage_v < 8.4
        assert not status.charging
        assert hal.power.charge_fraction(status) == pytest.approx(0.5, abs=0.06)
        assert hal.arena.outcome() is None
        truth = hal.arena.ground_truth()
        assert truth["stamp_s"] == pytest.approx(0.2)
        hal.arena.reset(options={"box_pose": (1.0, 1.8, 0.0)})
        assert hal.arena.outcome() is Outcome.SUCCESS
        with pytest.raises(HalError, match="unknown reset option"):
            hal.arena.reset(options={"bogus": 1})


def test_two_robots_from_one_seed_see_the_same_frames() -> None:
    def frames() -> list[bytes]:
        hal, clock = _hal("sim://pbig?seed=9&start=2", camera_width_px=80, camera_height_px=60)
        out = []
        with hal:
            for _ in range(5):
                hal.drive.set_wheel_speeds(150.0, 220.0)
                clock.advance(0.1)
                frame = hal.camera.latest()
                assert frame is not None
                out.append(frame.image.tobytes())
        return out

    assert frames() == frames()


def test_a_camera_alone_and_real_time() -> None:
    camera = create_camera("sim://pbig?seed=1", HalSettings(clock=RealClock(), camera_fps=30.0,
                                                            camera_width_px=64,
                                                            camera_height_px=48))
    with camera:
        deadline = time.monotonic() + 2.0
        frame = None
        while frame is None and time.monotonic() < deadline:
            time.sleep(0.02)
            frame = camera.latest()
        assert frame is not None
        assert frame.image.shape == (48, 64, 3)
        assert frame.stamp_s <= time.monotonic()
    camera.close()


def test_closing_the_robot_stops_the_wheels() -> None:
    hal, clock = _hal("sim://pbig?watchdog_ms=0&slip=0")
    assert hal.arena is not None
    hal.open()
    hal.drive.set_wheel_speeds(200.0, 200.0)
    clock.advance(0.5)
    hal.close()
    session = hal.drive._session  # type: ignore[attr-defined]
    assert session.world.wheel_targets_mm_s() == (0.0, 0.0)


def test_the_simulated_head_is_the_configured_one() -> None:
    # Vision computes distances from [camera] height_mm and tilt_deg: the world must agree.
    settings = HalSettings(clock=SimClock(), camera_height_mm=400.0, camera_tilt_deg=-30.0)
    params, _ = session_params(HalUrl.parse("sim://pbig"), settings)
    assert params.world.camera_height_m == pytest.approx(0.4)
    assert params.world.default_tilt_deg == pytest.approx(-30.0)
    hal = create_hal("sim://pbig", settings)
    hal.open()
    try:
        assert hal.pantilt.angles()[1] == pytest.approx(-30.0)  # the head rests there
    finally:
        hal.close()
