"""The logical sensors in the simulated world: out of view and back, with real wheel slip.

The robot (its odometry from the simulated encoders, slip on, as the daemon gets it) looks at
the box, turns until the box is 90 deg to its side -- far out of the 60 deg view -- and turns
back, a tick at a time at 10 Hz, with frames rendered by the simulator and the vision
pipeline in the loop.  At every tick the filter's most likely bearing state must stay within
one state of the truth (and known).
"""

from __future__ import annotations

import math

import pytest

from robotd.config import Config
from robotd.odometry import OdometryIntegrator
from robotd.vision import LogicalSensors
from robotd.vision.statespace import bearing_states
from sim_hal.render import Renderer
from sim_hal.world import World, WorldParams

from .simscenes import CAMERA, body_bearing_deg, extractor

TICK_S = 0.1


def run(seed: int, turn_left: bool, *, drive_mm: float = 0.0,
        box: tuple[float, float] = (1.0, 1.0)) -> list[tuple[int, int | None, float, bool]]:
    """Look, turn 90 deg away (and drive a little), turn back; (truth, state, error, seen)."""
    cfg = Config()
    world = World(WorldParams(lighting=1.0), seed=seed)
    physics = world.params.physics
    world.reset(seed=seed, options={"robot_pose": (1.0, 0.4, 90.0),
                                    "box_pose": (box[0], box[1], 15.0)})
    renderer = Renderer(CAMERA)
    ex = extractor()
    sensors = LogicalSensors(cfg.filter, labels=tuple(cfg.vision.objects), camera=CAMERA,
                             camera_height_mm=cfg.camera.height_mm,
                             tilt_deg=cfg.camera.tilt_deg,
                             head_forward_mm=cfg.vision.head_forward_mm)
    states = bearing_states(cfg.filter)
    odometry = OdometryIntegrator(physics.wheel_base_m * 1000.0)
    sign = 1.0 if turn_left else -1.0
    log: list[tuple[int, int | None, float, bool]] = []

    def tick(left: float, right: float) -> None:
        world.set_wheel_speeds(left, right)
        world.step(TICK_S)
        motion = odometry.step(_odometry(world))
        sensors.predict(motion.forward_mm, motion.left_mm, motion.turn_deg)
        pan, tilt = world.head_angles_deg()
        detections = ex.detect(renderer.render(world.scene()), pan, tilt_deg=tilt)
        sensors.update(detections, pan, tilt_deg=tilt)
        pose = world.robot_pose()
        box_pose = world.box_pose()
        truth = body_bearing_deg(box_pose.x_m, box_pose.y_m,
                                 (pose.x_m, pose.y_m, pose.heading_rad))
        state = sensors.states()["box"]
        error = math.nan if state.bearing_deg is None else abs(
            (state.bearing_deg - truth + 180.0) % 360.0 - 180.0)
        log.append((states.index(truth), state.bearing_state, error,
                    any(d.label == "box" for d in detections)))

    odometry.step(_odometry(world))
    for _ in range(5):
        tick(0.0, 0.0)  # look at the box
    start = odometry.heading_deg
    while abs(odometry.heading_deg - start) < 90.0:  # turn away on odometry alone
        tick(-100.0 * sign, 100.0 * sign)
    for _ in range(int(drive_mm / 20.0)):
        tick(200.0, 200.0)
    while abs(odometry.heading_deg - start) > 3.0:  # and back
        tick(100.0 * sign, -100.0 * sign)
    for _ in range(5):
        tick(0.0, 0.0)
    return log


def _odometry(world: World):  # type: ignore[no-untyped-def]
    from robotd.hal.base import Odometry

    left, right = world.encoders_mm()
    return Odometry(left, right, world.time_s)


@pytest.mark.parametrize(("seed", "turn_left"), [(1, True), (2, False), (3, True)])
def test_turn_away_and_back_stays_within_one_state(seed: int, turn_left: bool) -> None:
    log = run(seed, turn_left)
    assert any(not seen for *_, seen in log), "the box never left the view"
    for truth, state, _, _ in log:
        assert state is not None, log
        assert abs(state - truth) <= 1, log
    # Back in view it follows the detections again (of a box 0.6 m away: their own error
    # is up to ~2.5 deg there, docs/vision.md).
    assert log[-1][2] <= 3.0, log[-1]


def test_turn_away_drive_and_back() -> None:
    # 90 deg away, 0.2 m forward out of view, back: the box's bearing changes with the
    # translation (through its estimated distance), not only with the turns.
    log = run(4, True, drive_mm=200.0, box=(1.2, 1.2))
    assert sum(not seen for *_, seen in log) >= 10
    for truth, state, _, _ in log:
        assert state is not None and abs(state - truth) <= 1, log
