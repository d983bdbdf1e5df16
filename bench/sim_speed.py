"""Simulator speed: world step + one rendered frame per 0.1 s tick, in simulated time.

Run ``python bench/sim_speed.py [--quick] [--json]``.  Each configuration is timed in turn
within every repeat (so the shared machine's noise hits them alike) and the table reports the
median over the repeats; ``run(quick)`` returns the same figures as a dict.

Rows:

* ``world+render WxH``: ``World.step(0.1)`` then ``Renderer.render`` of one frame, the
  issue's targets (>= 1000 ticks/s at 160x120, >= 400 at 320x240);
* ``world only``: the physics alone (10 substeps per tick);
* ``hal WxH``: the same through the ``sim://`` backend on a ``SimClock``, as the daemon's
  ``--fast`` loop uses it: a wheel and a head command, odometry, battery, and the camera's
  latest frame (camera at 10 fps, so one render per tick).

The robot drives the paper's primitive actions in a fixed cycle, so it moves, turns, meets the
walls and the box; an episode that ends is reset.  OpenCV runs on one thread.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from collections.abc import Callable

import cv2

from robotd.clock import SimClock
from robotd.config import ActionsConfig
from robotd.hal import HalSettings, create_hal
from robotd.hal.camera_model import PinholeCamera
from sim_hal.render import Renderer
from sim_hal.world import World

TICK_S = 0.1
TARGETS = {"world+render 160x120": 1000.0, "world+render 320x240": 400.0}
SPEEDS = [(p.left_mm_s, p.right_mm_s) for p in ActionsConfig().primitives.values()]


def _world_loop(width: int, height: int, render: bool) -> Callable[[int], None]:
    world = World(seed=1)
    renderer = Renderer(PinholeCamera(width, height, 60.0))

    def ticks(n: int) -> None:
        for i in range(n):
            left, right = SPEEDS[(i // 5) % len(SPEEDS)]  # each action for 0.5 s
            world.set_wheel_speeds(left, right)
            world.step(TICK_S)
            if render:
                renderer.render(world.scene())
            if world.outcome() is not None:
                world.reset()

    return ticks


def _hal_loop(width: int, height: int) -> Callable[[int], None]:
    clock = SimClock()
    hal = create_hal("sim://pbig?seed=1", HalSettings(
        clock=clock, camera_width_px=width, camera_height_px=height, camera_fps=10.0))
    hal.open()
    arena = hal.arena
    assert arena is not None

    def ticks(n: int) -> None:
        for i in range(n):
            clock.advance(TICK_S)
            frame = hal.camera.latest()
            assert frame is not None
            hal.drive.odometry()
            hal.power.status()
            left, right = SPEEDS[(i // 5) % len(SPEEDS)]
            hal.drive.set_wheel_speeds(left, right)
            hal.pantilt.set_angles(0.0, -20.0)
            if arena.outcome() is not None:
                arena.reset()

    return ticks


def run(quick: bool = False) -> dict[str, dict[str, float]]:
    """Median ticks/s of every row (and ms per tick, and the ratio to a target if any)."""
    repeats, ticks = (3, 100) if quick else (9, 400)
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        loops = {
            "world+render 160x120": _world_loop(160, 120, True),
            "world+render 320x240": _world_loop(320, 240, True),
            "world only": _world_loop(160, 120, False),
            "hal 160x120": _hal_loop(160, 120),
            "hal 320x240": _hal_loop(320, 240),
        }
        for loop in loops.values():
            loop(20)  # warm up: first frames, noise banks, caches
        samples: dict[str, list[float]] = {name: [] for name in loops}
        for _ in range(repeats):
            for name, loop in loops.items():
                start = time.perf_counter()
                loop(ticks)
                samples[name].append(ticks / (time.perf_counter() - start))
    finally:
        cv2.setNumThreads(threads)
    results: dict[str, dict[str, float]] = {}
    for name, values in samples.items():
        rate = statistics.median(values)
        row = {"ticks_per_s": rate, "ms_per_tick": 1000.0 / rate,
               "spread": (max(values) - min(values)) / rate}
        if name in TARGETS:
            row["target_ticks_per_s"] = TARGETS[name]
            row["ratio_to_target"] = rate / TARGETS[name]
        results[name] = row
    return results


def _table(results: dict[str, dict[str, float]]) -> str:
    lines = [f"{'row':<22} {'ticks/s':>9} {'ms/tick':>8} {'target':>7} {'ratio':>6} {'spread':>7}"]
    for name, row in results.items():
        target = row.get("target_ticks_per_s")
        ratio = row.get("ratio_to_target")
        lines.append(f"{name:<22} {row['ticks_per_s']:>9.0f} {row['ms_per_tick']:>8.3f} "
                     f"{(f'{target:.0f}' if target else '-'):>7} "
                     f"{(f'{ratio:.2f}' if ratio else '-'):>6} {row['spread']:>6.0%}")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer, shorter repeats")
    parser.add_argument("--json", action="store_true", help="one JSON document")
    parser.add_argument("--cpu", type=int, default=0, help="pin to this core (Linux)")
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {args.cpu})  # one core, as on the robot
    results = run(args.quick)
    print(json.dumps(results, indent=2) if args.json else _table(results))


if __name__ == "__main__":
    main()
