"""The fixed geometry of the PBIG playground: walls, goal, dock, the lab room, start poses.

World frame: origin at the playground's south-west corner, x east, y north, z up, metres;
headings counter-clockwise from +x.  The playground is the square [0, 2] x [0, 2].  Walls
stand on its west, north and east sides; the south side is open onto the lab floor, which
reaches ``LAB_MARGIN_M`` beyond the playground on every side and ends at the room's dull walls.

Everything here is plain data (no numpy), shared by the physics, the renderer and the docs.
"""

from __future__ import annotations

import math

from robotd.records import record


@record(frozen=True)
class Rect:
    """An axis-aligned rectangle on the floor, metres."""

    x_min: float
    y_min: float
    x_max: float
    y_max: float

    def contains(self, x: float, y: float) -> bool:
        """Whether the point lies inside (edges included)."""
        return self.x_min <= x <= self.x_max and self.y_min <= y <= self.y_max

    @property
    def centre(self) -> tuple[float, float]:
        """The rectangle's centre."""
        return (self.x_min + self.x_max) / 2.0, (self.y_min + self.y_max) / 2.0

    def corners(self) -> tuple[tuple[float, float], ...]:
        """The four corners, counter-clockwise from the south-west one."""
        return ((self.x_min, self.y_min), (self.x_max, self.y_min),
                (self.x_max, self.y_max), (self.x_min, self.y_max))


@record(frozen=True)
class Wall:
    """A wall: a solid rectangular prism standing on the floor."""

    name: str
    footprint: Rect
    height_m: float


@record(frozen=True)
class Panel:
    """A coloured panel fixed on the face of a wall (seen only from the wall's side it faces).

    ``normal`` is the outward unit normal of the wall face it hangs on (e.g. (0, -1) for the
    south face of the north wall); ``span`` is its extent along the wall, ``z`` its heights.
    """

    name: str
    wall: str
    normal: tuple[float, float]
    face_offset_m: float  # the x (or y) of the wall face the panel lies on
    span_min_m: float
    span_max_m: float
    z_min_m: float
    z_max_m: float


@record(frozen=True)
class StartPose:
    """Where an episode starts: the robot's pose and the box's pose (headings in degrees)."""

    robot_x_m: float
    robot_y_m: float
    robot_heading_deg: float
    box_x_m: float
    box_y_m: float
    box_heading_deg: float


PLAYGROUND = Rect(0.0, 0.0, 2.0, 2.0)
WALL_THICKNESS_M = 0.05
WALL_HEIGHT_M = 0.30
LAB_MARGIN_M = 1.0  # the lab room's walls stand this far beyond the playground
ROOM = Rect(-LAB_MARGIN_M, -LAB_MARGIN_M, 2.0 + LAB_MARGIN_M, 2.0 + LAB_MARGIN_M)
ROOM_WALL_HEIGHT_M = 2.0

# The south wall has a doorway in its middle onto the lab floor: the way a robot (or a
# pushed box) escapes the playground, as in the paper where the robot "often escaped".  With
# the whole south side open, a robot exploring from scratch escaped in most trials before it
# learned anything; with a door it must find the way out first.
DOOR_X_MIN_M = 0.70
DOOR_X_MAX_M = 1.30

# The walls do not overlap (the north wall covers both northern corners, the south walls both
# southern ones), so that any two of them are separated by a line: the renderer's depth order
# relies on it.
WALLS: tuple[Wall, ...] = (
    Wall("west", Rect(-WALL_THICKNESS_M, 0.0, 0.0, 2.0), WALL_HEIGHT_M),
    Wall("north", Rect(-WALL_THICKNESS_M, 2.0, 2.0 + WALL_THICKNESS_M, 2.0 + WALL_THICKNESS_M),
         WALL_HEIGHT_M),
    Wall("east", Rect(2.0, 0.0, 2.0 + WALL_THICKNESS_M, 2.0), WALL_HEIGHT_M),
    Wall("south-west", Rect(-WALL_THICKNESS_M, -WALL_THICKNESS_M, DOOR_X_MIN_M, 0.0),
         WALL_HEIGHT_M),
    Wall("south-east", Rect(DOOR_X_MAX_M, -WALL_THICKNESS_M, 2.0 + WALL_THICKNESS_M, 0.0),
         WALL_HEIGHT_M),
)

# The goal: a blue floor region against the middle of the north wall, with a blue panel on the
# wall above it so that it can be seen from across the playground.
GOAL = Rect(0.75, 1.70, 1.25, 2.0)
GOAL_PANEL = Panel("goal", "north", (0.0, -1.0), 2.0, 0.75, 1.25, 0.04, 0.28)

# The charging dock: a green panel on the east wall, and the floor plate in front of it on
# which the robot charges (its centre on the plate, facing the panel).
DOCK = Rect(1.70, 0.35, 2.0, 0.75)
DOCK_PANEL = Panel("dock", "east", (-1.0, 0.0), 2.0, 0.40, 0.70, 0.04, 0.28)
DOCK_MAX_HEADING_ERROR_DEG = 35.0  # how far from facing east the robot may be and still charge

# The paper's two initial positions of Fig. 9 (robot in the south half, box in the middle),
# mirror images of each other: the robot stands off to one side behind the box, facing it,
# so it has to walk onto the goal-box line before it can turn and push.  Both are 0.6 m from
# the open south side, so that an escape takes some wandering, as in the paper.
# 1: the robot south-west of the box, facing north-east;
# 2: the robot south-east of the box, facing north-west.
START_POSES: dict[int, StartPose] = {
    1: StartPose(0.55, 0.60, 60.0, 1.00, 1.05, 0.0),
    2: StartPose(1.45, 0.60, 120.0, 1.00, 1.05, 0.0),
}
RANDOM_START = 0
# Random starts (start=0) draw the robot in this region (south half) and the box in the middle.
RANDOM_ROBOT_REGION = Rect(0.25, 0.25, 1.75, 0.80)
RANDOM_BOX_REGION = Rect(0.45, 0.85, 1.55, 1.30)


def heading_error_deg(heading_rad: float, target_deg: float) -> float:
    """The absolute angle between a heading and a target direction, degrees in [0, 180]."""
    diff = (math.degrees(heading_rad) - target_deg + 180.0) % 360.0 - 180.0
    return abs(diff)
