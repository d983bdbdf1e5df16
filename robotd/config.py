"""The configuration: TOML (tomllib) into frozen, validated dataclasses.

A file only needs the keys it changes; everything else keeps its default, also inside tables
(``[vision.objects.box]`` with one key changes that key of the box only).  Every value is
checked for its type and its range, and the first problem is reported as one line naming the
file, the key and the bad value, for example::

    /etc/robotd/robotd.toml: [tick] rate_hz = 0: must be in [1, 100]

Unknown keys are errors too (with the nearest known key suggested): a typo must never turn
into a silently ignored setting on a robot.

The section classes are plain data; the modules that use a section document what its values
mean.  ``docs/configuration.md`` lists every key.
"""

from __future__ import annotations

import dataclasses
import math
import os
import socket
import tomllib
import types
import typing
from collections.abc import Mapping
from dataclasses import field
from pathlib import Path
from typing import Any, ClassVar, Literal, TypeVar, get_args, get_origin, get_type_hints

from robotd.errors import ConfigError
from robotd.records import record

DEFAULT_CONFIG_PATH = Path("/etc/robotd/robotd.toml")
DEFAULT_STATE_DIR = Path("/var/lib/robotd")


def _check(ok: bool, key: str, value: object, message: str) -> None:
    """Raise the validation error the loader turns into ``[section] key = value: message``."""
    if not ok:
        raise _InvalidValueError(key, value, message)


class _InvalidValueError(ValueError):
    def __init__(self, key: str, value: object, message: str) -> None:
        super().__init__(f"{key} = {value!r}: {message}")
        self.key = key


