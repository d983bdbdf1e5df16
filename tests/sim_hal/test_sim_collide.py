"""The contact tests on the floor plane."""

from __future__ import annotations

import math

import pytest

from sim_hal.collide import circle_rect, circle_square, square_corners, square_rect
from sim_hal.layout import Rect

WALL = Rect(2.0, 0.0, 2.05, 2.0)


def test_circle_rect_apart_touching_and_overlapping() -> None:
    assert circle_rect(1.0, 1.0, 0.12, WALL) is None
    assert circle_rect(2.0 - 0.12, 1.0, 0.12, WALL) is None  # touching is not overlapping
    c = circle_rect(1.9, 1.0, 0.12, WALL)
    assert c is not None
    assert (c.normal_x, c.normal_y) == (-1.0, 0.0)
    assert c.depth_m == pytest.approx(0.02)
    assert (c.point_x, c.point_y) == (2.0, 1.0)


def test_circle_centre_inside_a_rect_leaves_by_the_nearest_side() -> None:
    c = circle_rect(2.01, 1.0, 0.12, WALL)
    assert c is not None
    assert (c.normal_x, c.normal_y) == (-1.0, 0.0)
    assert c.depth_m == pytest.approx(0.13)


def test_circle_square_normal_points_from_square_to_circle() -> None:
    # A square turned by 45 degrees, a circle touching its right corner.
    half = 0.1
    corner_x = 1.0 + half * math.sqrt(2.0)
    c = circle_square(corner_x + 0.05, 1.0, 0.06, 1.0, 1.0, math.cos(math.pi / 4),
                      math.sin(math.pi / 4), half)
    assert c is not None
    assert c.normal_x == pytest.approx(1.0)
    assert c.normal_y == pytest.approx(0.0, abs=1e-12)
    assert c.depth_m == pytest.approx(0.01)
    assert c.point_x == pytest.approx(corner_x)


def test_square_corners_are_counter_clockwise_at_half_diagonal() -> None:
    corners = square_corners(1.0, 2.0, math.cos(0.3), math.sin(0.3), 0.1)
    area = sum(x0 * y1 - x1 * y0 for (x0, y0), (x1, y1)
               in zip(corners, corners[1:] + corners[:1], strict=True)) / 2.0
    assert area == pytest.approx(0.04)  # positive: counter-clockwise; side 0.2
    for x, y in corners:
        assert math.hypot(x - 1.0, y - 2.0) == pytest.approx(0.1 * math.sqrt(2.0))


def test_square_flat_against_a_wall_pushes_at_the_middle_of_its_side() -> None:
    c = square_rect(1.91, 1.0, 1.0, 0.0, 0.1, WALL)
    assert c is not None
    assert (c.normal_x, c.normal_y) == (-1.0, 0.0)
    assert c.depth_m == pytest.approx(0.01)
    assert c.point_y == pytest.approx(1.0)  # no torque


def test_tilted_square_pushes_at_its_corner() -> None:
    angle = math.radians(30)
    c = square_rect(1.88, 1.0, math.cos(angle), math.sin(angle), 0.1, WALL)
    assert c is not None
    deepest = max(square_corners(1.88, 1.0, math.cos(angle), math.sin(angle), 0.1))
    assert c.normal_x == -1.0
    assert (c.point_x, c.point_y) == pytest.approx(deepest)
    assert c.depth_m == pytest.approx(deepest[0] - 2.0)


def test_wall_end_poking_a_square_side_uses_the_wall_corner() -> None:
    # The square sits below the wall's south end, turned 30 degrees, both corners of the
    # wall's end inside it and none of its own corners inside the wall.
    angle = math.radians(30)
    c = square_rect(2.0908, -0.0573, math.cos(angle), math.sin(angle), 0.1, WALL)
    assert c is not None
    assert c.depth_m > 0
    assert (c.point_x, c.point_y) in WALL.corners()
    # The normal is the square's own side normal (pointing away from the wall, downwards).
    assert c.normal_y < 0


def test_separated_square_and_rect() -> None:
    assert square_rect(1.85, 1.0, 1.0, 0.0, 0.1, WALL) is None
    angle = math.radians(45)  # bounding boxes overlap, the shapes do not
    assert square_rect(1.87, 2.12, math.cos(angle), math.sin(angle), 0.1,
                       Rect(2.0, 2.0, 2.05, 2.05)) is None
