"""Per-object HSV masks of one frame: cv2.inRange per bound pair vs one lookup pass.

    .venv/bin/python bench/hsv_masks.py          # any stack; the i386 root's python3 too

Both candidates fill the same preallocated masks of the default objects (box: red, wrapping
around 180, so two inRange and an OR; goal; charger) on robotd.bench.vision's synthetic
320x240 frame, with OpenCV on one thread (the robot's single core).  Interleaved repeats,
medians, ratio measured side by side in the same run.
"""

from __future__ import annotations

import platform
import statistics
import time

import cv2
import numpy as np

from robotd.bench.vision import synthetic_frame
from robotd.config import Config
from robotd.vision.extract import _colour_range
from robotd.vision.hsv_lut import HsvRangeMasks

REPEATS = 31
CALLS = 50


def main() -> None:
    cv2.setNumThreads(1)
    hsv = np.asarray(cv2.cvtColor(synthetic_frame(), cv2.COLOR_BGR2HSV), dtype=np.uint8)
    ranges = [_colour_range(label, colour) for label, colour in Config().vision.objects.items()]
    masks = np.empty((len(ranges), *hsv.shape[:2]), np.uint8)
    wrap = np.empty(hsv.shape[:2], np.uint8)
    lut = HsvRangeMasks([r.bounds for r in ranges], hsv.shape[:2])

    def in_range() -> None:
        for i, r in enumerate(ranges):
            (lo, hi), *rest = r.bounds
            cv2.inRange(hsv, lo, hi, dst=masks[i])
            for lo2, hi2 in rest:
                cv2.inRange(hsv, lo2, hi2, dst=wrap)
                cv2.bitwise_or(masks[i], wrap, dst=masks[i])

    def lookup() -> None:
        lut.fill(hsv, masks)

    in_range()
    expected = masks.copy()
    lookup()
    assert np.array_equal(masks, expected), "the lookup masks differ from inRange's"
    times: dict[str, list[float]] = {"inRange": [], "lookup": []}
    for _ in range(REPEATS):
        for name, fn in (("inRange", in_range), ("lookup", lookup)):
            start = time.perf_counter()
            for _ in range(CALLS):
                fn()
            times[name].append((time.perf_counter() - start) / CALLS * 1e3)
    med = {name: statistics.median(values) for name, values in times.items()}
    print(f"{platform.machine()} numpy {np.__version__} OpenCV {cv2.__version__}: "
          f"inRange {med['inRange']:.3f} ms, lookup {med['lookup']:.3f} ms, "
          f"ratio {med['inRange'] / med['lookup']:.2f}x (medians of {REPEATS})")


if __name__ == "__main__":
    main()
