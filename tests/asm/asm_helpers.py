"""Percepts built by hand, for the ASM's unit tests."""

from __future__ import annotations

from robotd.asm.percept import Percept
from robotd.config import FilterConfig
from robotd.vision.statespace import ObjectState, bearing_states, distance_bands

BEARINGS = bearing_states(FilterConfig())
BANDS = distance_bands(FilterConfig())


def obj(label: str, bearing_deg: float | None, distance_m: float | None = 1.0,
        visible: bool = True) -> ObjectState:
    if bearing_deg is None:
        return ObjectState(label, None, None, None, None, 0.1, False)
    band = None if distance_m is None else BANDS.index(distance_m)
    return ObjectState(label, BEARINGS.index(bearing_deg), band, bearing_deg, distance_m, 0.9,
                       visible)


def percept(now_s: float = 0.0, *, box: tuple[float | None, float | None] = (None, None),
            goal: tuple[float | None, float | None] = (None, None),
            charger: tuple[float | None, float | None] = (None, None), battery: float = 1.0,
            charging: bool = False, box_in_goal: bool | None = None) -> Percept:
    return Percept(now_s, {"box": obj("box", *box), "goal": obj("goal", *goal),
                           "charger": obj("charger", *charger)}, battery, charging, 0.0,
                   box_in_goal)
