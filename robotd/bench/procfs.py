"""What the bench reads about processes and the machine, from Linux's ``/proc``.

The daemon's CPU share and memory are measured from outside, the way ``top`` or systemd see
them: ``/proc/PID/stat`` (utime + stime, in clock ticks) and ``/proc/PID/status`` (VmHWM, the
peak resident set; VmRSS, the current one).  The same helpers start the processes compared
side by side: a real ``robotd run`` on the simulator, and the *bare-imports* process that only
imports the robot's libraries (numpy, cv2, zmq, msgpack, serial) and then waits.

Only the standard library is imported here.
"""

from __future__ import annotations

import atexit
import os
import platform
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from robotd.errors import RobotdError
from robotd.records import record

#: the robot's libraries; a process importing only these is the reference for memory and start
BARE_IMPORTS = ("numpy", "cv2", "zmq", "msgpack", "serial")
#: the simulated robot every daemon measurement runs on
SIM_URL = "sim://pbig?seed=1"
#: variables systemd or a developer may have set that would change what a child does
_SCRUBBED = ("NOTIFY_SOCKET", "WATCHDOG_USEC", "WATCHDOG_PID", "ROBOTD_DEBUG", "INVOCATION_ID",
             "JOURNAL_STREAM", "PYTHONPROFILEIMPORTTIME", "PYTHONTRACEMALLOC", "PYTHONDEVMODE")


class BenchError(RobotdError):
    """The bench cannot run here, or was asked for something it cannot do."""


@record(frozen=True, slots=True)
class ProcMemory:
    """A process's memory as ``/proc/PID/status`` reports it (KiB), and its thread count."""

    hwm_kb: int  # VmHWM: the peak resident set since the process started
    rss_kb: int  # VmRSS: the resident set now
    anon_kb: int  # RssAnon: heap, stacks, anonymous maps (the rest is file-backed code)
    threads: int


def _proc(pid: int, name: str) -> str:
    try:
        return Path(f"/proc/{pid}/{name}").read_text()
    except FileNotFoundError:
        raise BenchError(f"process {pid} is gone (no /proc/{pid}/{name})") from None
    except OSError as exc:
        raise BenchError(f"cannot read /proc/{pid}/{name}: {exc}") from None


def cpu_seconds(pid: int) -> float:
    """User plus system CPU time the process has used, in seconds (its threads included)."""
    # The command name (field 2) may hold spaces and parentheses: split after the last ')'.
    fields = _proc(pid, "stat").rpartition(")")[2].split()
    utime, stime = int(fields[11]), int(fields[12])
    return (utime + stime) / os.sysconf("SC_CLK_TCK")


def parse_status(text: str) -> ProcMemory:
    """The memory fields of a ``/proc/PID/status`` text (missing fields read as 0)."""
    values: dict[str, int] = {}
    for line in text.splitlines():
        key, _, rest = line.partition(":")
        if key in ("VmHWM", "VmRSS", "RssAnon", "Threads"):
            try:
                values[key] = int(rest.split()[0])
            except (IndexError, ValueError):
                continue
    return ProcMemory(values.get("VmHWM", 0), values.get("VmRSS", 0), values.get("RssAnon", 0),
                      values.get("Threads", 0))


def memory(pid: int) -> ProcMemory:
    """The process's peak and current resident set."""
    return parse_status(_proc(pid, "status"))


def require_linux() -> None:
    """The bench measures processes through ``/proc``: refuse clearly where there is none."""
    if not Path("/proc/self/stat").exists():
        raise BenchError("robotd bench needs Linux's /proc (to read CPU time and peak RSS)")


#: the modules a daemon on the simulator imports (for compiling them ahead of measuring)
DAEMON_MODULES = ("robotd.cli", "robotd.daemon", "robotd.logs", "robotd.asm.brain",
                  "robotd.control", "robotd.persist", "robotd.pipeline", "robotd.telemetry",
                  "robotd.vision.extract", "robotd.vision.sensors", "sim_hal.backend",
                  "sim_hal.render", "robotd.bench.growth")
_pycache: list[str] = []  # the bench's own bytecode folder, once made
_warmed: list[bool] = []


def _pycache_prefix() -> str:
    if not _pycache:
        folder = tempfile.mkdtemp(prefix="robotd-bench-pyc-")
        atexit.register(shutil.rmtree, folder, True)
        _pycache.append(folder)
    return _pycache[0]


