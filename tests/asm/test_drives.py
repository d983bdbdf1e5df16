"""Internal states: the battery drive rises as the charge falls; the push drive is consummatory."""

from __future__ import annotations

import pytest

from robotd.asm.drives import Drives
from robotd.config import AsmConfig

from asm_helpers import percept


def test_battery_drive_is_linear_in_the_charge_and_clamped() -> None:
    drives = Drives(AsmConfig(battery_drive_gain=1.2, battery_low_fraction=0.2))
    assert drives.battery(1.0) == 0.0
    assert drives.battery(0.6) == pytest.approx(1.2 * 0.4 / 0.8)
    assert drives.battery(0.2) == pytest.approx(1.2)
    assert drives.battery(0.0) == pytest.approx(1.2)  # saturated below the low fraction
    assert drives.battery(1.05) == 0.0  # a reading above full (charging current) is full
    levels = [i / 20 for i in range(21)]
    values = [drives.battery(c) for c in levels]
    assert values == sorted(values, reverse=True)


def test_push_drive_is_constant_until_the_box_is_in_and_then_stays_off() -> None:
    config = AsmConfig(push_drive=0.7)
    drives = Drives(config)
    p = percept(battery=0.8)
    assert drives.values(p, False)["push"] == pytest.approx(0.7)
    assert drives.values(p, True)["push"] == 0.0
    assert drives.values(p, False)["push"] == 0.0  # a flickering verdict does not re-arm it
    drives.reset()
    assert drives.values(p, False)["push"] == pytest.approx(0.7)


def test_values_carry_both_drives() -> None:
    drives = Drives(AsmConfig())
    values = drives.values(percept(battery=0.4), False)
    assert set(values) == set(Drives.names)
    assert values["battery"] == pytest.approx(drives.battery(0.4))
