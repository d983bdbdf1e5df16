"""Device fault changes: reported at once, but a flapping device at most twice in 10 s."""

from __future__ import annotations

from robotd.fault_reports import FAULT_REPORT_INTERVAL_S, FaultReporter


def test_a_fault_and_its_recovery_are_reported_at_once() -> None:
    r = FaultReporter()
    assert r.update(0.0, {}) == []
    [fault] = r.update(0.1, {"power": "board: low battery"})
    assert (fault.kind, fault.device, fault.changes) == ("fault", "power", 1)
    assert fault.message == "power: board: low battery"
    assert r.update(0.2, {"power": "board: low battery"}) == []  # no change: nothing
    [back] = r.update(0.3, {})
    assert (back.kind, back.message) == ("recovered", "power is healthy again")


def test_a_flapping_device_is_counted_then_reported_once_per_interval() -> None:
    r = FaultReporter()
    reports = []
    t = 0.0
    for i in range(600):  # 60 s of a bit toggling every tick at 10 Hz
        t = i * 0.1
        reports += r.update(t, {"power": "board: low battery"} if i % 2 == 0 else {})
    # 2 at once, then about 2 per 10 s: not 600
    assert 8 <= len(reports) <= 14
    assert sum(rep.changes for rep in reports) <= 600
    assert max(rep.changes for rep in reports) > 50
    flap = next(rep for rep in reports if rep.changes > 1)
    assert "flapping" in flap.message
    # Every change is accounted for once the device settles and the interval has passed.
    settled = r.update(t + FAULT_REPORT_INTERVAL_S, {})
    total = sum(rep.changes for rep in reports + settled)
    assert total == 600


def test_devices_are_limited_each_on_its_own() -> None:
    r = FaultReporter()
    for i in range(10):
        r.update(i * 0.1, {"power": "low"} if i % 2 == 0 else {})
    [cam] = r.update(1.5, {"camera": "no frame for 0.5 s"})
    assert cam.device == "camera" and cam.changes == 1
