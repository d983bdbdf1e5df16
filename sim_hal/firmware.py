"""The motor board's firmware, emulated: the protocol of ``docs/protocol.md`` over a plant.

:class:`Firmware` is the board's logic with the I/O taken out: bytes in, bytes out, and a
:meth:`Firmware.poll` that advances time (the motor watchdog, the status stream, the plant).
``sim_hal.pty_link.PtyBoard`` runs it on a real pty so the real ``serial://`` backend talks to
it through pyserial; tests can also drive it directly.

The *plant* is whatever the board's wheels, servos and battery sensor are attached to: the
simulated world (through an adapter), or :class:`KinematicPlant` (a lone robot on an empty
floor) for the standalone emulator and tests.  Its interface is :class:`Plant`.

The firmware also has the faults tests inject: :attr:`Firmware.mute` (the board hangs: it
reads but never answers) and :attr:`Firmware.corrupt_crc` (every frame it sends has a wrong
CRC, like a line with a bad ground).

Run it standalone with ``python -m sim_hal.pty_link`` (see there).
"""

from __future__ import annotations

import math
import threading
from typing import Protocol

from robotd.hal import protocol as p
from robotd.records import record


class Plant(Protocol):
    """What the board's firmware drives and senses."""

    def set_wheel_speeds(self, left_mm_s: float, right_mm_s: float) -> None:
        """Motor speed set-points."""
        ...

    def set_pan_tilt(self, pan_deg: float, tilt_deg: float) -> None:
        """Servo set-points."""
        ...

    def step(self, dt_s: float) -> None:
        """Advance the physics by ``dt_s`` seconds."""
        ...

    def wheel_distances_mm(self) -> tuple[float, float]:
        """Cumulative distance each wheel has rolled (what the encoders count)."""
        ...

    def pan_tilt_deg(self) -> tuple[float, float]:
        """Measured servo angles."""
        ...

    def battery_v(self) -> float:
        """Battery voltage."""
        ...

    def charging(self) -> bool:
        """Whether the robot sits on a live charger."""
        ...

    def bumpers(self) -> tuple[bool, bool]:
        """(left, right) bumper contacts."""
        ...


class KinematicPlant:
    """A lone differential-drive robot: wheels with an acceleration limit, slewing servos.

    Good enough for the emulator's own tests and for ``hal check`` against the emulator:
    it answers like a robot whose wheels turn and whose battery slowly drains.
    """

    def __init__(self, *, wheel_base_mm: float = 200.0, accel_mm_s2: float = 1500.0,
                 servo_deg_s: float = 240.0, battery_v: float = 8.2) -> None:
        self.wheel_base_mm = wheel_base_mm
        self.accel_mm_s2 = accel_mm_s2
        self.servo_deg_s = servo_deg_s
        self._target_mm_s = (0.0, 0.0)
        self.speed_mm_s = (0.0, 0.0)
        self.distance_mm = (0.0, 0.0)
        self._servo_target = (0.0, 0.0)
        self.servo_deg = (0.0, 0.0)
        self.pose = (0.0, 0.0, 0.0)  # x_mm, y_mm, heading_rad
        self.voltage_v = battery_v
        self.on_charger = False
        self.bumper_contacts = (False, False)

    def set_wheel_speeds(self, left_mm_s: float, right_mm_s: float) -> None:
        """Motor set-points."""
        self._target_mm_s = (left_mm_s, right_mm_s)

    def set_pan_tilt(self, pan_deg: float, tilt_deg: float) -> None:
        """Servo set-points."""
        self._servo_target = (pan_deg, tilt_deg)

    def step(self, dt_s: float) -> None:
        """Integrate wheel speeds (acceleration-limited), servo slews and battery drain."""
        dv = self.accel_mm_s2 * dt_s
        speeds = tuple(cur + min(max(tgt - cur, -dv), dv)
                       for cur, tgt in zip(self.speed_mm_s, self._target_mm_s, strict=True))
        left, right = speeds
        self.speed_mm_s = (left, right)
        self.distance_mm = (self.distance_mm[0] + left * dt_s,
                            self.distance_mm[1] + right * dt_s)
        x, y, heading = self.pose
        forward = (left + right) / 2.0 * dt_s
        heading += (right - left) / self.wheel_base_mm * dt_s
        self.pose = (x + forward * math.cos(heading), y + forward * math.sin(heading), heading)
        ds = self.servo_deg_s * dt_s
        pan, tilt = (cur + min(max(tgt - cur, -ds), ds)
                     for cur, tgt in zip(self.servo_deg, self._servo_target, strict=True))
        self.servo_deg = (pan, tilt)
        # ~0.1 V per 10 minutes of driving: enough to see the reading move.
        effort = (abs(left) + abs(right)) / 600.0
        self.voltage_v = max(5.5, self.voltage_v - (1e-5 + 1.6e-4 * effort) * dt_s)

    def wheel_distances_mm(self) -> tuple[float, float]:
        """Cumulative wheel distances."""
        return self.distance_mm

    def pan_tilt_deg(self) -> tuple[float, float]:
        """Measured servo angles."""
        return self.servo_deg

    def battery_v(self) -> float:
        """Battery voltage."""
        return self.voltage_v

    def charging(self) -> bool:
        """Whether on a charger."""
        return self.on_charger

    def bumpers(self) -> tuple[bool, bool]:
        """Bumper contacts."""
        return self.bumper_contacts


