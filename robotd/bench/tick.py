"""The tick: each stage and the whole tick at 320x240, against the bare OpenCV calls it needs.

``run(quick)`` sets up a real :class:`~robotd.daemon.Daemon` on ``sim://pbig`` with a
:class:`~robotd.clock.SimClock` (the default config: 10 Hz ticks, a 15 fps 320x240 camera,
learning online, telemetry and control sockets on loopback, autosave on) and ticks it the way
:meth:`Daemon.run` does, with the daemon's own :class:`~robotd.tickstats.TickStats` timing
the stages (camera, vision, filters, asm, learn, telemetry, hal_write, total).

**The simulator is not part of the tick.**  On the robot a camera read is a buffer hand-off
from the capture thread; in the simulator the first ``latest()`` after an exposure steps the
physics to the exposure and renders the frame.  So before each tick (outside its timing)
the bench calls ``hal.camera.latest()`` and ``hal.drive.odometry()`` itself: the world is
stepped to "now" and the frame rendered there, timed apart as ``simulator``.  The tick's own
reads then get the same frame (no newer exposure exists at the same instant) and find the
world already in step: what remains in ``camera`` is the hand-off, as on the robot.  (A rare
episode reset by the arena still happens inside the tick, in ``learn``.)

**The bare kernels** (:class:`robotd.bench.vision._Bare`: one ``cvtColor`` to HSV, per object
``inRange``, two and an OR for the red box's wrapped hue, and ``connectedComponentsWithStats``,
into preallocated buffers, with the extractor's own colour ranges) run on every frame the
tick saw, right before or right after it (alternating), so tick and kernels share the
machine's noise.  The ratio is median tick / median kernels over all ticks, and also the
median of that ratio over ``blocks`` consecutive blocks of ticks.

Every stage is also timed in this thread's CPU time (``time.thread_time``): on a shared
machine a p99 in wall time mostly measures other processes; the CPU p99 is the tick's own.
"""

from __future__ import annotations

import bisect
import gc
import math
import statistics
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from robotd.bench.procfs import load_average
from robotd.bench.rig import SilentNotifier, bench_config
from robotd.clock import SimClock
from robotd.records import record
from robotd.tickstats import STAGES, Ring, TickStats

TARGET_P50_MS = 1.5
TARGET_P99_MS = 3.0
TARGET_RATIO = 1.5
WARMUP_TICKS = 50
#: log-spaced histogram bin edges for the plot and the JSON, 0.02 ms .. 100 ms
HISTOGRAM_EDGES_MS = tuple(round(0.02 * 10 ** (i / 12), 5) for i in range(12 * 4 - 4))

Progress = Callable[[float], None]


class DualTickStats(TickStats):
    """The daemon's stage timing, plus each stage in this thread's CPU time.

    The extra clock read per lap (~0.1 us) lands in the next stage's wall time.
    """

    def __init__(self, size: int) -> None:
        super().__init__(size)
        self.cpu_rings = {name: Ring(size) for name in STAGES}
        self._cpu_stage = 0.0
        self._cpu_tick = 0.0

    def begin_tick(self) -> None:
        """Start timing a tick (wall and CPU)."""
        super().begin_tick()
        self._cpu_tick = self._cpu_stage = time.thread_time()

    def lap(self, stage: str) -> None:
        """End a stage (wall and CPU)."""
        super().lap(stage)
        now = time.thread_time()
        self.cpu_rings[stage].add(now - self._cpu_stage)
        self._cpu_stage = now

    def end_tick(self) -> float:
        """End the tick (wall and CPU); returns its wall duration."""
        duration = super().end_tick()
        self.cpu_rings["total"].add(time.thread_time() - self._cpu_tick)
        return duration


class _GcWatch:
    """Garbage collections (per generation) and the wall time they took, while installed."""

    def __init__(self) -> None:
        self.collections = [0, 0, 0]
        self.seconds = 0.0
        self._start = 0.0

    def __call__(self, phase: str, info: dict[str, int]) -> None:
        if phase == "start":
            self._start = time.perf_counter()
        else:
            self.collections[info["generation"]] += 1
            self.seconds += time.perf_counter() - self._start


def percentile(values: Sequence[float], q: float) -> float:
    """Nearest-rank percentile ``q`` (0..100) of ``values``; NaN when empty."""
    if not values:
        return math.nan
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, max(0, round(q / 100.0 * (len(ordered) - 1))))]


