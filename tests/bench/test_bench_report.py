"""The bench's report: verdicts, the table for people, strict JSON, the plot, the progress bar."""

from __future__ import annotations

import io
import json
import math
from pathlib import Path
from typing import Any

import pytest

from robotd.bench import report
from robotd.bench.plot import check_plot_path, write_plot
from robotd.bench.progress import BenchProgress
from robotd.bench.tick import HISTOGRAM_EDGES_MS, histogram, percentile, summary_ms
from robotd.errors import UsageError


def _document(sections: dict[str, Any]) -> dict[str, Any]:
    doc: dict[str, Any] = {
        "schema": report.SCHEMA, "robotd": "0.0", "quick": True,
        "started_at": "2026-01-01T00:00:00Z", "wall_s": 1.0, "argv": [],
        "machine": {"cpu": "test cpu", "cores": 2, "usable_cores": 2, "memory_mb": 512,
                    "arch": "i686", "kernel": "6.1", "python": "3.11.2",
                    "load_average": [0.1, 0.2, 0.3], "load_average_end": [0.1, 0.2, 0.3]},
        "libraries": {"numpy": "1.24.2"},
        "sections": sections,
    }
    doc["targets"] = report.all_targets(sections)
    doc["ok"] = report.overall_ok(doc)
    return doc


def _tick_result(p50: float = 1.0, p99: float = 2.0) -> dict[str, Any]:
    stage = {"p50_ms": p50, "p99_ms": p99, "max_ms": 9.0, "mean_ms": 1.1,
             "cpu_p50_ms": p50, "cpu_p99_ms": p99}
    counts = [0] * (len(HISTOGRAM_EDGES_MS) - 1)
    counts[20] = 5
    return {
        "frame": "320x240", "ticks": 10, "frames": 10, "blocks": 2, "episodes_ended": 0,
        "opencv_threads": 1,
        "stages": {name: dict(stage) for name in ("camera", "vision", "filters", "asm",
                                                  "learn", "telemetry", "hal_write", "total")},
        "bare": {"p50_ms": 1.0, "p99_ms": 1.5, "max_ms": 2.0, "mean_ms": 1.0},
        "simulator": {"p50_ms": 0.8, "p99_ms": 1.0, "max_ms": 2.0, "mean_ms": 0.8,
                      "cpu_p50_ms": 0.8},
        "ratio_tick_to_bare": 1.0, "ratio_tick_to_bare_blocks_median": 1.0,
        "ratio_vision_to_bare": 0.6, "bare_median_ms": 1.0, "p99_ms_blocks_median": p99,
        "gc": {"collections": [1, 0, 0], "ms": 0.1}, "load_average": [[0.1], [0.1]],
        "histogram": {"edges_ms": list(HISTOGRAM_EDGES_MS),
                      "counts": {"total": counts, "bare kernels": counts}},
        "targets": [{"name": "tick p50 (wall)", "value": p50, "limit": 1.5, "unit": "ms",
                     "ok": p50 <= 1.5},
                    {"name": "tick p99 (wall)", "value": p99, "limit": 3.0, "unit": "ms",
                     "ok": p99 <= 3.0}],
    }


def _learning_result() -> dict[str, Any]:
    def row(env: str, learner: str, episodes: int | None, updates: int, cpu: float
            ) -> dict[str, Any]:
        return {"env": env, "learner": learner, "optimal_steps": 10.0, "episodes": episodes,
                "reached": 1, "runs": 1, "env_steps": 100, "value_updates": updates,
                "cpu_ms": cpu}

    return {"tabular": [row("a", "q-learning", 40, 900, 9.0), row("a", "spql", 2, 300, 2.0),
                        row("a", "dyna-q", 3, 3000, 8.0),
                        row("b", "q-learning", None, 900, 9.0), row("b", "spql", 5, 300, 2.0),
                        row("b", "dyna-q", 4, 3000, 8.0)]}


