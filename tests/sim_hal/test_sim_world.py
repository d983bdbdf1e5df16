"""The world's API: episodes, options, outcomes, determinism."""

from __future__ import annotations

import json
import math

import pytest

from robotd.errors import HalError
from robotd.hal.bundle import Outcome
from sim_hal.errors import SimInputError
from sim_hal.layout import RANDOM_BOX_REGION, RANDOM_ROBOT_REGION, START_POSES
from sim_hal.world import World, WorldParams

from sim_helpers import make_world, run


def _drive_pattern(world: World) -> list[tuple[float, ...]]:
    trace: list[tuple[float, ...]] = []
    for left, right in ((200, 200), (100, 250), (-150, 150), (250, 250), (200, 80)):
        world.set_wheel_speeds(left, right)
        world.step(1.0)
        r, b = world.robot_pose(), world.box_pose()
        trace.append((r.x_m, r.y_m, r.heading_rad, b.x_m, b.y_m, b.heading_rad,
                      *world.encoders_mm(), world.battery_voltage_v))
    return trace


def test_same_seed_same_episode_and_different_seeds_differ() -> None:
    a = _drive_pattern(World(seed=7))
    b = _drive_pattern(World(seed=7))
    c = _drive_pattern(World(seed=8))
    assert a == b
    assert a != c


def test_reset_with_a_seed_replays_the_episode_whatever_came_before() -> None:
    world = World(seed=1)
    _drive_pattern(world)
    world.reset(seed=42)
    first = _drive_pattern(world)
    world.reset(seed=None)
    _drive_pattern(world)
    world.reset(seed=42)
    assert _drive_pattern(world) == first


def test_chunking_of_steps_does_not_change_the_physics() -> None:
    a, b = World(seed=3), World(seed=3)
    for w in (a, b):
        w.set_wheel_speeds(220, 180)
    a.step(2.0)
    for _ in range(80):
        b.step(0.025)
    assert a.robot_pose() == b.robot_pose()
    assert a.encoders_mm() == b.encoders_mm()
    assert a.time_s == pytest.approx(b.time_s)


@pytest.mark.parametrize("start", sorted(START_POSES))
def test_the_fixed_starts_are_where_the_docs_say(start: int) -> None:
    world = make_world(start=start)
    pose, box, s = world.robot_pose(), world.box_pose(), START_POSES[start]
    assert (pose.x_m, pose.y_m) == (s.robot_x_m, s.robot_y_m)
    assert pose.heading_deg == pytest.approx(s.robot_heading_deg)
    assert (box.x_m, box.y_m) == (s.box_x_m, s.box_y_m)
    assert pose.y_m < 1.0  # the robot in the south half
    assert 0.5 < box.y_m < 1.5  # the box in the middle
    assert world.outcome() is None


def test_random_starts_vary_and_stay_in_their_regions() -> None:
    world = World(WorldParams(start=0), seed=0)
    seen = set()
    for seed in range(20):
        world.reset(seed=seed)
        r, b = world.robot_pose(), world.box_pose()
        assert RANDOM_ROBOT_REGION.contains(r.x_m, r.y_m)
        assert RANDOM_BOX_REGION.contains(b.x_m, b.y_m)
        assert world.overlaps() == []
        seen.add((round(r.x_m, 3), round(b.x_m, 3)))
    assert len(seen) == 20


