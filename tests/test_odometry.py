"""Dead reckoning from cumulative wheel distances."""

from __future__ import annotations

import math

import pytest

from robotd.hal.base import Odometry
from robotd.odometry import OdometryIntegrator


def test_first_reading_is_still_then_straight_motion_is_forward() -> None:
    odo = OdometryIntegrator(wheel_base_mm=200.0)
    assert odo.step(Odometry(10.0, 10.0, 0.0)).is_still
    motion = odo.step(Odometry(60.0, 60.0, 0.1))
    assert motion.forward_mm == pytest.approx(50.0)
    assert motion.left_mm == pytest.approx(0.0)
    assert motion.turn_deg == pytest.approx(0.0)


def test_turning_on_the_spot_rotates_without_moving() -> None:
    odo = OdometryIntegrator(wheel_base_mm=200.0)
    odo.step(Odometry(0.0, 0.0, 0.0))
    quarter = math.pi / 2 * 100.0  # each wheel rolls a quarter circle of radius 100 mm
    motion = odo.step(Odometry(-quarter, quarter, 1.0))
    assert motion.turn_deg == pytest.approx(90.0)
    assert abs(motion.forward_mm) < 1e-9 and abs(motion.left_mm) < 1e-9


def test_a_circle_brings_the_pose_back() -> None:
    odo = OdometryIntegrator(wheel_base_mm=200.0)
    odo.step(Odometry(0.0, 0.0, 0.0))
    radius = 500.0
    left = right = 0.0
    steps = 360
    for _ in range(steps):  # a full circle of radius 500 mm, CCW
        left += 2 * math.pi * (radius - 100.0) / steps
        right += 2 * math.pi * (radius + 100.0) / steps
        odo.step(Odometry(left, right, 0.0))
    assert abs(odo.x_mm) < 1.0 and abs(odo.y_mm) < 1.0
    assert abs(odo.heading_deg) < 1e-6


def test_non_finite_readings_are_ignored() -> None:
    odo = OdometryIntegrator(wheel_base_mm=200.0)
    odo.step(Odometry(0.0, 0.0, 0.0))
    assert odo.step(Odometry(float("nan"), 5.0, 0.1)).is_still
    with pytest.raises(ValueError):
        OdometryIntegrator(wheel_base_mm=0.0)
