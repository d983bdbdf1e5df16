"""Physics invariants: walls hold, kinematics, pushing, jamming, slip, battery."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robotd.hal.bundle import Outcome
from sim_hal.layout import ROOM

from sim_helpers import angle_diff_deg, make_world, run

R = 0.12  # the robot's radius
HALF = 0.10  # half the box's side


@pytest.mark.parametrize("max_speed_m_s", [0.3, 2.0])
@pytest.mark.parametrize(("heading_deg", "corner"), [(45.0, (2.0, 2.0)), (135.0, (0.0, 2.0))])
def test_full_speed_into_a_corner_never_passes_a_wall(max_speed_m_s: float, heading_deg: float,
                                                      corner: tuple[float, float]) -> None:
    world = make_world(slip=1.0, max_speed_m_s=max_speed_m_s,
                       robot_pose=(1.0, 1.0, heading_deg), box_pose=(1.0, 0.3, 0.0))
    limit = max_speed_m_s * 1000.0
    last = world.robot_pose()
    for left, right, seconds in ((limit, limit, 5.0), (limit, 0.8 * limit, 2.0),
                                 (0.8 * limit, limit, 2.0), (limit, limit, 2.0)):
        world.set_wheel_speeds(left, right)
        for _ in range(round(seconds / 0.01)):
            world.step(0.01)
            pose = world.robot_pose()
            assert world.overlaps() == []
            # Less than a wall's thickness per substep, and no overlap at either end: so the
            # robot cannot have jumped through a wall between two substeps either.
            assert math.hypot(pose.x_m - last.x_m, pose.y_m - last.y_m) < 0.03
            assert ROOM.contains(pose.x_m, pose.y_m)
            last = pose
        if seconds == 5.0:  # the straight run ends wedged in the corner
            assert abs(pose.x_m - corner[0]) < R + 0.05
            assert abs(pose.y_m - corner[1]) < R + 0.05
            assert world.bumper


def test_random_driving_keeps_every_body_out_of_every_wall() -> None:
    world = make_world(slip=1.0, seed=5)
    rng = np.random.default_rng(11)
    for _ in range(60):
        left, right = rng.uniform(-300, 300, 2)
        if rng.random() < 0.5:
            left = right = 300.0  # long straight runs reach the walls and the box
        run(world, 0.5, float(left), float(right))
        pose, box = world.robot_pose(), world.box_pose()
        assert ROOM.contains(pose.x_m, pose.y_m)
        assert ROOM.contains(box.x_m, box.y_m)


def test_pose_follows_the_differential_drive_model_with_slip_off() -> None:
    world = make_world(robot_pose=(1.0, 0.6, 0.0), box_pose=(0.25, 1.75, 0.0))
    run(world, 0.5, 100.0, 200.0)  # past the acceleration ramp (0.2 s at 1 m/s^2)
    # With both wheels at speed, the robot turns on a circle of radius b/2 (vr+vl)/(vr-vl).
    radius = 0.2 / 2 * (200 + 100) / (200 - 100)
    p0 = world.robot_pose()
    centre = (p0.x_m - radius * math.sin(p0.heading_rad),
              p0.y_m + radius * math.cos(p0.heading_rad))
    rate = (0.2 - 0.1) / 0.2  # rad/s
    for _ in range(10):
        run(world, 0.1, 100.0, 200.0)
        pose = world.robot_pose()
        assert math.hypot(pose.x_m - centre[0], pose.y_m - centre[1]) == pytest.approx(
            radius, abs=1e-6)
    assert angle_diff_deg(world.robot_pose().heading_rad, p0.heading_rad) == pytest.approx(
        math.degrees(rate * 1.0), abs=1e-4)


def test_odometry_integrates_to_the_true_pose_with_slip_off() -> None:
    world = make_world(robot_pose=(0.5, 0.5, 30.0), box_pose=(1.7, 1.7, 0.0))
    x, y, h = 0.5, 0.5, math.radians(30.0)
    last = world.encoders_mm()
    for speeds in ((150.0, 250.0), (250.0, 250.0), (-100.0, 100.0), (200.0, 120.0)):
        world.set_wheel_speeds(*speeds)
        for _ in range(50):
            world.step(0.01)
            left, right = world.encoders_mm()
            dl, dr = (left - last[0]) / 1000.0, (right - last[1]) / 1000.0
            last = (left, right)
            dh = (dr - dl) / 0.2
            x += (dl + dr) / 2.0 * math.cos(h + dh / 2.0)
            y += (dl + dr) / 2.0 * math.sin(h + dh / 2.0)
            h += dh
    pose = world.robot_pose()
    assert pose.x_m == pytest.approx(x, abs=1e-5)
    assert pose.y_m == pytest.approx(y, abs=1e-5)
    assert angle_diff_deg(pose.heading_rad, h) == pytest.approx(0.0, abs=1e-3)


def test_wheel_slip_makes_odometry_differ_from_the_truth() -> None:
    world = make_world(slip=1.0, seed=2, robot_pose=(1.0, 0.3, 90.0), box_pose=(0.3, 1.7, 0.0))
    run(world, 4.0, 250.0, 250.0)
    left, right = world.encoders_mm()
    pose = world.robot_pose()
    travelled_mm = math.hypot(pose.x_m - 1.0, pose.y_m - 0.3) * 1000.0
    odometry_mm = (left + right) / 2.0
    assert abs(travelled_mm - odometry_mm) > 1.0
    assert abs(travelled_mm - odometry_mm) < 0.1 * odometry_mm  # slip, not a different robot
    assert abs(angle_diff_deg(pose.heading_rad, math.pi / 2)) > 0.01


def test_acceleration_is_limited() -> None:
    world = make_world(robot_pose=(1.0, 0.5, 90.0), box_pose=(0.3, 1.7, 0.0))
    world.set_wheel_speeds(300.0, 300.0)
    world.step(0.1)
    left, _ = world.encoders_mm()
    assert left == pytest.approx(0.5 * 1.0 * 0.1**2 * 1000.0, rel=0.15)  # v = a t, s = a t^2 / 2


def test_a_pushed_box_moves_with_the_robot_and_stops_at_the_wall() -> None:
    world = make_world(robot_pose=(1.0, 0.4, 90.0), box_pose=(1.0, 1.0, 0.0))  # box ahead
    run(world, 2.5, 200.0, 200.0)
    robot, box = world.robot_pose(), world.box_pose()
    assert world.pushing_box
    assert box.y_m > 1.05  # it moved ...
    assert box.y_m - robot.y_m == pytest.approx(R + HALF, abs=2e-3)  # ... in front of the robot
    assert box.x_m == pytest.approx(1.0, abs=1e-6)  # a centred push goes straight
    run(world, 6.0, 200.0, 200.0)
    robot, box = world.robot_pose(), world.box_pose()
    assert box.y_m == pytest.approx(2.0 - HALF, abs=1e-4)  # flush against the north wall
    assert robot.y_m == pytest.approx(2.0 - 2 * HALF - R, abs=1e-3)  # jammed box blocks robot
    assert world.bumper
    assert world.outcome() is Outcome.SUCCESS  # and it is in the goal


def test_a_jammed_box_blocks_the_robot_while_its_wheels_spin() -> None:
    world = make_world(robot_pose=(1.5, 1.0, 0.0), box_pose=(1.9, 1.0, 0.0))  # box at east wall
    run(world, 2.5, 200.0, 200.0)
    before = world.robot_pose()
    enc_before = world.encoders_mm()
    run(world, 1.0, 200.0, 200.0)
    after = world.robot_pose()
    assert after.x_m == pytest.approx(before.x_m, abs=1e-6)
    assert world.box_pose().x_m == pytest.approx(2.0 - HALF, abs=1e-6)
    assert world.encoders_mm()[0] - enc_before[0] == pytest.approx(200.0, rel=1e-6)
    assert world.bumper
    assert world.bumper_sides == (True, True)


def test_an_off_centre_push_turns_the_box() -> None:
    # The robot meets the box left of its centre line: the box turns clockwise and slides right.
    world = make_world(robot_pose=(1.0, 0.5, 90.0), box_pose=(1.08, 1.0, 0.0))
    run(world, 3.0, 200.0, 200.0)
    box = world.box_pose()
    assert box.heading_deg < -5.0
    assert box.x_m > 1.08
    mirrored = make_world(robot_pose=(1.0, 0.5, 90.0), box_pose=(0.92, 1.0, 0.0))
    run(mirrored, 3.0, 200.0, 200.0)
    assert mirrored.box_pose().heading_deg == pytest.approx(-box.heading_deg, abs=1e-6)


def test_a_box_pushed_into_a_wall_at_an_angle_swings_flat_against_it() -> None:
    world = make_world(robot_pose=(1.4, 1.0, 0.0), box_pose=(1.7, 1.0, 25.0))
    run(world, 5.0, 150.0, 150.0)
    box = world.box_pose()
    assert abs(((box.heading_deg + 45.0) % 90.0) - 45.0) < 2.0  # a side lies on the wall
    assert box.x_m == pytest.approx(2.0 - HALF, abs=5e-3)


def test_the_bumper_side_shows_where_the_wall_is() -> None:
    world = make_world(robot_pose=(1.0, 1.6, 60.0), box_pose=(0.3, 0.3, 0.0))
    run(world, 3.0, 200.0, 200.0)  # the north wall is ahead and to the left
    assert world.bumper_sides == (True, False)


def test_the_battery_drains_with_motion_and_charges_on_the_dock() -> None:
    idle = make_world(robot_pose=(1.0, 1.0, 0.0), box_pose=(0.3, 0.3, 0.0))
    moving = make_world(robot_pose=(1.0, 1.0, 0.0), box_pose=(0.3, 0.3, 0.0))
    run(idle, 30.0, 0.0, 0.0, check_every_step=False)
    run(moving, 30.0, 300.0, -300.0, check_every_step=False)  # turning on the spot
    assert 1.0 > idle.charge_fraction > moving.charge_fraction
    assert moving.battery_voltage_v < idle.battery_voltage_v
    docked = make_world(robot_pose=(1.85, 0.55, 5.0), box_pose=(0.3, 0.3, 0.0), battery=0.5)
    assert docked.charging
    run(docked, 30.0, 0.0, 0.0, check_every_step=False)
    assert docked.charge_fraction > 0.5
    assert not idle.charging


def test_a_flat_battery_stops_the_motors() -> None:
    world = make_world(robot_pose=(1.0, 1.0, 0.0), box_pose=(0.3, 0.3, 0.0), battery=0.0)
    run(world, 1.0, 200.0, 200.0)
    assert world.robot_pose().x_m == pytest.approx(1.0)
