"""Benchmark of telemetry: what publishing costs the tick at the default rates.

``run(quick)`` plays the daemon's telemetry step tick after tick on simulated time (10 Hz,
the default ``TelemetryConfig`` rates, realistic payloads from
:func:`robotd.telemetry_schema.example_fields`, an event every 5 s), exactly as the tick
does it: ``due`` then ``publish`` per topic, ``flush``, and an idle ``ControlServer.poll``.
Measured side by side in one run (every repeat runs every scenario in turn, so the machine's
noise falls on all alike), medians over the repeats:

* ``none``: no subscriber (ZeroMQ drops every message at once);
* ``reading``: a subscriber in another process that reads everything (``robotd watch``);
* ``stalled``: a subscriber that connected and never reads (its queues fill, then ZeroMQ
  drops): what a frozen ``robotd watch`` costs the robot.

Per scenario: the mean, median, 99th percentile and worst time of one tick's telemetry
step, in microseconds; the ratios stalled / reading (does a stalled subscriber cost more
than a healthy one?) and stalled / none; and per topic the cost of one message (encode and
send).  The budget is 100 us per tick here (~1.5 ms on the robot's VIA C3).

``format_table(result)`` renders it; ``python -m robotd.bench.telemetry`` prints it.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
import timeit
from typing import Any

import msgpack
import zmq

from robotd.clock import SimClock
from robotd.config import ControlConfig, TelemetryConfig
from robotd.control import ControlServer
from robotd.telemetry import TelemetryPublisher
from robotd.telemetry_schema import example_fields

BUDGET_US = 100.0
TICK_S = 0.1  # the default 10 Hz
EVENT_EVERY_TICKS = 50
PERIODIC = ("health", "perception", "asm", "learn")
SCENARIOS = ("none", "reading", "stalled")
# The reading subscriber: another process, so its work does not compete for our GIL.
_READER = """
import sys, zmq
ctx = zmq.Context(); sub = ctx.socket(zmq.SUB); sub.setsockopt(zmq.SUBSCRIBE, b"")
sub.setsockopt(zmq.LINGER, 0); sub.connect(sys.argv[1]); print("ready", flush=True)
while True:
    sub.recv_multipart()
"""


def _percentile(sorted_values: list[float], fraction: float) -> float:
    return sorted_values[min(len(sorted_values) - 1, int(fraction * len(sorted_values)))]


def _stalled_subscriber(context: zmq.Context[Any], endpoint: str) -> zmq.Socket[bytes]:
    sub: zmq.Socket[bytes] = context.socket(zmq.SUB)
    sub.setsockopt(zmq.LINGER, 0)
    sub.setsockopt(zmq.RCVHWM, 10)
    sub.setsockopt(zmq.RCVBUF, 4096)
    sub.setsockopt(zmq.SUBSCRIBE, b"")
    sub.connect(endpoint)
    return sub


def _start_reader(endpoint: str) -> subprocess.Popen[str]:
    reader = subprocess.Popen([sys.executable, "-c", _READER, endpoint],
                              stdout=subprocess.PIPE, text=True)
    assert reader.stdout is not None
    if reader.stdout.readline().strip() != "ready":
        reader.kill()
        reader.communicate()
        raise RuntimeError("the reading subscriber did not start")
    return reader


def _run_ticks(scenario: str, ticks: int, context: zmq.Context[Any],
               state_dir: str) -> dict[str, float]:
    clock = SimClock(start_s=1000.0)
    publisher = TelemetryPublisher(TelemetryConfig(endpoint="tcp://127.0.0.1:*"),
                                   robot_id="bench", clock=clock, context=context)
    publisher.open()
    control = ControlServer(ControlConfig(endpoint="tcp://127.0.0.1:*"), state_dir=state_dir,
                            context=context)
    control.open()
    sub = _stalled_subscriber(context, publisher.endpoint) if scenario == "stalled" else None
    reader = _start_reader(publisher.endpoint) if scenario == "reading" else None
    if sub is not None or reader is not None:
        time.sleep(0.2)  # connected and subscribed before the measured ticks
    fields = {topic: example_fields(topic) for topic in PERIODIC}
    times_s: list[float] = []
    perf = time.perf_counter
    try:
        for tick in range(ticks):
            clock.advance(TICK_S)
            now_s = clock.monotonic()
            start = perf()
            if tick % EVENT_EVERY_TICKS == 0:
                publisher.event("saved", "tables saved (autosave)", data={"bytes": 48213})
            for topic in PERIODIC:
                if publisher.due(topic, now_s):
                    publisher.publish(topic, fields[topic], now_s)
            publisher.flush()
            control.poll()
            times_s.append(perf() - start)
        sent = publisher.stats["sent"]
        payload_bytes = sum(len(b) for b in publisher.last_payloads().values())
    finally:
        if sub is not None:
            sub.close()
        if reader is not None:
            reader.kill()
            reader.communicate()  # reaps it and closes its pipe
        control.close()
        publisher.close()
    ordered = sorted(times_s)
    return {"mean_us": statistics.fmean(times_s) * 1e6,
            "p50_us": _percentile(ordered, 0.5) * 1e6,
            "p99_us": _percentile(ordered, 0.99) * 1e6,
            "max_us": ordered[-1] * 1e6,
            "messages_per_tick": sent / ticks,
            "last_payload_bytes": float(payload_bytes)}


def _per_message_us(context: zmq.Context[Any], repeats: int) -> dict[str, float]:
    """One message's encode and send per topic, with the rate limit out of the way."""
    clock = SimClock()
    rates = dict.fromkeys(("health", "perception", "asm", "learn", "event"), 1000.0)
    publisher = TelemetryPublisher(TelemetryConfig(endpoint="tcp://127.0.0.1:*",
                                                   rates_hz=rates),
                                   robot_id="bench", clock=clock, context=context)
    publisher.open()
    result: dict[str, float] = {}
    try:
        for topic in PERIODIC:
            fields = example_fields(topic)
            samples = []
            for _ in range(repeats):
                clock.advance(0.01)
                start = time.perf_counter()
                publisher.publish(topic, fields)
                samples.append(time.perf_counter() - start)
            result[topic] = statistics.median(samples) * 1e6
    finally:
        publisher.close()
    return result


