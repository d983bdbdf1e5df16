"""The simulated PBIG world: playground, robot, box, head, battery and episode outcome.

This is the one object every simulated device talks to: the sim HAL backend
(:mod:`sim_hal.backend`), the firmware emulator behind the serial port, and the Gymnasium env.
It knows nothing of clocks or devices; its owner calls :meth:`World.step` with the time that
passed.

Public API (units in the names; world frame and the playground's layout in
:mod:`sim_hal.layout`, the physical model in :mod:`sim_hal.physics`)::

    world = World(WorldParams(), seed=3)         # ready to step (reset(seed=3) is done)
    world.reset(seed=None, options=None)         # a new episode; options below
    world.set_wheel_speeds(left_mm_s, right_mm_s)  # commands, clamped to the speed limit
    world.set_head_target(pan_deg, tilt_deg)     # clamped to the head's limits
    world.step(dt_s)                             # advance; fixed substeps inside
    world.time_s                                 # simulated time since reset
    world.encoders_mm()      -> (left_mm, right_mm)   # wheel distances since reset
    world.head_angles_deg()  -> (pan_deg, tilt_deg)   # measured (servos lag the target)
    world.battery_voltage_v, world.charge_fraction, world.charging
    world.bumper             # robot pressed against a wall or a jammed box in the last step
    world.bumper_sides       # (left, right) switches of the front bumper in the last step
    world.pushing_box        # robot in contact with the box in the last substep
    world.robot_pose(), world.box_pose()  -> Pose2D (true poses)
    world.outcome()          -> Outcome.SUCCESS | Outcome.ESCAPE | None (latched until reset)
    world.scene()            -> SceneState (what the camera renderer needs)
    world.ground_truth()     -> plain dict, JSON-ready
    world.np_random          # the one numpy Generator every random draw flows from

Reset options (Gymnasium style; anything else is a :class:`~sim_hal.errors.SimInputError`):
``start`` 1 or 2 (the two initial positions of the paper's Fig. 9) or 0 (random);
``robot_pose`` / ``box_pose`` ``(x_m, y_m, heading_deg)`` to place a body explicitly;
``battery`` a charge fraction in [0, 1], or ``"keep"`` to carry the charge over.

Outcomes: :attr:`Outcome.SUCCESS` once the box's centre is inside the goal region,
:attr:`Outcome.ESCAPE` once the robot's or the box's centre leaves the 2 m x 2 m square.  The
time-out belongs to whoever runs episodes (a Gymnasium ``TimeLimit``, the daemon).

Randomness: ``reset(seed=s)`` re-seeds ``np_random``; each episode then draws from it the seed of
the slip process, the seed of the camera's sensor noise, the lighting, the wheels' mismatch and,
for ``start=0``, the poses.  The same seed and the same calls give the same episode, bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import field
from typing import Any

import numpy as np

from robotd.hal.base import PanTiltLimits
from robotd.hal.bundle import Outcome
from robotd.records import record
from sim_hal.battery import Battery, BatteryParams
from sim_hal.errors import SimInputError
from sim_hal.layout import (
    DOCK,
    DOCK_MAX_HEADING_ERROR_DEG,
    GOAL,
    PLAYGROUND,
    RANDOM_BOX_REGION,
    RANDOM_ROBOT_REGION,
    RANDOM_START,
    ROOM,
    START_POSES,
    heading_error_deg,
)
from sim_hal.lighting import Lighting, draw_lighting
from sim_hal.options import RESET_OPTIONS
from sim_hal.options import finite as _finite
from sim_hal.options import option_battery as _option_battery
from sim_hal.options import option_pose as _option_pose
from sim_hal.options import option_start as _option_start
from sim_hal.physics import Physics, PhysicsParams


@record(frozen=True)
class WorldParams:
    """Everything fixed about a world across its episodes."""

    physics: PhysicsParams = field(default_factory=PhysicsParams)
    battery: BatteryParams = field(default_factory=BatteryParams)
    pantilt_limits: PanTiltLimits = field(default_factory=PanTiltLimits)
    pan_rate_deg_s: float = 200.0  # servo speed limits
    tilt_rate_deg_s: float = 150.0
    camera_height_m: float = 0.25  # lens above the floor
    head_offset_m: float = 0.04  # pan axis ahead of the wheel axle's centre
    default_tilt_deg: float = -20.0
    lighting: float = 1.0  # 0: neutral constant light; 1: the default variation
    start: int = 1  # the default start of reset() without a start option
    initial_charge: float = 1.0

    def __post_init__(self) -> None:
        if self.start not in (RANDOM_START, *START_POSES):
            raise ValueError(f"start must be 0 (random) or one of {sorted(START_POSES)}")
        if not 0.0 <= self.initial_charge <= 1.0:
            raise ValueError("initial_charge must be in [0, 1]")
        if not self.lighting >= 0:
            raise ValueError("lighting must not be negative")
        if not (self.pan_rate_deg_s > 0 and self.tilt_rate_deg_s > 0):
            raise ValueError("head rates must be positive")
        if not 0 < self.camera_height_m < 2.0:
            raise ValueError("camera_height_m must be in (0, 2)")


@record(frozen=True, slots=True)
class Pose2D:
    """A pose on the floor: metres and radians (``heading_deg`` for people)."""

    x_m: float
    y_m: float
    heading_rad: float

    @property
    def heading_deg(self) -> float:
        """The heading in degrees, (-180, 180]."""
        return math.degrees(self.heading_rad)


@record(frozen=True, slots=True)
class SceneState:
    """What the camera sees at one instant: its pose, the box, the light, the sensor's seed."""

    time_s: float
    camera_x_m: float
    camera_y_m: float
    camera_z_m: float
    camera_yaw_rad: float  # optical axis direction on the floor, CCW from +x
    camera_pitch_rad: float  # optical axis above the horizontal (negative: looking down)
    box_x_m: float
    box_y_m: float
    box_heading_rad: float
    box_size_m: float
    lighting: Lighting
    sensor_seed: int  # the camera's noise of this episode


