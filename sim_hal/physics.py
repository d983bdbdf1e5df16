"""Rigid-body physics of the playground: a differential-drive robot and a box it can push.

One fixed substep (:meth:`Physics.substep`) does, in order:

1. **Wheels.**  Each wheel's speed approaches its command within the acceleration limit.  The
   encoders count what the wheels turn, whatever happens on the ground.
2. **Slip.**  The ground speed of each wheel is its turning speed times ``1 + e``, where ``e`` is
   a per-episode mismatch (worn tyres, unequal radii) plus an Ornstein-Uhlenbeck process (dust,
   bumps), and the robot loses ``push_slip`` of its speed while it shoves the box.  So odometry
   drifts from the true motion as on a real floor.
3. **Kinematics.**  The body moves along the exact arc of the differential-drive model.
4. **Contacts.**  The robot's circle pushes the box quasi-statically (the box's floor friction
   is far above its inertia at these speeds, so it moves only while pushed): for a push of depth
   ``d`` along the contact normal ``n`` at the contact point ``r`` (from the box's centre), the
   box translates by ``k n`` and turns by ``k (r x n) / c^2`` with ``k = d / (1 + (r x n)^2 /
   c^2)``: the ellipsoidal limit surface of a uniformly loaded square, whose radius of gyration
   of friction ``c`` is 0.383 of its side (Lynch and Mason's pushing model).  A push off the
   centre therefore turns the box.  The walls push the box back the same way (a box pressed
   into a wall at an angle swings flat against it), the walls push the robot back, and what
   still overlaps the box after that pushes the robot back: a jammed box blocks the robot.
5. **Safety net.**  If any overlap remains beyond a micrometre (a squeeze no push resolves),
   the substep is undone for the bodies (the wheels still turned): nothing ever passes through
   a wall or the box.

Plain floats throughout: a substep runs in a few microseconds.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from robotd.records import record
from sim_hal.collide import circle_rect, circle_square, square_rect
from sim_hal.layout import ROOM, WALLS, Rect

# The lab room's walls as thick solid blocks around the room's floor.
_ROOM_BLOCKS = (
    Rect(ROOM.x_min - 1.0, ROOM.y_min - 1.0, ROOM.x_min, ROOM.y_max + 1.0),
    Rect(ROOM.x_max, ROOM.y_min - 1.0, ROOM.x_max + 1.0, ROOM.y_max + 1.0),
    Rect(ROOM.x_min, ROOM.y_min - 1.0, ROOM.x_max, ROOM.y_min),
    Rect(ROOM.x_min, ROOM.y_max, ROOM.x_max, ROOM.y_max + 1.0),
)
OBSTACLES: tuple[Rect, ...] = tuple(w.footprint for w in WALLS) + _ROOM_BLOCKS
OBSTACLE_NAMES: tuple[str, ...] = (*(f"{w.name} wall" for w in WALLS), "room's west wall",
                                   "room's east wall", "room's south wall", "room's north wall")
_BUMPER_HALF_WIDTH = math.tan(math.radians(15.0))  # a contact this near dead ahead hits both
_OVERLAP_TOLERANCE_M = 1e-6
_CONTACT_ITERATIONS = 4
_BUMP_THRESHOLD_M = 1e-4  # a push-back larger than this per substep counts as a bump
_FRICTION_GYRATION = 0.383  # mean distance from a square's centre over its side
_NEAR_MARGIN_M = 0.1  # the robot's obstacle shortlist holds within this much travel


def _near(x: float, y: float, reach_m: float) -> tuple[Rect, ...]:
    """The obstacles within ``reach_m`` of a point."""
    found = []
    for rect in OBSTACLES:
        dx = max(rect.x_min - x, 0.0, x - rect.x_max)
        dy = max(rect.y_min - y, 0.0, y - rect.y_max)
        if dx * dx + dy * dy < reach_m * reach_m:
            found.append(rect)
    return tuple(found)


@record(frozen=True)
class PhysicsParams:
    """The bodies and the floor."""

    robot_radius_m: float = 0.12
    wheel_base_m: float = 0.20
    max_speed_m_s: float = 0.30
    accel_m_s2: float = 1.0
    box_size_m: float = 0.20
    slip: float = 1.0  # scale of every slip effect; 0 gives ideal wheels
    slip_sigma: float = 0.03  # stationary std of the random slip fraction
    slip_tau_s: float = 1.0  # how long a patch of slippery floor lasts
    wheel_mismatch_sigma: float = 0.01  # per-episode systematic ground/encoder ratio error
    push_slip: float = 0.15  # speed lost while pushing the box
    dt_s: float = 0.01

    def __post_init__(self) -> None:
        for name in ("robot_radius_m", "wheel_base_m", "max_speed_m_s", "accel_m_s2",
                     "box_size_m", "slip_tau_s", "dt_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"physics {name} must be positive")
        for name in ("slip", "slip_sigma", "wheel_mismatch_sigma", "push_slip"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"physics {name} must not be negative")
        if self.push_slip * self.slip >= 1.0:
            raise ValueError("push_slip * slip must be below 1")
        # A body must not cross a wall's thickness within one substep.
        if self.max_speed_m_s * self.dt_s > 0.02:
            raise ValueError(f"max_speed_m_s * dt_s must be at most 0.02 m per substep, got "
                             f"{self.max_speed_m_s * self.dt_s:.3f}")


_STATE = ("_normal_at", "box_heading", "box_x", "box_y", "bump_left", "bump_right", "bumped",
          "enc_left_m", "enc_right_m", "mismatch_left", "mismatch_right", "pushing",
          "robot_heading", "robot_x", "robot_y", "slip_left", "slip_right", "target_left",
          "target_right", "wheel_left", "wheel_right")


class Physics:
    """The bodies' state and the substep that advances it.

    ``normals`` supplies standard normal draws (the slip process); it is called only while the
    wheels turn, so a standing robot consumes no randomness.
    """

    __slots__ = (
        "_bumped_behind",
        "_c2",
        "_half",
        "_near_robot",
        "_near_robot_at",
        "_normal_at",
        "_normals",
        "_reach2",
        "box_heading",
        "box_x",
        "box_y",
        "bump_left",
        "bump_right",
        "bumped",
        "enc_left_m",
        "enc_right_m",
        "mismatch_left",
        "mismatch_right",
        "params",
        "pushing",
        "robot_heading",
        "robot_x",
        "robot_y",
        "slip_left",
        "slip_right",
        "target_left",
        "target_right",
        "wheel_left",
        "wheel_right",
    )

    def __init__(self, params: PhysicsParams, normals: Callable[[], list[float]]) -> None:
        self.params = params
        self._normals = normals
        self._normal_at: list[float] = []
        self._half = params.box_size_m / 2.0
        c = _FRICTION_GYRATION * params.box_size_m
        self._c2 = c * c
        reach = params.robot_radius_m + self._half * math.sqrt(2.0)
        self._reach2 = reach * reach
        self.robot_x = self.robot_y = self.robot_heading = 0.0
        self.box_x = self.box_y = self.box_heading = 0.0
        self.wheel_left = self.wheel_right = 0.0  # turning speed, m/s
        self.target_left = self.target_right = 0.0
        self.enc_left_m = self.enc_right_m = 0.0
        self.slip_left = self.slip_right = 0.0
        self.mismatch_left = self.mismatch_right = 0.0
        self.pushing = False
        self.bumped = False
        self.bump_left = self.bump_right = False  # the front bumper's two switches
        self._bumped_behind = False
        # The obstacles near the robot, found again once it has moved _NEAR_MARGIN_M away.
        self._near_robot: tuple[Rect, ...] = OBSTACLES
        self._near_robot_at = (math.inf, math.inf)

    def place(self, robot: tuple[float, float, float], box: tuple[float, float, float],
              mismatch: tuple[float, float]) -> None:
        """Start an episode: poses (x_m, y_m, heading_rad), wheels at rest, encoders zero."""
        self.robot_x, self.robot_y, self.robot_heading = robot
        self.box_x, self.box_y, self.box_heading = box
        self.wheel_left = self.wheel_right = self.target_left = self.target_right = 0.0
        self.enc_left_m = self.enc_right_m = 0.0
        self.slip_left = self.slip_right = 0.0
        self.mismatch_left, self.mismatch_right = mismatch
        self.pushing = self.bumped = self.bump_left = self.bump_right = False
        self._normal_at = []  # a fresh episode draws fresh slip noise
        self._near_robot_at = (math.inf, math.inf)

    def save(self) -> tuple[object, ...]:
        """The whole mutable state, for :meth:`load` (a refused reset restores it)."""
        return tuple(getattr(self, name) for name in _STATE)

    def load(self, state: tuple[object, ...]) -> None:
        """Restore a state from :meth:`save`."""
        for name, value in zip(_STATE, state, strict=True):
            setattr(self, name, value)

    def overlaps(self) -> list[str]:
        """What currently overlaps (empty in every valid state): for checks and tests."""
        found: list[str] = []
        p = self.params
        cos_b, sin_b = math.cos(self.box_heading), math.sin(self.box_heading)
        for name, rect in zip(OBSTACLE_NAMES, OBSTACLES, strict=True):
            c = circle_rect(self.robot_x, self.robot_y, p.robot_radius_m, rect)
            if c is not None and c.depth_m > _OVERLAP_TOLERANCE_M:
                found.append(f"the robot in the {name}")
            c = square_rect(self.box_x, self.box_y, cos_b, sin_b, self._half, rect)
            if c is not None and c.depth_m > _OVERLAP_TOLERANCE_M:
                found.append(f"the box in the {name}")
        c = circle_square(self.robot_x, self.robot_y, p.robot_radius_m, self.box_x, self.box_y,
                          cos_b, sin_b, self._half)
        if c is not None and c.depth_m > _OVERLAP_TOLERANCE_M:
            found.append("the robot in the box")
        return found

    def _next_normal(self) -> float:
        if not self._normal_at:
            self._normal_at = self._normals()
        return self._normal_at.pop()

    def substep(self) -> float:
        """Advance one substep; returns the wheels' load (|left| + |right| over the limit)."""
        p = self.params
        dt = p.dt_s
        max_dv = p.accel_m_s2 * dt
        left = self.wheel_left + min(max(self.target_left - self.wheel_left, -max_dv), max_dv)
        right = self.wheel_right + min(max(self.target_right - self.wheel_right, -max_dv), max_dv)
        self.wheel_left, self.wheel_right = left, right
        self.enc_left_m += left * dt
        self.enc_right_m += right * dt
        if left == 0.0 and right == 0.0:
            self.pushing = self.bumped = self.bump_left = self.bump_right = False
            return 0.0
        gain_left = gain_right = 1.0
        if p.slip > 0.0:
            decay = dt / p.slip_tau_s
            kick = p.slip_sigma * math.sqrt(2.0 * decay)
            self.slip_left += -self.slip_left * decay + kick * self._next_normal()
            self.slip_right += -self.slip_right * decay + kick * self._next_normal()
            loss = p.push_slip if self.pushing else 0.0
            gain_left = (1.0 + p.slip * (self.mismatch_left + self.slip_left - loss))
            gain_right = (1.0 + p.slip * (self.mismatch_right + self.slip_right - loss))
        self._move_robot(left * gain_left, right * gain_right, dt)
        return (abs(left) + abs(right)) / p.max_speed_m_s

    def _move_robot(self, ground_left: float, ground_right: float, dt: float) -> None:
        prev = (self.robot_x, self.robot_y, self.robot_heading,
                self.box_x, self.box_y, self.box_heading)
        v = (ground_left + ground_right) / 2.0
        w = (ground_right - ground_left) / self.params.wheel_base_m
        h = self.robot_heading
        if abs(w) < 1e-9:
            self.robot_x += v * dt * math.cos(h)
            self.robot_y += v * dt * math.sin(h)
        else:
            h2 = h + w * dt
            radius = v / w
            self.robot_x += radius * (math.sin(h2) - math.sin(h))
            self.robot_y -= radius * (math.cos(h2) - math.cos(h))
            self.robot_heading = (h2 + math.pi) % (2.0 * math.pi) - math.pi
        self._resolve_contacts(prev)

    def _resolve_contacts(self, prev: tuple[float, ...]) -> None:
        p = self.params
        radius = p.robot_radius_m
        half = self._half
        pushing = False
        self.bump_left = self.bump_right = False
        dx, dy = self.robot_x - self.box_x, self.robot_y - self.box_y
        near_box = dx * dx + dy * dy < self._reach2
        ax, ay = self._near_robot_at
        if (self.robot_x - ax) ** 2 + (self.robot_y - ay) ** 2 > (_NEAR_MARGIN_M / 2) ** 2:
            # Travel within a substep is far below the margin, so the shortlist stays valid.
            self._near_robot = _near(self.robot_x, self.robot_y, radius + _NEAR_MARGIN_M)
            self._near_robot_at = (self.robot_x, self.robot_y)
        near_robot = self._near_robot
        box_moved = False
        for _ in range(_CONTACT_ITERATIONS):
            moved_box = False
            if near_box:
                cos_b, sin_b = math.cos(self.box_heading), math.sin(self.box_heading)
                c = circle_square(self.robot_x, self.robot_y, radius, self.box_x, self.box_y,
                                  cos_b, sin_b, half)
                if c is not None:  # the robot shoves the box away from itself
                    self._push_box(-c.normal_x, -c.normal_y, c.depth_m, c.point_x, c.point_y)
                    pushing = moved_box = box_moved = True
            if moved_box:
                for _pass in range(_CONTACT_ITERATIONS):
                    if not self._box_against_walls():
                        break
            for rect in near_robot:
                c = circle_rect(self.robot_x, self.robot_y, radius, rect)
                if c is not None:
                    self.robot_x += c.normal_x * c.depth_m
                    self.robot_y += c.normal_y * c.depth_m
                    self._bump(c.normal_x, c.normal_y, c.depth_m)
            if not moved_box:
                break
        if near_box:  # what the box would not make room for pushes the robot back
            cos_b, sin_b = math.cos(self.box_heading), math.sin(self.box_heading)
            c = circle_square(self.robot_x, self.robot_y, radius, self.box_x, self.box_y,
                              cos_b, sin_b, half)
            if c is not None:
                self.robot_x += c.normal_x * c.depth_m
                self.robot_y += c.normal_y * c.depth_m
                self._bump(c.normal_x, c.normal_y, c.depth_m)
        if self._overlapping(near_robot, near_box, box_moved):
            (self.robot_x, self.robot_y, self.robot_heading,
             self.box_x, self.box_y, self.box_heading) = prev
            self.bump_left = self.bump_right = True
        self.pushing = pushing
        self.bumped = self.bump_left or self.bump_right or self._bumped_behind
        self._bumped_behind = False

    def _overlapping(self, near_robot: tuple[Rect, ...], near_box: bool,
                     box_moved: bool) -> bool:
        """:meth:`overlaps` for what this substep may have changed (the hot path's check)."""
        radius = self.params.robot_radius_m
        for rect in near_robot:
            c = circle_rect(self.robot_x, self.robot_y, radius, rect)
            if c is not None and c.depth_m > _OVERLAP_TOLERANCE_M:
                return True
        if not near_box:
            return False
        cos_b, sin_b = math.cos(self.box_heading), math.sin(self.box_heading)
        c = circle_square(self.robot_x, self.robot_y, radius, self.box_x, self.box_y, cos_b,
                          sin_b, self._half)
        if c is not None and c.depth_m > _OVERLAP_TOLERANCE_M:
            return True
        if box_moved:
            for rect in OBSTACLES:
                c = square_rect(self.box_x, self.box_y, cos_b, sin_b, self._half, rect)
                if c is not None and c.depth_m > _OVERLAP_TOLERANCE_M:
                    return True
        return False

    def _bump(self, nx: float, ny: float, depth_m: float) -> None:
        """Record a push-back of the robot: which front bumper switch it presses, if any."""
        if depth_m <= _BUMP_THRESHOLD_M:
            return
        cos_h, sin_h = math.cos(self.robot_heading), math.sin(self.robot_heading)
        ahead = -(nx * cos_h + ny * sin_h)  # where the obstacle is, in the robot's frame
        leftward = -(-nx * sin_h + ny * cos_h)
        if ahead <= 0.0:
            self._bumped_behind = True  # no bumper at the back; the contact still counts
            return
        if leftward > -_BUMPER_HALF_WIDTH * ahead:
            self.bump_left = True
        if leftward < _BUMPER_HALF_WIDTH * ahead:
            self.bump_right = True

    def _push_box(self, nx: float, ny: float, depth: float, px: float, py: float) -> None:
        """Move the box quasi-statically by a push of ``depth`` along ``n`` at point ``p``."""
        rx, ry = px - self.box_x, py - self.box_y
        cross = rx * ny - ry * nx
        k = depth / (1.0 + cross * cross / self._c2)
        self.box_x += k * nx
        self.box_y += k * ny
        heading = self.box_heading + k * cross / self._c2
        self.box_heading = (heading + math.pi) % (2.0 * math.pi) - math.pi

    def _box_against_walls(self) -> bool:
        """Push the box out of every wall it overlaps; whether any did."""
        touched = False
        half = self._half
        for rect in OBSTACLES:
            c = square_rect(self.box_x, self.box_y, math.cos(self.box_heading),
                            math.sin(self.box_heading), half, rect)
            if c is not None and c.depth_m > 0.0:
                self._push_box(c.normal_x, c.normal_y, c.depth_m, c.point_x, c.point_y)
                touched = True
        return touched
