"""The device base classes: lifecycle, idempotent close, validation written once."""

from __future__ import annotations

import math

import pytest

from robotd.hal.base import (
    Camera,
    DeviceClosedError,
    Drive,
    Frame,
    Odometry,
    PanTilt,
    PanTiltLimits,
    Power,
    PowerStatus,
)
from robotd.hal.bundle import Hal


class RecordingDrive(Drive):
    def __init__(self) -> None:
        super().__init__(wheel_base_mm=200.0, max_speed_mm_s=300.0)
        self.sent: list[tuple[float, float]] = []
        self.opens = self.closes = 0

    def _open(self) -> None:
        self.opens += 1

    def _close(self) -> None:
        self.closes += 1

    def _set_wheel_speeds(self, left_mm_s: float, right_mm_s: float) -> None:
        self.sent.append((left_mm_s, right_mm_s))

    def _odometry(self) -> Odometry:
        return Odometry(0.0, 0.0, 0.0)


class RecordingHead(PanTilt):
    def __init__(self) -> None:
        super().__init__(limits=PanTiltLimits(-90, 90, -45, 20))
        self.target = (0.0, 0.0)

    def _open(self) -> None:
        pass

    def _close(self) -> None:
        pass

    def _set_angles(self, pan_deg: float, tilt_deg: float) -> None:
        self.target = (pan_deg, tilt_deg)

    def _angles(self) -> tuple[float, float]:
        return self.target


class NullCamera(Camera):
    def _open(self) -> None:
        pass

    def _close(self) -> None:
        pass

    def _latest(self) -> Frame | None:
        return None


class FixedPower(Power):
    def _open(self) -> None:
        pass

    def _close(self) -> None:
        pass

    def _status(self) -> PowerStatus:
        return PowerStatus(7.2, False, 0.0)


def test_nothing_is_touched_before_open_and_close_is_idempotent() -> None:
    drive = RecordingDrive()
    assert drive.opens == 0 and not drive.is_open
    with pytest.raises(DeviceClosedError):
        drive.odometry()
    drive.stop()  # safe on a closed device
    with drive:
        assert drive.is_open and drive.opens == 1
        drive.open()
        assert drive.opens == 1
    drive.close()
    drive.close()
    assert drive.closes == 1


def test_speeds_are_clamped_and_must_be_finite() -> None:
    drive = RecordingDrive()
    drive.open()
    assert drive.set_wheel_speeds(500.0, -999.0) == (300.0, -300.0)
    for bad in (math.nan, math.inf):
        with pytest.raises(ValueError, match="finite"):
            drive.set_wheel_speeds(bad, 0.0)
    assert drive.sent == [(300.0, -300.0)]
    drive.stop()
    assert drive.sent[-1] == (0.0, 0.0)


def test_head_angles_are_clamped_to_the_limits() -> None:
    head = RecordingHead()
    head.open()
    assert head.set_angles(120.0, -80.0) == (90.0, -45.0)
    assert head.angles() == (90.0, -45.0)
    with pytest.raises(ValueError):
        head.set_angles(math.nan, 0.0)


def test_invalid_settings_are_refused() -> None:
    with pytest.raises(ValueError):
        NullCamera(width_px=0)
    with pytest.raises(ValueError):
        NullCamera(hfov_deg=180.0)
    with pytest.raises(ValueError):
        PanTiltLimits(pan_min_deg=10.0, pan_max_deg=0.0)
    with pytest.raises(ValueError):
        FixedPower(empty_v=9.0, full_v=8.0)


def test_charge_fraction_is_clamped() -> None:
    power = FixedPower(empty_v=6.0, full_v=8.4)
    assert power.charge_fraction(PowerStatus(7.2, False, 0.0)) == pytest.approx(0.5)
    assert power.charge_fraction(PowerStatus(9.0, True, 0.0)) == 1.0
    assert power.charge_fraction(PowerStatus(5.0, False, 0.0)) == 0.0


def test_the_bundle_stops_the_wheels_and_closes_everything_twice_safely() -> None:
    drive = RecordingDrive()
    hal = Hal("test://", NullCamera(), RecordingHead(), drive, FixedPower())
    with hal:
        assert all(d.is_open for d in hal.devices())
        drive.set_wheel_speeds(100.0, 100.0)
    assert drive.sent[-1] == (0.0, 0.0)
    assert not any(d.is_open for d in hal.devices())
    hal.close()
    assert drive.closes == 1
    assert hal.faults() == {}
