"""The bench section of the tables (robotd/bench/persist.py) works and says what it measures."""

from __future__ import annotations

from pathlib import Path

from robotd.bench import persist as bench
from robotd.persist import decode, encode

from .tables_helpers import make_tables


def test_the_realistic_tables_are_what_the_bench_claims() -> None:
    tables = bench.realistic_tables()
    assert sum(len(s["ltm"]) for s in tables.tables.values()) == 10_000
    assert sum(len(s["q"]) for s in tables.tables.values()) == 3000
    data = encode(tables, generation=1, created_s=0.0, saved_s=0.0)
    assert decode(data, "bench").tables.signature == tables.signature


def test_measure_and_format_table(tmp_path: Path) -> None:
    result = bench.measure(make_tables(), repeats=2, ticks=3, directory=str(tmp_path))
    assert result["bytes"] > 1000
    assert set(result["ms"]) == {"msgpack", "encode", "save", "raw_durable",
                                 "raw_plain", "load"}
    assert result["ratio_save_to_raw_durable"] > 0
    text = bench.format_table(result)
    assert "save / raw with fsync" in text and "tick thread" in text
    assert list(tmp_path.iterdir()) == []  # the bench cleans up after itself