def test_target_rows_compare_both_ways_and_refuse_nan() -> None:
    assert report.target("t", 1.0, 1.5, "ms")["ok"] is True
    assert report.target("t", 2.0, 1.5, "ms")["ok"] is False
    assert report.target("t", math.nan, 1.5, "ms")["ok"] is False
    assert report.target("t", None, 1.5, "ms")["ok"] is False
    assert report.target("t", 500.0, 400.0, "ticks/s", cmp=">=")["ok"] is True
    assert report.target("t", 300.0, 400.0, "ticks/s", cmp=">=")["ok"] is False
    assert report.target("t", 3.0, math.inf, "x", figure_only=True)["ok"] is None


def test_own_targets_are_kept_and_foreign_sections_are_read_by_adapters() -> None:
    tick = report.section_targets("tick", _tick_result(p50=1.0, p99=4.0))
    assert [(t["section"], t["name"], t["ok"]) for t in tick] == [
        ("tick", "tick p50 (wall)", True), ("tick", "tick p99 (wall)", False)]
    assert all(t["cmp"] == "<=" for t in tick)

    learning = {t["name"]: t for t in report.section_targets("learning", _learning_result())}
    fewer = learning["SPQL: fewer episodes than Q-learning (problems)"]
    assert (fewer["value"], fewer["limit"], fewer["ok"]) == (2, 2, True)  # None = never
    no_more = learning["SPQL: no more episodes than Dyna-Q (problems)"]
    assert (no_more["value"], no_more["ok"]) == (1, False)  # 5 > 4 on problem b

    telemetry = report.section_targets("telemetry", {
        "budget_us": 100.0, "scenarios": {"none": {"mean_us": 20.0},
                                          "stalled": {"mean_us": 140.0}}})
    assert len(telemetry) == 1 and "stalled" in telemetry[0]["name"]
    assert telemetry[0]["ok"] is False

    sim = report.section_targets("sim", {"world only": {"ticks_per_s": 9000.0},
                                         "world+render 320x240": {"ticks_per_s": 500.0,
                                                                  "target_ticks_per_s": 400.0}})
    assert [(t["name"], t["ok"]) for t in sim] == [("simulator world+render 320x240", True)]


def test_a_section_whose_format_changed_gets_no_verdict_instead_of_a_crash() -> None:
    assert report.section_targets("vision", {"something": "else"}) == []
    assert report.section_targets("learning", {"tabular": [{"env": "a"}]}) == []


def test_only_sections_that_ran_give_verdicts_and_any_failure_is_not_ok() -> None:
    sections = {"tick": {"status": "ok", "wall_s": 1.0, "result": _tick_result()},
                "asm": {"status": "error", "wall_s": 0.1, "error": "BenchError: nope"}}
    doc = _document(sections)
    assert {t["section"] for t in doc["targets"]} == {"tick"}
    assert doc["ok"] is False  # asm failed
    doc = _document({"tick": sections["tick"]})
    assert doc["ok"] is True
    doc = _document({"tick": {"status": "ok", "wall_s": 1.0,
                              "result": _tick_result(p99=5.0)}})
    assert doc["ok"] is False


def test_the_table_shows_verdicts_sections_and_errors() -> None:
    sections = {"tick": {"status": "ok", "wall_s": 1.0, "result": _tick_result(p99=5.0)},
                "ready": {"status": "error", "wall_s": 0.1, "error": "no systemd-python"}}
    text = report.format_report(_document(sections))
    assert "machine: test cpu, 2 cores" in text
    assert "tick p99 (wall)" in text and "MISSED" in text and "met" in text
    assert "== tick:" in text and "hal_write" in text
    assert "error: no systemd-python" in text
    assert text.rstrip().endswith("NOT every target met (see above)")


def test_a_broken_formatter_does_not_lose_the_other_tables() -> None:
    broken = _tick_result()
    del broken["stages"]
    sections = {"tick": {"status": "ok", "wall_s": 1.0, "result": broken},
                "sim": {"status": "ok", "wall_s": 1.0,
                        "result": {"world only": {"ticks_per_s": 9000.0, "ms_per_tick": 0.1}}}}
    text = report.format_report(_document(sections))
    assert "cannot format this section's result: KeyError" in text
    assert "world only" in text


