"""The discrete perceptual states the logical sensors output, and their description.

The paper's Fig. 7 gives each of the box and the goal a discrete angle of 11 states (gamma
for the box, delta for the goal).  Here the 11 bearing states are sectors of the circle around
the robot, bounded by ``FilterConfig.bearing_state_edges_deg`` and mirrored to the right,
finer near straight ahead where pushing needs it, with a "beside" and a "behind" sector on each
side for walking round the box.  With the default edges (4, 12, 24, 45, 90):

=====  ===============  ====================================================
index  name             bearing_deg (positive left)
=====  ===============  ====================================================
0      ``R5``           [-180, -90)   behind on the right
1      ``R4``           [-90, -45)    beside, right
2..4   ``R3``..``R1``   [-45, -24), [-24, -12), [-12, -4)
5      ``C``            [-4, 4]       straight ahead
6..8   ``L1``..``L3``   (4, 12], (12, 24], (24, 45]
9      ``L4``           (45, 90]      beside, left
10     ``L5``           (90, 180)     behind on the left
=====  ===============  ====================================================

Each bearing variable also has "not known" (``None`` in :class:`ObjectState`, ``"unknown"``
in :class:`StateSpace`), when the belief is too spread to name a state.  The distance bands
(``touching``, ``near``, ``far`` by default) work the same way.  Pure Python: the ASM and the
table store import this without numpy.
"""

from __future__ import annotations

import bisect
from typing import Any

from robotd.config import FilterConfig
from robotd.records import record

UNKNOWN = "unknown"

# The paper's names of the bearing variables of the objects that have one.
PAPER_SYMBOLS = {"box": "gamma", "goal": "delta"}


@record(frozen=True)
class BearingStates:
    """The sectors of the circle that name an object's bearing."""

    edges_deg: tuple[float, ...]  # the positive edges; the negative ones mirror them

    @property
    def size(self) -> int:
        """Number of states (2 * edges + 1)."""
        return 2 * len(self.edges_deg) + 1

    @property
    def centre_index(self) -> int:
        """Index of the straight-ahead state."""
        return len(self.edges_deg)

    def names(self) -> tuple[str, ...]:
        """``R5 .. R1, C, L1 .. L5`` (for the default five edges)."""
        n = len(self.edges_deg)
        return (*(f"R{i}" for i in range(n, 0, -1)), "C", *(f"L{i}" for i in range(1, n + 1)))

    def index(self, bearing_deg: float) -> int:
        """The state of a bearing (any angle; wrapped to [-180, 180))."""
        angle = (bearing_deg + 180.0) % 360.0 - 180.0
        side = bisect.bisect_left(self.edges_deg, abs(angle))  # edges belong to the inner state
        centre = len(self.edges_deg)
        return centre + side if angle > 0 else centre - side

    def mirror(self, index: int) -> int:
        """The state of the mirrored bearing (left for right): the sectors are symmetric.

        A negative index (not known) stays as it is.
        """
        return index if index < 0 else self.size - 1 - index

    def bounds_deg(self, index: int) -> tuple[float, float]:
        """The (low, high) bearing of a state."""
        centre = len(self.edges_deg)
        outer = (0.0, *self.edges_deg, 180.0)
        if index == centre:
            return -self.edges_deg[0], self.edges_deg[0]
        k = abs(index - centre)
        if index > centre:
            return outer[k], outer[k + 1]
        return -outer[k + 1], -outer[k]


@record(frozen=True)
class DistanceBands:
    """Named distance bands (``touching``, ``near``, ``far``)."""

    edges_m: tuple[float, ...]
    band_names: tuple[str, ...]

    @property
    def size(self) -> int:
        """Number of bands."""
        return len(self.band_names)

    def index(self, distance_m: float) -> int:
        """The band of a distance."""
        return bisect.bisect_right(self.edges_m, distance_m)

    def names(self) -> tuple[str, ...]:
        """The band names, nearest first."""
        return self.band_names


@record(frozen=True)
class StateVariable:
    """One discrete variable: its name and its values (plus ``unknown``)."""

    name: str
    values: tuple[str, ...]

    @property
    def size(self) -> int:
        """Number of known values (``unknown`` excluded)."""
        return len(self.values)


@record(frozen=True)
class StateSpace:
    """The discrete variables the logical sensors output, for the tables' signature."""

    variables: tuple[StateVariable, ...]
    edges: dict[str, tuple[float, ...]]  # the bins behind the values, so a change shows

    def sizes(self) -> dict[str, int]:
        """Variable name -> number of known values."""
        return {v.name: v.size for v in self.variables}

    def as_dict(self) -> dict[str, Any]:
        """Plain data (JSON/msgpack), stable across runs: the signature's ingredient."""
        return {
            "unknown": UNKNOWN,
            "variables": [{"name": v.name, "values": list(v.values)} for v in self.variables],
            "edges": {name: list(values) for name, values in sorted(self.edges.items())},
        }


@record(frozen=True, slots=True)
class ObjectState:
    """One object's discrete perceptual state and the estimates behind it.

    ``bearing_state`` indexes :meth:`BearingStates.names` (``None``: not known);
    ``distance_band`` indexes the distance band names (``None``: not known).
    ``bearing_deg`` and ``distance_m`` are the most likely values (``None`` when not known);
    ``certainty`` is the belief mass within ``known_window_deg`` of the most likely bearing;
    ``visible`` tells whether the object was detected in the last frame.
    """

    label: str
    bearing_state: int | None
    distance_band: int | None
    bearing_deg: float | None
    distance_m: float | None
    certainty: float
    visible: bool

    def as_dict(self, bearing_names: tuple[str, ...], band_names: tuple[str, ...]
                ) -> dict[str, Any]:
        """Plain fields with the state names spelled out (for telemetry)."""
        return {
            "bearing_state": (UNKNOWN if self.bearing_state is None
                              else bearing_names[self.bearing_state]),
            "distance_band": (UNKNOWN if self.distance_band is None
                              else band_names[self.distance_band]),
            "bearing_deg": None if self.bearing_deg is None else round(self.bearing_deg, 2),
            "distance_m": None if self.distance_m is None else round(self.distance_m, 3),
            "certainty": round(self.certainty, 3),
            "visible": self.visible,
        }


def bearing_states(config: FilterConfig) -> BearingStates:
    """The bearing states of a filter configuration."""
    return BearingStates(tuple(float(e) for e in config.bearing_state_edges_deg))


def distance_bands(config: FilterConfig) -> DistanceBands:
    """The distance bands of a filter configuration."""
    return DistanceBands(tuple(float(e) for e in config.distance_band_edges_m),
                         tuple(config.distance_band_names))


def state_space(config: FilterConfig, labels: tuple[str, ...]) -> StateSpace:
    """The variables ``<label>.bearing`` and ``<label>.distance`` of every object."""
    bearings = bearing_states(config)
    bands = distance_bands(config)
    variables: list[StateVariable] = []
    for label in labels:
        variables.append(StateVariable(f"{label}.bearing", bearings.names()))
        variables.append(StateVariable(f"{label}.distance", bands.names()))
    edges = {"bearing_deg": bearings.edges_deg, "distance_m": bands.edges_m}
    return StateSpace(tuple(variables), edges)
