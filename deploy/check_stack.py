"""Check an installed robotd on the machine's own Debian packages, and measure it.

Run by ``deploy/check-i386.sh`` inside the Debian bookworm i386 root it builds (and usable on
a robot as it is): the versions of the stack found, the commands a deploy must pass
(``robotd --version``, ``python3 -m robotd --version``, ``robotd hal check --hal sim://pbig``,
a ``--fast`` run of the daemon), the run's wall time and peak RSS against a bare import of
the robot's libraries, the start-up of every command (``bench/startup.py``), and, given a CPU
cgroup, a real-time run confined to it (the VIA C3's budget).

    /opt/robotd/bin/python3 deploy/check_stack.py [--ticks 2000] [--cgroup DIR] [--json OUT]

Only the standard library is imported here; every measurement is a separate process, so
what this script holds in memory is never counted.  Exit code 0 when every check passed,
1 otherwise; the goals (RSS ratio, no cv2 at start-up, overruns) are reported, not enforced.
"""

from __future__ import annotations

import argparse
import json
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from cpu_budget import baseline_run, budget_run
from measure import fresh_env, run_measured

STARTUP_BENCH = Path(__file__).resolve().parent.parent / "bench" / "startup.py"
BARE_STACK = "import numpy, cv2, zmq, msgpack, serial"
RSS_GOAL_RATIO = 1.2  # the daemon's peak RSS over a bare import of its libraries
OVERRUN_GOAL = 0.01  # at most 1 % of the ticks late under the CPU budget
DEBIAN_PACKAGES = ("python3", "python3.11", "python3-numpy", "python3-opencv", "python3-zmq",
                   "libzmq5", "python3-msgpack", "python3-serial", "python3-systemd")
VERSIONS_SCRIPT = r"""
import json, platform, sys
import numpy, cv2, zmq, msgpack, serial
try:
    import systemd.journal, systemd.daemon
    systemd_ok = True
except ImportError:
    systemd_ok = False
print(json.dumps({
    "machine": platform.machine(), "python": platform.python_version(),
    "numpy": numpy.__version__, "numpy_int_bits": numpy.dtype(numpy.int_).itemsize * 8,
    "cv2": cv2.__version__, "pyzmq": zmq.__version__, "libzmq": zmq.zmq_version(),
    "curve": bool(zmq.has("curve")), "msgpack": ".".join(map(str, msgpack.version)),
    "msgpack_c_extension": msgpack.Packer.__module__ == "msgpack._cmsgpack",
    "pyserial": serial.__version__, "python3_systemd_imports": systemd_ok,
}))
"""


