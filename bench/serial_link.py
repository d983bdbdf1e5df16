"""What the serial motor board backend costs, side by side: bench/serial_link.py [--json].

* ``tick_us``: one tick's device calls (set wheels, odometry, head angles, battery, faults) on
  ``serial://`` (the emulator on a real pty) and on ``sim://pbig``, medians over repeats, and
  their ratio.  The serial calls only read the I/O thread's latest state under a lock.
* ``io_thread``: CPU of the serial I/O thread (keepalive at 10 Hz, a 10 Hz tick) as a share of
  one core and in ms per 100 ms tick, from ``/proc/self/task/<tid>/schedstat``: event-driven
  (select on the tty and a wake pipe, the default) with the status stream at 20 Hz (default)
  and 50 Hz, and the polled fallback (10 ms read timeout) at 20 Hz; ratios side by side.
* ``latency_ms``: from ``set_wheel_speeds`` on the tick to the board applying it, median and
  max over trials.
* ``frame_us``: encode and decode of one status frame (pure Python CRC and COBS).
* ``bare_wakeup_us``: the CPU of one empty ``select()`` timeout wakeup of a thread on this
  machine, the floor under any I/O thread's cost (high in a VM: read the shares with it).
"""

from __future__ import annotations

import argparse
import json
import os
import select
import statistics
import threading
import time

from robotd.clock import RealClock
from robotd.hal import protocol as p
from robotd.hal import serial_link
from robotd.hal.base import Camera, Frame
from robotd.hal.registry import HalSettings, create_hal
from robotd.hal.serial_board import SerialDrive
from robotd.hal.serial_link import LinkTiming
from sim_hal.firmware import KinematicPlant
from sim_hal.pty_link import create_linked_robot

TICKS_PER_HZ = os.sysconf("SC_CLK_TCK")


class StubCamera(Camera):
    """The serial body's devices are measured, not a camera's."""

    def _open(self) -> None:
        pass

    def _close(self) -> None:
        pass

    def _latest(self) -> Frame | None:
        return None


def _tick(hal) -> None:
    hal.drive.set_wheel_speeds(100.0, 100.0)
    hal.drive.odometry()
    hal.pantilt.angles()
    hal.power.status()
    hal.faults()


def _tick_us(hal, calls: int = 2000) -> float:
    started = time.perf_counter()
    for _ in range(calls):
        _tick(hal)
    return (time.perf_counter() - started) / calls * 1e6


def _thread_cpu_s(native_id: int) -> float:
    try:  # nanoseconds on the CPU
        with open(f"/proc/self/task/{native_id}/schedstat") as stat:
            return int(stat.read().split()[0]) / 1e9
    except OSError:  # kernels without schedstats: clock ticks (10 ms resolution)
        with open(f"/proc/self/task/{native_id}/stat") as stat:
            fields = stat.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / TICKS_PER_HZ  # utime + stime


def _thread_id(name: str) -> int:
    for thread in threading.enumerate():
        if thread.name == name and thread.native_id is not None:
            return thread.native_id
    raise RuntimeError(f"no thread {name}")


def _io_thread_share(polled: bool, status_hz: float, window_s: float) -> tuple[float, float]:
    """CPU share of the link's and the emulator's threads over ``window_s`` of 10 Hz ticks."""
    saved = serial_link._selectable_fd
    if polled:  # the fallback of ports select() cannot watch: a 10 ms read timeout
        serial_link._selectable_fd = lambda port: None
    try:
        hal, _ = create_linked_robot(KinematicPlant(), StubCamera(),
                                     HalSettings(clock=RealClock()),
                                     timing=LinkTiming(status_hz=status_hz))
        with hal:
            link_tid, board_tid = _thread_id("robotd-serial"), _thread_id("sim-firmware")
            link0, board0, wall0 = _thread_cpu_s(link_tid), _thread_cpu_s(board_tid), \
                time.monotonic()
            while time.monotonic() < wall0 + window_s:
                _tick(hal)
                time.sleep(0.1)
            wall = time.monotonic() - wall0
            return ((_thread_cpu_s(link_tid) - link0) / wall,
                    (_thread_cpu_s(board_tid) - board0) / wall)
    finally:
        serial_link._selectable_fd = saved


