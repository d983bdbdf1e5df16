"""The emulated motor board on a real pty, and a HAL whose body talks to it through pyserial.

:class:`PtyBoard` runs :class:`~sim_hal.firmware.Firmware` on its own thread behind the master
side of ``os.openpty()``; the backend opens the slave side (``/dev/pts/N``) with pyserial like
any tty.  With ``link_path`` the board keeps a stable symlink to its current pty, as the udev
rule gives the real board a stable name, so a backend reconnects to the same path after the
board vanished (:meth:`PtyBoard.vanish`) and came back on a new pty (:meth:`come_back`).

Fault injection for tests: :meth:`inject` (garbage bytes), ``corrupt_crc`` (every frame fails
its CRC), ``mute`` (the board hangs), :meth:`vanish`/:meth:`come_back` (USB unplugged, plugged).

:func:`create_linked_robot` builds the whole body: the real ``serial://`` drive, head and power
on the pty of an emulator driving ``plant``, plus any camera.  The simulator's backend uses it
for ``sim://...?link=pty`` (its camera renders the world the emulator drives), so the daemon
runs end to end through real pyserial on a real tty.

Standalone, on a lone robot (:class:`~sim_hal.firmware.KinematicPlant`)::

    python -m sim_hal.pty_link --link /tmp/ttyROBOT      # prints the path, Ctrl-C stops
    robotd hal check --hal serial:///tmp/ttyROBOT --camera file:///path/run.avi
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import os
import queue
import select
import shutil
import signal
import sys
import tempfile
import threading
import time
import tty
from collections.abc import Callable
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING

from robotd.hal.base import Camera
from robotd.hal.bundle import Arena, Hal
from robotd.hal.registry import HalSettings
from robotd.hal.serial_board import (
    SerialDrive,
    SerialPanTilt,
    SerialPower,
    link_from_url,
)
from robotd.hal.serial_link import LinkTiming, SerialLink
from robotd.hal.url import HalUrl
from sim_hal.firmware import Firmware, FirmwareConfig, KinematicPlant, Plant

if TYPE_CHECKING:
    from sim_hal.world import World


class PtyBoard:
    """The emulated board behind a pty, on a thread; ``start()``/``stop()`` (idempotent)."""

    def __init__(self, plant: Plant | None = None, *, link_path: str | os.PathLike[str] | None
                 = None, config: FirmwareConfig | None = None, step_s: float = 0.005,
                 clock: Callable[[], float] = time.monotonic,
                 remove_dir: Path | None = None) -> None:
        self._clock = clock
        self._remove_dir = remove_dir  # a private folder of the link, removed by stop()
        self.firmware = Firmware(plant or KinematicPlant(), config, now_s=clock())
        self.link_path = Path(link_path) if link_path is not None else None
        self.step_s = step_s
        self._io_lock = threading.Lock()  # guards the fds against vanish() mid-select
        self._master: int | None = None
        self._slave: int | None = None
        self._pty_name = ""
        self._inject = bytearray()
        #: vanish() requests for the board's own thread to act on (see vanish)
        self._vanish_requests: queue.SimpleQueue[threading.Event] = queue.SimpleQueue()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.bytes_dropped = 0

    # --- lifecycle ------------------------------------------------------------------------

    @property
    def path(self) -> str:
        """What a backend opens: the stable link if there is one, else the pty itself."""
        return str(self.link_path) if self.link_path is not None else self._pty_name

    @property
    def pty_name(self) -> str:
        """The current ``/dev/pts/N`` ("" while vanished)."""
        return self._pty_name

    def start(self) -> None:
        """Create the pty and run the firmware."""
        if self._thread is not None:
            return
        with self.firmware.lock:
            self.firmware.reboot(self._clock())  # power on now, not at construction
        self._open_pty()
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="sim-firmware", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the firmware, close the pty, remove the link.  Idempotent."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        self._close_pty()
        if self._remove_dir is not None:
            shutil.rmtree(self._remove_dir, ignore_errors=True)

    def __enter__(self) -> PtyBoard:
        self.start()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.stop()

    @property
    def lock(self) -> threading.Lock:
        """Held while the firmware steps its plant: take it to touch the plant from outside."""
        return self.firmware.lock

    # --- faults -----------------------------------------------------------------------------

    def vanish(self) -> None:
        """Close the pty and remove the link: the board is unplugged (it keeps running).

        The board's thread does it, between two of its steps: it holds the I/O lock over
        each select(), and a caller waiting for that lock could wait for a second under load
        (commands would still reach the "unplugged" board meanwhile).
        """
        thread = self._thread
        if thread is None or not thread.is_alive():
            self._close_pty()
            return
        done = threading.Event()
        self._vanish_requests.put(done)
        if not done.wait(2.0):
            self._close_pty()  # the thread is stuck: as before

    def come_back(self) -> None:
        """A new pty, the link re-pointed at it: the board is plugged in again."""
        if self._master is None:
            self._open_pty()

    def inject(self, data: bytes) -> None:
        """Send raw bytes to the host ahead of the next frames (line noise, garbage)."""
        with self._io_lock:
            self._inject += data

    @property
    def mute(self) -> bool:
        """Whether the board has hung (reads nothing, answers nothing)."""
        return self.firmware.mute

    @mute.setter
    def mute(self, value: bool) -> None:
        self.firmware.mute = value

    @property
    def corrupt_crc(self) -> bool:
        """Whether every frame the board sends fails its CRC."""
        return self.firmware.corrupt_crc

    @corrupt_crc.setter
    def corrupt_crc(self, value: bool) -> None:
        self.firmware.corrupt_crc = value

    # --- internals --------------------------------------------------------------------------

    def _open_pty(self) -> None:
        master, slave = os.openpty()
        # Raw mode before anyone opens the slave: no echo of what the board sends back to
        # the board, no CR/LF translation, no signal characters: a byte is a byte.
        tty.setraw(slave)
        os.set_blocking(master, False)
        name = os.ttyname(slave)
        if self.link_path is not None:
            temp = self.link_path.with_name(self.link_path.name + ".new")
            with contextlib.suppress(FileNotFoundError):
                temp.unlink()
            os.symlink(name, temp)
            os.replace(temp, self.link_path)
        with self._io_lock:
            # The board holds the slave open too, so the master never reads EIO while no
            # host is connected.
            self._master, self._slave, self._pty_name = master, slave, name

    def _close_pty(self) -> None:
        with self._io_lock:
            master, slave = self._master, self._slave
            self._master = self._slave = None
            self._pty_name = ""
            self._inject.clear()
        if self.link_path is not None:
            with contextlib.suppress(FileNotFoundError):
                self.link_path.unlink()
        for fd in (master, slave):
            if fd is not None:
                os.close(fd)

    def _run(self) -> None:
        firmware = self.firmware
        while not self._stop.is_set():
            while not self._vanish_requests.empty():
                self._close_pty()
                self._vanish_requests.get().set()
            with self._io_lock:
                master = self._master
                if master is None:
                    data = b""
                else:
                    ready, _, _ = select.select([master], [], [], self.step_s)
                    data = _read(master) if ready else b""
                now = self._clock()
                with firmware.lock:
                    out = firmware.receive(data, now) if data else b""
                    out += firmware.poll(now)
                if master is not None:
                    if self._inject:
                        out = bytes(self._inject) + out
                        self._inject.clear()
                    if out:
                        self._write(master, out)
            if master is None:
                self._stop.wait(self.step_s)

    def _write(self, master: int, data: bytes) -> None:
        try:
            written = os.write(master, data)
        except BlockingIOError:  # nobody reads the slave: the pty buffer is full
            written = 0
        except OSError:
            written = 0
        self.bytes_dropped += len(data) - written


def _read(fd: int) -> bytes:
    try:
        return os.read(fd, 4096)
    except (BlockingIOError, OSError):
        return b""


class _BoardPower(SerialPower):
    """The power device of a linked HAL also owns the emulator: opened first, closed last."""

    def __init__(self, board: PtyBoard, link: SerialLink, *, empty_v: float,
                 full_v: float) -> None:
        super().__init__(link, empty_v=empty_v, full_v=full_v)
        self.board = board

    def _open(self) -> None:
        self.board.start()
        try:
            super()._open()
        except BaseException:
            self.board.stop()
            raise

    def _close(self) -> None:
        try:
            super()._close()
        finally:
            self.board.stop()


def create_linked_robot(plant: Plant, camera: Camera, settings: HalSettings, *,
                        link_path: str | os.PathLike[str] | None = None,
                        url_text: str = "sim://?link=pty", arena: Arena | None = None,
                        timing: LinkTiming | None = None,
                        config: FirmwareConfig | None = None) -> tuple[Hal, PtyBoard]:
    """A HAL whose drive, head and power are the real serial backend on an emulator's pty.

    The emulator is started when the HAL opens and stopped when it closes.  Without
    ``link_path`` the backend opens the pty by its ``/dev/pts/N`` name, which is only known
    once the board runs, so a stable link is made in a private temporary folder instead.
    """
    private_dir = None
    if link_path is None:
        private_dir = Path(tempfile.mkdtemp(prefix="robotd-pty-"))
        link_path = private_dir / "ttyBOARD"
    board = PtyBoard(plant, link_path=link_path, config=config, remove_dir=private_dir)
    link = link_from_url(HalUrl.parse(f"serial://{link_path}"), settings, timing)
    hal = Hal(
        url=url_text,
        camera=camera,
        pantilt=SerialPanTilt(link, limits=settings.pantilt_limits),
        drive=SerialDrive(link, wheel_base_mm=settings.wheel_base_mm,
                          max_speed_mm_s=settings.max_speed_mm_s),
        power=_BoardPower(board, link, empty_v=settings.battery_empty_v,
                          full_v=settings.battery_full_v),
        arena=arena,
        link_stats=lambda: dataclasses.asdict(link.stats),
    )
    return hal, board


class WorldPlant:
    """Adapts :class:`sim_hal.world.World` to the firmware's :class:`~sim_hal.firmware.Plant`.

    The emulator's thread steps the world in real time, as a real board's motors move the
    real robot; anything else that touches the world (the camera renderer, episode resets)
    must hold :attr:`PtyBoard.lock`.  The world's encoders restart at each episode reset; a
    board's do not, so the adapter carries the distance over.
    """

    def __init__(self, world: World) -> None:
        self.world = world
        self._episode = world.episode
        self._offset_mm = (0.0, 0.0)
        self._last_mm = world.encoders_mm()

    def set_wheel_speeds(self, left_mm_s: float, right_mm_s: float) -> None:
        """Motor set-points."""
        self.world.set_wheel_speeds(left_mm_s, right_mm_s)

    def set_pan_tilt(self, pan_deg: float, tilt_deg: float) -> None:
        """Servo set-points."""
        self.world.set_head_target(pan_deg, tilt_deg)

    def step(self, dt_s: float) -> None:
        """Advance the world."""
        self.world.step(dt_s)

    def wheel_distances_mm(self) -> tuple[float, float]:
        """Encoder distances, continuous across episode resets."""
        world = self.world
        if world.episode != self._episode:
            self._episode = world.episode
            self._offset_mm = (self._offset_mm[0] + self._last_mm[0],
                               self._offset_mm[1] + self._last_mm[1])
        left, right = world.encoders_mm()
        self._last_mm = (left, right)
        return self._offset_mm[0] + left, self._offset_mm[1] + right

    def pan_tilt_deg(self) -> tuple[float, float]:
        """Measured head angles."""
        return self.world.head_angles_deg()

    def battery_v(self) -> float:
        """Battery voltage."""
        return self.world.battery_voltage_v

    def charging(self) -> bool:
        """On the dock."""
        return self.world.charging

    def bumpers(self) -> tuple[bool, bool]:
        """The world has one bumper; the board has two contacts wired together."""
        return self.world.bumper, self.world.bumper


def main(argv: list[str] | None = None) -> int:
    """``python -m sim_hal.pty_link``: serve the emulated board on a pty until interrupted."""
    parser = argparse.ArgumentParser(prog="python -m sim_hal.pty_link",
                                     description="The motor board emulator on a pty.")
    parser.add_argument("--link", metavar="PATH",
                        help="a stable symlink to the pty (as the udev rule gives the board)")
    args = parser.parse_args(argv)
    board = PtyBoard(KinematicPlant(), link_path=args.link)
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    board.start()
    try:
        print(board.path, flush=True)
        stop.wait()
    finally:
        board.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
