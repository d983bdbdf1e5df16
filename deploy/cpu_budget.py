"""The VIA C3's CPU budget: the daemon in real time, confined to a CPU cgroup, watched.

``budget_run`` runs ``robotd run --hal sim://pbig --ticks N`` (no ``--fast``) inside a cgroup
that ``deploy/check-i386.sh`` limited (v1 ``cpu.cfs_quota_us`` or v2 ``cpu.max``), records
its ``health`` telemetry with ``robotd watch`` from outside, and reports the tick rate,
overruns, tick times and the cgroup's throttling.  ``baseline_run`` runs, in the same cgroup,
a loop that burns a fixed CPU time per 10 Hz tick and counts overruns the daemon's way: what
this host's scheduling noise alone costs at that load (a VM's stolen time is charged to the
cgroup as if the task had run).
"""

from __future__ import annotations

import contextlib
import json
import statistics
import subprocess
from pathlib import Path
from typing import Any

from measure import run_measured


def cgroup_cpu_stat(cgroup: Path) -> dict[str, int]:
    """The cgroup's ``cpu.stat`` counters (throttling), or nothing if it cannot be read."""
    try:
        text = (cgroup / "cpu.stat").read_text()
    except OSError:
        return {}
    return {key: int(value) for key, value in (line.split() for line in text.splitlines())}


def budget_run(robotd: Path, python: Path, cgroup: Path, *, ticks: int, work: Path,
               env: dict[str, str]) -> dict[str, Any]:
    """A real-time run (no ``--fast``) whose process lives in ``cgroup``, watched from outside.

    The daemon joins the cgroup before it execs (the shell writes its own pid, then becomes
    robotd), so its start-up counts against the budget too; this script and the control
    ``robotd watch`` that records its ``health`` telemetry stay outside.
    """
    state = work / "budget-state"
    daemon = [str(robotd), "run", "--hal", "sim://pbig", "--ticks", str(ticks),
              "--state-dir", str(state), "--telemetry", "tcp://127.0.0.1:*",
              "--control", "tcp://127.0.0.1:*"]
    shell = f'echo $$ > "{cgroup}/cgroup.procs" && exec "$@"'
    before = cgroup_cpu_stat(cgroup)
    polled = work / "budget-status.jsonl"
    with polled.open("wb") as poll_out:
        poller = subprocess.Popen([str(python), "-c", POLL_SCRIPT, str(state / "endpoints.json"),
                                   str(robotd)],
                                  stdin=subprocess.DEVNULL, stdout=poll_out,
                                  stderr=subprocess.DEVNULL, env=env)
    try:
        wall_s, usage, exit_code, stderr = run_measured(
            ["/bin/sh", "-c", shell, "sh", *daemon], env, log=work / "budget.log")
    finally:
        poller.terminate()
        poller.wait(timeout=30)
    after = cgroup_cpu_stat(cgroup)
    samples = []
    for line in polled.read_text().splitlines():
        with contextlib.suppress(ValueError, KeyError):  # a line cut short by terminate()
            samples.append(json.loads(line)["msg"])
    result: dict[str, Any] = {
        "command": " ".join(daemon[1:]), "exit_code": exit_code, "wall_s": round(wall_s, 1),
        "cpu_pct_of_wall": round(100 * (usage.ru_utime + usage.ru_stime) / wall_s, 2),
        "peak_rss_mb": round(usage.ru_maxrss / 1024, 1), "health_messages": len(samples),
        "cgroup_throttled": {key: after[key] - before.get(key, 0)
                             for key in ("nr_periods", "nr_throttled", "throttled_time",
                                         "throttled_usec") if key in after},
        "last_line": (stderr.strip().splitlines() or [""])[-1],
    }
    if not samples:
        result["error"] = "no health telemetry from the daemon"
        return result
    last = samples[-1]
    # Steady state: from the first poll after the first 10 ticks to the last one.
    steady = [s for s in samples if s["tick"] >= 10] or samples
    first = steady[0]
    span_s = last["mono"] - first["mono"]
    result.update({
        "ticks_seen": last["tick"], "overruns": last["overruns"],
        "overrun_fraction": round(last["overruns"] / max(last["tick"], 1), 4),
        "steady_rate_hz": round((last["tick"] - first["tick"]) / span_s, 3) if span_s else None,
        "steady_overruns": last["overruns"] - first["overruns"],
        "steady_ticks": last["tick"] - first["tick"],
        "rate_hz_min": min(s["rate_hz"] for s in steady), "tick_ms_p50": last["tick_ms_p50"],
        "tick_ms_p99": last["tick_ms_p99"], "cpu_pct_daemon": last["cpu_pct"],
        # CPU per tick in the steady state, from the daemon's own per-second measurements.
        "cpu_ms_per_tick": round(statistics.median(s["cpu_pct"] for s in steady)
                                 / max(last["target_hz"], 1e-9) * 10, 2),
    })
    return result