def _bare_wakeup_us() -> float:
    """CPU of one select() timeout wakeup on this machine: the floor under every I/O thread."""
    read_fd, write_fd = os.pipe()
    result: list[float] = []

    def loop() -> None:
        started, count = time.thread_time(), 0
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            select.select([read_fd], [], [], 0.025)
            count += 1
        result.append((time.thread_time() - started) / count * 1e6)

    thread = threading.Thread(target=loop)
    thread.start()
    thread.join()
    os.close(read_fd)
    os.close(write_fd)
    return result[0]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    settings = HalSettings(clock=RealClock())
    serial_hal, board = create_linked_robot(KinematicPlant(), StubCamera(), settings)
    sim_hal = create_hal("sim://pbig", settings)
    serial_hal.open()
    for device in (sim_hal.power, sim_hal.drive, sim_hal.pantilt):
        device.open()  # the sim camera would render; the tick's device calls are compared
    try:
        serial_us, sim_us = [], []
        for _ in range(args.repeats):  # interleaved, so noise falls on both alike
            serial_us.append(_tick_us(serial_hal))
            sim_us.append(_tick_us(sim_hal))
        drive = serial_hal.drive
        assert isinstance(drive, SerialDrive)
        latencies = []
        for trial in range(40):
            speed = 50 + trial
            started = time.perf_counter()
            drive.set_wheel_speeds(float(speed), float(speed))
            while board.firmware.wheel_command != (speed, speed):
                time.sleep(0.0002)
            latencies.append((time.perf_counter() - started) * 1000)
            time.sleep(0.03)
    finally:
        serial_hal.close()
        sim_hal.close()
    status = p.Status(1, 2, 3, 200, 4, 5, 8200, 16, 0, 40, 0).pack()
    frame_us = []
    for _ in range(args.repeats):
        started = time.perf_counter()
        for seq in range(1000):
            p.FrameReader().feed(p.encode_frame(p.MsgType.STATUS_STREAM, seq, status))
        frame_us.append((time.perf_counter() - started) / 1000 * 1e6)
    window_s = 2.0
    modes = {"event_20hz": (False, 20.0), "event_50hz": (False, 50.0),
             "polled_20hz": (True, 20.0)}
    shares: dict[str, list[float]] = {name: [] for name in modes}
    emulator = []
    for _ in range(3):  # interleaved repeats, medians
        for name, (is_polled, hz) in modes.items():
            link_share, emu_share = _io_thread_share(is_polled, hz, window_s)
            shares[name].append(link_share)
            emulator.append(emu_share)
    share = {name: statistics.median(values) for name, values in shares.items()}
    result = {
        "tick_us": {"serial": round(statistics.median(serial_us), 2),
                    "sim": round(statistics.median(sim_us), 2),
                    "ratio_serial_to_sim": round(statistics.median(serial_us)
                                                 / statistics.median(sim_us), 2)},
        "io_thread": {"core_share": {k: round(v, 5) for k, v in share.items()},
                      "ms_per_100ms_tick": {k: round(v * 100, 3) for k, v in share.items()},
                      "ratio_polled_to_event_20hz": round(share["polled_20hz"]
                                                          / share["event_20hz"], 1),
                      "ratio_50hz_to_20hz": round(share["event_50hz"] / share["event_20hz"],
                                                  2),
                      "emulator_core_share": round(statistics.median(emulator), 4),
                      "window_s": window_s},
        "latency_ms": {"median": round(statistics.median(latencies), 2),
                       "max": round(max(latencies), 2)},
        "frame_us": round(statistics.median(frame_us), 1),
        "bare_wakeup_us": round(_bare_wakeup_us(), 1),
    }
    if args.json:
        print(json.dumps(result))
        return
    print(f"tick device calls: serial {result['tick_us']['serial']} us, sim "
          f"{result['tick_us']['sim']} us (ratio {result['tick_us']['ratio_serial_to_sim']})")
    io = result["io_thread"]
    for name, value in share.items():
        print(f"serial I/O thread, {name}: {value:.2%} of a core = "
              f"{io['ms_per_100ms_tick'][name]} ms per 100 ms tick")
    print(f"  polled/event {io['ratio_polled_to_event_20hz']}x, 50 Hz/20 Hz "
          f"{io['ratio_50hz_to_20hz']}x (emulator thread {io['emulator_core_share']:.1%})")
    print(f"command latency: median {result['latency_ms']['median']} ms, max "
          f"{result['latency_ms']['max']} ms")
    print(f"status frame encode+decode: {result['frame_us']} us")
    print(f"one bare select() wakeup of a thread here: {result['bare_wakeup_us']} us CPU")


if __name__ == "__main__":
    main()