def _positive(obj: object, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        _check(value > 0, name, value, "must be positive")


# --- sections -----------------------------------------------------------------------------


def is_robot_id(text: str) -> bool:
    """Whether ``text`` can name a robot: at most 64 printable characters."""
    return len(text) <= 64 and text.isprintable()


@record(frozen=True)
class RobotConfig:
    """Who this robot is and its body's dimensions."""

    id: str = ""  # empty: the host name
    wheel_base_mm: float = 200.0
    max_speed_mm_s: float = 300.0

    def __post_init__(self) -> None:
        _check(is_robot_id(self.id), "id", self.id,
               "must be at most 64 printable characters")
        _positive(self, "wheel_base_mm", "max_speed_mm_s")
        # The serial protocol carries speeds as signed 16-bit mm/s (docs/protocol.md).
        _check(self.max_speed_mm_s <= 10_000, "max_speed_mm_s", self.max_speed_mm_s,
               "must be at most 10000 (10 m/s)")

    @property
    def robot_id(self) -> str:
        """The configured id, or the host name when none is set."""
        return self.id or socket.gethostname()


@record(frozen=True)
class HalConfig:
    """Which backends to use: the robot's body, and optionally a separate camera."""

    url: str = "sim://pbig"
    camera_url: str = ""  # empty: the camera of the robot backend (the simulator has one)
    trace: bool = False  # log every serial frame, decoded (robotd.hal.serial.trace, level info)

    def __post_init__(self) -> None:
        _check("://" in self.url, "url", self.url, "must be an URL such as sim://pbig")
        _check(not self.camera_url or "://" in self.camera_url, "camera_url", self.camera_url,
               "must be empty or an URL such as v4l2:///dev/video0")


@record(frozen=True)
class CameraConfig:
    """The camera: image size, frame rate, field of view and where it sits on the robot."""

    width_px: int = 320
    height_px: int = 240
    fps: float = 15.0
    hfov_deg: float = 60.0
    height_mm: float = 250.0  # lens above the floor
    tilt_deg: float = -20.0  # the head's default tilt (negative: looking down)

    def __post_init__(self) -> None:
        _check(16 <= self.width_px <= 4096, "width_px", self.width_px, "must be in [16, 4096]")
        _check(16 <= self.height_px <= 4096, "height_px", self.height_px, "must be in [16, 4096]")
        _check(0 < self.fps <= 240, "fps", self.fps, "must be in (0, 240]")
        _check(1 <= self.hfov_deg < 180, "hfov_deg", self.hfov_deg, "must be in [1, 180)")
        _check(0 < self.height_mm <= 2000, "height_mm", self.height_mm, "must be in (0, 2000]")
        _check(-90 <= self.tilt_deg <= 90, "tilt_deg", self.tilt_deg, "must be in [-90, 90]")


@record(frozen=True)
class PanTiltConfig:
    """The head's mechanical range, degrees (pan positive left, tilt positive up)."""

    pan_min_deg: float = -90.0
    pan_max_deg: float = 90.0
    tilt_min_deg: float = -45.0
    tilt_max_deg: float = 20.0

    def __post_init__(self) -> None:
        # The serial protocol carries angles as signed 16-bit centidegrees (docs/protocol.md).
        for name in ("pan_min_deg", "pan_max_deg", "tilt_min_deg", "tilt_max_deg"):
            _check(-180 <= getattr(self, name) <= 180, name, getattr(self, name),
                   "must be in [-180, 180]")
        _check(self.pan_min_deg < self.pan_max_deg, "pan_min_deg", self.pan_min_deg,
               "must be below pan_max_deg")
        _check(self.tilt_min_deg < self.tilt_max_deg, "tilt_min_deg", self.tilt_min_deg,
               "must be below tilt_max_deg")


@record(frozen=True)
class PowerConfig:
    """Battery voltages that count as empty and full."""

    empty_v: float = 6.0
    full_v: float = 8.4

    def __post_init__(self) -> None:
        _check(0 < self.empty_v < self.full_v, "empty_v", self.empty_v,
               "must be positive and below full_v")


@record(frozen=True)
class TickConfig:
    """The control loop's rate."""

    # At least 1 Hz: the loop polls the control socket, answers SIGTERM and pings the
    # watchdog once per tick, and a 0.5 s primitive needs ticks to end on.  (At 0.05 Hz a
    # SIGTERM took 18 s, past the unit's TimeoutStopSec, and WatchdogSec=5 killed it.)
    rate_hz: float = 10.0

    def __post_init__(self) -> None:
        _check(1 <= self.rate_hz <= 100, "rate_hz", self.rate_hz, "must be in [1, 100]")

    @property
    def period_s(self) -> float:
        """Seconds per tick."""
        return 1.0 / self.rate_hz


@record(frozen=True)
class ColourConfig:
    """An object's colour as an HSV box (OpenCV ranges: hue 0..179, s and v 0..255).

    ``hue_min > hue_max`` wraps around 180, as red does (e.g. 170 .. 10).  ``size_m`` is the
    object's apparent size (the square root of its visible area seen from the front) for the
    area-based distance model, used when the blob's base is not in the picture (see
    docs/vision.md).  A label that is not one of the built-in objects must give its hue range:
    ``[vision.objects.bxo]`` with only ``hue_min`` is a typo, not a new object.
    """

    #: what a new entry (a label the defaults do not have) must give (see ``_convert``)
    required_when_new: ClassVar[tuple[str, ...]] = ("hue_min", "hue_max")

    hue_min: int = 0
    hue_max: int = 179
    sat_min: int = 0
    sat_max: int = 255
    val_min: int = 0
    val_max: int = 255
    min_area_px: int = 20
    size_m: float = 0.2
    base_height_m: float = 0.0  # height of the object's lowest visible edge above the floor
    top_height_m: float = 0.0  # height of its top edge (0: unknown), used when the base is cut
    # Front to back (0: a flat panel).  A camera above the top edge sees the top face, whose
    # highest row is its far edge: the near side is this much nearer (docs/vision.md).
    depth_m: float = 0.0

    def __post_init__(self) -> None:
        for name in ("hue_min", "hue_max"):
            value = getattr(self, name)
            _check(0 <= value <= 179, name, value, "must be in [0, 179]")
        for name in ("sat_min", "sat_max", "val_min", "val_max"):
            value = getattr(self, name)
            _check(0 <= value <= 255, name, value, "must be in [0, 255]")
        _check(self.sat_min <= self.sat_max, "sat_min", self.sat_min, "must not exceed sat_max")
        _check(self.val_min <= self.val_max, "val_min", self.val_min, "must not exceed val_max")
        _check(1 <= self.min_area_px <= 1_000_000, "min_area_px", self.min_area_px,
               "must be in [1, 1000000]")
        _check(0 < self.size_m <= 10, "size_m", self.size_m, "must be in (0, 10]")
        _check(0 <= self.base_height_m <= 5, "base_height_m", self.base_height_m,
               "must be in [0, 5]")
        _check(self.top_height_m == 0 or self.base_height_m < self.top_height_m <= 5,
               "top_height_m", self.top_height_m, "must be 0 (unknown) or in (base_height_m, 5]")
        _check(0 <= self.depth_m <= 10, "depth_m", self.depth_m, "must be in [0, 10]")


def _default_objects() -> dict[str, ColourConfig]:
    # Heights and sizes of the PBIG objects (docs/vision.md): a 0.2 m cube; the goal's blue
    # floor patch and the panel above it; the charger's green panel 0.04..0.28 m up the wall.
    return {
        "box": ColourConfig(hue_min=170, hue_max=15, sat_min=120, val_min=60, size_m=0.2,
                            top_height_m=0.2, depth_m=0.2),
        "goal": ColourConfig(hue_min=100, hue_max=130, sat_min=120, val_min=50, size_m=0.35,
                             top_height_m=0.28),
        "charger": ColourConfig(hue_min=45, hue_max=85, sat_min=120, val_min=50, size_m=0.25,
                                base_height_m=0.04, top_height_m=0.28),
    }


@record(frozen=True)
class VisionConfig:
    """Colour segmentation: one HSV range per object label, and the clean-up of the masks.

    ``cleanup``: ``"roi"`` opens only the region of a ragged candidate blob (cheap),
    ``"frame"`` opens the whole mask before labelling, ``"none"`` relies on ``min_area_px``
    alone.  ``head_forward_mm`` is how far the pan axis stands ahead of the wheel axle's centre.
    """

    objects: dict[str, ColourConfig] = field(default_factory=_default_objects)
    cleanup: Literal["roi", "frame", "none"] = "roi"
    open_kernel_px: int = 3  # morphological opening removes speckle noise smaller than this
    head_forward_mm: float = 40.0
    # OpenCV's worker threads: 1 for a daemon on one core (a thread pool's hand-offs cost more
    # than they save on 320x240 masks, and add jitter); 0 leaves OpenCV's own default.
    opencv_threads: int = 1
    # Intel's IPP kernels inside OpenCV: off, as on the robot (Debian builds OpenCV without
    # IPP, which is not free software), so that here measures what the robot runs; for our
    # kernels they were no faster, and using them pages in ~2 MB more of OpenCV.
    opencv_ipp: bool = False

    def __post_init__(self) -> None:
        _check(bool(self.objects), "objects", self.objects, "must name at least one object")
        for label in self.objects:
            _check(label.isidentifier() and len(label) <= 32, "objects", label,
                   "an object label must be a short identifier (letters, digits, _)")
        _check(1 <= self.open_kernel_px <= 15, "open_kernel_px", self.open_kernel_px,
               "must be in [1, 15]")
        _check(-500 <= self.head_forward_mm <= 500, "head_forward_mm", self.head_forward_mm,
               "must be within +-500")
        _check(0 <= self.opencv_threads <= 64, "opencv_threads", self.opencv_threads,
               "must be in [0, 64]")


def _increasing(values: tuple[float, ...]) -> bool:
    return all(values[i] < values[i + 1] for i in range(len(values) - 1))


@record(frozen=True)
class FilterConfig:
    """The grid Bayesian filter of each logical sensor (see docs/vision.md for each value).

    The belief is a polar grid (bearing cells of ``bearing_cell_deg`` times ``range_cells``
    log-spaced rings from ``range_min_m`` to ``range_max_m``) around the robot.  The
    discrete outputs: the bearing states bounded by ``bearing_state_edges_deg`` (positive
    edges, mirrored to the right: 5 edges give the paper's 11 states) and the distance bands
    bounded by ``distance_band_edges_m`` and named by ``distance_band_names``.
    """

    bearing_cell_deg: float = 5.0
    range_cells: int = 20
    range_min_m: float = 0.1
    range_max_m: float = 3.5
    turn_noise: float = 0.06  # sigma of the odometry's turn error, fraction of the turn
    travel_noise: float = 0.06  # sigma of the travelled distance error, fraction of it
    drift_deg_per_m: float = 3.0  # sigma of the heading error per metre travelled
    regrid_mm: float = 150.0  # re-sample the grid around the robot after this much travel
    # Per frame, the object may move unseen by odometry (pushed, the robot bumped) and the
    # detections' errors are correlated from frame to frame: without this spread, a long
    # look at a still object would make the belief far sharper than the detections are.
    process_noise_deg: float = 1.0
    process_noise_range: float = 0.03  # the same, relative, for the distance
    detection_sigma_deg: float = 3.0
    detection_range_sigma: float = 0.12  # relative (log-normal) error of a detection's distance
    detection_probability: float = 0.9  # P(detected | in view), for negative information
    outlier_probability: float = 0.02  # P(a detection is not where the object is)
    known_threshold: float = 0.5  # below this mass near the peak the object is "not known"
    known_window_deg: float = 15.0  # half-width of the window that mass is counted in
    bearing_state_edges_deg: tuple[float, ...] = (4.0, 12.0, 24.0, 45.0, 90.0)
    distance_band_edges_m: tuple[float, ...] = (0.25, 0.6)
    distance_band_names: tuple[str, ...] = ("touching", "near", "far")

    def __post_init__(self) -> None:
        _check(0.5 <= self.bearing_cell_deg <= 45 and (360 / self.bearing_cell_deg).is_integer(),
               "bearing_cell_deg", self.bearing_cell_deg, "must divide 360 and be in [0.5, 45]")
        _check(2 <= self.range_cells <= 64, "range_cells", self.range_cells, "must be in [2, 64]")
        _check(0.01 <= self.range_min_m < self.range_max_m, "range_min_m", self.range_min_m,
               "must be at least 0.01 and below range_max_m")
        _check(self.range_max_m <= 100, "range_max_m", self.range_max_m, "must be at most 100")
        for name in ("turn_noise", "travel_noise"):
            value = getattr(self, name)
            _check(0 <= value <= 1, name, value, "must be in [0, 1]")
        _check(0 <= self.drift_deg_per_m <= 90, "drift_deg_per_m", self.drift_deg_per_m,
               "must be in [0, 90]")
        _check(1 <= self.regrid_mm <= 10000, "regrid_mm", self.regrid_mm,
               "must be in [1, 10000]")
        _check(0 <= self.process_noise_deg <= 30, "process_noise_deg", self.process_noise_deg,
               "must be in [0, 30]")
        _check(0 <= self.process_noise_range <= 1, "process_noise_range",
               self.process_noise_range, "must be in [0, 1]")
        _check(0 < self.detection_sigma_deg <= 90, "detection_sigma_deg",
               self.detection_sigma_deg, "must be in (0, 90]")
        _check(0 < self.detection_range_sigma <= 5, "detection_range_sigma",
               self.detection_range_sigma, "must be in (0, 5]")
        _check(0 < self.detection_probability < 1, "detection_probability",
               self.detection_probability, "must be in (0, 1)")
        _check(0 < self.outlier_probability < 1, "outlier_probability",
               self.outlier_probability, "must be in (0, 1)")
        _check(0 < self.known_threshold < 1, "known_threshold", self.known_threshold,
               "must be in (0, 1)")
        _check(0 < self.known_window_deg <= 90, "known_window_deg", self.known_window_deg,
               "must be in (0, 90]")
        edges = self.bearing_state_edges_deg
        _check(1 <= len(edges) <= 20 and edges[0] > 0 and edges[-1] < 180 and _increasing(edges),
               "bearing_state_edges_deg", list(edges),
               "must be 1 to 20 increasing angles in (0, 180)")
        bands = self.distance_band_edges_m
        _check(len(bands) <= 10 and all(b > 0 for b in bands) and _increasing(bands),
               "distance_band_edges_m", list(bands), "must be at most 10 increasing distances")
        names = self.distance_band_names
        _check(len(names) == len(bands) + 1, "distance_band_names", list(names),
               f"must name {len(bands) + 1} bands (one more than distance_band_edges_m)")
        _check(len(set(names)) == len(names) and all(n.isidentifier() for n in names),
               "distance_band_names", list(names), "must be distinct identifiers")
        _check("unknown" not in names, "distance_band_names", list(names),
               "'unknown' is reserved for a belief too spread to tell")


@record(frozen=True)
class PrimitiveActionConfig:
    """One primitive motor action: wheel speeds held for a duration."""

    left_mm_s: float
    right_mm_s: float
    duration_s: float = 0.5

    def __post_init__(self) -> None:
        for name in ("left_mm_s", "right_mm_s"):
            value = getattr(self, name)
            _check(math.isfinite(value) and abs(value) <= 1000, name, value,
                   "must be within +-1000 mm/s")
        _check(0 < self.duration_s <= 10, "duration_s", self.duration_s, "must be in (0, 10]")


def _default_primitives() -> dict[str, PrimitiveActionConfig]:
    # The paper's Fig. 8a naming: F forward, L/R left/right; FFL = forward, a little left.
    # No backward move: the camera cannot see where the robot would go (a real robot's
    # learner should not be able to back out of the playground blind).
    return {
        "moveF": PrimitiveActionConfig(200.0, 200.0),
        "moveFFL": PrimitiveActionConfig(150.0, 200.0),
        "moveFFR": PrimitiveActionConfig(200.0, 150.0),
        "moveFL": PrimitiveActionConfig(60.0, 200.0),
        "moveFR": PrimitiveActionConfig(200.0, 60.0),
        # 14 deg per step on the spot: about one bearing state near straight ahead
        "turnL": PrimitiveActionConfig(-50.0, 50.0),
        "turnR": PrimitiveActionConfig(50.0, -50.0),
        # 43 deg per step: turning round to a box behind the robot
        "turnLL": PrimitiveActionConfig(-150.0, 150.0),
        "turnRR": PrimitiveActionConfig(150.0, -150.0),
    }


@record(frozen=True)
class ActionsConfig:
    """The primitive motor actions of the action pattern layer, by name."""

    primitives: dict[str, PrimitiveActionConfig] = field(default_factory=_default_primitives)

    def __post_init__(self) -> None:
        _check(len(self.primitives) >= 2, "primitives", sorted(self.primitives),
               "needs at least two actions")


@record(frozen=True)
class LearnConfig:
    """The learner of the action patterns and of the DBMs, and its parameters.

    ``learner = "hand"`` uses the hand-coded action patterns instead of learning them.  The
    defaults are the recommended configuration (docs/learning.md and docs/experiments.md say
    why); ``eta`` and ``q_init`` set to None (from Python) mean the learner's own default for its
    variant; ``eta = 1.0`` in a file is the library's default for "path" and "bound".
    """

    learner: Literal["spql", "q", "dyna", "hand"] = "spql"
    alpha: float = 0.1
    gamma: float = 0.95
    epsilon: float = 0.1
    exploration: Literal["epsilon", "softmax"] = "epsilon"
    temperature: float = 0.1
    # A little optimism (reward 1 at a reward state): an untried tuple is preferred to one
    # tried in vain, which spreads the first trial's exploration (docs/asm.md).
    q_init: float | None = 0.01
    spql_variant: Literal["path", "bound", "paper"] = "path"
    # "path" backs up every tried action of the states on the shortest-path tree, not only the
    # tree's pair (docs/learning.md: the most probable path is not always the best policy).
    spql_sweep: bool = True
    # SPQL's boost: a tenth of the way to the shortest path's value per pass.  The library's
    # default (None: 1.0 for "path"/"bound", 0.5 for "paper") is the fastest on Markov
    # problems; on the robot's noisy perception a full boost locks in paths seen once, and
    # 0.1 learned the PBIG patterns best (docs/experiments.md, Table I).
    eta: float | None = 0.1
    reward_threshold: float = 0.5
    max_ltm_edges: int = 20000
    planning_steps: int = 10  # Dyna-Q's simulated backups per real step
    # An escaped (failed) trial's values are discarded, as in the paper; its observations
    # (SPQL's LTM, Dyna-Q's model) are kept: the world did what it did (docs/asm.md).
    keep_memory_of_failures: bool = True

    def __post_init__(self) -> None:
        _check(0 < self.alpha <= 1, "alpha", self.alpha, "must be in (0, 1]")
        _check(0 <= self.gamma <= 1, "gamma", self.gamma, "must be in [0, 1]")
        _check(0 <= self.epsilon <= 1, "epsilon", self.epsilon, "must be in [0, 1]")
        _check(0 < self.temperature <= 100, "temperature", self.temperature,
               "must be in (0, 100]")
        # The library's ranges (robotd/learn/spql.py), checked here so that the error names
        # the file: a fraction of the way for "path"/"bound", a factor 1 + eta for "paper".
        if self.spql_variant == "paper":
            _check(self.eta is None or 0 <= self.eta <= 100, "eta", self.eta,
                   "must be in [0, 100] for spql_variant 'paper'")
        else:
            _check(self.eta is None or 0 < self.eta <= 1, "eta", self.eta,
                   f"must be in (0, 1] for spql_variant {self.spql_variant!r}")
        _check(self.q_init is None or abs(self.q_init) <= 1e6, "q_init", self.q_init,
               "must be within +-1e6")
        _check(100 <= self.max_ltm_edges <= 10_000_000, "max_ltm_edges", self.max_ltm_edges,
               "must be in [100, 10000000]")
        _check(0 <= self.planning_steps <= 1000, "planning_steps", self.planning_steps,
               "must be in [0, 1000]")


#: the action patterns that are learned (robotd/asm/pbig.py), whose repertoires can be set
LEARNED_PATTERNS = ("move-to-the-position", "turn", "push")


def _default_repertoires() -> dict[str, tuple[str, ...]]:
    return {
        "move-to-the-position": ("moveF", "moveFFL", "moveFFR", "moveFL", "moveFR", "turnL",
                                 "turnR"),
        "turn": ("turnL", "turnR", "turnLL", "turnRR"),
        "push": ("moveF", "moveFFL", "moveFFR"),
    }


@record(frozen=True)
class AsmConfig:
    """The action selection mechanism: perception filter geometry, pattern limits, gaze.

    The perception filters of the PBIG task read the logical sensors' estimates: the robot is
    *in position* when the box lies on its line of sight to the goal (bearings within
    ``align_tol_deg``, the box nearer than the goal and within ``position_distance_m``), and
    *facing* when, in position, the box is within ``face_tol_deg`` of straight ahead.
    See docs/asm.md, which also says why the reactive plan layer's values (from
    ``push_drive`` on: Eq. 1's drives and gains, Eq. 2, plan learning) are what they are.
    """

    plan: Literal["designed", "pbig", "innate"] = "designed"  # the starting plan (asm/plans.py)
    learn_plan: bool = True  # learn DBMs on plan failures (III.B); off: the plan stays as given
    # Each learned pattern's repertoire: the primitive actions its tuples may hold (the
    # restricted search space of the paper's IV.D; see docs/asm.md).
    pattern_actions: dict[str, tuple[str, ...]] = field(default_factory=_default_repertoires)
    # The sectors of the goal's bearing relative to the box's (phi = delta - gamma), the
    # sensory variable of walking onto the goal-box line; mirrored like the bearing states.
    phi_edges_deg: tuple[float, ...] = (4.0, 10.0, 20.0, 40.0, 80.0)
    # move-to-the-position reads coarser sectors of the box's bearing and of phi (7 each):
    # walking round the box needs the side and the rough angle, not the degree, and a table
    # of 7 x 7 x 3 states is learned in a few trials where 11 x 11 x 3 was not (docs/asm.md).
    move_to_bearing_edges_deg: tuple[float, ...] = (12.0, 45.0, 90.0)
    move_to_phi_edges_deg: tuple[float, ...] = (10.0, 30.0, 70.0)
    align_tol_deg: float = 15.0
    face_tol_deg: float = 8.0
    position_distance_m: float = 1.0
    pattern_step_limit: int = 60  # primitive actions before a pattern gives up (failure)
    # The bump reflex: pressed against something that does not give way (not the box), the
    # robot turns away on the spot for this many steps, whatever the pattern (0: no reflex).
    bump_reflex_steps: int = 3
    # A learned pattern's failure state (move-to-the-position's: touching the box in front):
    # the reward of the terminal transition into it (0: no better or worse than any step; a
    # negative value makes running into the box cost more than a step that gets nowhere).
    failure_reward: float = 0.0
    # When a firing fails: "state", whenever it is in its failure state after its first
    # primitive; "entry", only on entering it (a firing that starts against the box, as one
    # handed over by a push that lost the line, fails only once it has left it and comes back).
    failure_trigger: Literal["state", "entry"] = "entry"
    # The learned patterns that learn each step twice: as it happened and as its mirror
    # image (bearings and phi to the other side, each primitive to the one with its wheel
    # speeds swapped).  The task is left-right symmetric, so the mirrored step is one the
    # robot could have made (docs/asm.md, "Mirrored experience"; none by default).
    mirror_patterns: tuple[str, ...] = ()
    gaze_dwell_s: float = 0.6  # how long the head looks at one object before the other
    search_pan_speed_deg_s: float = 120.0
    charged_fraction: float = 0.95  # the charging task is satisfied at this charge
    push_drive: float = 0.5  # the constant internal state of box pushing
    battery_drive_gain: float = 1.5  # the battery drive at battery_low_fraction and below
    battery_low_fraction: float = 0.0  # the charge at which the battery drive is at its gain
    inhibition_gain: float = 1.5  # I_il between the SBMs of one level (> 1: hysteresis)
    feedback_weight: float = 0.05  # w_i, the weight of the best DBM's value
    docked_gain: float = 0.4  # PF docked in the charging SBM: on the dock, stay till charged
    satisfied_gain: float = 1.0  # a task's goal PF, subtracted: a satisfied task lets go
    dbm_epsilon: float = 0.001  # Eq. 2's constant (the paper's example value)
    dbm_threshold: float = 0.3  # reliability above which an LTM element becomes a DBM
    dbm_min_count: int = 2  # ... once it has been tried this often (one success is luck)
    repeat_limit: int = 3  # failure (iii): a DBM fired this often without the goal
    explore_period_s: float = 20.0  # step 3: an explored PF/pattern pair runs this long
    plan_epsilon: float = 0.1  # step 2: chance of a random pattern instead of the best
    plan_alpha: float = 0.5  # the plan learner's step size (few, long firings to learn from)
    plan_gamma: float = 0.8  # its discount per firing (a firing that loops must cost)
    plan_repertoire: Literal["task", "all"] = "task"  # patterns an SBM's DBMs may fire
    # step 1's filters: "situation", the task's own released situation filter (one: they
    # are mutually exclusive), or "released", any released filter of any task, the paper's
    # literal "randomly selected among all PFs that have a value above the threshold"
    plan_explore_pfs: Literal["situation", "released"] = "situation"
    # step 2's choice among the filter's LTM elements: "best", the most reliable (the least
    # tried among equals), or "weighted", at random in proportion to reliability (the other
    # reading of "chosen by considering the extracted reliability values")
    plan_explore_choice: Literal["best", "weighted"] = "best"

    def __post_init__(self) -> None:
        for name in self.pattern_actions:
            if name not in LEARNED_PATTERNS:
                import difflib  # only for this error message

                close = difflib.get_close_matches(name, LEARNED_PATTERNS, n=1)
                _check(False, f"pattern_actions.{name}", list(self.pattern_actions[name]),
                       f"{name!r} is not a learned action pattern (learned: "
                       f"{', '.join(LEARNED_PATTERNS)})"
                       + (f"; did you mean {close[0]}?" if close else ""))
        for name in self.mirror_patterns:
            _check(name in LEARNED_PATTERNS and self.mirror_patterns.count(name) == 1,
                   "mirror_patterns", list(self.mirror_patterns),
                   f"each must be a learned action pattern, once (learned: "
                   f"{', '.join(LEARNED_PATTERNS)})")
        for name, actions in self.pattern_actions.items():
            _check(len(actions) >= 1 and len(set(actions)) == len(actions),
                   f"pattern_actions.{name}", list(actions),
                   "must name at least one primitive action, each once")
        for name in ("phi_edges_deg", "move_to_bearing_edges_deg", "move_to_phi_edges_deg"):
            edges = getattr(self, name)
            _check(1 <= len(edges) <= 20 and edges[0] > 0 and edges[-1] < 180
                   and _increasing(edges),
                   name, list(edges), "must be 1 to 20 increasing angles in (0, 180)")
        _check(0 < self.align_tol_deg <= 45, "align_tol_deg", self.align_tol_deg,
               "must be in (0, 45]")
        _check(0 < self.face_tol_deg <= 45, "face_tol_deg", self.face_tol_deg,
               "must be in (0, 45]")
        _check(0 < self.position_distance_m <= 3, "position_distance_m",
               self.position_distance_m, "must be in (0, 3]")
        _check(0 <= self.bump_reflex_steps <= 20, "bump_reflex_steps", self.bump_reflex_steps,
               "must be in [0, 20]")
        _check(math.isfinite(self.failure_reward) and -10 <= self.failure_reward <= 0,
               "failure_reward", self.failure_reward, "must be in [-10, 0]")
        _check(1 <= self.pattern_step_limit <= 10000, "pattern_step_limit",
               self.pattern_step_limit, "must be in [1, 10000]")
        _check(0 < self.gaze_dwell_s <= 10, "gaze_dwell_s", self.gaze_dwell_s,
               "must be in (0, 10]")
        _check(0 < self.search_pan_speed_deg_s <= 1000, "search_pan_speed_deg_s",
               self.search_pan_speed_deg_s, "must be in (0, 1000]")
        _check(0 < self.charged_fraction <= 1, "charged_fraction", self.charged_fraction,
               "must be in (0, 1]")
        for name in ("push_drive", "battery_drive_gain", "inhibition_gain"):
            value = getattr(self, name)
            _check(0 <= value <= 10, name, value, "must be in [0, 10]")
        _check(0 <= self.battery_low_fraction < 1, "battery_low_fraction",
               self.battery_low_fraction, "must be in [0, 1)")
        _check(0 <= self.feedback_weight < 1, "feedback_weight", self.feedback_weight,
               "must be in [0, 1) (the feedback loop must converge)")
        for name in ("docked_gain", "satisfied_gain"):
            value = getattr(self, name)
            _check(0 <= value <= 10, name, value, "must be in [0, 10]")
        _check(0 <= self.dbm_epsilon <= 0.1, "dbm_epsilon", self.dbm_epsilon,
               "must be in [0, 0.1]")
        _check(0 < self.dbm_threshold < 1, "dbm_threshold", self.dbm_threshold,
               "must be in (0, 1) (a reliability)")
        _check(1 <= self.repeat_limit <= 100, "repeat_limit", self.repeat_limit,
               "must be in [1, 100]")
        _check(1 <= self.dbm_min_count <= 100, "dbm_min_count", self.dbm_min_count,
               "must be in [1, 100]")
        _check(0 < self.explore_period_s <= 600, "explore_period_s", self.explore_period_s,
               "must be in (0, 600]")
        _check(0 <= self.plan_epsilon <= 1, "plan_epsilon", self.plan_epsilon,
               "must be in [0, 1]")
        _check(0 < self.plan_alpha <= 1, "plan_alpha", self.plan_alpha, "must be in (0, 1]")
        _check(0 < self.plan_gamma < 1, "plan_gamma", self.plan_gamma, "must be in (0, 1)")


#: the largest seed: every seed derived from it (a learner's, the simulator's) fits the
#: tables' 64-bit integers, and numpy's legacy seeding takes it too
MAX_SEED = 2**32 - 1


@record(frozen=True)
class RunConfig:
    """How the daemon runs: learning online or only using what it has learned."""

    mode: Literal["learn", "run"] = "learn"
    seed: int = 0  # of every random choice (the learners, the simulator), 0 .. 2^32 - 1
    episode_timeout_s: float = 120.0  # simulator only: a learning episode's time limit

    def __post_init__(self) -> None:
        _check(0 <= self.seed <= MAX_SEED, "seed", self.seed, f"must be in [0, {MAX_SEED}]")
        _positive(self, "episode_timeout_s")


@record(frozen=True)
class PersistConfig:
    """Where the learned tables live and how often they are saved."""

    state_dir: str = str(DEFAULT_STATE_DIR)
    debounce_s: float = 5.0  # save this long after the last change ...
    max_interval_s: float = 60.0  # ... but at least this often while changes keep coming

    def __post_init__(self) -> None:
        _check(bool(self.state_dir), "state_dir", self.state_dir, "must not be empty")
        _check(self.debounce_s >= 0, "debounce_s", self.debounce_s, "must not be negative")
        _check(self.max_interval_s >= self.debounce_s, "max_interval_s", self.max_interval_s,
               "must be at least debounce_s")


def _default_rates() -> dict[str, float]:
    return {"health": 1.0, "perception": 5.0, "asm": 5.0, "learn": 1.0, "event": 50.0}


@record(frozen=True)
class TelemetryConfig:
    """The ZeroMQ PUB socket and the highest rate of each topic (messages per second)."""

    endpoint: str = "tcp://127.0.0.1:5555"
    rates_hz: dict[str, float] = field(default_factory=_default_rates)
    send_hwm: int = 100  # messages queued per subscriber before ZeroMQ drops (never blocks)

    def __post_init__(self) -> None:
        _check("://" in self.endpoint, "endpoint", self.endpoint,
               "must be a ZeroMQ endpoint such as tcp://127.0.0.1:5555")
        for topic, rate in self.rates_hz.items():
            _check(topic in _default_rates(), f"rates_hz.{topic}", rate,
                   f"unknown topic (known: {', '.join(_default_rates())})")
            _check(0 <= rate <= 1000, f"rates_hz.{topic}", rate, "must be in [0, 1000]")
        _check(1 <= self.send_hwm <= 100000, "send_hwm", self.send_hwm,
               "must be in [1, 100000]")


@record(frozen=True)
class ControlConfig:
    """The control socket; any bind but loopback needs CURVE keys."""

    endpoint: str = "tcp://127.0.0.1:5556"
    authorized_keys_dir: str = "/etc/robotd/clients.d"  # public keys of allowed clients
    max_request_bytes: int = 65536

    def __post_init__(self) -> None:
        _check("://" in self.endpoint, "endpoint", self.endpoint,
               "must be a ZeroMQ endpoint such as tcp://127.0.0.1:5556")
        _check(self.max_request_bytes >= 64, "max_request_bytes", self.max_request_bytes,
               "must be at least 64")


@record(frozen=True)
class LogConfig:
    """Logging."""

    level: Literal["debug", "info", "warning", "error"] = "info"


@record(frozen=True)
class Config:
    """The whole configuration of one robot."""

    robot: RobotConfig = field(default_factory=RobotConfig)
    hal: HalConfig = field(default_factory=HalConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    pantilt: PanTiltConfig = field(default_factory=PanTiltConfig)
    power: PowerConfig = field(default_factory=PowerConfig)
    tick: TickConfig = field(default_factory=TickConfig)
    vision: VisionConfig = field(default_factory=VisionConfig)
    filter: FilterConfig = field(default_factory=FilterConfig)
    actions: ActionsConfig = field(default_factory=ActionsConfig)
    learn: LearnConfig = field(default_factory=LearnConfig)
    asm: AsmConfig = field(default_factory=AsmConfig)
    run: RunConfig = field(default_factory=RunConfig)
    persist: PersistConfig = field(default_factory=PersistConfig)
    telemetry: TelemetryConfig = field(default_factory=TelemetryConfig)
    control: ControlConfig = field(default_factory=ControlConfig)
    log: LogConfig = field(default_factory=LogConfig)

    def __post_init__(self) -> None:
        # Across sections: a learned pattern's repertoire names primitives that exist.
        for name, actions in self.asm.pattern_actions.items():
            missing = [a for a in actions if a not in self.actions.primitives]
            if missing:
                raise ConfigError(
                    f"[asm] pattern_actions.{name}: no primitive action "
                    f"{', '.join(missing)} in [actions.primitives] (have: "
                    f"{', '.join(self.actions.primitives)})")
        self._check_mirrored_repertoires()
        # A primitive the wheels cannot run as written would be clamped to the top speed by
        # the drive, silently: the robot would not do what its tables say it does.
        top = self.robot.max_speed_mm_s
        for name, p in self.actions.primitives.items():
            for side, speed in (("left_mm_s", p.left_mm_s), ("right_mm_s", p.right_mm_s)):
                if abs(speed) > top:
                    raise ConfigError(
                        f"[actions.primitives.{name}] {side} = {speed:g}: above [robot] "
                        f"max_speed_mm_s ({top:g}), which the drive clamps it to")
        # The head's default tilt is one the pan/tilt unit can take: the gaze and the search
        # command it, and the camera model projects from it.
        pt = self.pantilt
        if not pt.tilt_min_deg <= self.camera.tilt_deg <= pt.tilt_max_deg:
            raise ConfigError(
                f"[camera] tilt_deg = {self.camera.tilt_deg!r}: must be within [pantilt] "
                f"tilt_min_deg .. tilt_max_deg ({pt.tilt_min_deg:g} .. {pt.tilt_max_deg:g})")

    def _check_mirrored_repertoires(self) -> None:
        """A mirrored pattern's repertoire holds the mirror image of each of its primitives."""
        primitives = self.actions.primitives
        for name in self.asm.mirror_patterns:
            # a pattern not named has every primitive (asm.brain)
            actions = self.asm.pattern_actions.get(name, tuple(primitives))
            for action in actions:
                twin = mirror_primitive(primitives, action)
                if twin is None or twin not in actions:
                    p = primitives[action]
                    raise ConfigError(
                        f"[asm] mirror_patterns: pattern_actions.{name} has {action} "
                        f"(left {p.left_mm_s:g}, right {p.right_mm_s:g} mm/s) but "
                        + ("no primitive of [actions.primitives] has its wheel speeds "
                           "swapped" if twin is None else f"not its mirror image {twin}")
                        + f"; add it, or take {name} out of mirror_patterns")


def mirror_primitive(primitives: Mapping[str, PrimitiveActionConfig], name: str) -> str | None:
    """The primitive whose wheel speeds are ``name``'s swapped (the same duration), or None.

    A primitive with equal wheel speeds (``moveF``) is its own mirror image.
    """
    p = primitives[name]
    if p.left_mm_s == p.right_mm_s:
        return name
    for other, q in primitives.items():
        if (q.left_mm_s, q.right_mm_s, q.duration_s) == (p.right_mm_s, p.left_mm_s,
                                                         p.duration_s):
            return other
    return None


# --- loading ------------------------------------------------------------------------------

T = TypeVar("T")


def _type_name(hint: Any) -> str:
    origin = get_origin(hint)
    if hint is bool:
        return "a boolean"
    if hint is int:
        return "an integer"
    if hint is float:
        return "a number"
    if hint is str:
        return "a string"
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in get_args(hint))
    if origin in (tuple, list):
        return "an array"
    if origin is dict or dataclasses.is_dataclass(hint):
        return "a table"
    return str(hint)


def _convert(hint: Any, value: Any, where: str, base: Any) -> Any:
    origin = get_origin(hint)
    bad = ConfigError(f"{_loc(where)} = {value!r}: expected {_type_name(hint)}")
    if origin in (types.UnionType, typing.Union):
        options = [a for a in get_args(hint) if a is not type(None)]
        return _convert(options[0], value, where, base)
    if hint is bool:
        if not isinstance(value, bool):
            raise bad
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise bad
        if not math.isfinite(value):
            raise ConfigError(f"{_loc(where)} = {value!r}: must be a finite number")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise bad
        return value
    if origin is Literal:
        if value not in get_args(hint) or type(value) is not type(get_args(hint)[0]):
            raise bad
        return value
    if origin is tuple:
        if not isinstance(value, list):
            raise bad
        args = get_args(hint)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, f"{where}[{i}]", None) for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"{_loc(where)} = {value!r}: expected {len(args)} values")
        return tuple(_convert(a, v, f"{where}[{i}]", None)
                     for i, (a, v) in enumerate(zip(args, value, strict=True)))
    if origin is dict:
        if not isinstance(value, dict):
            raise bad
        _, value_hint = get_args(hint)
        base_map = base if isinstance(base, Mapping) else {}
        merged = dict(base_map)
        for key, item in value.items():
            needed = [k for k in getattr(value_hint, "required_when_new", ())
                      if key not in base_map and isinstance(item, dict) and k not in item]
            if needed:
                import difflib

                close = difflib.get_close_matches(str(key), [str(k) for k in base_map], n=1)
                hint = f" (did you mean {close[0]}?)" if close else ""
                raise ConfigError(f"{_section(f'{where}.{key}')}: a new entry must give "
                                  f"{', '.join(needed)}{hint}")
            merged[key] = _convert(value_hint, item, f"{where}.{key}", base_map.get(key))
        return merged
    if isinstance(hint, type) and dataclasses.is_dataclass(hint):
        if not isinstance(value, dict):
            raise bad
        return _from_mapping(hint, value, where, base)
    raise TypeError(f"config loader cannot convert {hint!r}")  # a bug in a section class


