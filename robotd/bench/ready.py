"""Start to READY=1: ``robotd run`` against a process that only imports the robot's libraries.

The bench plays systemd: it binds a ``NOTIFY_SOCKET`` datagram socket and times, from the
spawn, the arrival of ``READY=1`` from

* the daemon: ``robotd run --hal sim://pbig`` (the console script, built-in defaults, its
  tables in a state folder kept across repeats, as a robot restarting), which says READY=1
  once its tables, sockets and devices are up; it is then stopped with SIGTERM;
* the bare-imports process: ``python -c "import numpy, cv2, zmq, msgpack, serial"`` that then
  sends ``READY=1`` to the same socket itself.

* the robot's daemon: ``robotd run --hal serial://PTY --camera file://CLIP``, the serial
  backend talking to the emulated motor board in a process of its own (``python -m
  sim_hal.pty_link``, started once for the section, as a real board is always there) and a
  short recorded clip as its camera: the robot's own start, with no simulator in the process.

They take turns (the order rotates), after one discarded warm-up each (cold page cache); the
figures are medians over the repeats, and the ratio is both the ratio of the medians and the
median of the per-repeat ratios.  The simulator's part of the simulated daemon's start
(importing ``sim_hal``, opening the simulated HAL: :func:`robotd.bench.simshare.start_ms`) is
none of the robot's, so that daemon's share without it is given too (an estimate; the robot's
daemon is the measurement).  Needs systemd-python (the ``systemd`` extra) in the daemon's
interpreter: without it the daemon never says READY=1.
"""

from __future__ import annotations

import contextlib
import importlib.util
import math
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from robotd.bench.procfs import (
    BenchError,
    bare_imports_code,
    clean_env,
    require_linux,
    warm_bytecode,
)
from robotd.bench.realtime import DaemonProcess

TARGET_RATIO = 1.5
READY_TIMEOUT_S = 60.0
_BARE_READY = bare_imports_code(
    "import os, socket\n"
    "s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)\n"
    "s.sendto(b'READY=1', os.environ['NOTIFY_SOCKET'])\n")

Progress = Callable[[float], None]


def _wait_ready(sock: socket.socket, started: float, process: subprocess.Popen[Any],
                what: str, log: Callable[[], str]) -> float:
    deadline = started + READY_TIMEOUT_S
    while (left := deadline - time.perf_counter()) > 0:
        sock.settimeout(min(left, 0.5))
        try:
            message = sock.recv(4096)
        except TimeoutError:
            if process.poll() is not None and process.returncode != 0:
                raise BenchError(f"{what} exited {process.returncode} before READY=1: "
                                 f"{log()}") from None
            continue
        if message.startswith(b"READY=1"):
            return time.perf_counter() - started
    raise BenchError(f"{what} sent no READY=1 within {READY_TIMEOUT_S:.0f} s: {log()}")


class _EmulatedBoard:
    """``python -m sim_hal.pty_link`` for the section; the context value is its pty path."""

    def __init__(self) -> None:
        self.process: subprocess.Popen[str] | None = None
        # A file, not a pipe (a full pipe would stall the board); closed by __exit__.
        self._log = tempfile.TemporaryFile("w+")  # noqa: SIM115

    def __enter__(self) -> str:
        self.process = subprocess.Popen([sys.executable, "-m", "sim_hal.pty_link"],
                                        stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                        stderr=self._log, text=True, env=clean_env())
        assert self.process.stdout is not None
        pty = self.process.stdout.readline().strip()
        if not pty:  # it exited (or closed its output): what did it say?
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.process.wait(timeout=10)
            self._log.seek(0)
            said = self._log.read().strip()[-300:] or "no output"
            self.__exit__()
            raise BenchError("the emulated motor board (python -m sim_hal.pty_link) did not "
                             f"start: {said}")
        return pty

    def __exit__(self, *exc: object) -> None:
        if self.process is not None and self.process.poll() is None:
            self.process.terminate()  # it stops on SIGTERM
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        if self.process is not None and self.process.stdout is not None:
            self.process.stdout.close()
        self._log.close()


def _write_clip(path: Path, frames: int = 15) -> Path:
    """A one-second 320x240 MJPG clip for the robot's daemon's ``file://`` camera."""
    import cv2
    import numpy as np

    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"MJPG"), 15.0, (320, 240))
    try:
        if not writer.isOpened():
            raise BenchError(f"OpenCV cannot write an MJPG clip to {path}")
        frame = np.full((240, 320, 3), 80, np.uint8)
        for i in range(frames):
            frame[100:140, 10 * i:10 * i + 40] = (0, 0, 200)  # a moving red patch
            writer.write(frame)
    finally:
        writer.release()
    return path


def _drain(sock: socket.socket) -> None:
    """Drop what a stopped daemon said after READY (STATUS=, STOPPING=1)."""
    sock.settimeout(0.0)
    try:
        while True:
            sock.recv(4096)
    except (BlockingIOError, TimeoutError):
        pass