@record(frozen=True)
class FirmwareConfig:
    """The board's fixed properties."""

    watchdog_s: float = 0.3  # motors stop when no SET_WHEELS arrives for this long
    ticks_per_100mm: int = 200  # encoder resolution: 2 ticks per mm
    firmware_version: int = 0x0100
    max_speed_mm_s: int = 1000  # the board refuses faster set-points (BAD_VALUE)
    pan_range_cdeg: tuple[int, int] = (-9000, 9000)
    tilt_range_cdeg: tuple[int, int] = (-4500, 2000)
    low_battery_mv: int = 6200
    protocol_version: int = p.PROTOCOL_VERSION  # another value emulates an older/newer board


class Firmware:
    """The board's logic: :meth:`receive` bytes from the host, :meth:`poll` to advance time."""

    def __init__(self, plant: Plant, config: FirmwareConfig | None = None, *,
                 now_s: float = 0.0) -> None:
        self.plant = plant
        self.config = config or FirmwareConfig()
        self.mute = False
        self.corrupt_crc = False
        self.lock = threading.Lock()  # held while the firmware runs; knobs may be set any time
        self._reader = p.FrameReader()
        self._odo_origin_mm: tuple[float, float] | None = None
        self._reset(now_s)  # the plant is not touched before the board is powered on

    def reboot(self, now_s: float) -> None:
        """Power-cycle the board: counters, stream and set-points start afresh."""
        self._reset(now_s)
        self._odo_origin_mm = self.plant.wheel_distances_mm()
        self.plant.set_wheel_speeds(0.0, 0.0)

    def _reset(self, now_s: float) -> None:
        self._boot_s = now_s
        self._last_step_s = now_s
        self._last_wheels_s = -math.inf
        self._wheels_cmd = (0, 0)
        self.watchdog_tripped = True  # nothing commanded yet: the motors are off
        self._stream_period_s = 0.0
        self._next_stream_s = math.inf
        self._stream_seq = 0
        self._rx_errors = 0
        self._odo_origin_mm = None
        self.frames_received = 0
        self._reader.reset()

    def _origin(self) -> tuple[float, float]:
        # The encoders count from the board's first moment of activity (not construction).
        if self._odo_origin_mm is None:
            self._odo_origin_mm = self.plant.wheel_distances_mm()
        return self._odo_origin_mm

    @property
    def wheel_command(self) -> tuple[int, int]:
        """The wheel speeds the board is applying now (zero once the watchdog tripped)."""
        return (0, 0) if self.watchdog_tripped else self._wheels_cmd

    @property
    def streaming(self) -> bool:
        """Whether the status stream is on."""
        return self._stream_period_s > 0

    # --- time -------------------------------------------------------------------------------

    def poll(self, now_s: float) -> bytes:
        """Advance to ``now_s``: watchdog, plant physics, status stream; returns bytes to send."""
        self._origin()
        if now_s - self._last_wheels_s > self.config.watchdog_s and not self.watchdog_tripped:
            self.watchdog_tripped = True
            self.plant.set_wheel_speeds(0.0, 0.0)
        dt_s = now_s - self._last_step_s
        if dt_s > 0:
            self.plant.step(dt_s)
            self._last_step_s = now_s
        out = b""
        if self.streaming and now_s >= self._next_stream_s:
            self._stream_seq = (self._stream_seq + 1) & 0xFF
            out = self._frame(p.MsgType.STATUS_STREAM, self._stream_seq,
                              self.status(now_s).pack())
            # Keep the cadence, but never try to catch up on a backlog after a stall.
            self._next_stream_s = max(self._next_stream_s + self._stream_period_s,
                                      now_s + self._stream_period_s / 2)
        return out

    # --- input ------------------------------------------------------------------------------

    def receive(self, data: bytes, now_s: float) -> bytes:
        """Take bytes from the host; return the replies."""
        if self.mute:  # a hung board: its UART buffer overflows, nothing is acted on
            return b""
        self._origin()
        out = bytearray()
        for item in self._reader.feed(data):
            if isinstance(item, p.BadFrame):
                self._rx_errors += 1
                continue
            self.frames_received += 1
            out += self._handle(item, now_s)
        return bytes(out)

    def _handle(self, frame: p.RawFrame, now_s: float) -> bytes:
        kind = frame.msg_type
        try:
            if kind == p.MsgType.PING:
                return self._frame(p.MsgType.PONG, frame.seq, p.Pong(
                    self.config.protocol_version, self.config.firmware_version,
                    round(self.config.watchdog_s * 1000)).pack())
            if kind == p.MsgType.GET_STATUS:
                return self._frame(p.MsgType.STATUS, frame.seq, self.status(now_s).pack())
            if kind == p.MsgType.SET_WHEELS:
                result = self._set_wheels(p.SetWheels.unpack(frame.payload), now_s)
            elif kind == p.MsgType.SET_PANTILT:
                result = self._set_pantilt(p.SetPanTilt.unpack(frame.payload))
            elif kind == p.MsgType.SET_STREAM:
                period_ms = p.SetStream.unpack(frame.payload).period_ms
                self._stream_period_s = period_ms / 1000.0
                self._next_stream_s = now_s if period_ms else math.inf
                result = p.AckResult.OK
            else:
                result = p.AckResult.UNKNOWN_TYPE
        except p.ProtocolError:
            result = p.AckResult.BAD_LENGTH
        return self._frame(p.MsgType.ACK, frame.seq, p.Ack(kind, result).pack())

    def _set_wheels(self, cmd: p.SetWheels, now_s: float) -> p.AckResult:
        limit = self.config.max_speed_mm_s
        if abs(cmd.left_mm_s) > limit or abs(cmd.right_mm_s) > limit:
            return p.AckResult.BAD_VALUE
        self._wheels_cmd = (cmd.left_mm_s, cmd.right_mm_s)
        self._last_wheels_s = now_s
        self.watchdog_tripped = False
        self.plant.set_wheel_speeds(float(cmd.left_mm_s), float(cmd.right_mm_s))
        return p.AckResult.OK

    def _set_pantilt(self, cmd: p.SetPanTilt) -> p.AckResult:
        (pan_lo, pan_hi), (tilt_lo, tilt_hi) = self.config.pan_range_cdeg, \
            self.config.tilt_range_cdeg
        if not (pan_lo <= cmd.pan_cdeg <= pan_hi and tilt_lo <= cmd.tilt_cdeg <= tilt_hi):
            return p.AckResult.BAD_VALUE
        self.plant.set_pan_tilt(cmd.pan_cdeg / 100.0, cmd.tilt_cdeg / 100.0)
        return p.AckResult.OK

    # --- output -----------------------------------------------------------------------------

    def status(self, now_s: float) -> p.Status:
        """The board's status report now."""
        plant = self.plant
        ticks_per_mm = self.config.ticks_per_100mm / 100.0
        left_mm, right_mm = plant.wheel_distances_mm()
        origin = self._origin()
        pan, tilt = plant.pan_tilt_deg()
        bump_left, bump_right = plant.bumpers()
        battery_mv = round(plant.battery_v() * 1000)
        flags = p.StatusFlags(0)
        if plant.charging():
            flags |= p.StatusFlags.CHARGING
        if bump_left:
            flags |= p.StatusFlags.BUMPER_LEFT
        if bump_right:
            flags |= p.StatusFlags.BUMPER_RIGHT
        if self.watchdog_tripped:
            flags |= p.StatusFlags.WATCHDOG_STOPPED
        if self.streaming:
            flags |= p.StatusFlags.STREAMING
        faults = p.BoardFaults(0)
        if battery_mv < self.config.low_battery_mv:
            faults |= p.BoardFaults.LOW_BATTERY
        age_ms = (now_s - self._last_wheels_s) * 1000
        return p.Status(
            uptime_ms=int((now_s - self._boot_s) * 1000) & 0xFFFFFFFF,
            left_ticks=_int32(round((left_mm - origin[0]) * ticks_per_mm)),
            right_ticks=_int32(round((right_mm - origin[1]) * ticks_per_mm)),
            ticks_per_100mm=self.config.ticks_per_100mm,
            pan_cdeg=round(pan * 100), tilt_cdeg=round(tilt * 100),
            battery_mv=min(max(battery_mv, 0), 0xFFFF), flags=int(flags), faults=int(faults),
            command_age_ms=min(int(age_ms), 0xFFFF) if math.isfinite(age_ms) else 0xFFFF,
            rx_errors=self._rx_errors)

    def _frame(self, msg_type: int, seq: int, payload: bytes) -> bytes:
        if self.mute:
            return b""
        frame = p.encode_frame(msg_type, seq, payload)
        if self.corrupt_crc:
            # Re-encode with the CRC's low byte flipped: a well-formed frame that fails its CRC.
            body = bytes([msg_type, seq & 0xFF]) + payload
            crc = p.crc16_ccitt(body) ^ 0x00FF
            frame = p.cobs_encode(body + crc.to_bytes(2, "little")) + p.DELIMITER
        return frame


def _int32(value: int) -> int:
    return ((value + 0x80000000) & 0xFFFFFFFF) - 0x80000000