def _run(argv: Sequence[str], *, timeout_s: float = 600.0,
         env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(list(argv), capture_output=True, text=True, timeout=timeout_s,
                          env=env, check=False)


def versions(python: Path) -> dict[str, Any]:
    """What the stack's interpreter imports, and the Debian packages behind it."""
    result = _run([str(python), "-c", VERSIONS_SCRIPT])
    if result.returncode != 0:
        return {"error": result.stderr.strip().splitlines()[-1:]}
    found: dict[str, Any] = json.loads(result.stdout)
    if shutil.which("dpkg-query"):
        query = _run(["dpkg-query", "-W", "-f", "${Package} ${Version}\\n", *DEBIAN_PACKAGES])
        found["debian"] = dict(line.split(" ", 1) for line in query.stdout.splitlines())
    return found


def check_commands(robotd: Path, python: Path, env: dict[str, str]) -> list[dict[str, Any]]:
    """The commands a deploy must pass: exit code and the line that says how it went."""
    checks = [
        ("robotd --version", [str(robotd), "--version"]),
        ("python3 -m robotd --version", [str(python), "-m", "robotd", "--version"]),
        ("robotd hal check --hal sim://pbig", [str(robotd), "hal", "check", "--hal",
                                               "sim://pbig"]),
    ]
    out = []
    for name, argv in checks:
        result = _run(argv, env=env, timeout_s=120)
        lines = (result.stdout + result.stderr).strip().splitlines()
        out.append({"check": name, "exit_code": result.returncode,
                    "output": lines[-1] if lines else ""})
    return out


def fast_run(robotd: Path, ticks: int, work: Path, env: dict[str, str]) -> dict[str, Any]:
    """``robotd run --fast --ticks N``: wall time, CPU time, peak RSS, exit code."""
    argv = [str(robotd), "run", "--hal", "sim://pbig", "--fast", "--ticks", str(ticks),
            "--state-dir", str(work / "fast-state"), "--telemetry", "tcp://127.0.0.1:*",
            "--control", "tcp://127.0.0.1:*"]
    wall_s, usage, exit_code, stderr = run_measured(argv, env)
    cpu_s = usage.ru_utime + usage.ru_stime
    return {"command": " ".join(argv[1:]), "exit_code": exit_code,
            "wall_s": round(wall_s, 2), "cpu_s": round(cpu_s, 2),
            "cpu_ms_per_tick": round(1e3 * cpu_s / max(ticks, 1), 2),
            "peak_rss_mb": round(usage.ru_maxrss / 1024, 1),
            "last_line": (stderr.strip().splitlines() or [""])[-1]}


def bare_import_rss_mb(python: Path, env: dict[str, str], repeats: int = 3) -> float:
    """Median peak RSS of ``import numpy, cv2, zmq, msgpack, serial`` alone."""
    samples: list[int] = [run_measured([str(python), "-c", BARE_STACK], env)[1].ru_maxrss
                          for _ in range(repeats)]
    return round(statistics.median(samples) / 1024, 1)


def startup_table(python: Path, repeats: int, work: Path, env: dict[str, str]) -> dict[str, Any]:
    """``bench/startup.py`` on this stack: its table, and its figures."""
    figures = work / "startup.json"
    result = _run([str(python), str(STARTUP_BENCH), "--stack", f"{platform.machine()}={python}",
                   "--repeats", str(repeats), "--json-out", str(figures)], env=env)
    if result.returncode != 0:
        return {"table": f"bench/startup.py failed: {result.stderr.strip()}"}
    found: dict[str, Any] = json.loads(figures.read_text())
    return {"table": result.stdout.rstrip(), **found}


def goals(report: dict[str, Any]) -> dict[str, bool]:
    """The issue's goals, each met or not (reported; only failed checks fail the script)."""
    met = {f"daemon peak RSS <= {RSS_GOAL_RATIO}x a bare import of its libraries":
           report["rss_ratio"] <= RSS_GOAL_RATIO}
    commands = report.get("startup", {}).get("commands", {})
    for name in ("--version", "watch --help"):
        for cell in commands.get(name, {}).values():
            if isinstance(cell, dict):
                met[f"`robotd {name}` imports no cv2"] = not cell["imports_cv2"]
    budget = report.get("budget")
    if budget and "error" not in budget:
        # Holding the rate is about the running loop: the ticks after start-up (the first
        # ticks pay for first-use initialisation, see the overall figure beside it).
        steady = budget["steady_overruns"] / max(budget["steady_ticks"], 1)
        met[f"<= {100 * OVERRUN_GOAL:.0f} % overruns under the CPU budget (after start-up)"] = (
            steady <= OVERRUN_GOAL)
    return met


def _summary(report: dict[str, Any]) -> list[str]:
    v = report["versions"]
    lines = ["== stack"]
    if "error" in v:
        lines.append(f"  cannot import the stack: {v['error']}")
    else:
        lines += [
            f"  machine {v['machine']}, python {v['python']}, numpy {v['numpy']} "
            f"(int {v['numpy_int_bits']}-bit), cv2 {v['cv2']}",
            f"  pyzmq {v['pyzmq']}, libzmq {v['libzmq']} (CURVE {'yes' if v['curve'] else 'no'}),"
            f" msgpack {v['msgpack']} "
            f"({'C extension' if v['msgpack_c_extension'] else 'pure Python'}),"
            f" pyserial {v['pyserial']}, python3-systemd "
            f"{'imports' if v['python3_systemd_imports'] else 'MISSING'}",
        ]
        for package, version in sorted(v.get("debian", {}).items()):
            lines.append(f"  deb {package:<16} {version}")
    lines.append("== commands")
    for check in report["commands"]:
        verdict = "PASS" if check["exit_code"] == 0 else f"FAIL (exit {check['exit_code']})"
        lines.append(f"  {verdict:<5} {check['check']}: {check['output']}")
    run = report["fast_run"]
    verdict = "PASS" if run["exit_code"] == 0 else f"FAIL (exit {run['exit_code']})"
    lines += [
        f"  {verdict:<5} robotd {run['command']}: {run['last_line']}",
        "== the fast run",
        f"  wall {run['wall_s']} s, CPU {run['cpu_s']} s ({run['cpu_ms_per_tick']} ms a tick), "
        f"peak RSS {run['peak_rss_mb']} MB",
        f"  bare `{BARE_STACK}`: peak RSS {report['bare_import_rss_mb']} MB; ratio "
        f"{report['rss_ratio']:.2f}x (goal <= {RSS_GOAL_RATIO}x)",
    ]
    start = report.get("startup")
    if start:
        lines.append("== start-up (bench/startup.py)")
        lines += ["  " + line for line in start["table"].splitlines()]
    budget = report.get("budget")
    if budget:
        lines.append(f"== CPU budget: {report['budget_note']}")
        if "error" in budget:
            lines.append(f"  FAIL  {budget['error']} (daemon: {budget['last_line']})")
        else:
            lines += [
                f"  {budget['ticks_seen']} ticks seen in {budget['wall_s']} s; steady rate "
                f"{budget['steady_rate_hz']} Hz (lowest 50-tick rate {budget['rate_hz_min']} Hz)",
                f"  overruns after start-up {budget['steady_overruns']} of "
                f"{budget['steady_ticks']} ticks "
                f"({100 * budget['steady_overruns'] / max(budget['steady_ticks'], 1):.1f} %, goal "
                f"<= {100 * OVERRUN_GOAL:.0f} %); overall {budget['overruns']} "
                f"({100 * budget['overrun_fraction']:.1f} %)",
                f"  tick p50 {budget['tick_ms_p50']} ms, p99 {budget['tick_ms_p99']} ms; CPU "
                f"{budget['cpu_pct_of_wall']} % of wall (daemon says {budget['cpu_pct_daemon']} %)",
                f"  cgroup: {budget['cgroup_throttled']}; peak RSS {budget['peak_rss_mb']} MB",
            ]
        base = report.get("baseline")
        if base and "error" not in base:
            lines.append(
                f"  baseline, a loop burning the daemon's {base['work_ms']} ms of CPU a tick in "
                f"the same cgroup: {base['overruns']} overruns "
                f"({100 * base['overrun_fraction']:.1f} %), tick p50 {base['tick_ms_p50']} ms, "
                f"p99 {base['tick_ms_p99']} ms")
        elif base:
            lines.append(f"  baseline failed: {base['error']}")
    lines.append("== goals")
    lines += [f"  {'met   ' if ok else 'MISSED'} {goal}" for goal, ok in report["goals"].items()]
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    """Check the installed robotd and print (and optionally write) the report."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--prefix", type=Path, default=Path("/opt/robotd"),
                        help="the venv deploy/install.sh made (default /opt/robotd)")
    parser.add_argument("--ticks", type=int, default=2000, help="ticks of the --fast run")
    parser.add_argument("--startup-repeats", type=int, default=5,
                        help="repeats of bench/startup.py (0: skip it)")
    parser.add_argument("--cgroup", type=Path, metavar="DIR",
                        help="a CPU cgroup (v1 or v2) to run the real-time budget run in")
    parser.add_argument("--budget-note", default="", help="how the cgroup is limited")
    parser.add_argument("--budget-ticks", type=int, default=600)
    parser.add_argument("--json", type=Path, metavar="OUT", help="also write the report here")
    args = parser.parse_args(argv)
    python, robotd = args.prefix / "bin" / "python3", args.prefix / "bin" / "robotd"
    if not robotd.exists():
        parser.error(f"no robotd in {args.prefix}: install it with deploy/install.sh")
    env = fresh_env()
    work = Path(tempfile.mkdtemp(prefix="robotd-check-"))
    try:
        report: dict[str, Any] = {"versions": versions(python),
                                  "commands": check_commands(robotd, python, env),
                                  "fast_run": fast_run(robotd, args.ticks, work, env),
                                  "bare_import_rss_mb": bare_import_rss_mb(python, env)}
        report["rss_ratio"] = round(report["fast_run"]["peak_rss_mb"]
                                    / report["bare_import_rss_mb"], 3)
        if args.startup_repeats > 0:
            report["startup"] = startup_table(python, args.startup_repeats, work, env)
        if args.cgroup is not None:
            report["budget_note"] = args.budget_note or str(args.cgroup)
            report["budget"] = budget_run(robotd, python, args.cgroup,
                                          ticks=args.budget_ticks, work=work, env=env)
            work_ms = report["budget"].get("cpu_ms_per_tick")
            if work_ms:
                report["baseline"] = baseline_run(python, args.cgroup, work_ms=work_ms,
                                                  ticks=args.budget_ticks, work=work, env=env)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    report["goals"] = goals(report)
    print("\n".join(_summary(report)))
    if args.json is not None:
        args.json.write_text(json.dumps(report, indent=1) + "\n")
    passed = (all(c["exit_code"] == 0 for c in report["commands"])
              and report["fast_run"]["exit_code"] == 0
              and report.get("budget", {}).get("exit_code", 0) == 0
              and "error" not in report.get("budget", {}))
    return 0 if passed else 1


if __name__ == "__main__":
    try:
        sys.exit(main())
    except KeyboardInterrupt:  # Ctrl-C: the children got it too; no traceback
        sys.exit(130)
