"""Vision and logical sensors: HSV object extraction and grid Bayesian filters.

The public API, re-exported lazily so that ``import robotd.vision`` costs neither OpenCV nor
numpy (the ASM and the table store only need the state descriptions):

* :class:`Detection` -- one object found in one frame;
* :class:`ObjectExtractor` -- frame -> detections (imports OpenCV when first used);
* :class:`LogicalSensors` -- the per-object grid Bayesian filters and their discrete states
  (imports numpy when first used);
* :class:`ObjectState`, :class:`StateSpace`, :func:`state_space` -- the discrete perceptual
  states (11 bearing states as the paper's gamma and delta, plus distance bands).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from robotd.lazy import lazy_getattr
from robotd.vision.detection import Detection
from robotd.vision.statespace import (
    UNKNOWN,
    BearingStates,
    DistanceBands,
    ObjectState,
    StateSpace,
    StateVariable,
    state_space,
)

if TYPE_CHECKING:
    from robotd.vision.extract import ObjectExtractor
    from robotd.vision.geometry import HeadGeometry
    from robotd.vision.sensors import LogicalSensors

__all__ = [
    "UNKNOWN",
    "BearingStates",
    "Detection",
    "DistanceBands",
    "HeadGeometry",
    "LogicalSensors",
    "ObjectExtractor",
    "ObjectState",
    "StateSpace",
    "StateVariable",
    "state_space",
]

_LAZY = {
    "ObjectExtractor": "robotd.vision.extract",
    "LogicalSensors": "robotd.vision.sensors",
    "HeadGeometry": "robotd.vision.geometry",
}

__getattr__ = lazy_getattr(__name__, _LAZY, globals())
