"""``robotd hal check``: the operator's self-test of a new or repaired robot.

One pass/fail line per check, in the order a person would test by hand: open the devices,
ping the board, read its status, sweep the head through its range, turn each wheel forward
and back and read the odometry, grab camera frames and measure their rate.  The exit code is
0 when every check passed and 1 otherwise (2 for bad input, as everywhere).  It runs in real
time and takes a few seconds; the wheels turn by a few centimetres only.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import time
from collections.abc import Callable
from dataclasses import asdict, field
from typing import Any

from robotd.clock import RealClock
from robotd.errors import CheckFailedError, HalError
from robotd.hal.base import Device
from robotd.hal.bundle import Hal
from robotd.hal.registry import HalSettings, create_hal
from robotd.records import record

WHEEL_SPEED_MM_S = 100.0
WHEEL_TIME_S = 0.3  # per direction: 30 mm at 100 mm/s
SETTLE_S = 0.25  # after a stop: the wheels coast down and a fresh status arrives
ANGLE_TOLERANCE_DEG = 1.0
SERVO_TIMEOUT_S = 1.5  # per sweep point
CAMERA_TIME_S = 1.0


@record
class CheckResult:
    """One line of the report."""

    name: str
    ok: bool
    detail: str
    duration_s: float = 0.0
    data: dict[str, Any] = field(default_factory=dict)

    def line(self) -> str:
        """``PASS  name     detail``."""
        return f"{'PASS' if self.ok else 'FAIL'}  {self.name:<11} {self.detail}"


class Checker:
    """Runs the checks on an open :class:`Hal`; ``sleep`` is injectable for tests."""

    def __init__(self, hal: Hal, *, sleep: Callable[[float], None] = time.sleep,
                 monotonic: Callable[[], float] = time.monotonic) -> None:
        self.hal = hal
        self.sleep = sleep
        self.monotonic = monotonic

    def run(self, on_result: Callable[[CheckResult], None] | None = None, *,
            body: bool = True, camera: bool = True) -> list[CheckResult]:
        """The checks of the parts that are open, in order; one that raises is a failure."""
        results = []
        steps: list[tuple[str, Callable[[], CheckResult]]] = []
        if body:
            steps += [("ping", self.check_ping), ("status", self.check_status),
                      ("pantilt", self.check_pantilt),
                      ("wheel left", lambda: self.check_wheel(0)),
                      ("wheel right", lambda: self.check_wheel(1))]
        if camera:
            steps.append(("camera", self.check_camera))
        for name, step in steps:
            started = self.monotonic()
            try:
                result = step()
            except Exception as exc:  # a device bug must still give a FAIL line
                result = CheckResult(name, False, f"{type(exc).__name__}: {exc}")
            result.duration_s = round(self.monotonic() - started, 3)
            results.append(result)
            if on_result is not None:
                on_result(result)
        self.hal.drive.stop()  # safe on a drive that did not open
        return results

    def _wait(self, predicate: Callable[[], bool], timeout_s: float) -> bool:
        deadline = self.monotonic() + timeout_s
        while not predicate():
            if self.monotonic() >= deadline:
                return False
            self.sleep(0.02)
        return True

    def _board_faults(self) -> str | None:
        hal = self.hal
        faults = [d.fault for d in (hal.drive, hal.pantilt, hal.power) if d.fault is not None]
        return faults[0] if faults else None

    # --- the checks ---------------------------------------------------------------------------

    def check_ping(self) -> CheckResult:
        """The board answers (a serial board's PONG, or a healthy simulated body)."""
        if not self._wait(lambda: self._board_faults() is None, 1.0):
            return CheckResult("ping", False, f"no answer: {self._board_faults()}")
        link = getattr(self.hal.drive, "link", None)
        pong = link.snapshot().pong if link is not None else None
        if pong is None:
            return CheckResult("ping", True, f"{self.hal.url}: answering (no board protocol)")
        version = f"{pong.firmware_version >> 8}.{pong.firmware_version & 0xFF}"
        return CheckResult("ping", True, f"protocol v{pong.protocol_version}, firmware "
                           f"{version}, board watchdog {pong.watchdog_ms} ms",
                           data={"protocol": pong.protocol_version, "firmware": version,
                                 "watchdog_ms": pong.watchdog_ms})

    def check_status(self) -> CheckResult:
        """Battery, charging and odometry read back, fresh and plausible."""
        hal = self.hal
        power = hal.power.status()
        odo = hal.drive.odometry()
        age_s = self.monotonic() - power.stamp_s  # stamps are on the (real) daemon clock
        data = {"battery_v": round(power.voltage_v, 3), "charging": power.charging,
                "charge": round(hal.power.charge_fraction(power), 3),
                "odometry_mm": [round(odo.left_mm, 1), round(odo.right_mm, 1)]}
        detail = (f"battery {power.voltage_v:.2f} V ({data['charge']:.0%}), "
                  f"{'charging' if power.charging else 'not charging'}, odometry "
                  f"{odo.left_mm:.1f}/{odo.right_mm:.1f} mm")
        fault = self._board_faults()
        if fault is not None:
            return CheckResult("status", False, f"{detail}; fault: {fault}", data=data)
        if not 0.0 < power.voltage_v < 2 * hal.power.full_v:
            return CheckResult("status", False, f"{detail}: implausible battery reading",
                               data=data)
        if age_s > 1.0:
            return CheckResult("status", False, f"{detail}: the reading is {age_s:.1f} s old",
                               data=data)
        if not (math.isfinite(odo.left_mm) and math.isfinite(odo.right_mm)):
            return CheckResult("status", False, f"{detail}: odometry is not a number", data=data)
        return CheckResult("status", True, detail, data=data)

    def check_pantilt(self) -> CheckResult:
        """Sweep to each end of both axes and back to the centre."""
        pantilt = self.hal.pantilt
        lim = pantilt.limits
        home_tilt = min(max(0.0, lim.tilt_min_deg), lim.tilt_max_deg)
        home_pan = min(max(0.0, lim.pan_min_deg), lim.pan_max_deg)
        points = [(lim.pan_min_deg, home_tilt), (lim.pan_max_deg, home_tilt),
                  (home_pan, lim.tilt_min_deg), (home_pan, lim.tilt_max_deg),
                  (home_pan, home_tilt)]
        for pan, tilt in points:
            target = pantilt.set_angles(pan, tilt)

            def reached(target: tuple[float, float] = target) -> bool:
                if not pantilt.measured:  # the commanded angles would "reach" at once
                    return False
                now = pantilt.angles()
                return (abs(now[0] - target[0]) <= ANGLE_TOLERANCE_DEG
                        and abs(now[1] - target[1]) <= ANGLE_TOLERANCE_DEG)

            if not self._wait(reached, SERVO_TIMEOUT_S):
                if not pantilt.measured:
                    why = pantilt.fault or "the board has not reported the head's angles"
                    return CheckResult("pantilt", False, f"no measured angles: {why}")
                got = pantilt.angles()
                return CheckResult("pantilt", False, f"did not reach pan {target[0]:.1f} "
                                   f"tilt {target[1]:.1f} in {SERVO_TIMEOUT_S:g} s (at "
                                   f"{got[0]:.1f}, {got[1]:.1f})")
        return CheckResult("pantilt", True, f"pan {lim.pan_min_deg:g}..{lim.pan_max_deg:g}, "
                           f"tilt {lim.tilt_min_deg:g}..{lim.tilt_max_deg:g} deg reached",
                           data={"points": [list(p) for p in points]})

    def _turn(self, wheel: int, speed_mm_s: float) -> tuple[float, float]:
        drive = self.hal.drive
        before = drive.odometry()
        speeds = (speed_mm_s, 0.0) if wheel == 0 else (0.0, speed_mm_s)
        deadline = self.monotonic() + WHEEL_TIME_S
        while self.monotonic() < deadline:  # re-commanded as the daemon's tick would
            drive.set_wheel_speeds(*speeds)
            self.sleep(0.05)
        drive.stop()
        self.sleep(SETTLE_S)
        after = drive.odometry()
        return after.left_mm - before.left_mm, after.right_mm - before.right_mm

    def check_wheel(self, wheel: int) -> CheckResult:
        """Turn one wheel forward, then back, and read the odometry of both."""
        name = ("wheel left", "wheel right")[wheel]
        speed = min(WHEEL_SPEED_MM_S, self.hal.drive.max_speed_mm_s)
        expected = speed * WHEEL_TIME_S
        forward = self._turn(wheel, speed)
        backward = self._turn(wheel, -speed)
        moved = (forward[wheel], backward[wheel])
        other = max(abs(forward[1 - wheel]), abs(backward[1 - wheel]))
        detail = (f"{moved[0]:+.1f} mm forward, {moved[1]:+.1f} mm back (commanded "
                  f"+-{expected:.0f}), other wheel {other:.1f} mm")
        data = {"forward_mm": round(moved[0], 1), "backward_mm": round(moved[1], 1),
                "other_mm": round(other, 1), "commanded_mm": expected}
        ok = (moved[0] > 0.3 * expected and moved[1] < -0.3 * expected
              and other <= 0.5 * min(abs(moved[0]), abs(moved[1])))
        if not ok:
            fault = self._board_faults()
            reason = (f"; fault: {fault}" if fault else
                      "; the wheel did not turn as commanded (wiring, encoder or motor?)")
            return CheckResult(name, False, detail + reason, data=data)
        return CheckResult(name, True, detail, data=data)

    def check_camera(self) -> CheckResult:
        """Grab frames for a second and measure their rate and size."""
        camera = self.hal.camera
        stamps: dict[int, float] = {}
        shape: tuple[int, ...] = ()
        started = self.monotonic()
        while self.monotonic() - started < CAMERA_TIME_S:
            frame = camera.latest()
            if frame is not None:
                stamps[frame.seq] = frame.stamp_s
                shape = tuple(frame.image.shape)
            self.sleep(0.01)
        seqs = sorted(stamps)
        # The camera's own rate: frames it produced (seq, drops included) per second of its
        # stamps, so the poll's phase against the frames does not bias it.
        span_s = stamps[seqs[-1]] - stamps[seqs[0]] if len(seqs) >= 2 else 0.0
        rate = (seqs[-1] - seqs[0]) / span_s if span_s > 0 else 0.0
        size = f"{shape[1]}x{shape[0]}" if len(shape) >= 2 else "-"
        data = {"fps": round(rate, 2), "expected_fps": camera.fps, "frames": len(seqs),
                "size": size}
        detail = f"{rate:.1f} fps (configured {camera.fps:g}), {len(seqs)} frames, {size}"
        if not seqs:
            return CheckResult("camera", False, f"no frames in {CAMERA_TIME_S:g} s"
                               + (f"; fault: {camera.fault}" if camera.fault else ""),
                               data=data)
        if shape != (camera.height_px, camera.width_px, 3):
            return CheckResult("camera", False, f"{detail}: expected {camera.width_px}x"
                               f"{camera.height_px} BGR", data=data)
        if rate < 0.5 * camera.fps:
            return CheckResult("camera", False, f"{detail}: too slow", data=data)
        return CheckResult("camera", True, detail, data=data)


def _open(name: str, devices: list[Device], what: str) -> CheckResult:
    started = time.monotonic()
    try:
        for device in devices:
            device.open()
    except (HalError, OSError) as exc:
        return CheckResult(name, False, str(exc), round(time.monotonic() - started, 3))
    elapsed_s = time.monotonic() - started
    return CheckResult(name, True, f"{what} in {elapsed_s:.2f} s", round(elapsed_s, 3))


def run_check(hal_url: str, camera_url: str | None, settings: HalSettings, *,
              on_result: Callable[[CheckResult], None] | None = None) -> list[CheckResult]:
    """Build and open the HAL, run every check, close it.

    The body and the camera open separately, so a missing camera does not hide the board's
    checks (and the other way round); the checks of a part that did not open are skipped.  A
    bad URL raises :class:`HalError` (bad input, exit 2) before anything is opened.
    """
    hal = create_hal(hal_url, settings, camera_url=camera_url)

    def report(result: CheckResult) -> None:
        results.append(result)
        if on_result is not None:
            on_result(result)

    results: list[CheckResult] = []
    try:
        body = _open("open body", [hal.power, hal.drive, hal.pantilt], hal_url)
        report(body)
        camera = _open("open camera", [hal.camera], camera_url or f"the camera of {hal_url}")
        report(camera)
        Checker(hal).run(report, body=body.ok, camera=camera.ok)
    finally:
        hal.close()
    return results


def cmd_check(args: argparse.Namespace) -> int:
    """``robotd hal check [--config F] [--hal URL] [--camera URL] [--json]``."""
    # The daemon module (and what it pulls in) only when the command runs.
    from robotd.config import load_config
    from robotd.hal.registry import hal_settings
    from robotd.logs import setup_logging

    if not logging.getLogger().handlers:  # unless whoever runs us has set logging up
        setup_logging(getattr(args, "log_level", "warning"))
    # A URL's trace=1 is asked for explicitly: its frames show whatever the level.
    logging.getLogger("robotd.hal.serial.trace").setLevel(logging.INFO)
    config = load_config(args.config)
    hal_url = args.hal or config.hal.url
    camera_url = args.camera or config.hal.camera_url or None
    def show(result: CheckResult) -> None:
        print(result.line(), flush=True)  # line by line: the operator watches it happen

    results = run_check(hal_url, camera_url, hal_settings(config, RealClock()),
                        on_result=None if args.json else show)
    passed = all(r.ok for r in results)
    if args.json:
        print(json.dumps({"hal": hal_url, "camera": camera_url, "ok": passed,
                          "checks": [asdict(r) for r in results]}, indent=2))
    else:
        print(f"{'all checks passed' if passed else 'FAILED'}: "
              f"{sum(r.ok for r in results)}/{len(results)}")
    return 0 if passed else CheckFailedError.exit_code
