"""CPU and memory of a real ``robotd run`` in real time, against a bare-imports process.

``run(quick)`` starts, side by side:

* the daemon, as a user starts it: ``robotd run --hal sim://pbig`` (the built-in defaults
  via an empty ``--config``: 10 Hz ticks, the camera at 15 fps, learning online, autosave,
  telemetry and control on loopback ephemeral ports), on the real clock;
* the *bare-imports* process: ``python -c "import numpy, cv2, zmq, msgpack, serial"``, then it
  waits.

Once the daemon is up (its ``endpoints.json``) and has settled for 2 s, its CPU time
(``/proc/PID/stat`` utime + stime) is read over 60 s (10 s with ``quick``) as a share of one
core, with its tick count and overruns from the control socket's ``status`` before and after.
Then both processes' peak resident sets (``/proc/PID/status`` VmHWM) are read, and the daemon
is stopped with SIGTERM (it must exit 0, tables saved).

The daemon's process holds the simulated world.  Its share, measured apart
(:mod:`robotd.bench.simshare`), is subtracted to give the robot's own figures: CPU minus the
simulator's per-tick CPU (a HAL loop in this process paced 0.1 s apart like the daemon, so
its caches are as cold) at the measured tick rate; resident set minus the simulator's steady
share.  The peak (VmHWM) of a simulated daemon is set by the renderer's noise bank, redrawn
each episode; the robot's own peak is estimated as its steady resident set.
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from robotd.bench.procfs import (
    BenchError,
    clean_env,
    cpu_seconds,
    daemon_argv,
    memory,
    require_linux,
    spawn_bare_holder,
    stop_bare_holder,
    warm_bytecode,
)

TARGET_CPU_PCT = 3.0
TARGET_RSS_RATIO = 1.3
SETTLE_S = 2.0
START_TIMEOUT_S = 60.0
STOP_TIMEOUT_S = 10.0

Progress = Callable[[float], None]


class DaemonProcess:
    """A ``robotd run`` subprocess on the simulator, its endpoints, its log; always stopped."""

    def __init__(self, folder: Path, *extra: str) -> None:
        self.folder = folder
        self.state_dir = folder / "state"
        config = folder / "bench.toml"
        config.write_text("# robotd bench: the built-in defaults\n")
        self.argv = daemon_argv(self.state_dir, "--config", str(config), *extra)
        self.log_path = folder / "daemon.log"
        self.process: subprocess.Popen[bytes] | None = None
        self.endpoints: dict[str, Any] = {}

    def start(self, env: dict[str, str] | None = None) -> None:
        """Spawn the daemon (does not wait for it)."""
        with open(self.log_path, "ab") as log:
            self.process = subprocess.Popen(self.argv, stdin=subprocess.DEVNULL,
                                            stdout=log, stderr=log,
                                            env=env if env is not None else clean_env())

    @property
    def pid(self) -> int:
        """The daemon's process id."""
        assert self.process is not None
        return self.process.pid

    def log_tail(self) -> str:
        """The last lines the daemon logged (for error messages)."""
        try:
            return self.log_path.read_text(errors="replace").strip()[-400:] or "no output"
        except OSError:
            return "no log"

    def wait_up(self, timeout_s: float = START_TIMEOUT_S) -> dict[str, Any]:
        """Wait for the daemon's ``endpoints.json`` (written once it is set up)."""
        assert self.process is not None
        path = self.state_dir / "endpoints.json"
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                raise BenchError(f"robotd run exited {self.process.returncode} while starting: "
                                 f"{self.log_tail()}")
            try:
                info: dict[str, Any] = json.loads(path.read_text())
            except (OSError, ValueError):
                info = {}
            if isinstance(info, dict) and info.get("pid") == self.process.pid:
                self.endpoints = info
                return info
            time.sleep(0.02)
        raise BenchError(f"robotd run did not come up within {timeout_s:.0f} s: "
                         f"{self.log_tail()}")

    def status(self) -> dict[str, Any]:
        """The control socket's ``status`` reply."""
        from robotd.control_client import ControlError, request

        try:
            reply = request(self.endpoints["control"], {"cmd": "status"}, timeout_s=5.0)
        except ControlError as exc:
            raise BenchError(f"the daemon's control socket did not answer: {exc}") from None
        if not reply.get("ok"):
            raise BenchError(f"the daemon refused status: {reply.get('error')}")
        return reply

    def stop(self) -> tuple[int, float]:
        """SIGTERM and wait; (exit code, seconds to exit).  Kills it if it does not exit."""
        assert self.process is not None
        started = time.monotonic()
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
        try:
            code = self.process.wait(timeout=STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
            raise BenchError(f"robotd run did not exit within {STOP_TIMEOUT_S:.0f} s of SIGTERM"
                             ) from None
        return code, time.monotonic() - started

    def kill(self) -> None:
        """Make sure the process is gone (after an error)."""
        if self.process is not None and self.process.poll() is None:
            self.process.kill()
            self.process.wait()


def measure(duration_s: float, *, settle_s: float = SETTLE_S, sim_ticks: int = 60,
            progress: Progress | None = None) -> dict[str, Any]:
    """The daemon's CPU share and memory in real time; see the module docstring."""
    from robotd.bench import simshare

    warm_bytecode()  # no measured start compiles robotd from source
    require_linux()
    with tempfile.TemporaryDirectory(prefix="robotd-bench-realtime-") as folder:
        daemon = DaemonProcess(Path(folder))
        bare = spawn_bare_holder()
        try:
            daemon.start()
            daemon.wait_up()
            time.sleep(settle_s)  # past the first frames, the first episode's noise bank
            before = daemon.status()
            cpu0, wall0 = cpu_seconds(daemon.pid), time.monotonic()
            end = wall0 + duration_s
            while (left := end - time.monotonic()) > 0:
                time.sleep(min(left, 1.0))
                if progress is not None:
                    progress(min(1.0, 1.0 - left / duration_s))
            cpu1, wall1 = cpu_seconds(daemon.pid), time.monotonic()
            after = daemon.status()
            daemon_mem, bare_mem = memory(daemon.pid), memory(bare.pid)
            code, stop_s = daemon.stop()
        finally:
            daemon.kill()
            stop_bare_holder(bare)
        tables_saved = (daemon.state_dir / "tables.rbt").exists()
    # Paced as the daemon was (0.1 s apart): the simulator's share with the caches as cold.
    sim_cpu_ms = simshare.cpu_ms_per_tick(sim_ticks, pace_s=0.1)
    sim_mem = simshare.memory_kb()
    elapsed_s = wall1 - wall0
    ticks = int(after["tick"]) - int(before["tick"])
    rate_hz = ticks / elapsed_s
    cpu_pct = 100.0 * (cpu1 - cpu0) / elapsed_s
    sim_pct = sim_cpu_ms * rate_hz / 10.0  # ms per tick x ticks per s / 1000 ms x 100 %
    robot_rss_kb = daemon_mem.rss_kb - sim_mem["steady_kb"]
    result: dict[str, Any] = {
        "duration_s": elapsed_s,
        "ticks": ticks,
        "rate_hz": rate_hz,
        "overruns": int(after["overruns"]) - int(before["overruns"]),
        "cpu_pct": cpu_pct,
        "daemon_reported_cpu_pct": after.get("cpu_pct"),
        "simulator_cpu_ms_per_tick": sim_cpu_ms,
        "simulator_cpu_pct": sim_pct,
        "robot_cpu_pct": cpu_pct - sim_pct,
        "daemon": {"hwm_kb": daemon_mem.hwm_kb, "rss_kb": daemon_mem.rss_kb,
                   "anon_kb": daemon_mem.anon_kb, "threads": daemon_mem.threads},
        "bare_imports": {"hwm_kb": bare_mem.hwm_kb, "rss_kb": bare_mem.rss_kb,
                         "anon_kb": bare_mem.anon_kb, "threads": bare_mem.threads},
        "simulator_memory": sim_mem,
        "ratio_hwm": daemon_mem.hwm_kb / bare_mem.hwm_kb,
        "ratio_rss": daemon_mem.rss_kb / bare_mem.hwm_kb,
        "robot_rss_kb": robot_rss_kb,
        "ratio_robot_rss": robot_rss_kb / bare_mem.hwm_kb,
        # Apart, because file-backed pages (code) are counted in the page cache's folios: a
        # library just written by pip maps in large folios, ~3x the RSS of one read back
        # from disk (docs/performance.md, "Peak RSS"); the anonymous part is not.
        "ratio_anon": daemon_mem.anon_kb / max(bare_mem.anon_kb, 1),
        "exit_code": code,
        "stop_s": stop_s,
        "tables_saved": tables_saved,
    }
    result["targets"] = [
        _target("CPU at 10 Hz / 15 fps (with simulator)", cpu_pct, TARGET_CPU_PCT, "%"),
        _target("CPU at 10 Hz / 15 fps (robot's share)", result["robot_cpu_pct"],
                TARGET_CPU_PCT, "%"),
        _target("peak RSS / bare imports (with simulator)", result["ratio_hwm"],
                TARGET_RSS_RATIO, "x"),
        _target("RSS / bare imports (robot's share)", result["ratio_robot_rss"],
                TARGET_RSS_RATIO, "x"),
    ]
    return result


def _target(name: str, value: float, limit: float, unit: str) -> dict[str, Any]:
    return {"name": name, "value": value, "limit": limit, "unit": unit,
            "ok": bool(math.isfinite(value) and value <= limit)}


def run(quick: bool = False, progress: Progress | None = None) -> dict[str, Any]:
    """The real-time section: 60 s of the daemon (10 s with ``quick``)."""
    return measure(10.0 if quick else 60.0, sim_ticks=40 if quick else 110, progress=progress)


def format_table(result: dict[str, Any]) -> str:
    """The result for a terminal."""
    d, b, s = result["daemon"], result["bare_imports"], result["simulator_memory"]

    def mb(kb: float) -> str:
        return f"{kb / 1024:.1f} MB"

    lines = [
        f"real time: robotd run --hal sim://pbig for {result['duration_s']:.0f} s: "
        f"{result['ticks']} ticks ({result['rate_hz']:.2f} Hz, {result['overruns']} overruns)",
        f"  CPU: {result['cpu_pct']:.2f} % of one core (the daemon itself reports "
        f"{result['daemon_reported_cpu_pct']} %); the simulator in it "
        f"{result['simulator_cpu_ms_per_tick']:.2f} ms per tick = "
        f"{result['simulator_cpu_pct']:.2f} % -> the robot's share "
        f"{result['robot_cpu_pct']:.2f} %",
        f"  memory: daemon peak {mb(d['hwm_kb'])}, now {mb(d['rss_kb'])} ({d['threads']} "
        f"threads); bare imports peak {mb(b['hwm_kb'])} ({b['threads']} threads)",
        f"    peak / bare {result['ratio_hwm']:.2f}x, now / bare {result['ratio_rss']:.2f}x; "
        f"the simulator in it: {mb(s['steady_kb'])} steady, {mb(s['peak_kb'])} at its peak "
        f"(noise bank) -> the robot's share {mb(result['robot_rss_kb'])} = "
        f"{result['ratio_robot_rss']:.2f}x bare",
        f"    of which anonymous (heap, buffers; not code): daemon {mb(d['anon_kb'])}, bare "
        f"{mb(b['anon_kb'])} = {result.get('ratio_anon', float('nan')):.2f}x; file-backed "
        f"(code, shared): {mb(d['rss_kb'] - d['anon_kb'])} vs {mb(b['rss_kb'] - b['anon_kb'])}",
        f"  SIGTERM: exit {result['exit_code']} in {result['stop_s']:.2f} s, tables saved: "
        f"{'yes' if result['tables_saved'] else 'NO'}",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    print(format_table(run(quick=True)))
