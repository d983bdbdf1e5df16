"""The masks of several HSV ranges from one lookup pass: exactly ``cv2.inRange``'s masks.

Debian's i386 OpenCV (the robot's) is built without an SSE2 baseline, so ``inRange`` runs its
scalar loop: 0.3-0.8 ms per 320x240 frame and range here, four ranges a frame (red wraps),
up to 3 ms of a 7 ms real-time tick (~30 ms on a C3).  Table lookups are cheap without SIMD:

1. one 3-channel ``LUT``: per channel, every range ("term") whose bounds hold the value adds
   ``4**term`` (a base-4 digit per term, up to four terms in a byte);
2. one ``transform`` sums the three channels: a term's digit is 3 exactly where all three
   channels are in its bounds (no carry: each digit is at most 3);
3. per object one 1-channel ``LUT`` maps the byte to 255 where one of its terms' digits is 3.

``bench/hsv_masks.py`` measures both side by side on a 320x240 frame with the three default
objects: on Debian i386 (OpenCV 4.6) the lookup is 2-5x faster (1.2 -> 0.57 ms under load,
1.7 -> 0.34 ms quiet); with the SIMD builds on amd64 (PyPI's 4.6 and 5.x) ``inRange`` wins
(0.31-0.34 vs 0.47-0.49 ms), so :data:`LOOKUP_IS_FASTER` picks the lookup for 32-bit x86
only.  The masks are bit-identical to the ``inRange``/``bitwise_or`` ones
(tests/vision/test_hsv_lut.py).
"""

from __future__ import annotations

import platform
import struct
from collections.abc import Sequence
from typing import TYPE_CHECKING

import cv2
import numpy as np

if TYPE_CHECKING:  # annotations only: numpy.typing costs ~4 ms at start
    import numpy.typing as npt

    Bounds = tuple[npt.ArrayLike, npt.ArrayLike]  # inRange's (lower, upper), each (h, s, v)
    Image = npt.NDArray[np.uint8]

# 32-bit x86: the only OpenCV there is a distribution's (no PyPI wheel), built for i686
# without SSE2; an i386 userland on an x86-64 kernel reports x86_64, hence the pointer size.
LOOKUP_IS_FASTER = (struct.calcsize("P") == 4
                    and platform.machine() in ("i386", "i486", "i586", "i686", "x86_64"))

_TERMS_PER_BYTE = 4  # base-4 digits: 3 * (1 + 4 + 16 + 64) = 255 still fits a byte
_SUM_CHANNELS = np.ones((1, 3), dtype=np.float32)  # transform: h + s + v codes, exact


def _terms(bounds: Sequence[Bounds]) -> list[tuple[Image, Image, Image]]:
    """One object's terms: per channel, which values 0..255 are inside.

    Bound pairs with the same saturation and value bounds (a wrapped hue range) merge into
    one term whose hue set is their union, so a red object costs one term, not two.
    """
    values = np.arange(256)
    merged: dict[tuple[int, int, int, int], Image] = {}
    for lower, upper in bounds:
        lo, hi = np.asarray(lower).tolist(), np.asarray(upper).tolist()
        key = (int(lo[1]), int(hi[1]), int(lo[2]), int(hi[2]))
        hue = ((values >= int(lo[0])) & (values <= int(hi[0]))).astype(np.uint8)
        merged[key] = merged[key] | hue if key in merged else hue
    return [(hue,
             ((values >= s_lo) & (values <= s_hi)).astype(np.uint8),
             ((values >= v_lo) & (values <= v_hi)).astype(np.uint8))
            for (s_lo, s_hi, v_lo, v_hi), hue in merged.items()]


class HsvRangeMasks:
    """Fills one mask per object (255 inside any of its HSV bound pairs, else 0) per frame.

    ``objects[i]`` is the list of ``(lower, upper)`` bound pairs of object ``i``, as given to
    ``cv2.inRange`` (two for a hue range that wraps around 180).  ``shape`` is the frames'
    ``(height, width)``: the scratch images are allocated once.
    """

    def __init__(self, objects: Sequence[Sequence[Bounds]], shape: tuple[int, int]) -> None:
        # Objects are packed into groups of at most four terms; each group is one pass.
        self._groups: list[tuple[Image, list[tuple[int, Image]]]] = []
        group: list[tuple[int, list[tuple[Image, Image, Image]]]] = []
        used = 0
        for index, bounds in enumerate(objects):
            terms = _terms(bounds)
            if len(terms) > _TERMS_PER_BYTE:
                raise ValueError(f"object {index}: at most {_TERMS_PER_BYTE} distinct "
                                 "saturation/value bounds")
            if used + len(terms) > _TERMS_PER_BYTE:
                self._groups.append(self._tables(group))
                group, used = [], 0
            group.append((index, terms))
            used += len(terms)
        if group:
            self._groups.append(self._tables(group))
        self._coded3 = np.empty((*shape, 3), dtype=np.uint8)
        self._coded = np.empty(shape, dtype=np.uint8)

    @staticmethod
    def _tables(group: list[tuple[int, list[tuple[Image, Image, Image]]]],
                ) -> tuple[Image, list[tuple[int, Image]]]:
        """The group's channel table (1, 256, 3) and each object's output table (256,)."""
        channel = np.zeros((1, 256, 3), dtype=np.int64)
        codes = np.arange(256, dtype=np.int64)
        outputs: list[tuple[int, Image]] = []
        digit = 0
        for index, terms in group:
            inside = np.zeros(256, dtype=bool)
            for hue, sat, val in terms:
                shift = 2 * digit  # base 4: two bits a digit
                channel[0, :, 0] += hue.astype(np.int64) << shift
                channel[0, :, 1] += sat.astype(np.int64) << shift
                channel[0, :, 2] += val.astype(np.int64) << shift
                # Shifts, not `codes // 4**digit`: Debian i386's numpy 1.24.2 divides int32
                # arrays by a scalar wrongly when it dispatches to AVX-512 (as on this host).
                inside |= ((codes >> shift) & 3) == 3
                digit += 1
            outputs.append((index, np.where(inside, 255, 0).astype(np.uint8)))
        return channel.astype(np.uint8), outputs

    def fill(self, hsv: Image, masks: Image) -> None:
        """Write object ``i``'s mask of the HSV frame ``hsv`` into ``masks[i]`` (contiguous)."""
        for channel_table, outputs in self._groups:
            cv2.LUT(hsv, channel_table, dst=self._coded3)
            cv2.transform(self._coded3, _SUM_CHANNELS, dst=self._coded)
            for index, table in outputs:
                cv2.LUT(self._coded, table, dst=masks[index])
