"""ObjectExtractor on synthetic frames: segmentation rules, buffers, validation."""

from __future__ import annotations

import dataclasses
import math
import tracemalloc

import cv2
import numpy as np
import pytest

from robotd.config import ColourConfig, Config, VisionConfig
from robotd.errors import VisionInputError
from robotd.hal.camera_model import PinholeCamera
from robotd.vision import Detection, ObjectExtractor

CAMERA = PinholeCamera()
GREY = (110, 112, 115)


def frame(noise: float = 3.0, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    image = np.empty((240, 320, 3), np.uint8)
    image[:] = GREY
    if noise:
        image[:] = np.clip(image + rng.normal(0, noise, image.shape), 0, 255).astype(np.uint8)
    return image


def hsv_colour(h: int, s: int = 220, v: int = 200) -> tuple[int, int, int]:
    bgr = cv2.cvtColor(np.array([[[h, s, v]]], np.uint8), cv2.COLOR_HSV2BGR)[0, 0]
    return int(bgr[0]), int(bgr[1]), int(bgr[2])


def extractor(**vision: object) -> ObjectExtractor:
    cfg = dataclasses.replace(Config().vision, **vision)  # type: ignore[arg-type]
    return ObjectExtractor(cfg, CAMERA)


def by_label(detections: list[Detection]) -> dict[str, Detection]:
    return {d.label: d for d in detections}


@pytest.mark.parametrize("hue", [172, 176, 179, 0, 4, 12])
def test_red_is_found_on_both_sides_of_the_hue_wrap(hue: int) -> None:
    image = frame()
    cv2.rectangle(image, (150, 100), (179, 129), hsv_colour(hue), -1)
    found = by_label(extractor().detect(image))
    assert set(found) == {"box"}
    assert found["box"].area_px == pytest.approx(900, abs=20)
    assert found["box"].centroid_px == pytest.approx((164.5, 114.5), abs=0.3)


@pytest.mark.parametrize("hue", [20, 40, 90, 140, 160])
def test_colours_outside_every_range_are_not_objects(hue: int) -> None:
    image = frame()
    cv2.rectangle(image, (150, 100), (179, 129), hsv_colour(hue), -1)
    assert extractor().detect(image) == []


def test_one_detection_per_object_the_largest_blob() -> None:
    image = frame()
    red = hsv_colour(3)
    cv2.rectangle(image, (20, 20), (39, 39), red, -1)  # 400 px
    cv2.rectangle(image, (200, 150), (249, 189), red, -1)  # 2000 px: this one
    cv2.rectangle(image, (100, 20), (109, 29), hsv_colour(115), -1)  # a goal
    found = by_label(extractor().detect(image))
    assert set(found) == {"box", "goal"}
    assert found["box"].bbox_px == (200, 150, 50, 40)
    assert found["box"].area_px == 2000


def test_blobs_below_the_minimum_area_are_ignored() -> None:
    image = frame()
    cv2.rectangle(image, (150, 100), (153, 103), hsv_colour(3), -1)  # 16 px < 20
    assert extractor().detect(image) == []
    cv2.rectangle(image, (150, 100), (155, 104), hsv_colour(3), -1)  # 30 px
    assert [d.label for d in extractor().detect(image)] == ["box"]


def test_speckle_does_not_make_a_detection() -> None:
    rng = np.random.default_rng(3)
    image = frame()
    ys, xs = rng.integers(0, 240, 400), rng.integers(0, 320, 400)
    image[ys, xs] = hsv_colour(3)  # 400 isolated red pixels
    for cleanup in ("roi", "frame", "none"):
        assert extractor(cleanup=cleanup).detect(image) == []


def test_roi_opening_removes_a_thin_spur_from_the_centroid() -> None:
    image = frame(noise=0)
    cv2.rectangle(image, (100, 100), (129, 129), hsv_colour(3), -1)
    cv2.line(image, (130, 115), (200, 115), hsv_colour(3), 1)  # 1 px spur, 71 px
    plain = by_label(extractor(cleanup="none").detect(image))["box"]
    opened = by_label(extractor(cleanup="roi").detect(image))["box"]
    assert opened.area_px == 900
    assert opened.centroid_px == pytest.approx((114.5, 114.5), abs=0.01)
    assert plain.centroid_px[0] > 116  # the spur pulls the raw centroid right


def test_labelling_the_bounding_box_equals_labelling_the_frame() -> None:
    rng = np.random.default_rng(7)
    ex = extractor(cleanup="none")
    for _ in range(30):
        mask = np.zeros((240, 320), np.uint8)
        for _ in range(int(rng.integers(1, 6))):
            x, y = int(rng.integers(0, 300)), int(rng.integers(0, 220))
            cv2.circle(mask, (x, y), int(rng.integers(2, 25)), 255, -1)
        _, _, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=8)
        best = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
        blob = ex._largest_blob(mask, 1)  # the private step: its equivalence is the point
        assert blob is not None
        assert blob.area_px == stats[best, cv2.CC_STAT_AREA]
        assert blob.bbox_px == tuple(int(v) for v in stats[best, :4])
        assert (blob.u_px, blob.v_px) == pytest.approx(tuple(centroids[best]), abs=1e-9)


