"""The telemetry benchmark runs and renders (a smoke test: the numbers are for the bench)."""

from __future__ import annotations

import zmq

from robotd.bench import telemetry as bench


def test_a_few_ticks_of_each_scenario_and_the_table(tmp_path):
    context = zmq.Context()
    try:
        scenarios = {name: bench._run_ticks(name, 60, context, str(tmp_path))
                     for name in bench.SCENARIOS}
    finally:
        context.term()
    for result in scenarios.values():
        assert 0 < result["p50_us"] <= result["p99_us"] <= result["max_us"]
        assert 1.0 < result["messages_per_tick"] < 1.5  # 1.2 at the default rates
    table = bench.format_table({
        "budget_us": 100.0, "ticks": 60, "repeats": 1, "msgpack": "C", "pyzmq": zmq.__version__,
        "scenarios": scenarios, "ratio_stalled_reading": 1.0, "ratio_stalled_none": 1.2,
        "per_message_us": {"health": 5.0}, "ok": True})
    assert "stalled / reading: 1.00x" in table and "budget 100 us per tick: met" in table
    assert all(name in table for name in bench.SCENARIOS)
