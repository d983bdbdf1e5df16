"""Penetration tests between the world's shapes on the floor plane, in plain float arithmetic.

Three pairs occur: the robot's circle against a wall (an axis-aligned rectangle), the robot's
circle against the box (a square at any angle), and the box against a wall.  Each test answers
``None`` when the shapes do not overlap, else a :class:`Contact`: the unit normal along which
the *first* shape must move to get out, the depth it must move, and the contact point (used
for the torque that turns the box).  The square-against-rectangle test is the separating axis
test on the four edge normals, which is exact for two convex polygons.

Plain floats, not numpy: these run hundreds of times per simulated second on tiny inputs, where
numpy's per-call overhead would dominate.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from sim_hal.layout import Rect


class Contact(NamedTuple):
    """How the first shape must move (along ``normal`` by ``depth``) to stop overlapping."""

    normal_x: float
    normal_y: float
    depth_m: float
    point_x: float
    point_y: float


def circle_rect(cx: float, cy: float, radius: float, rect: Rect) -> Contact | None:
    """Contact of a circle (centre, radius) with an axis-aligned rectangle."""
    qx = min(max(cx, rect.x_min), rect.x_max)
    qy = min(max(cy, rect.y_min), rect.y_max)
    dx = cx - qx
    dy = cy - qy
    dist2 = dx * dx + dy * dy
    if dist2 >= radius * radius:
        return None
    if dist2 > 1e-18:
        dist = math.sqrt(dist2)
        return Contact(dx / dist, dy / dist, radius - dist, qx, qy)
    # The centre is inside the rectangle: leave through the nearest side.
    exits = ((cx - rect.x_min, -1.0, 0.0), (rect.x_max - cx, 1.0, 0.0),
             (cy - rect.y_min, 0.0, -1.0), (rect.y_max - cy, 0.0, 1.0))
    gap, nx, ny = min(exits)
    return Contact(nx, ny, gap + radius, cx + nx * gap, cy + ny * gap)


# The hot-path tests take plain positional floats: packing them into objects costs more than
# the arithmetic itself.
def circle_square(cx: float, cy: float, radius: float, bx: float, by: float,  # noqa: PLR0917
                  cos_b: float, sin_b: float, half_m: float) -> Contact | None:
    """Contact of a circle with a square (centre, heading cos/sin, half side)."""
    rx = cx - bx
    ry = cy - by
    lx = rx * cos_b + ry * sin_b  # the circle's centre in the square's own frame
    ly = -rx * sin_b + ry * cos_b
    qx = min(max(lx, -half_m), half_m)
    qy = min(max(ly, -half_m), half_m)
    dx = lx - qx
    dy = ly - qy
    dist2 = dx * dx + dy * dy
    if dist2 >= radius * radius:
        return None
    if dist2 > 1e-18:
        dist = math.sqrt(dist2)
        nlx, nly, depth = dx / dist, dy / dist, radius - dist
    else:
        exits = ((half_m + lx, -1.0, 0.0), (half_m - lx, 1.0, 0.0),
                 (half_m + ly, 0.0, -1.0), (half_m - ly, 0.0, 1.0))
        gap, nlx, nly = min(exits)
        depth = gap + radius
        qx, qy = lx + nlx * gap, ly + nly * gap
    return Contact(nlx * cos_b - nly * sin_b, nlx * sin_b + nly * cos_b, depth,
                   bx + qx * cos_b - qy * sin_b, by + qx * sin_b + qy * cos_b)


def square_corners(bx: float, by: float, cos_b: float, sin_b: float,
                   half_m: float) -> tuple[tuple[float, float], ...]:
    """The square's four corners, counter-clockwise."""
    ax, ay = half_m * cos_b, half_m * sin_b  # half the side along the square's own x axis
    return ((bx - ax + ay, by - ay - ax), (bx + ax + ay, by + ay - ax),
            (bx + ax - ay, by + ay + ax), (bx - ax - ay, by - ay + ax))


def square_rect(bx: float, by: float, cos_b: float, sin_b: float,  # noqa: PLR0917
                half_m: float, rect: Rect) -> Contact | None:
    """Contact of a square with an axis-aligned rectangle (separating axis test)."""
    ex = (rect.x_max - rect.x_min) / 2.0
    ey = (rect.y_max - rect.y_min) / 2.0
    dx = bx - (rect.x_min + ex)
    dy = by - (rect.y_min + ey)
    abs_c, abs_s = abs(cos_b), abs(sin_b)
    reach = half_m * (abs_c + abs_s)  # the square's half extent along x and along y
    overlap_x = reach + ex - abs(dx)
    if overlap_x <= 0.0:
        return None
    overlap_y = reach + ey - abs(dy)
    if overlap_y <= 0.0:
        return None
    du = dx * cos_b + dy * sin_b
    dv = -dx * sin_b + dy * cos_b
    overlap_u = half_m + ex * abs_c + ey * abs_s - abs(du)
    if overlap_u <= 0.0:
        return None
    overlap_v = half_m + ex * abs_s + ey * abs_c - abs(dv)
    if overlap_v <= 0.0:
        return None
    best = min(overlap_x, overlap_y, overlap_u, overlap_v)
    if best in (overlap_x, overlap_y):
        nx, ny = ((math.copysign(1.0, dx), 0.0) if best == overlap_x
                  else (0.0, math.copysign(1.0, dy)))
        return _square_into_rect(bx, by, cos_b, sin_b, half_m, rect, nx, ny, best)
    if best == overlap_u:
        nx, ny = math.copysign(1.0, du) * cos_b, math.copysign(1.0, du) * sin_b
    else:
        nx, ny = -math.copysign(1.0, dv) * sin_b, math.copysign(1.0, dv) * cos_b
    # A corner of the rectangle pokes into a side of the square: that corner is the contact.
    px, py = max(rect.corners(), key=lambda p: p[0] * nx + p[1] * ny)
    return Contact(nx, ny, best, px, py)


def _square_into_rect(bx: float, by: float, cos_b: float, sin_b: float,  # noqa: PLR0917
                      half_m: float, rect: Rect, nx: float, ny: float,
                      depth_m: float) -> Contact:
    """The contact of a square's corners pressing into a face of a rectangle.

    The point is the depth-weighted mean of the corners inside, so a square lying flat against
    a wall presses at the middle of its side (no spurious torque) and a tilted one at its corner.
    """
    face = _rect_face(rect, nx, ny)  # the rectangle's face the square sits against
    total = sx = sy = 0.0
    for px, py in square_corners(bx, by, cos_b, sin_b, half_m):
        pen = face - (px * nx + py * ny)
        # Only corners beside the face itself touch it (not those past the rectangle's ends).
        beside = (rect.y_min <= py <= rect.y_max) if nx != 0.0 else (
            rect.x_min <= px <= rect.x_max)
        if pen > 0.0 and beside:
            total += pen
            sx += pen * px
            sy += pen * py
    if total <= 0.0:  # cannot happen when the test found an overlap; stay safe
        return Contact(nx, ny, depth_m, bx, by)
    return Contact(nx, ny, depth_m, sx / total, sy / total)


def _rect_face(rect: Rect, nx: float, ny: float) -> float:
    """The offset along (nx, ny) of the rectangle's face whose outward normal it is."""
    if nx > 0.5:
        return rect.x_max
    if nx < -0.5:
        return -rect.x_min
    if ny > 0.5:
        return rect.y_max
    return -rect.y_min
