"""What the daemon hands the ASM each tick, and what the ASM hands back.

The daemon builds an :class:`Observation` from the HAL and the logical sensors, calls
:meth:`Brain.step`, and sends the returned :class:`MotorCommand` to the wheels and the head.
Telemetry and snapshots only *read* the brain (``telemetry()``, ``state_dict()``); they never
change it (py_trees' visitors).
"""

from __future__ import annotations

from dataclasses import field
from typing import Any, Protocol

from robotd.hal.bundle import Outcome
from robotd.records import record


@record(frozen=True, slots=True)
class Observation:
    """One tick's view of the world, as the robot itself perceives it."""

    now_s: float
    states: dict[str, Any]  # logical sensor output: discrete state per object (None: unknown)
    bearings_deg: dict[str, float | None]  # most likely bearing of each object, robot frame
    visible: frozenset[str]  # objects detected in this tick's frame
    battery: float  # charge fraction 0 (empty) .. 1 (full)
    charging: bool
    pan_deg: float
    tilt_deg: float
    extra: dict[str, Any] = field(default_factory=dict)


@record(frozen=True, slots=True)
class MotorCommand:
    """Wheel speeds and head angles for this tick, and a name for telemetry."""

    left_mm_s: float
    right_mm_s: float
    pan_deg: float
    tilt_deg: float
    action: str = ""


class Brain(Protocol):
    """The action selection and learning the daemon drives; the ASM is the real one."""

    mode: str

    def step(self, obs: Observation) -> MotorCommand:
        """Choose this tick's command (and learn from the last one in learn mode)."""
        ...

    def end_episode(self, outcome: Outcome) -> None:
        """A simulated episode ended (the arena's verdict); learn or discard accordingly."""
        ...

    def set_mode(self, mode: str) -> None:
        """Switch between ``learn`` and ``run``."""
        ...

    def reset(self) -> None:
        """Forget the transient state of the current episode (not what was learned)."""
        ...

    def state_dict(self) -> dict[str, Any]:
        """Everything learned, as plain data (tables and plan)."""
        ...

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` returned."""
        ...

    def signature(self) -> dict[str, Any]:
        """The state and action spaces the tables are learned in."""
        ...

    def changes(self) -> int:
        """A counter that grows whenever something learned changes (for debounced saving)."""
        ...

    def telemetry(self) -> dict[str, dict[str, Any]]:
        """Topic -> plain fields (``asm``, ``learn``) describing the current state."""
        ...
