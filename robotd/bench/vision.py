"""Benchmark of the vision tick: extraction of three objects plus the filters, against bare OpenCV.

``run(quick)`` measures, side by side in one run (every repeat times every candidate in turn,
in a rotating order, so the machine's noise falls on all of them alike), medians over repeats:

* ``bare``: the OpenCV calls the extraction cannot do without, on the whole frame: one
  ``cvtColor`` to HSV, per object ``inRange`` (two and an OR for the box's red, whose hue range
  wraps around 180) and ``connectedComponentsWithStats``, all into preallocated buffers;
* ``extract``: :meth:`ObjectExtractor.detect` (the same plus labelling only the masks'
  bounding boxes, the opening of each chosen blob's region, centroid, bearing, distance);
* ``filters``: one tick of :class:`LogicalSensors` (predict with a small motion, update with
  the three detections, the discrete states);
* ``tick``: ``extract`` + ``filters``, what the daemon pays per frame.

The frame is 320x240, drawn with the simulator's colours and sensor noise (sigma 3): the box
(about 60x55 px), the goal's panel and floor patch, the charger's panel.  Everything runs
twice: with OpenCV's default thread pool and with one thread (the robot's single core).
Targets (issue 3): ``tick`` median <= 1.0 ms here and <= 1.3x ``bare``.

``format_table(result)`` renders it; ``python -m robotd.bench.vision`` prints it.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from robotd.config import Config
from robotd.hal.camera_model import PinholeCamera
from robotd.vision.extract import ObjectExtractor
from robotd.vision.sensors import LogicalSensors

TARGET_TICK_MS = 1.0
TARGET_RATIO = 1.3


def synthetic_frame(seed: int = 0) -> npt.NDArray[np.uint8]:
    """A 320x240 frame with the PBIG objects in the simulator's colours and noise."""
    rng = np.random.default_rng(seed)
    image = np.empty((240, 320, 3), np.uint8)
    image[:60] = (150, 160, 168)  # the lab's walls
    image[60:] = (160, 170, 176)  # the playground's mat
    box_front = np.array([[120, 120], [178, 124], [176, 176], [122, 172]], np.int32)
    box_top = np.array([[126, 106], [182, 108], [178, 124], [120, 120]], np.int32)
    cv2.fillConvexPoly(image, box_front, (34, 52, 180))
    cv2.fillConvexPoly(image, box_top, (40, 62, 212))
    cv2.rectangle(image, (200, 30), (290, 58), (190, 90, 25), -1)  # goal panel
    cv2.fillConvexPoly(image, np.array([[196, 64], [294, 64], [304, 76], [186, 76]], np.int32),
                       (170, 80, 22))  # goal floor patch
    cv2.rectangle(image, (20, 40), (56, 62), (50, 170, 40), -1)  # charger panel
    noise = rng.normal(0.0, 3.0, image.shape)
    return np.clip(image + noise, 0, 255).astype(np.uint8)


class _Bare:
    """The unavoidable OpenCV calls, into buffers allocated once."""

    def __init__(self, extractor: ObjectExtractor) -> None:
        h, w = extractor.camera.height_px, extractor.camera.width_px
        self.hsv = np.empty((h, w, 3), np.uint8)
        self.mask = np.empty((h, w), np.uint8)
        self.wrap = np.empty((h, w), np.uint8)
        self.labels = np.empty((h, w), np.int32)
        self.bounds = [r.bounds for r in extractor._ranges]  # the very same ranges

    def __call__(self, image: npt.NDArray[np.uint8]) -> None:
        cv2.cvtColor(image, cv2.COLOR_BGR2HSV, dst=self.hsv)
        for bounds in self.bounds:
            (lo, hi), *rest = bounds
            cv2.inRange(self.hsv, lo, hi, dst=self.mask)
            for lo2, hi2 in rest:
                cv2.inRange(self.hsv, lo2, hi2, dst=self.wrap)
                cv2.bitwise_or(self.mask, self.wrap, dst=self.mask)
            cv2.connectedComponentsWithStats(self.mask, labels=self.labels, connectivity=8,
                                             ltype=cv2.CV_32S)


def _interleaved(candidates: dict[str, Callable[[], object]], repeats: int, inner: int
                 ) -> dict[str, list[float]]:
    """Per candidate, the mean seconds per call of each repeat (candidates rotate order)."""
    names = list(candidates)
    times: dict[str, list[float]] = {name: [] for name in names}
    for r in range(repeats):
        for name in names[r % len(names):] + names[:r % len(names)]:
            call = candidates[name]
            start = time.perf_counter()
            for _ in range(inner):
                call()
            times[name].append((time.perf_counter() - start) / inner)
    return times