def clean_env() -> dict[str, str]:
    """This environment without what systemd or profiling would set for a child.

    An installed robot has its bytecode compiled (Debian and pip compile it at install).
    Where ``PYTHONDONTWRITEBYTECODE`` is set, as in some development set-ups, every child would
    compile robotd from source at each start instead; so the children write and read their
    bytecode in a temporary folder of the bench's (``PYTHONPYCACHEPREFIX``), warmed once by
    :func:`warm_bytecode`, and the source tree stays untouched.
    """
    env = {key: value for key, value in os.environ.items() if key not in _SCRUBBED}
    if env.pop("PYTHONDONTWRITEBYTECODE", None) and "PYTHONPYCACHEPREFIX" not in env:
        env["PYTHONPYCACHEPREFIX"] = _pycache_prefix()
    env["PYTHONUNBUFFERED"] = "1"
    return env


def bytecode_note() -> str:
    """How the children get their bytecode (for the report)."""
    if _pycache:
        return (f"compiled once into {_pycache[0]} (PYTHONDONTWRITEBYTECODE is set here; an "
                "installed robot has its bytecode)")
    return "as this environment has it (__pycache__ folders)"


def warm_bytecode() -> None:
    """Import what a daemon imports once in a child, so no measured start compiles anything."""
    if _warmed:
        return
    code = bare_imports_code("import systemd.daemon\n" if _has_systemd() else "")
    code += "".join(f"import {name}\n" for name in DAEMON_MODULES)
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            env=clean_env(), timeout=300, check=False)
    if result.returncode != 0:
        raise BenchError(f"importing the daemon's modules failed: {result.stderr[-300:]}")
    _warmed.append(True)


def _has_systemd() -> bool:
    import importlib.util

    return importlib.util.find_spec("systemd") is not None


def robotd_argv() -> list[str]:
    """How a user starts robotd from this interpreter: its console script, else ``-m``."""
    script = Path(sys.executable).with_name("robotd")
    if script.exists():
        return [str(script)]
    return [sys.executable, "-m", "robotd"]


def daemon_argv(state_dir: Path, *extra: str) -> list[str]:
    """``robotd run`` on the simulator with loopback ephemeral ports and its own state."""
    return [*robotd_argv(), "run", "--hal", SIM_URL, "--state-dir", str(state_dir),
            "--telemetry", "tcp://127.0.0.1:*", "--control", "tcp://127.0.0.1:*",
            "--log-level", "warning", *extra]


def bare_imports_code(then: str = "") -> str:
    """Python source that imports the robot's libraries, then runs ``then``."""
    return f"import {', '.join(BARE_IMPORTS)}\n{then}"


def spawn_bare_holder() -> subprocess.Popen[str]:
    """A bare-imports process that says ``ready`` on stdout and waits for its stdin to close."""
    code = bare_imports_code("import sys\nprint('ready', flush=True)\nsys.stdin.read()")
    process = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               env=clean_env())
    assert process.stdout is not None
    if process.stdout.readline().strip() != "ready":
        _, err = process.communicate(timeout=30)
        raise BenchError(f"the bare-imports process failed: {err.strip()[-300:]}")
    return process


def stop_bare_holder(process: subprocess.Popen[str]) -> None:
    """End a process of :func:`spawn_bare_holder` (closing its stdin ends it)."""
    if process.poll() is None:
        try:
            process.communicate(input="", timeout=10)
        except subprocess.TimeoutExpired:
            process.kill()
            process.communicate()


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.partition(":")[2].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _mem_total_mb() -> float:
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                return int(line.split()[1]) / 1024
    except (OSError, ValueError, IndexError):
        pass
    return 0.0


def load_average() -> list[float]:
    """The 1, 5 and 15 minute load averages (empty where unknown)."""
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return []


def machine() -> dict[str, object]:
    """The machine and software stack the figures were measured on."""
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
    return {
        "cpu": _cpu_model(),
        "cores": os.cpu_count(),
        "usable_cores": usable,
        "memory_mb": round(_mem_total_mb()),
        "kernel": platform.release(),
        "arch": platform.machine(),
        "python": platform.python_version(),
        "load_average": load_average(),
    }


def library_versions() -> dict[str, str]:
    """Versions of the robot's libraries in this interpreter (imports them: call it late)."""
    import cv2
    import msgpack
    import numpy
    import serial
    import zmq

    fallback = msgpack.Packer.__module__.endswith("fallback")
    return {"numpy": numpy.__version__, "opencv": cv2.__version__, "pyzmq": zmq.__version__,
            "libzmq": zmq.zmq_version(), "msgpack": ".".join(map(str, msgpack.version))
            + (" (pure Python)" if fallback else " (C)"),
            "pyserial": getattr(serial, "__version__", "?")}