def _from_mapping(cls: type[T], data: Mapping[str, Any], where: str, base: T | None) -> T:
    hints = get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]  # type: ignore[arg-type]
    for key in data:
        if key not in names:
            import difflib  # only for this error message: not on every start (~1 ms)

            close = difflib.get_close_matches(key, names, n=1)
            hint = f" (did you mean {close[0]}?)" if close else ""
            raise ConfigError(f"{_section(where)}: unknown key {key!r}{hint}")
    kwargs: dict[str, Any] = {}
    for f in dataclasses.fields(cls):  # type: ignore[arg-type]
        if base is not None:
            default = getattr(base, f.name)
        elif f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:
            default = f.default_factory()
        else:
            default = dataclasses.MISSING
        if f.name in data:
            kwargs[f.name] = _convert(hints[f.name], data[f.name], _join(where, f.name),
                                      default if default is not dataclasses.MISSING else None)
        elif default is dataclasses.MISSING:
            raise ConfigError(f"{_section(where)}: missing key {f.name!r}")
        else:
            kwargs[f.name] = default
    try:
        return cls(**kwargs)
    except _InvalidValueError as exc:
        raise ConfigError(f"{_section(where)} {exc}") from None


def _join(where: str, key: str) -> str:
    return f"{where}.{key}" if where else key


