"""The logical sensors: one grid Bayesian filter per object, and the states the ASM reads.

The paper's robot "has only a single camera with which to find objects ... our robot needed
to have a logical sensor to process perceptual state information, especially to estimate
locations for out-of-sight objects" (IV.C.2).  :class:`LogicalSensors` is that sensor for every
configured object: it tracks each one's position relative to the robot with a
:class:`~robotd.vision.polar.PolarBeliefs` grid filter, moved by odometry and corrected by the
detections of every frame (or by their absence, for the part of the belief the camera sees),
and reads out the discrete states of :mod:`robotd.vision.statespace`.

One tick, as the daemon runs it::

    sensors.predict(motion.forward_mm, motion.left_mm, motion.turn_deg)
    sensors.update(extractor.detect(frame.image, pan_deg), pan_deg)   # only on a new frame
    states = sensors.states()            # {"box": ObjectState(bearing_state=5, ...), ...}
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from robotd.config import FilterConfig
from robotd.hal.camera_model import PinholeCamera
from robotd.vision.detection import Detection
from robotd.vision.geometry import HeadGeometry
from robotd.vision.polar import Measurement, PolarBeliefs
from robotd.vision.statespace import (
    PAPER_SYMBOLS,
    ObjectState,
    StateSpace,
    bearing_states,
    distance_bands,
    state_space,
)


class LogicalSensors:
    """Grid Bayesian filters of the objects ``labels``, seen through ``camera``.

    ``camera_height_mm``, ``tilt_deg`` (the head's usual tilt; :meth:`update` takes the
    current one) and ``head_forward_mm`` place the camera on the robot: they decide which
    cells the camera sees, for the negative information.
    """

    def __init__(self, config: FilterConfig, *, labels: tuple[str, ...],
                 camera: PinholeCamera, camera_height_mm: float = 250.0,
                 tilt_deg: float = -20.0, head_forward_mm: float = 0.0) -> None:
        if not labels:
            raise ValueError("the logical sensors need at least one object label")
        if len(set(labels)) != len(labels):
            raise ValueError(f"object labels must be distinct, got {labels}")
        self.config = config
        self.labels = tuple(labels)
        self.camera = camera
        self.head = HeadGeometry(camera, height_m=camera_height_mm / 1000.0, tilt_deg=tilt_deg,
                                 forward_m=head_forward_mm / 1000.0)
        self.bearing_states = bearing_states(config)
        self.distance_bands = distance_bands(config)
        self._beliefs = PolarBeliefs(config, len(self.labels))
        self._index = {label: i for i, label in enumerate(self.labels)}
        self._nearest_cache: dict[float, float | None] = {}
        self._visible: frozenset[str] = frozenset()
        self._states: dict[str, ObjectState] | None = None

    # --- the filter steps --------------------------------------------------------------------

    def reset(self, label: str | None = None) -> None:
        """Forget where one object (or every object) is: a uniform belief, "not known"."""
        self._beliefs.reset(None if label is None else self._index[label])
        if label is None:
            self._visible = frozenset()
        self._states = None

    def predict(self, d_forward_mm: float, d_left_mm: float, d_theta_deg: float) -> None:
        """The robot moved ``d_forward_mm`` ahead and ``d_left_mm`` left and turned CCW.

        The motion is in the robot's frame at the start of the step (the odometry's); the pan
        angle does not move the beliefs (they are relative to the body) and enters
        :meth:`update` instead.
        """
        self._beliefs.predict(d_forward_mm, d_left_mm, d_theta_deg)
        self._states = None

    def update(self, detections: Sequence[Detection], pan_deg: float,
               camera_hfov_deg: float | None = None, *, tilt_deg: float | None = None) -> None:
        """One frame's detections, taken with the head at ``pan_deg`` (and ``tilt_deg``).

        An object with no detection in the frame is negative information for the part of its
        belief inside the camera's view; detections of labels not tracked here are ignored
        and, should a label come twice, the more confident detection counts.
        """
        chosen: dict[str, Detection] = {}
        for detection in detections:
            if detection.label not in self._index:
                continue
            other = chosen.get(detection.label)
            if other is None or detection.confidence > other.confidence:
                chosen[detection.label] = detection
        measurements: list[Measurement | None] = []
        for label in self.labels:
            det = chosen.get(label)
            measurements.append(None if det is None else Measurement(
                det.bearing_deg, det.distance_m, det.confidence))
        hfov = self.camera.hfov_deg if camera_hfov_deg is None else float(camera_hfov_deg)
        self._beliefs.update(measurements, fov_centre_deg=pan_deg, hfov_deg=hfov,
                             nearest_visible_m=self._nearest_visible_m(tilt_deg),
                             camera_forward_m=self.head.forward_m)
        self._visible = frozenset(chosen)
        self._states = None

    def _nearest_visible_m(self, tilt_deg: float | None) -> float | None:
        key = self.head.tilt_deg if tilt_deg is None else round(float(tilt_deg), 1)
        if key not in self._nearest_cache:
            if len(self._nearest_cache) > 256:
                self._nearest_cache.clear()
            self._nearest_cache[key] = self.head.nearest_floor_m(key)
        return self._nearest_cache[key]

    # --- the outputs -----------------------------------------------------------------------------

    def states(self) -> dict[str, ObjectState]:
        """Label -> the object's discrete state (``bearing_state`` ``None``: not known)."""
        if self._states is not None:
            return dict(self._states)
        threshold = self.config.known_threshold
        result: dict[str, ObjectState] = {}
        for label, readout in zip(self.labels, self._beliefs.readouts(), strict=True):
            known = readout.certainty >= threshold
            band_mass = max(readout.band_masses)
            band = readout.band_masses.index(band_mass)
            result[label] = ObjectState(
                label=label,
                bearing_state=self.bearing_states.index(readout.bearing_deg) if known else None,
                distance_band=band if known and band_mass >= threshold else None,
                bearing_deg=readout.bearing_deg if known else None,
                distance_m=readout.distance_m if known else None,
                certainty=readout.certainty,
                visible=label in self._visible,
            )
        self._states = result
        return dict(result)

    def bearings_deg(self) -> dict[str, float | None]:
        """Label -> the most likely bearing (robot frame, positive left), ``None``: not known."""
        return {label: state.bearing_deg for label, state in self.states().items()}

    def paper_states(self) -> dict[str, int | None]:
        """The paper's variables: ``gamma`` (box bearing state), ``delta`` (goal's)."""
        states = self.states()
        return {symbol: states[label].bearing_state
                for label, symbol in PAPER_SYMBOLS.items() if label in states}

    def bearing_beliefs(self) -> dict[str, list[float]]:
        """Label -> the belief's bearing marginal (one value per sector, -180 deg first)."""
        marginal = self._beliefs.bearing_marginals()
        return {label: [float(v) for v in marginal[i]] for i, label in enumerate(self.labels)}

    def state_space(self) -> StateSpace:
        """The discrete variables and their values, for the tables' signature."""
        return state_space(self.config, self.labels)

    @property
    def beliefs(self) -> PolarBeliefs:
        """The filters themselves (read-only use: tests, plots)."""
        return self._beliefs

    def telemetry(self, detections: Sequence[Detection] | None = None) -> dict[str, Any]:
        """The ``perception`` topic's fields: states, estimates, beliefs, the last detections.

        ``beliefs`` carries each object's bearing marginal quantised to 0..255 of its peak
        (``bearing_cell_deg`` sectors from -180 deg): small on the wire, enough for a plot.
        """
        names = self.bearing_states.names()
        bands = self.distance_bands.names()
        marginal = self._beliefs.bearing_marginals()
        peak = marginal.max(axis=1, keepdims=True)
        scaled = (marginal / (peak + 1e-300) * 255.0 + 0.5).astype("uint8")
        return {
            "objects": {label: state.as_dict(names, bands)
                        for label, state in self.states().items()},
            "paper": self.paper_states(),
            "beliefs": {label: bytes(scaled[i]) for i, label in enumerate(self.labels)},
            "belief_sector_deg": self.config.bearing_cell_deg,
            "detections": [d.as_dict() for d in detections] if detections else [],
        }
