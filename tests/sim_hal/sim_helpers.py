"""Helpers of the simulator's tests: worlds with the randomness that a test does not want off."""

from __future__ import annotations

import math

from sim_hal.physics import PhysicsParams
from sim_hal.world import World, WorldParams


def make_world(*, slip: float = 0.0, lighting: float = 0.0, seed: int = 0, start: int = 1,
               max_speed_m_s: float = 0.30, **options: object) -> World:
    """A world (slip and lighting off unless asked), reset with ``options``."""
    params = WorldParams(physics=PhysicsParams(slip=slip, max_speed_m_s=max_speed_m_s),
                         lighting=lighting, start=start)
    world = World(params, seed=seed)
    if options:
        world.reset(seed=seed, options=options)
    return world


def run(world: World, seconds: float, left_mm_s: float, right_mm_s: float,
        check_every_step: bool = True) -> None:
    """Drive with constant commands, asserting after every substep that nothing overlaps."""
    world.set_wheel_speeds(left_mm_s, right_mm_s)
    dt = world.params.physics.dt_s
    for _ in range(round(seconds / dt)):
        world.step(dt)
        if check_every_step:
            assert world.overlaps() == []


def angle_diff_deg(a_rad: float, b_rad: float) -> float:
    """The signed difference a - b, degrees in (-180, 180]."""
    return (math.degrees(a_rad - b_rad) + 180.0) % 360.0 - 180.0