class World:
    """The simulated playground (see the module docstring for the API)."""

    def __init__(self, params: WorldParams | None = None, *, seed: int | None = None) -> None:
        self.params = params or WorldParams()
        self.np_random: np.random.Generator = np.random.default_rng(seed)
        self._physics_rng = self.np_random
        self._physics = Physics(self.params.physics, self._draw_normals)
        self._battery = Battery(self.params.battery, self.params.initial_charge)
        self._steps = 0
        self._target_s = 0.0
        self._pan_deg = self._pan_target_deg = 0.0
        self._tilt_deg = self._tilt_target_deg = self.params.default_tilt_deg
        self._lighting = Lighting()
        self._sensor_seed = 0
        self._outcome: Outcome | None = None
        self._charging = False
        self._bumper = False
        self._bumper_sides = (False, False)
        self.episode = 0
        self.reset(seed=seed)

    # --- episodes ---------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: Mapping[str, Any] | None = None) -> None:
        """Start a new episode; ``seed`` re-seeds ``np_random`` (see the module docstring)."""
        options = dict(options or {})
        unknown = sorted(set(options) - RESET_OPTIONS)
        if unknown:
            raise SimInputError(f"unknown reset option(s) {', '.join(unknown)} "
                                f"(known: {', '.join(sorted(RESET_OPTIONS))})")
        start = _option_start(options.get("start", self.params.start))
        charge = _option_battery(options.get("battery", self.params.initial_charge),
                                 self._battery.charge)
        robot_pose = (_option_pose("robot_pose", options["robot_pose"])
                      if "robot_pose" in options else None)
        box_pose = _option_pose("box_pose", options["box_pose"]) if "box_pose" in options else None
        if seed is not None:
            self.np_random = np.random.default_rng(seed)
        rng = self.np_random
        physics_rng = np.random.default_rng(int(rng.integers(2**63)))
        sensor_seed = int(rng.integers(2**63))
        lighting = draw_lighting(rng, self.params.lighting)
        mismatch = rng.normal(0.0, self.params.physics.wheel_mismatch_sigma, 2)
        robot, box = self._start_poses(start, rng)
        robot = robot_pose or robot
        box = box_pose or box
        saved = self._physics.save()
        self._physics.place(robot, box, (float(mismatch[0]), float(mismatch[1])))
        problems = self._physics.overlaps()
        if not (ROOM.contains(robot[0], robot[1]) and ROOM.contains(box[0], box[1])):
            problems.append("a body outside the lab room")
        if problems:  # refuse the poses and keep the episode that was running
            self._physics.load(saved)
            raise SimInputError(f"reset: impossible start poses ({'; '.join(problems)})")
        self._physics_rng = physics_rng
        self._sensor_seed = sensor_seed
        self._lighting = lighting
        self._battery = Battery(self.params.battery, charge)
        self._steps = 0
        self._target_s = 0.0
        self._pan_deg = self._pan_target_deg = 0.0
        self._tilt_deg = self._tilt_target_deg = self.params.pantilt_limits.clamp(
            0.0, self.params.default_tilt_deg)[1]
        self._outcome = None
        self._bumper = False
        self._bumper_sides = (False, False)
        self._charging = self._docked()
        self.episode += 1
        self._check_outcome()

    def _start_poses(self, start: int, rng: np.random.Generator,
                     ) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        if start != RANDOM_START:
            s = START_POSES[start]
            return ((s.robot_x_m, s.robot_y_m, math.radians(s.robot_heading_deg)),
                    (s.box_x_m, s.box_y_m, math.radians(s.box_heading_deg)))
        p = self.params.physics
        clearance = p.robot_radius_m + p.box_size_m * math.sqrt(0.5) + 0.05
        for _ in range(100):
            values = rng.random(6)
            r, b = RANDOM_ROBOT_REGION, RANDOM_BOX_REGION
            robot = (r.x_min + (r.x_max - r.x_min) * float(values[0]),
                     r.y_min + (r.y_max - r.y_min) * float(values[1]),
                     math.pi * (2.0 * float(values[2]) - 1.0))
            box = (b.x_min + (b.x_max - b.x_min) * float(values[3]),
                   b.y_min + (b.y_max - b.y_min) * float(values[4]),
                   math.pi * (2.0 * float(values[5]) - 1.0))
            if math.hypot(robot[0] - box[0], robot[1] - box[1]) > clearance:
                return robot, box
        raise AssertionError("no random start found")  # the regions make this impossible

    def _draw_normals(self) -> list[float]:
        values: list[float] = self._physics_rng.standard_normal(512).tolist()
        return values

    # --- commands -------------------------------------------------------------------------

    def set_wheel_speeds(self, left_mm_s: float, right_mm_s: float) -> None:
        """Command the wheels (clamped to the speed limit); the motors ramp to it."""
        limit = self.params.physics.max_speed_m_s
        left, right = _finite(left_mm_s, "left_mm_s"), _finite(right_mm_s, "right_mm_s")
        self._physics.target_left = min(max(left / 1000.0, -limit), limit)
        self._physics.target_right = min(max(right / 1000.0, -limit), limit)

    def set_head_target(self, pan_deg: float, tilt_deg: float) -> None:
        """Command the head (clamped to its limits); the servos move at their rate."""
        pan, tilt = _finite(pan_deg, "pan_deg"), _finite(tilt_deg, "tilt_deg")
        self._pan_target_deg, self._tilt_target_deg = self.params.pantilt_limits.clamp(pan, tilt)

    # --- time -----------------------------------------------------------------------------

    def step(self, dt_s: float) -> None:
        """Advance by ``dt_s`` seconds, in whole physics substeps (the rest carries over)."""
        if not dt_s >= 0 or not math.isfinite(dt_s):
            raise ValueError(f"cannot step a world by {dt_s!r} s")
        dt = self.params.physics.dt_s
        self._target_s += dt_s
        count = math.floor(self._target_s / dt + 1e-6) - self._steps
        if count > 0:
            self._substeps(count)

    def _substeps(self, count: int) -> None:
        physics = self._physics
        battery = self._battery
        params = self.params
        dt = params.physics.dt_s
        pan_step = params.pan_rate_deg_s * dt
        tilt_step = params.tilt_rate_deg_s * dt
        bumper = bump_left = bump_right = False
        for _ in range(count):
            if battery.empty:  # the motor board browns out
                physics.target_left = physics.target_right = 0.0
            load = physics.substep()
            bumper = bumper or physics.bumped
            bump_left = bump_left or physics.bump_left
            bump_right = bump_right or physics.bump_right
            if load > 0.0:
                self._charging = self._docked()
                if self._outcome is None:
                    self._check_outcome()
            battery.step(dt, load, self._charging)
            if self._pan_deg != self._pan_target_deg:
                self._pan_deg += min(max(self._pan_target_deg - self._pan_deg, -pan_step),
                                     pan_step)
            if self._tilt_deg != self._tilt_target_deg:
                self._tilt_deg += min(max(self._tilt_target_deg - self._tilt_deg, -tilt_step),
                                      tilt_step)
        self._steps += count
        self._bumper = bumper
        self._bumper_sides = (bump_left, bump_right)

    @property
    def time_s(self) -> float:
        """Simulated time since the episode started (whole substeps)."""
        return self._steps * self.params.physics.dt_s

    # --- readings -------------------------------------------------------------------------

    def encoders_mm(self) -> tuple[float, float]:
        """The distances the wheels turned since reset (what the encoders count), mm."""
        return self._physics.enc_left_m * 1000.0, self._physics.enc_right_m * 1000.0

    def head_angles_deg(self) -> tuple[float, float]:
        """The head's measured (pan_deg, tilt_deg)."""
        return self._pan_deg, self._tilt_deg

    def head_target_deg(self) -> tuple[float, float]:
        """The head's commanded (pan_deg, tilt_deg)."""
        return self._pan_target_deg, self._tilt_target_deg

    def wheel_targets_mm_s(self) -> tuple[float, float]:
        """The wheels' current speed commands, mm/s."""
        return self._physics.target_left * 1000.0, self._physics.target_right * 1000.0

    @property
    def battery_voltage_v(self) -> float:
        """The battery's terminal voltage."""
        return self._battery.voltage_v

    @property
    def charge_fraction(self) -> float:
        """The battery's true state of charge, 0 .. 1."""
        return self._battery.charge

    @property
    def charging(self) -> bool:
        """Whether the robot sits on the dock (the charger is connected)."""
        return self._charging

    @property
    def bumper(self) -> bool:
        """Whether the robot pressed against a wall or a jammed box during the last step."""
        return self._bumper

    @property
    def bumper_sides(self) -> tuple[bool, bool]:
        """The front bumper's (left, right) switches during the last step."""
        return self._bumper_sides

    @property
    def pushing_box(self) -> bool:
        """Whether the robot was in contact with the box in the last substep."""
        return self._physics.pushing

    def robot_pose(self) -> Pose2D:
        """The robot's true pose (the centre of its wheel axle)."""
        p = self._physics
        return Pose2D(p.robot_x, p.robot_y, p.robot_heading)

    def box_pose(self) -> Pose2D:
        """The box's true pose (its centre)."""
        p = self._physics
        return Pose2D(p.box_x, p.box_y, p.box_heading)

    def overlaps(self) -> list[str]:
        """Interpenetrations in the current state: always empty (for tests and checks)."""
        return self._physics.overlaps()

    def outcome(self) -> Outcome | None:
        """How the episode ended, or ``None`` while it runs (latched until reset)."""
        return self._outcome

    def _check_outcome(self) -> None:
        p = self._physics
        if GOAL.contains(p.box_x, p.box_y):
            self._outcome = Outcome.SUCCESS
        elif not (PLAYGROUND.contains(p.robot_x, p.robot_y)
                  and PLAYGROUND.contains(p.box_x, p.box_y)):
            self._outcome = Outcome.ESCAPE

    def _docked(self) -> bool:
        p = self._physics
        return DOCK.contains(p.robot_x, p.robot_y) and heading_error_deg(
            p.robot_heading, 0.0) <= DOCK_MAX_HEADING_ERROR_DEG

    def scene(self) -> SceneState:
        """The camera's view of the current instant, for :mod:`sim_hal.render`."""
        p = self._physics
        params = self.params
        h = p.robot_heading
        return SceneState(
            time_s=self.time_s,
            camera_x_m=p.robot_x + params.head_offset_m * math.cos(h),
            camera_y_m=p.robot_y + params.head_offset_m * math.sin(h),
            camera_z_m=params.camera_height_m,
            camera_yaw_rad=h + math.radians(self._pan_deg),
            camera_pitch_rad=math.radians(self._tilt_deg),
            box_x_m=p.box_x, box_y_m=p.box_y, box_heading_rad=p.box_heading,
            box_size_m=params.physics.box_size_m,
            lighting=self._lighting,
            sensor_seed=self._sensor_seed,
        )

    def ground_truth(self) -> dict[str, Any]:
        """The true state as plain JSON-ready values (poses, head, battery, outcome)."""
        robot, box = self.robot_pose(), self.box_pose()
        outcome = self._outcome
        return {
            "time_s": self.time_s,
            "episode": self.episode,
            "robot": {"x_m": robot.x_m, "y_m": robot.y_m, "heading_deg": robot.heading_deg},
            "box": {"x_m": box.x_m, "y_m": box.y_m, "heading_deg": box.heading_deg},
            "head": dict(zip(("pan_deg", "tilt_deg"), self.head_angles_deg(), strict=True)),
            "goal": _rect_dict(GOAL),
            "dock": _rect_dict(DOCK),
            "battery_v": self.battery_voltage_v,
            "charge_fraction": self.charge_fraction,
            "charging": self.charging,
            "bumper": self.bumper,
            "outcome": outcome.value if outcome is not None else None,
        }


def _rect_dict(rect: Any) -> dict[str, float]:
    return {"x_min_m": rect.x_min, "y_min_m": rect.y_min, "x_max_m": rect.x_max,
            "y_max_m": rect.y_max}