def measure(repeats: int, *, progress: Progress | None = None) -> dict[str, Any]:
    """READY=1 times of the daemon and of the bare-imports process; see the module doc."""
    require_linux()
    if repeats < 1:
        raise ValueError(f"repeats must be at least 1, got {repeats}")
    if importlib.util.find_spec("systemd") is None:
        raise BenchError("start to READY=1 needs systemd-python in this interpreter "
                         "(pip install 'robotd[systemd]', or Debian's python3-systemd)")
    warm_bytecode()  # no measured start compiles robotd from source
    kinds = ("daemon", "robot", "bare")
    times: dict[str, list[float]] = {kind: [] for kind in kinds}
    stops: list[float] = []
    with tempfile.TemporaryDirectory(prefix="robotd-bench-ready-") as folder, \
            _EmulatedBoard() as pty:
        root = Path(folder)
        clip = _write_clip(root / "clip.avi")
        path = str(root / "notify.sock")
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        try:
            sock.bind(path)
            env = {**clean_env(), "NOTIFY_SOCKET": path}
            (root / "sim").mkdir()
            (root / "robot").mkdir()
            daemons = {"daemon": DaemonProcess(root / "sim"),
                       "robot": DaemonProcess(root / "robot", "--hal", f"serial://{pty}",
                                              "--camera", f"file://{clip}")}
            total = len(kinds) * (repeats + 1)
            done = 0
            for r in range(repeats + 1):  # repeat 0 warms the page cache and is dropped
                order = kinds[r % len(kinds):] + kinds[:r % len(kinds)]
                for kind in order:
                    if kind in daemons:
                        daemon = daemons[kind]
                        started = time.perf_counter()
                        daemon.start(env)
                        assert daemon.process is not None
                        try:
                            took = _wait_ready(sock, started, daemon.process,
                                               " ".join(daemon.argv[1:4]), daemon.log_tail)
                            code, stop_s = daemon.stop()
                        finally:
                            daemon.kill()
                        if code != 0:
                            raise BenchError(f"robotd run exited {code} on SIGTERM: "
                                             f"{daemon.log_tail()}")
                        if kind == "daemon":
                            stops.append(stop_s)
                    else:
                        started = time.perf_counter()
                        bare = subprocess.Popen([sys.executable, "-c", _BARE_READY], env=env,
                                                stdin=subprocess.DEVNULL,
                                                stdout=subprocess.DEVNULL,
                                                stderr=subprocess.PIPE)
                        try:
                            took = _wait_ready(sock, started, bare, "the bare-imports process",
                                               lambda: "")
                        finally:
                            bare.communicate(timeout=30)
                    _drain(sock)
                    if r > 0:
                        times[kind].append(took)
                    done += 1
                    if progress is not None:
                        progress(done / total)
        finally:
            sock.close()
            if os.path.exists(path):
                os.unlink(path)
    from robotd.bench.simshare import start_ms

    return _result(times, stops, start_ms() / 1e3)


def _target(name: str, value: float) -> dict[str, Any]:
    return {"name": name, "value": value, "limit": TARGET_RATIO, "unit": "x",
            "ok": bool(math.isfinite(value) and value <= TARGET_RATIO)}


def _result(times: dict[str, list[float]], stops: list[float], sim_s: float) -> dict[str, Any]:
    daemon_s, bare_s = statistics.median(times["daemon"]), statistics.median(times["bare"])
    robot_s = statistics.median(times["robot"])
    per_repeat = [d / b for d, b in zip(times["daemon"], times["bare"], strict=True)]
    robot_per_repeat = [d / b for d, b in zip(times["robot"], times["bare"], strict=True)]
    ratio = daemon_s / bare_s
    robot_ratio = (daemon_s - sim_s) / bare_s
    robot_daemon_ratio = robot_s / bare_s
    return {
        "repeats": len(times["daemon"]),
        "daemon_ms": daemon_s * 1e3,
        "robot_daemon_ms": robot_s * 1e3,
        "bare_ms": bare_s * 1e3,
        "daemon_runs_ms": [t * 1e3 for t in times["daemon"]],
        "robot_daemon_runs_ms": [t * 1e3 for t in times["robot"]],
        "bare_runs_ms": [t * 1e3 for t in times["bare"]],
        "ratio": ratio,
        "ratio_per_repeat_median": statistics.median(per_repeat),
        "simulator_ms": sim_s * 1e3,
        "robot_ratio": robot_ratio,
        "robot_daemon_ratio": robot_daemon_ratio,
        "robot_daemon_ratio_per_repeat_median": statistics.median(robot_per_repeat),
        "sigterm_exit_ms": statistics.median(stops) * 1e3 if stops else math.nan,
        "targets": [_target("start to READY=1 / bare imports (with simulator)", ratio),
                    _target("start to READY=1 / bare imports (simulated, less the simulator)",
                            robot_ratio),
                    _target("start to READY=1 / bare imports (robot: serial board, camera)",
                            robot_daemon_ratio)],
    }


def run(quick: bool = False, progress: Progress | None = None) -> dict[str, Any]:
    """The READY=1 section: 3 repeats with ``quick``, else 15.

    (15, not 9: on a shared machine the median of 9 moved by ±10 % between runs of one
    commit, the width of the target's margin.)
    """
    return measure(3 if quick else 15, progress=progress)


def format_table(result: dict[str, Any]) -> str:
    """The result for a terminal."""
    return "\n".join([
        f"start to READY=1: medians of {result['repeats']} runs, interleaved, after a warm-up",
        f"  robotd run --hal sim://pbig   {result['daemon_ms']:8.1f} ms   (SIGTERM to exit "
        f"{result['sigterm_exit_ms']:.0f} ms)",
        f"  robotd run --hal serial://PTY --camera file://CLIP (emulated board apart) "
        f"{result['robot_daemon_ms']:8.1f} ms",
        f"  bare imports, then READY=1    {result['bare_ms']:8.1f} ms",
        f"  simulated daemon: ratio {result['ratio']:.2f}x (per-repeat median "
        f"{result['ratio_per_repeat_median']:.2f}x); the simulator's imports and open take "
        f"{result['simulator_ms']:.1f} ms of it (measured apart) -> without it "
        f"{result['robot_ratio']:.2f}x",
        f"  robot's daemon: ratio {result['robot_daemon_ratio']:.2f}x (per-repeat median "
        f"{result['robot_daemon_ratio_per_repeat_median']:.2f}x)",
    ])


if __name__ == "__main__":
    print(format_table(run(quick=True)))