def packer_vs_fallback(repeats: int = 5) -> float:
    """Our packer's time for a perception message over msgpack's pure-Python ``Packer``'s."""
    from msgpack import fallback

    from robotd.telemetry_pack import make_packer

    message = {"v": 1, "seq": 7, "t": 1.7e9, "mono": 12.5, "robot": "r1",
               **example_fields("perception")}
    ours, slow = make_packer(), fallback.Packer(use_bin_type=True)
    ratios = []
    for _ in range(repeats):  # side by side, so that the machine's load cancels
        ours_s = timeit.timeit(lambda: ours(message), number=200)
        slow_s = timeit.timeit(lambda: slow.pack(message), number=200)
        ratios.append(ours_s / slow_s)
    return statistics.median(ratios)


def run(quick: bool) -> dict[str, Any]:
    """Measure; ``quick`` is a smoke run (fewer ticks and repeats)."""
    repeats = 3 if quick else 7
    ticks = 300 if quick else 2000
    context: zmq.Context[Any] = zmq.Context(io_threads=1)
    runs: dict[str, list[dict[str, float]]] = {name: [] for name in SCENARIOS}
    try:
        with tempfile.TemporaryDirectory(prefix="robotd-bench-") as state_dir:
            for _ in range(repeats):
                for name in SCENARIOS:
                    runs[name].append(_run_ticks(name, ticks, context, state_dir))
        per_message = _per_message_us(context, 200 if quick else 2000)
    finally:
        context.term()
    scenarios = {name: {key: statistics.median(r[key] for r in results)
                        for key in results[0]}
                 for name, results in runs.items()}
    def ratio(a: str, b: str) -> float:
        return statistics.median(x["mean_us"] / max(y["mean_us"], 1e-9)
                                 for x, y in zip(runs[a], runs[b], strict=True))

    worst_mean_us = max(s["mean_us"] for s in scenarios.values())
    return {
        "budget_us": BUDGET_US,
        "ticks": ticks,
        "repeats": repeats,
        "msgpack": "pure Python" if msgpack.Packer.__module__.endswith("fallback") else "C",
        "pyzmq": zmq.__version__,
        "scenarios": scenarios,
        "ratio_stalled_reading": ratio("stalled", "reading"),
        "ratio_stalled_none": ratio("stalled", "none"),
        "per_message_us": per_message,
        "packer_vs_pure_python": packer_vs_fallback(3 if quick else 7),
        "ok": worst_mean_us <= BUDGET_US,
    }


def format_table(result: dict[str, Any]) -> str:
    """The result as a small table for a terminal."""
    lines = [f"telemetry per tick at default rates (10 Hz; msgpack {result['msgpack']}, "
             f"pyzmq {result['pyzmq']}; {result['ticks']} ticks x {result['repeats']} "
             "repeats, medians)",
             f"  {'subscriber':<10} {'mean us':>9} {'p50 us':>8} {'p99 us':>8} "
             f"{'max us':>8} {'msg/tick':>9}"]
    for name, s in result["scenarios"].items():
        lines.append(f"  {name:<10} {s['mean_us']:9.1f} {s['p50_us']:8.1f} {s['p99_us']:8.1f} "
                     f"{s['max_us']:8.1f} {s['messages_per_tick']:9.2f}")
    lines.append(f"  stalled / reading: {result['ratio_stalled_reading']:.2f}x   stalled / none: "
                 f"{result['ratio_stalled_none']:.2f}x   budget "
                 f"{result['budget_us']:.0f} us per tick: "
                 f"{'met' if result['ok'] else 'MISSED'}")
    lines.append("  one message (encode + send), us: " + ", ".join(
        f"{topic} {us:.1f}" for topic, us in result["per_message_us"].items()))
    if "packer_vs_pure_python" in result:
        lines.append(f"  our packer / msgpack's pure-Python Packer: "
                     f"{result['packer_vs_pure_python']:.2f}x")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """``python -m robotd.bench.telemetry [--quick] [--json]``."""
    parser = argparse.ArgumentParser(prog="python -m robotd.bench.telemetry")
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    result = run(args.quick)
    print(json.dumps(result, indent=2) if args.json else format_table(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