def _loc(where: str) -> str:
    """``a.b.c`` -> ``[a.b] c``: the TOML table and the key, as a user finds them."""
    section, _, key = where.rpartition(".")
    return f"{_section(section)} {key}"


def _section(where: str) -> str:
    return f"[{where}]" if where else "[top level]"


def config_from_dict(data: Mapping[str, Any], *, source: str = "config") -> Config:
    """Build a :class:`Config` from parsed TOML (or any nested mapping)."""
    try:
        return _from_mapping(Config, data, "", None)
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from None


def load_config(path: str | os.PathLike[str] | None = None) -> Config:
    """Load ``path``; with ``None``, the default file if it exists, else the defaults."""
    if path is None:
        if not DEFAULT_CONFIG_PATH.exists():
            return Config()
        path = DEFAULT_CONFIG_PATH
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the config: {exc.strerror or exc}") from None
    try:
        data = tomllib.loads(raw.decode("utf-8-sig"))  # a BOM (Windows editors) is no error
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not a UTF-8 text file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: malformed TOML: {exc}") from None
    return config_from_dict(data, source=str(path))


def with_overrides(config: Config, **sections: Mapping[str, Any]) -> Config:
    """A copy of ``config`` with some values replaced, e.g. ``run={"seed": 3}`` (validated)."""
    replaced: dict[str, Any] = {}
    for name, values in sections.items():
        current = getattr(config, name)
        try:
            replaced[name] = dataclasses.replace(current, **values)
        except _InvalidValueError as exc:
            raise ConfigError(f"[{name}] {exc}") from None
    return dataclasses.replace(config, **replaced)
