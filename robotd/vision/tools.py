"""The vision commands people use when they set a robot up (``robotd vision ...``).

* ``detect IMAGE [--json] [--pan DEG]`` -- the detections in one image file;
* ``inspect IMAGE -o OUT.png`` -- the frame with masks, blobs, centroids and bearings;
* ``calibrate IMAGE --object LABEL --roi x,y,w,h [--json]`` -- an HSV range for the config.

Each takes the robot's config (``--config``, else /etc/robotd/robotd.toml, else the
built-ins) for the colour ranges and the camera, so what it shows is what the daemon would
see.  Bad input is one :class:`~robotd.errors.RobotdError` line.
"""

from __future__ import annotations

import argparse
import json
import math

from robotd.config import Config, load_config
from robotd.errors import UsageError, VisionInputError
from robotd.hal.camera_model import PinholeCamera
from robotd.vision.calibrate import parse_roi, suggest
from robotd.vision.extract import ObjectExtractor
from robotd.vision.imageio import read_bgr, write_image


def _extractor(config: Config) -> ObjectExtractor:
    cam = config.camera
    return ObjectExtractor(config.vision, PinholeCamera(cam.width_px, cam.height_px, cam.hfov_deg),
                           camera_height_mm=cam.height_mm, tilt_deg=cam.tilt_deg)


def _pan(args: argparse.Namespace) -> float:
    pan = float(getattr(args, "pan", 0.0) or 0.0)
    if not math.isfinite(pan) or abs(pan) > 180:
        raise UsageError(f"--pan {pan}: must be a finite angle within +-180 degrees")
    return pan


def _check_image(extractor: ObjectExtractor, image: object, path: str) -> None:
    """The extractor's check of the image, its error naming the file as every input error does."""
    try:
        extractor.check_image(image)
    except VisionInputError as exc:
        raise VisionInputError(f"{path}: {exc}") from None


def cmd_detect(args: argparse.Namespace) -> int:
    """Print the detections in one image (``--json``: one JSON document)."""
    config = load_config(args.config)
    pan = _pan(args)
    image = read_bgr(args.image)
    extractor = _extractor(config)
    _check_image(extractor, image, args.image)
    detections = extractor.detect(image, pan)
    if args.json:
        height, width = image.shape[:2]
        print(json.dumps({"image": str(args.image), "width_px": width, "height_px": height,
                          "pan_deg": pan, "detections": [d.as_dict() for d in detections]}))
        return 0
    if not detections:
        print(f"{args.image}: no objects found ({', '.join(extractor.labels)})")
    for d in detections:
        bearing = round(d.bearing_deg, 2) + 0.0  # + 0.0: never "-0.00"
        print(f"{d.label:8s} bearing {bearing:+7.2f} deg  distance {d.distance_m:5.2f} m  "
              f"area {d.area_px:6d} px  centroid ({d.centroid_px[0]:6.1f}, "
              f"{d.centroid_px[1]:6.1f})  confidence {d.confidence:.2f}")
    return 0


def cmd_inspect(args: argparse.Namespace) -> int:
    """Write the frame with masks, blobs, centroids and bearings drawn on it."""
    from robotd.vision.overlay import draw_inspection

    config = load_config(args.config)
    pan = _pan(args)
    image = read_bgr(args.image)
    extractor = _extractor(config)
    _check_image(extractor, image, args.image)
    detections = extractor.detect(image, pan)
    picture = draw_inspection(image, extractor, detections, pan)
    path = write_image(args.output, picture, keep=args.image)
    found = ", ".join(f"{d.label} {d.bearing_deg:+.1f} deg" for d in detections) or "nothing"
    print(f"wrote {path}: {found}")
    return 0


def cmd_calibrate(args: argparse.Namespace) -> int:
    """Suggest an HSV range for ``--object`` from the ``--roi`` of an image."""
    label = str(args.object)
    if not label.isidentifier() or len(label) > 32:
        raise UsageError(f"--object {label!r}: a label is a short identifier (letters, "
                         "digits, _)")
    config = load_config(getattr(args, "config", None))
    image = read_bgr(args.image)
    height, width = image.shape[:2]
    roi = parse_roi(args.roi, width, height)
    suggestion = suggest(image, roi)
    if args.json:
        print(json.dumps(suggestion.as_dict(label)))
        return 0
    known = label in config.vision.objects
    note = (f"replaces the current range of {label!r}" if known
            else f"{label!r} is a new object: add it with this table")
    print(f"# robotd vision calibrate {args.image} --object {label} --roi {args.roi}")
    print(suggestion.toml(label, note), end="")
    return 0
