"""The robot's battery: a charge that drains with the load and refills on the dock.

The model is the simplest one whose readings behave like a real pack's: the open-circuit voltage
is linear in the state of charge between ``empty_v`` and ``full_v`` (so the daemon's linear
charge estimate is right at rest), and the terminal voltage sags under load and rises while
charging by the current times the internal resistance.  The load is the embedded PC's constant
draw plus the motors' draw, proportional to how fast each wheel turns.  ``rate`` speeds the
whole battery up (drain and charge alike) so that charging episodes fit a short experiment.
"""

from __future__ import annotations

from robotd.records import record


@record(frozen=True)
class BatteryParams:
    """The pack and its loads (defaults: ~75 min of driving at full speed, ~3 h idle)."""

    empty_v: float = 6.0
    full_v: float = 8.4
    capacity_ah: float = 2.5
    idle_a: float = 0.8  # the embedded PC, camera and servos
    motor_a_per_wheel: float = 0.6  # one wheel at full speed
    charge_a: float = 3.0
    internal_ohm: float = 0.15
    rate: float = 1.0  # time-lapse factor of both drain and charge

    def __post_init__(self) -> None:
        if not 0 < self.empty_v < self.full_v:
            raise ValueError(f"need 0 < empty_v < full_v, got {self.empty_v}, {self.full_v}")
        for name in ("capacity_ah", "rate"):
            if not getattr(self, name) > 0:
                raise ValueError(f"battery {name} must be positive")
        for name in ("idle_a", "motor_a_per_wheel", "charge_a", "internal_ohm"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"battery {name} must not be negative")


class Battery:
    """The state of charge, advanced by :meth:`step`, and the voltage it shows."""

    __slots__ = ("_capacity_as", "_current_a", "charge", "params")

    def __init__(self, params: BatteryParams, charge: float = 1.0) -> None:
        self.params = params
        self._capacity_as = params.capacity_ah * 3600.0
        self.charge = min(max(charge, 0.0), 1.0)
        self._current_a = 0.0  # positive while charging, negative under load

    @property
    def empty(self) -> bool:
        """Whether the pack is flat (the motor board browns out)."""
        return self.charge <= 0.0

    def step(self, dt_s: float, wheel_load: float, charging: bool) -> None:
        """Advance by ``dt_s``; ``wheel_load`` is |left| + |right| speed over the speed limit."""
        p = self.params
        current_a = -(p.idle_a + p.motor_a_per_wheel * wheel_load)
        if charging:
            current_a += p.charge_a
        self._current_a = current_a
        charge = self.charge + current_a * p.rate * dt_s / self._capacity_as
        self.charge = 0.0 if charge < 0.0 else 1.0 if charge > 1.0 else charge

    @property
    def voltage_v(self) -> float:
        """The terminal voltage: open-circuit voltage plus current times internal resistance."""
        p = self.params
        open_v = p.empty_v + (p.full_v - p.empty_v) * self.charge
        if self.charge >= 1.0 and self._current_a > 0:
            return p.full_v  # the charger holds a full pack at its float voltage
        return max(open_v + self._current_a * p.internal_ohm, 0.0)