def test_the_bearing_comes_from_the_tilted_camera_and_the_pan() -> None:
    image = frame()
    u = CAMERA.column_for_bearing(20.0)
    cv2.rectangle(image, (round(u) - 5, 115), (round(u) + 5, 125), hsv_colour(3), -1)
    vision = dataclasses.replace(Config().vision, head_forward_mm=0.0)
    level = ObjectExtractor(vision, CAMERA, tilt_deg=0.0)
    det = level.detect(image, pan_deg=0.0)[0]
    assert det.bearing_deg == pytest.approx(20.0, abs=0.1)
    det = level.detect(image, pan_deg=-35.0)[0]
    assert det.bearing_deg == pytest.approx(-15.0, abs=0.1)
    det = level.detect(image, pan_deg=170.0)[0]
    assert det.bearing_deg == pytest.approx(-170.0, abs=0.1)  # wrapped
    tilted = ObjectExtractor(vision, CAMERA, tilt_deg=-20.0).detect(image)[0]
    # On the centre row a camera tilted by t sees bearing atan(tan(b) / cos(t)).
    expected = math.degrees(math.atan(math.tan(math.radians(20.0)) / math.cos(math.radians(20))))
    assert tilted.bearing_deg == pytest.approx(expected, abs=0.1)


def test_confidence_is_lower_at_the_border_and_for_small_blobs() -> None:
    ex = extractor()
    image = frame()
    cv2.rectangle(image, (150, 100), (189, 139), hsv_colour(3), -1)
    inside = ex.detect(image)[0].confidence
    image = frame()
    cv2.rectangle(image, (0, 100), (39, 139), hsv_colour(3), -1)
    border = ex.detect(image)[0].confidence
    image = frame()
    cv2.rectangle(image, (150, 100), (155, 104), hsv_colour(3), -1)
    small = ex.detect(image)[0].confidence
    assert inside > 0.99
    assert border == pytest.approx(inside * 0.1, rel=0.01)
    assert small < 0.8


def test_masks_are_kept_for_the_inspect_tool() -> None:
    ex = extractor()
    with pytest.raises(RuntimeError):
        ex.mask("box")
    image = frame()
    cv2.rectangle(image, (150, 100), (179, 129), hsv_colour(3), -1)
    ex.detect(image)
    assert cv2.countNonZero(ex.mask("box")) >= 900
    assert cv2.countNonZero(ex.mask("goal")) == 0
    assert ex.blob_bbox("box") == (150, 100, 30, 30)
    assert ex.blob_bbox("goal") is None


@pytest.mark.parametrize("cleanup", ["roi", "frame", "none"])
def test_no_frame_sized_allocation_per_call(cleanup: str) -> None:
    ex = extractor(cleanup=cleanup)
    image = frame()
    for hue, x in ((3, 20), (115, 120), (60, 220)):
        cv2.rectangle(image, (x, 100), (x + 60, 180), hsv_colour(hue), -1)
    ex.detect(image, 5.0)  # the first call may allocate (OpenCV's own lazy set-up)
    tracemalloc.start()
    try:
        for _ in range(5):
            assert len(ex.detect(image, 5.0)) == 3
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 240 * 320 // 4, f"peak {peak} bytes: something frame-sized is allocated"


@pytest.mark.parametrize(("image", "message"), [
    (np.zeros((240, 320), np.uint8), "colour (BGR)"),
    (np.zeros((240, 320, 4), np.uint8), "colour (BGR)"),
    (np.zeros((240, 320, 3), np.float32), "8-bit"),
    (np.zeros((480, 640, 3), np.uint8), "640x480 but the camera is configured as 320x240"),
    ([[1, 2, 3]], "numpy array"),
])
def test_bad_frames_are_refused_clearly(image: object, message: str) -> None:
    with pytest.raises(VisionInputError, match=message.replace("(", r"\(").replace(")", r"\)")):
        extractor().detect(image)  # type: ignore[arg-type]


def test_a_new_object_from_the_config_is_found() -> None:
    objects = {**Config().vision.objects,
               "ball": ColourConfig(hue_min=20, hue_max=30, sat_min=120, val_min=60)}
    ex = ObjectExtractor(VisionConfig(objects=objects), CAMERA)
    image = frame()
    cv2.rectangle(image, (150, 100), (179, 129), hsv_colour(25), -1)
    assert [d.label for d in ex.detect(image)] == ["ball"]
    assert ex.labels == ("box", "goal", "charger", "ball")


def test_detection_as_dict_is_plain_data() -> None:
    image = frame()
    cv2.rectangle(image, (150, 100), (179, 129), hsv_colour(3), -1)
    fields = extractor().detect(image)[0].as_dict()
    assert set(fields) == {"label", "bearing_deg", "distance_m", "area_px", "centroid_px",
                           "confidence", "bbox_px"}
    assert fields["label"] == "box" and isinstance(fields["area_px"], int)


def test_opencv_ipp_follows_the_config_process_wide() -> None:
    # Off by default, as on the robot (Debian's OpenCV has no IPP); a build without IPP
    # cannot turn it on, so "on" is asserted only where OpenCV has it.
    before = cv2.ipp.useIPP()
    try:
        cv2.ipp.setUseIPP(True)
        has_ipp = cv2.ipp.useIPP()
        ObjectExtractor(VisionConfig(), CAMERA)
        assert cv2.ipp.useIPP() is False
        ObjectExtractor(VisionConfig(opencv_ipp=True), CAMERA)
        assert cv2.ipp.useIPP() is has_ipp
    finally:
        cv2.ipp.setUseIPP(before)