@pytest.mark.parametrize(("options", "message"), [
    ({"speed": 3}, "unknown reset option"),
    ({"start": 3}, "start=3"),
    ({"start": "1"}, "start='1'"),
    ({"battery": 1.5}, "battery=1.5"),
    ({"battery": "full"}, "battery='full'"),
    ({"robot_pose": (1.0, 2.0)}, "robot_pose"),
    ({"robot_pose": (1.0, math.nan, 0.0)}, "not finite"),
    ({"robot_pose": (1.0, 1.0, 0.0), "box_pose": (1.05, 1.0, 0.0)}, "the robot in the box"),
    ({"robot_pose": (2.0, 1.0, 0.0)}, "east wall"),
    ({"box_pose": (9.0, 1.0, 0.0)}, "outside the lab room"),
])
def test_bad_reset_options_are_refused_and_the_episode_goes_on(
        options: dict[str, object], message: str) -> None:
    world = make_world()
    run(world, 1.0, 200, 100)
    before = (world.robot_pose(), world.box_pose(), world.encoders_mm(), world.time_s)
    with pytest.raises(SimInputError, match=message) as info:
        world.reset(options=options)
    assert isinstance(info.value, HalError) and isinstance(info.value, ValueError)
    assert "\n" not in str(info.value)
    assert (world.robot_pose(), world.box_pose(), world.encoders_mm(), world.time_s) == before


def test_reset_options_place_bodies_and_set_the_battery() -> None:
    world = make_world(robot_pose=(0.5, 0.5, -45.0), box_pose=(1.5, 1.2, 10.0), battery=0.25)
    assert world.robot_pose().heading_deg == pytest.approx(-45.0)
    assert world.box_pose().x_m == 1.5
    assert world.charge_fraction == 0.25
    run(world, 1.0, 100, 100)
    charge = world.charge_fraction
    world.reset(options={"battery": "keep"})
    assert world.charge_fraction == charge
    assert world.encoders_mm() == (0.0, 0.0)
    assert world.time_s == 0.0


def test_escape_to_the_south_is_a_failure_and_latches() -> None:
    world = make_world(robot_pose=(1.0, 0.3, -90.0))
    run(world, 2.0, 250, 250)
    assert world.robot_pose().y_m < 0
    assert world.outcome() is Outcome.ESCAPE
    run(world, 3.0, -250, -250)  # coming back does not undo the escape
    assert world.robot_pose().y_m > 0
    assert world.outcome() is Outcome.ESCAPE


def test_a_box_pushed_out_of_the_playground_is_an_escape() -> None:
    world = make_world(robot_pose=(1.0, 0.6, -90.0), box_pose=(1.0, 0.3, 0.0))
    run(world, 2.5, 200, 200)
    assert world.box_pose().y_m < 0
    assert world.robot_pose().y_m > 0
    assert world.outcome() is Outcome.ESCAPE


def test_the_box_in_the_goal_is_a_success() -> None:
    assert make_world(box_pose=(1.0, 1.8, 0.0)).outcome() is Outcome.SUCCESS
    assert make_world(box_pose=(1.4, 1.8, 0.0)).outcome() is None  # beside the goal


def test_head_servos_slew_at_their_rate_within_the_limits() -> None:
    world = make_world()
    world.set_head_target(120.0, -90.0)  # beyond the limits: clamped
    assert world.head_target_deg() == (90.0, -45.0)
    world.step(0.1)
    pan, tilt = world.head_angles_deg()
    assert pan == pytest.approx(20.0)  # 200 deg/s
    assert tilt == pytest.approx(-20.0 - 15.0)  # 150 deg/s
    world.step(1.0)
    assert world.head_angles_deg() == pytest.approx((90.0, -45.0))
    with pytest.raises(ValueError, match="pan_deg"):
        world.set_head_target(math.inf, 0.0)


def test_wheel_commands_are_clamped_and_validated() -> None:
    world = make_world()
    world.set_wheel_speeds(1000.0, -1000.0)
    assert world.wheel_targets_mm_s() == pytest.approx((300.0, -300.0))
    with pytest.raises(ValueError, match="left_mm_s"):
        world.set_wheel_speeds(math.nan, 0.0)
    with pytest.raises(ValueError, match="cannot step"):
        world.step(-1.0)


def test_ground_truth_is_plain_json() -> None:
    world = make_world()
    run(world, 0.5, 100, 100)
    truth = json.loads(json.dumps(world.ground_truth()))
    assert truth["robot"]["y_m"] == pytest.approx(world.robot_pose().y_m)
    assert truth["outcome"] is None
    assert set(truth) >= {"robot", "box", "head", "goal", "dock", "battery_v", "charging",
                          "time_s"}