def _measure(repeats: int, inner: int) -> dict[str, Any]:
    cfg = Config()
    camera = PinholeCamera(cfg.camera.width_px, cfg.camera.height_px, cfg.camera.hfov_deg)
    extractor = ObjectExtractor(cfg.vision, camera, camera_height_mm=cfg.camera.height_mm,
                                tilt_deg=cfg.camera.tilt_deg)
    sensors = LogicalSensors(cfg.filter, labels=tuple(cfg.vision.objects), camera=camera,
                             camera_height_mm=cfg.camera.height_mm, tilt_deg=cfg.camera.tilt_deg,
                             head_forward_mm=cfg.vision.head_forward_mm)
    image = synthetic_frame()
    bare = _Bare(extractor)
    detections = extractor.detect(image, 5.0)
    if len(detections) != 3:  # pragma: no cover - the frame is made for it
        raise RuntimeError(f"the benchmark frame shows {len(detections)} objects, not 3")

    def filters() -> None:
        sensors.predict(15.0, 0.5, 1.5)
        sensors.update(detections, 5.0)
        sensors.states()

    def tick() -> None:
        found = extractor.detect(image, 5.0)
        sensors.predict(15.0, 0.5, 1.5)
        sensors.update(found, 5.0)
        sensors.states()

    candidates: dict[str, Callable[[], object]] = {
        "bare": lambda: bare(image),
        "extract": lambda: extractor.detect(image, 5.0),
        "filters": filters,
        "tick": tick,
    }
    for call in candidates.values():  # warm up caches and OpenCV's lazy set-up
        for _ in range(20):
            call()
    times = _interleaved(candidates, repeats, inner)
    us = {name: statistics.median(values) * 1e6 for name, values in times.items()}
    per_repeat = [t / b for t, b in zip(times["tick"], times["bare"], strict=True)]
    return {
        "us": us,
        "ratio_extract_to_bare": us["extract"] / us["bare"],
        "ratio_tick_to_bare": us["tick"] / us["bare"],
        "ratio_tick_to_bare_per_repeat_median": statistics.median(per_repeat),
    }


def run(quick: bool = False) -> dict[str, Any]:
    """Measure with OpenCV's default threads and with one thread; see the module docstring."""
    repeats, inner = (11, 20) if quick else (41, 60)
    threads = cv2.getNumThreads()
    result: dict[str, Any] = {"frame": "320x240, 3 objects (synthetic, simulator colours)",
                              "repeats": repeats, "calls_per_repeat": inner,
                              "default_threads": threads}
    try:
        result["default"] = _measure(repeats, inner)
        cv2.setNumThreads(1)
        result["one_thread"] = _measure(repeats, inner)
    finally:
        cv2.setNumThreads(threads)
    default = result["default"]
    result["targets"] = {"tick_ms": TARGET_TICK_MS, "ratio": TARGET_RATIO}
    result["ok"] = bool(default["us"]["tick"] <= TARGET_TICK_MS * 1000.0
                        and default["ratio_tick_to_bare"] <= TARGET_RATIO)
    return result


def format_table(result: dict[str, Any]) -> str:
    """The result for a terminal."""
    lines = [f"vision: {result['frame']}; medians of {result['repeats']} repeats x "
             f"{result['calls_per_repeat']} calls, interleaved"]
    for key, title in (("default", f"OpenCV threads: {result['default_threads']}"),
                       ("one_thread", "OpenCV threads: 1 (the robot's one core)")):
        part = result[key]
        us = part["us"]
        lines.append(f"  {title}")
        lines.append(f"    {'bare OpenCV calls':<30}{us['bare']:8.1f} us")
        lines.append(f"    {'extraction (3 objects)':<30}{us['extract']:8.1f} us   "
                     f"{part['ratio_extract_to_bare']:.2f}x bare")
        lines.append(f"    {'filters (predict+update+states)':<30}{us['filters']:8.1f} us")
        lines.append(f"    {'tick = extraction + filters':<30}{us['tick']:8.1f} us   "
                     f"{part['ratio_tick_to_bare']:.2f}x bare "
                     f"(per-repeat median {part['ratio_tick_to_bare_per_repeat_median']:.2f}x)")
    verdict = "meets" if result["ok"] else "MISSES"
    lines.append(f"  target: tick <= {result['targets']['tick_ms']:.1f} ms and <= "
                 f"{result['targets']['ratio']:.1f}x bare (default threads): {verdict}")
    return "\n".join(lines)


if __name__ == "__main__":
    print(format_table(run(quick=False)))
