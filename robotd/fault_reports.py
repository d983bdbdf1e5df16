"""Which device fault changes become a log line and an ``event``, and which are only counted.

``health.faults`` always shows the devices as they are this tick.  The log and the ``event``
topic say when a fault starts, changes or ends; a fault that flaps (a low-battery bit
toggling as the voltage sags under the motors, a link dropping every other second) would
write one line per change, every tick, for hours.  So each device is reported at most twice
per ``interval_s`` (a fault and its recovery go out at once): further changes are counted,
and once the interval allows, one report gives the device's state then and how many changes
it stands for.
"""

from __future__ import annotations

from collections.abc import Mapping

from robotd.records import record

#: a device is reported at most REPORTS_PER_INTERVAL times within this many seconds
FAULT_REPORT_INTERVAL_S = 10.0
REPORTS_PER_INTERVAL = 2


@record(frozen=True)
class FaultReport:
    """One line for the log and the ``event`` topic."""

    device: str
    fault: str | None  # what is wrong now; None: healthy again
    changes: int  # the changes this report stands for (1 unless the device flapped)

    @property
    def kind(self) -> str:
        """The event kind: ``fault`` or ``recovered``."""
        return "fault" if self.fault is not None else "recovered"

    @property
    def message(self) -> str:
        """The text of the log line and of the event."""
        now = f"{self.device}: {self.fault}" if self.fault else f"{self.device} is healthy again"
        if self.changes <= 1:
            return now
        return f"{now} (flapping: {self.changes} changes since the last report)"


class FaultReporter:
    """Turns each tick's ``{device: fault}`` into rate-limited :class:`FaultReport` s."""

    def __init__(self, interval_s: float = FAULT_REPORT_INTERVAL_S) -> None:
        self.interval_s = interval_s
        self._shown: dict[str, str] = {}  # the faults as last looked at
        self._reported_s: dict[str, list[float]] = {}  # device -> its latest report times
        self._pending: dict[str, int] = {}  # device -> changes not reported yet

    def update(self, now_s: float, faults: Mapping[str, str]) -> list[FaultReport]:
        """This tick's faults; the reports due now (usually none)."""
        reports: list[FaultReport] = []
        if faults != self._shown:
            for device in sorted(set(faults) | set(self._shown)):
                if faults.get(device) != self._shown.get(device):
                    self._pending[device] = self._pending.get(device, 0) + 1
            self._shown = dict(faults)
        if self._pending:
            for device in sorted(self._pending):
                times = self._reported_s.setdefault(device, [])
                if len(times) == REPORTS_PER_INTERVAL and now_s - times[0] < self.interval_s:
                    continue  # counted, for a later report
                reports.append(FaultReport(device, faults.get(device), self._pending.pop(device)))
                times.append(now_s)
                del times[:-REPORTS_PER_INTERVAL]
        return reports