def test_json_is_strict_one_document_with_nan_as_null() -> None:
    result = _tick_result()
    result["ratio_tick_to_bare"] = math.nan
    result["extra"] = (1, math.inf, {"k": -math.inf})
    doc = _document({"tick": {"status": "ok", "wall_s": 1.0, "result": result}})
    text = report.to_json(doc)
    data = json.loads(text)
    tick = data["sections"]["tick"]["result"]
    assert tick["ratio_tick_to_bare"] is None
    assert tick["extra"] == [1, None, {"k": None}]
    assert data["schema"] == "robotd.bench/1"
    assert "NaN" not in text and "Infinity" not in text


def test_percentiles_summaries_and_histograms() -> None:
    values = [i / 1000.0 for i in range(1, 101)]  # 1..100 ms
    assert percentile(values, 50) == pytest.approx(0.050, abs=0.0011)
    assert percentile(values, 99) == pytest.approx(0.099, abs=0.0011)
    assert math.isnan(percentile([], 50))
    summary = summary_ms(values)
    assert summary["max_ms"] == pytest.approx(100.0)
    assert summary["mean_ms"] == pytest.approx(50.5)
    assert math.isnan(summary_ms([])["p50_ms"])
    counts = histogram([0.000001, 0.001, 0.001, 10.0], HISTOGRAM_EDGES_MS)
    assert sum(counts) == 4
    assert counts[0] == 1 and counts[-1] == 1  # below and above the range are kept


def test_plot_path_is_checked_before_the_run(tmp_path: Path) -> None:
    with pytest.raises(UsageError, match="PNG"):
        check_plot_path(str(tmp_path / "out.txt"))
    with pytest.raises(UsageError, match="PNG"):
        check_plot_path(str(tmp_path / ".png"))  # no name ("--plot ./" would write ./.png)
    with pytest.raises(UsageError, match="no folder"):
        check_plot_path(str(tmp_path / "missing" / "out.png"))
    (tmp_path / "dir.png").mkdir()
    with pytest.raises(UsageError, match="is a folder"):
        check_plot_path(str(tmp_path / "dir.png"))


def test_the_plot_is_a_png_of_the_document(tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    curves = {"env": "four-rooms", "optimal_steps": 20.0, "seeds": 2, "episodes": 3,
              "steps": {"spql": [100.0, 30.0, 21.0], "q-learning": [300.0, 200.0, 90.0]}}
    learning = {**_learning_result(), "curves": curves}
    doc = _document({"tick": {"status": "ok", "wall_s": 1.0, "result": _tick_result()},
                     "learning": {"status": "ok", "wall_s": 1.0, "result": learning}})
    out = check_plot_path(str(tmp_path / "bench.png"))
    write_plot(doc, out)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    alone = tmp_path / "tick-only.png"
    write_plot(_document({}), alone)  # nothing measured: still a plot that says so
    assert alone.stat().st_size > 1000


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_moves_within_sections_and_is_silent_off_a_terminal() -> None:
    quiet = io.StringIO()
    bar = BenchProgress({"a": 1.0, "b": 3.0}, stream=quiet)
    bar.start("a")
    bar.finish("a")
    bar.close()
    assert quiet.getvalue() == ""

    tty = _Tty()
    bar = BenchProgress({"a": 1.0, "b": 3.0}, stream=tty)
    bar.start("a")
    bar.finish("a")
    assert bar.fraction() == pytest.approx(0.25)
    bar.start("b")
    bar.update(0.5)
    assert bar.fraction() == pytest.approx(0.625)
    bar.update(7.0)  # clamped
    assert bar.fraction() == pytest.approx(1.0)
    bar.close()
    assert "b (2/2)" in tty.getvalue()


def test_the_header_names_the_sections_of_a_run_with_only() -> None:
    doc = _document({"asm": {"ok": True}})
    assert report.format_machine(doc).startswith("robotd 0.0 bench, quick run, started")
    doc["argv"] = ["--quick", "--only=asm"]
    assert report.format_machine(doc).startswith("robotd 0.0 bench, quick run of asm, started")
