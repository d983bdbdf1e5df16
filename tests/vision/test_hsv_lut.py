"""The lookup-table masks are exactly what cv2.inRange (and an OR for a wrapped hue) gives."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robotd.vision.hsv_lut import HsvRangeMasks

Image = np.ndarray[Any, np.dtype[np.uint8]]
Pairs = Sequence[tuple[tuple[int, int, int], tuple[int, int, int]]]


def _in_range(hsv: Image, bounds: Pairs) -> Image:
    mask: Image = np.zeros(hsv.shape[:2], np.uint8)
    for lo, hi in bounds:
        part = cv2.inRange(hsv, np.array(lo, np.uint8), np.array(hi, np.uint8))
        mask = np.asarray(cv2.bitwise_or(mask, part), dtype=np.uint8)
    return mask


def _every_value_image() -> Image:
    """256 x 256 pixels: every hue with every saturation, values cycling through 0..255."""
    h, s = np.meshgrid(np.arange(256), np.arange(256), indexing="ij")
    v = (h * 7 + s * 13) % 256
    return np.stack([h, s, v], axis=-1).astype(np.uint8)


def _object(hue: tuple[int, int], sat: tuple[int, int], val: tuple[int, int]) -> Pairs:
    (h0, h1) = hue
    s0, s1 = sorted(sat)
    v0, v1 = sorted(val)
    if h0 <= h1:
        return [((h0, s0, v0), (h1, s1, v1))]
    return [((h0, s0, v0), (179, s1, v1)), ((0, s0, v0), (h1, s1, v1))]


def test_the_default_objects_give_inranges_masks() -> None:
    hsv = _every_value_image()
    objects = [_object((170, 15), (120, 255), (60, 255)),
               _object((100, 130), (120, 255), (50, 255)),
               _object((45, 85), (120, 255), (50, 255))]
    masks = np.empty((3, *hsv.shape[:2]), np.uint8)
    HsvRangeMasks(objects, hsv.shape[:2]).fill(hsv, masks)
    for mask, bounds in zip(masks, objects, strict=True):
        expected = _in_range(hsv, bounds)
        assert np.count_nonzero(expected) > 0
        np.testing.assert_array_equal(mask, expected)


ranges = st.tuples(st.integers(0, 255), st.integers(0, 255))


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.tuples(st.integers(0, 179), st.integers(0, 179)), ranges, ranges),
                min_size=1, max_size=7))
def test_any_objects_give_inranges_masks(
        specs: list[tuple[tuple[int, int], tuple[int, int], tuple[int, int]]]) -> None:
    # Up to seven objects, wrapped or not: several groups of four terms.
    hsv = _every_value_image()
    objects = [_object(*spec) for spec in specs]
    masks = np.empty((len(objects), *hsv.shape[:2]), np.uint8)
    HsvRangeMasks(objects, hsv.shape[:2]).fill(hsv, masks)
    for mask, bounds in zip(masks, objects, strict=True):
        np.testing.assert_array_equal(mask, _in_range(hsv, bounds))


def test_pairs_with_different_saturation_bounds_stay_separate_terms() -> None:
    hsv = _every_value_image()
    bounds: Pairs = [((10, 0, 0), (20, 100, 255)), ((30, 150, 0), (40, 255, 255))]
    masks = np.empty((1, *hsv.shape[:2]), np.uint8)
    HsvRangeMasks([bounds], hsv.shape[:2]).fill(hsv, masks)
    np.testing.assert_array_equal(masks[0], _in_range(hsv, bounds))


def test_more_than_four_distinct_terms_in_one_object_is_refused() -> None:
    bounds = [((h, h, 0), (h + 1, h + 1, 255)) for h in range(0, 50, 10)]
    with pytest.raises(ValueError, match="at most 4"):
        HsvRangeMasks([bounds], (4, 4))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_extractor_finds_the_same_with_either_path(seed: int,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    # The lookup path is the robot's (32-bit x86); force each path here and compare.
    from robotd.bench.vision import synthetic_frame
    from robotd.config import Config
    from robotd.hal.camera_model import PinholeCamera
    from robotd.vision import extract

    config = Config()
    camera = PinholeCamera(320, 240, config.camera.hfov_deg)
    frame = synthetic_frame(seed)
    detections = {}
    masks = {}
    for lookup in (False, True):
        monkeypatch.setattr(extract, "LOOKUP_IS_FASTER", lookup)
        extractor = extract.ObjectExtractor(config.vision, camera)
        detections[lookup] = extractor.detect(frame)
        masks[lookup] = {label: extractor.mask(label).copy() for label in extractor.labels}
    assert len(detections[True]) == 3
    assert detections[True] == detections[False]
    for label, mask in masks[True].items():
        np.testing.assert_array_equal(mask, masks[False][label])