# Runs beside the daemon until terminated: waits for the daemon's endpoints.json, then
# becomes `robotd watch --json --topic health` on its telemetry endpoint (a subscriber costs
# the daemon nothing; polling `status` on the control socket would add work to its ticks).
POLL_SCRIPT = r"""
import json, os, sys, time
endpoints, robotd = sys.argv[1], sys.argv[2]
while not os.path.exists(endpoints):
    time.sleep(0.05)
telemetry = json.load(open(endpoints))["telemetry"]  # written by rename: complete
os.execv(robotd, [robotd, "watch", "--json", "--topic", "health", telemetry])
"""


def baseline_run(python: Path, cgroup: Path, *, work_ms: float, ticks: int, work: Path,
                 env: dict[str, str]) -> dict[str, Any]:
    """A loop burning ``work_ms`` of CPU per 10 Hz tick in ``cgroup``: the host's own overruns.

    Same clock, same rule as the daemon's loop (late when a tick ends after the next one's
    start; then the schedule restarts from now).  Whatever it overruns, the daemon at that
    CPU per tick cannot beat here.
    """
    shell = f'echo $$ > "{cgroup}/cgroup.procs" && exec "$@"'
    log = work / "baseline.json"
    argv = ["/bin/sh", "-c", shell, "sh", str(python), "-c", BASELINE_SCRIPT,
            f"{work_ms / 1e3:.6f}", str(ticks), str(log)]
    wall_s, _, exit_code, stderr = run_measured(argv, env)
    if exit_code != 0 or not log.exists():
        return {"error": (stderr.strip().splitlines() or ["the baseline loop failed"])[-1]}
    found: dict[str, Any] = json.loads(log.read_text())
    found.update({"work_ms": round(work_ms, 2), "wall_s": round(wall_s, 1),
                  "overrun_fraction": round(found["overruns"] / max(found["ticks"], 1), 4)})
    return found


BASELINE_SCRIPT = r"""
import json, sys, time
work_s, ticks, out = float(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
period_s, overruns, late_ms = 0.1, 0, []
def burn(seconds):  # CPU time, as the cgroup charges it
    start = time.thread_time()
    while time.thread_time() - start < seconds:
        pass
next_s = time.monotonic()
for _ in range(ticks):
    begin = time.monotonic()
    burn(work_s)
    now = time.monotonic()
    late_ms.append((now - begin) * 1e3)
    next_s += period_s
    if now > next_s:
        overruns += 1
        next_s = now
    time.sleep(max(0.0, next_s - time.monotonic()))
late_ms.sort()
p50, p99 = late_ms[len(late_ms) // 2], late_ms[int(0.99 * (len(late_ms) - 1))]
json.dump({"ticks": ticks, "overruns": overruns, "tick_ms_p50": round(p50, 2),
           "tick_ms_p99": round(p99, 2)}, open(out, "w"))
"""
