"""Validation of the world's reset options and commands: one-line errors, nothing half-done."""

from __future__ import annotations

import math
from typing import Any

from sim_hal.errors import SimInputError
from sim_hal.layout import RANDOM_START, START_POSES

RESET_OPTIONS = frozenset({"start", "robot_pose", "box_pose", "battery"})


def finite(value: float, name: str) -> float:
    """``value`` as a float; ValueError (naming it) if it is not finite."""
    number = float(value)
    if not math.isfinite(number):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    return number


def option_start(value: Any) -> int:
    """The ``start`` option: 0 (random) or a fixed start's number."""
    allowed = (RANDOM_START, *sorted(START_POSES))
    if isinstance(value, bool) or not isinstance(value, int) or value not in allowed:
        raise SimInputError(f"reset option start={value!r} is not one of "
                       f"{', '.join(map(str, allowed))} (0: random)")
    return value


def option_battery(value: Any, current: float) -> float:
    """The ``battery`` option: a charge fraction, or ``"keep"`` (the ``current`` one)."""
    if value == "keep":
        return current
    if isinstance(value, bool) or not isinstance(value, int | float) or not 0 <= value <= 1:
        raise SimInputError(f"reset option battery={value!r} is not a charge fraction in [0, 1] "
                       "or 'keep'")
    return float(value)


def option_pose(name: str, value: Any) -> tuple[float, float, float]:
    """A pose option ``(x_m, y_m, heading_deg)``, returned with the heading in radians."""
    try:
        x_m, y_m, heading_deg = (float(v) for v in value)
    except (TypeError, ValueError):
        raise SimInputError(f"reset option {name}={value!r} is not (x_m, y_m, heading_deg)",
                            ) from None
    if not all(math.isfinite(v) for v in (x_m, y_m, heading_deg)):
        raise SimInputError(f"reset option {name}={value!r} is not finite")
    return x_m, y_m, math.radians(heading_deg)