def summary_ms(seconds: Sequence[float]) -> dict[str, float]:
    """p50, p99, max and mean of durations in seconds, in milliseconds."""
    if not seconds:
        return {"p50_ms": math.nan, "p99_ms": math.nan, "max_ms": math.nan, "mean_ms": math.nan}
    return {"p50_ms": percentile(seconds, 50) * 1e3, "p99_ms": percentile(seconds, 99) * 1e3,
            "max_ms": max(seconds) * 1e3, "mean_ms": statistics.fmean(seconds) * 1e3}


def histogram(seconds: Sequence[float], edges_ms: Sequence[float] = HISTOGRAM_EDGES_MS
              ) -> list[int]:
    """Counts per bin ``[edges[i], edges[i+1])``; the first and last bins hold what is beyond."""
    counts = [0] * (len(edges_ms) - 1)
    for value in seconds:
        index = bisect.bisect_right(edges_ms, value * 1e3) - 1
        counts[min(max(index, 0), len(counts) - 1)] += 1
    return counts


def _blocks(values: list[float], n_blocks: int) -> list[list[float]]:
    size = max(1, len(values) // n_blocks)
    return [values[i * size:(i + 1) * size] for i in range(n_blocks) if values[i * size:]]


def measure(ticks: int, blocks: int, *, seed: int = 1, pace_s: float = 0.0,
            progress: Progress | None = None) -> dict[str, Any]:
    """Tick a real daemon ``ticks`` times on simulated time; see the module docstring.

    ``pace_s``: really sleep this long before each measured tick, as the daemon does between
    its real-time ticks (other processes then evict its caches: the *paced* figures).
    """
    import cv2

    from robotd.bench.vision import _Bare  # the very kernels the vision section compares to
    from robotd.daemon import Daemon

    if ticks < blocks or blocks < 1:
        raise ValueError(f"need at least one tick per block, got {ticks} ticks, {blocks} blocks")
    threads_before = cv2.getNumThreads()
    watch = _GcWatch()
    load_before = load_average()
    with tempfile.TemporaryDirectory(prefix="robotd-bench-tick-") as folder:
        config = bench_config(Path(folder) / "state", seed=seed)
        clock = SimClock()
        daemon = Daemon(config, clock=clock, notifier=SilentNotifier())
        try:
            daemon.setup()
            hal, pipeline = daemon.hal, daemon.pipeline
            assert hal is not None and pipeline is not None
            bare = _Bare(pipeline.extractor)
            period_s = config.tick.period_s
            next_s = clock.monotonic()
            sim_s: list[float] = []
            sim_cpu_s: list[float] = []
            bare_s: list[float] = []
            tick_of_bare: list[int] = []
            episodes_before = daemon.episode
            last_seq = -1
            stats = DualTickStats(ticks)
            for i in range(WARMUP_TICKS + ticks):
                if i == WARMUP_TICKS:
                    # Fresh rings for the measured ticks: the daemon and its pipeline share them.
                    daemon.stats = pipeline.stats = stats
                    episodes_before = daemon.episode
                    gc.callbacks.append(watch)
                measured = i >= WARMUP_TICKS
                next_s += period_s
                clock.sleep_until(next_s)
                if measured and pace_s > 0:
                    time.sleep(pace_s)
                # The world: physics to now and the frame exposed by now (outside the tick).
                started, started_cpu = time.perf_counter(), time.thread_time()
                frame = hal.camera.latest()
                hal.drive.odometry()
                if measured:
                    sim_s.append(time.perf_counter() - started)
                    sim_cpu_s.append(time.thread_time() - started_cpu)
                # The kernels only where the tick's vision has a new frame to work on.
                image = None
                if frame is not None and frame.seq != last_seq:
                    image, last_seq = frame.image, frame.seq
                kernels_first = i % 2 == 0
                took = 0.0
                if image is not None and kernels_first:
                    started = time.perf_counter()
                    bare(image)
                    took = time.perf_counter() - started
                daemon.tick()
                if image is not None and not kernels_first:
                    started = time.perf_counter()
                    bare(image)
                    took = time.perf_counter() - started
                if measured and image is not None:
                    bare_s.append(took)
                    tick_of_bare.append(i - WARMUP_TICKS)
                if progress is not None and measured and i % 100 == 0:
                    progress((i - WARMUP_TICKS) / ticks)
            episodes = daemon.episode - episodes_before
        finally:
            if watch in gc.callbacks:
                gc.callbacks.remove(watch)
            daemon.close()
            cv2.setNumThreads(threads_before)
    recorded = _Recorded(
        wall={name: ring.values() for name, ring in stats.rings.items()},
        cpu={name: ring.values() for name, ring in stats.cpu_rings.items()},
        sim_s=sim_s, sim_cpu_s=sim_cpu_s, bare_s=bare_s, tick_of_bare=tick_of_bare,
        episodes=episodes, gc_watch=watch, opencv_threads=config.vision.opencv_threads,
        load=[load_before, load_average()])
    return _result(recorded, blocks)


@record
class _Recorded:
    """What one measurement recorded, in seconds, in tick order."""

    wall: dict[str, list[float]]  # stage -> wall time of each measured tick
    cpu: dict[str, list[float]]  # stage -> this thread's CPU time of each measured tick
    sim_s: list[float]  # the world's step and render before each tick
    sim_cpu_s: list[float]
    bare_s: list[float]  # the bare kernels on each frame ...
    tick_of_bare: list[int]  # ... and the tick that frame belongs to
    episodes: int
    gc_watch: _GcWatch
    opencv_threads: int
    load: list[list[float]]


def _result(rec: _Recorded, blocks: int) -> dict[str, Any]:
    wall, cpu, bare_s, tick_of_bare = rec.wall, rec.cpu, rec.bare_s, rec.tick_of_bare
    stages = {}
    for name in STAGES:
        row = summary_ms(wall[name])
        cpu_row = summary_ms(cpu[name])
        row["cpu_p50_ms"], row["cpu_p99_ms"] = cpu_row["p50_ms"], cpu_row["p99_ms"]
        stages[name] = row
    total = wall["total"]
    paired_total = [total[i] for i in tick_of_bare]
    paired_vision = [wall["vision"][i] for i in tick_of_bare]
    bare_median = statistics.median(bare_s) if bare_s else math.nan

    def ratio(a: list[float], b: list[float]) -> float:
        return statistics.median(a) / statistics.median(b) if a and b else math.nan

    block_ratios = [ratio(t, b) for t, b in zip(_blocks(paired_total, blocks),
                                                _blocks(bare_s, blocks), strict=True)]
    block_p99 = [percentile(b, 99) * 1e3 for b in _blocks(total, blocks)]
    result: dict[str, Any] = {
        "frame": "320x240 (sim://pbig, default config: 10 Hz ticks, 15 fps camera)",
        "ticks": len(total),
        "frames": len(bare_s),
        "blocks": blocks,
        "episodes_ended": rec.episodes,
        "opencv_threads": rec.opencv_threads,
        "stages": stages,
        "bare": summary_ms(bare_s),
        "simulator": {**summary_ms(rec.sim_s), "cpu_p50_ms": percentile(rec.sim_cpu_s, 50) * 1e3},
        "ratio_tick_to_bare": ratio(paired_total, bare_s),
        "ratio_tick_to_bare_blocks_median": (statistics.median(block_ratios)
                                             if block_ratios else math.nan),
        "ratio_vision_to_bare": ratio(paired_vision, bare_s),
        "bare_median_ms": bare_median * 1e3,
        "p99_ms_blocks_median": statistics.median(block_p99) if block_p99 else math.nan,
        "gc": {"collections": rec.gc_watch.collections, "ms": rec.gc_watch.seconds * 1e3},
        "load_average": rec.load,
        "histogram": {"edges_ms": list(HISTOGRAM_EDGES_MS),
                      "counts": {"total": histogram(total), "vision": histogram(wall["vision"]),
                                 "bare kernels": histogram(bare_s),
                                 "simulator": histogram(rec.sim_s)}},
    }
    total_row = stages["total"]
    result["targets"] = [
        _target("tick p50 (wall)", total_row["p50_ms"], TARGET_P50_MS, "ms"),
        _target("tick p99 (wall)", total_row["p99_ms"], TARGET_P99_MS, "ms"),
        _target("tick p99 (CPU time)", total_row["cpu_p99_ms"], TARGET_P99_MS, "ms"),
        _target("tick / bare vision kernels", result["ratio_tick_to_bare"], TARGET_RATIO, "x"),
    ]
    return result


def _target(name: str, value: float, limit: float, unit: str) -> dict[str, Any]:
    return {"name": name, "value": value, "limit": limit, "unit": unit,
            "ok": bool(math.isfinite(value) and value <= limit)}


def paced_summary(result: dict[str, Any], pace_s: float) -> dict[str, Any]:
    """The few figures of a paced measurement that the report shows."""
    stages = result["stages"]
    return {"ticks": result["ticks"], "pace_s": pace_s,
            "stages": {name: {k: stages[name][k] for k in ("p50_ms", "p99_ms", "cpu_p50_ms")}
                       for name in STAGES},
            "simulator_cpu_p50_ms": result["simulator"]["cpu_p50_ms"],
            "bare_median_ms": result["bare_median_ms"]}


def run(quick: bool = False, progress: Progress | None = None) -> dict[str, Any]:
    """The tick section: 600 ticks in 5 blocks with ``quick``, else 4000 in 10.

    Then a few ticks paced as in real time (30 with ``quick``, else 150, 0.1 s apart): what
    the same tick costs when the daemon sleeps between ticks and its caches go cold, which is
    what the real-time CPU share sees.  The targets are judged on the back-to-back ticks.
    """
    ticks, blocks, paced = (600, 5, 30) if quick else (4000, 10, 150)

    def main_part(fraction: float) -> None:
        if progress is not None:
            progress(0.7 * fraction)

    def paced_part(fraction: float) -> None:
        if progress is not None:
            progress(0.7 + 0.3 * fraction)

    result = measure(ticks, blocks, progress=main_part)
    pace_s = 0.1
    result["paced"] = paced_summary(measure(paced, 1, pace_s=pace_s, progress=paced_part),
                                    pace_s)
    return result


def format_table(result: dict[str, Any]) -> str:
    """The result for a terminal."""
    stages = result["stages"]
    lines = [f"tick: {result['frame']}; {result['ticks']} ticks on simulated time "
             f"({result['frames']} frames, {result['episodes_ended']} episode ends), "
             f"OpenCV threads {result['opencv_threads']}",
             f"  {'stage':<14}{'p50 ms':>9}{'p99 ms':>9}{'max ms':>9}{'mean ms':>9}"
             f"{'CPU p50':>9}{'CPU p99':>9}"]
    for name in STAGES:
        row = stages[name]
        lines.append(f"  {name:<14}{row['p50_ms']:9.3f}{row['p99_ms']:9.3f}{row['max_ms']:9.2f}"
                     f"{row['mean_ms']:9.3f}{row['cpu_p50_ms']:9.3f}{row['cpu_p99_ms']:9.3f}")
    bare, sim = result["bare"], result["simulator"]
    lines.append(f"  {'bare kernels':<14}{bare['p50_ms']:9.3f}{bare['p99_ms']:9.3f}"
                 f"{bare['max_ms']:9.2f}{bare['mean_ms']:9.3f}   (cvtColor, inRange per "
                 "object, connectedComponentsWithStats, same frames)")
    lines.append(f"  {'simulator':<14}{sim['p50_ms']:9.3f}{sim['p99_ms']:9.3f}"
                 f"{sim['max_ms']:9.2f}{sim['mean_ms']:9.3f}{sim['cpu_p50_ms']:9.3f}"
                 "            (world step + render: not in the tick)")
    paced = result.get("paced")
    if paced:
        p_total, p_vision = paced["stages"]["total"], paced["stages"]["vision"]
        lines.append(f"  paced as in real time ({paced['ticks']} ticks, {paced['pace_s']:g} s "
                     f"apart, caches cold): tick p50 {p_total['p50_ms']:.3f} ms (CPU "
                     f"{p_total['cpu_p50_ms']:.3f}), vision {p_vision['p50_ms']:.3f}, bare "
                     f"kernels {paced['bare_median_ms']:.3f}, simulator CPU "
                     f"{paced['simulator_cpu_p50_ms']:.3f}")
    gc_info = result["gc"]
    lines.append(f"  tick / bare kernels {result['ratio_tick_to_bare']:.2f}x (median of "
                 f"{result['blocks']} blocks {result['ratio_tick_to_bare_blocks_median']:.2f}x); "
                 f"vision / bare {result['ratio_vision_to_bare']:.2f}x; p99 median of blocks "
                 f"{result['p99_ms_blocks_median']:.2f} ms")
    lines.append(f"  garbage collections (gen 0/1/2) "
                 f"{'/'.join(str(n) for n in gc_info['collections'])}, {gc_info['ms']:.1f} ms in "
                 f"all; load average before/after {result['load_average']}")
    return "\n".join(lines)


if __name__ == "__main__":
    print(format_table(run(quick=True)))
