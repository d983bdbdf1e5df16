"""The simulator's own share of a simulated daemon's CPU time and memory, measured apart.

A daemon on ``sim://pbig`` carries the world in its process: the physics, and a renderer that
draws each exposure and keeps a bank of sensor noise (redrawn every episode).  On the robot
none of that exists, so the real-time figures are reported with and without this share:

* :func:`cpu_ms_per_tick`: in this process, a ``sim://pbig`` HAL on simulated time driven the
  way the daemon drives it at 10 Hz (a frame read, odometry, a wheel and a head command per
  tick, the camera at 15 fps), the CPU time of each tick's HAL calls, optionally paced by
  real sleeps as in real time;
* :func:`start_ms`: in a child that has imported everything else a daemon imports and built
  its brain, the time that importing ``sim_hal`` and opening the simulated HAL take (part of
  a simulated daemon's start to READY=1, none of the robot's; ``numpy.random`` among it, which
  only the simulator loads: the learners draw from ``random``);
* :func:`memory_kb`: in a child interpreter that has already imported everything the daemon
  imports but the simulator, built its brain and run the robot's vision once (so the OpenCV
  code both touch is the robot's), the resident set added by importing and opening the
  simulated HAL and running it for a few seconds of simulated time (steady: with
  ``numpy.random`` and the OpenSSL it loads on numpy 2), and its peak above that (the noise
  bank's transient).
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import time

from robotd.bench.procfs import SIM_URL, BenchError, clean_env

_MEMORY_CHILD = f"""
import json, pathlib
import numpy, cv2, zmq, msgpack, serial
import robotd.cli, robotd.daemon, robotd.asm.brain, robotd.control, robotd.persist
import robotd.pipeline, robotd.telemetry, robotd.vision.extract, robotd.vision.sensors
import numpy.fft  # the filters' blur (the robot's too)
from robotd.asm.brain import AsmBrain
from robotd.bench.procfs import parse_status
from robotd.clock import SimClock
from robotd.config import Config
from robotd.hal.registry import create_hal, hal_settings
from robotd.hal.camera_model import PinholeCamera
from robotd.vision.extract import ObjectExtractor
brain = AsmBrain(Config(), mode="learn")
camera = Config().camera
extractor = ObjectExtractor(Config().vision,
                            PinholeCamera(camera.width_px, camera.height_px, camera.hfov_deg))
# A speckled frame (not numpy.random: that is the simulator's), every kernel of the tick run.
speckle = (numpy.arange(camera.height_px * camera.width_px * 3) * 2654435761 % 251)
extractor.detect(speckle.astype(numpy.uint8).reshape(camera.height_px, camera.width_px, 3))

def status():
    m = parse_status(pathlib.Path("/proc/self/status").read_text())
    return {{"rss_kb": m.rss_kb, "hwm_kb": m.hwm_kb}}

before = status()
import sim_hal.backend, sim_hal.render  # the simulator's code is its share too
clock = SimClock()
hal = create_hal({SIM_URL!r}, hal_settings(Config(), clock))
hal.open()
for i in range(50):
    clock.advance(0.1)
    hal.camera.latest(); hal.drive.odometry(); hal.drive.set_wheel_speeds(100.0, 120.0)
print(json.dumps({{"before": before, "after": status()}}))
hal.close()
"""


_START_CHILD = f"""
import time
import numpy, cv2, zmq, msgpack, serial
import robotd.cli, robotd.daemon, robotd.asm.brain, robotd.control, robotd.persist
import robotd.pipeline, robotd.telemetry, robotd.vision.extract, robotd.vision.sensors
from robotd.asm.brain import AsmBrain
from robotd.clock import SimClock
from robotd.config import Config
from robotd.hal.registry import create_hal, hal_settings
# (Not numpy.random: only the simulator loads it, and that is its share.)
brain = AsmBrain(Config(), mode="learn")
started = time.perf_counter()
hal = create_hal({SIM_URL!r}, hal_settings(Config(), SimClock()))  # imports sim_hal
hal.open()
print((time.perf_counter() - started) * 1e3)
hal.close()
"""


def start_ms(repeats: int = 3) -> float:
    """Median milliseconds a daemon's start spends on the simulator: its imports and open."""
    times: list[float] = []
    for _ in range(repeats):
        result = subprocess.run([sys.executable, "-c", _START_CHILD], capture_output=True,
                                text=True, env=clean_env(), timeout=120, check=False)
        if result.returncode != 0:
            raise BenchError(f"the simulator start child failed: {result.stderr[-300:]}")
        times.append(float(result.stdout.strip().splitlines()[-1]))
    return statistics.median(times)


def cpu_ms_per_tick(ticks: int = 300, rate_hz: float = 10.0, fps: float = 15.0, *,
                    pace_s: float = 0.0) -> float:
    """Median CPU milliseconds of the simulator's work per daemon tick (see the module doc).

    ``pace_s``: really sleep this long between ticks, as a real-time daemon does (the caches
    go cold in between, which on a busy machine makes the same work dearer).
    """
    from robotd.clock import SimClock
    from robotd.config import ActionsConfig
    from robotd.hal.registry import HalSettings, create_hal

    clock = SimClock()
    hal = create_hal(SIM_URL, HalSettings(clock=clock, camera_fps=fps))
    speeds = [(p.left_mm_s, p.right_mm_s) for p in ActionsConfig().primitives.values()]
    arena = hal.arena
    samples: list[float] = []
    hal.open()
    try:
        for i in range(ticks):
            clock.advance(1.0 / rate_hz)
            if pace_s > 0 and i >= 10:  # ten hot ticks first: the first frames, caches
                time.sleep(pace_s)
            started = time.thread_time()
            hal.camera.latest()
            hal.drive.odometry()
            hal.pantilt.angles()
            hal.power.status()
            left, right = speeds[(i // 10) % len(speeds)]  # each primitive for 1 s
            hal.drive.set_wheel_speeds(left, right)
            hal.pantilt.set_angles(0.0, -20.0)
            if i >= 10:
                samples.append(time.thread_time() - started)
            if arena is not None and arena.outcome() is not None:
                arena.reset()
    finally:
        hal.close()
    return statistics.median(samples) * 1e3


def memory_kb() -> dict[str, int]:
    """The simulated HAL's resident set in a fully imported daemon-like child (KiB)."""
    result = subprocess.run([sys.executable, "-c", _MEMORY_CHILD], capture_output=True,
                            text=True, env=clean_env(), timeout=120, check=False)
    if result.returncode != 0:
        raise BenchError(f"the simulator memory child failed: {result.stderr.strip()[-300:]}")
    data = json.loads(result.stdout.strip().splitlines()[-1])
    before, after = data["before"], data["after"]
    return {"imports_rss_kb": before["rss_kb"],
            "steady_kb": after["rss_kb"] - before["rss_kb"],
            "peak_kb": after["hwm_kb"] - before["rss_kb"]}
