"""/proc readers, section names, and the sections that run processes, run small."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from robotd.bench import growth, procfs, ready, realtime, sections
from robotd.bench.procfs import BenchError

pytestmark = pytest.mark.skipif(not os.path.exists("/proc/self/stat"), reason="needs /proc")


def test_status_fields_are_parsed_and_missing_ones_read_zero() -> None:
    text = ("Name:\tpython\nVmPeak:\t  9 kB\nVmHWM:\t   70840 kB\nVmRSS:\t   67152 kB\n"
            "RssAnon:\t   30064 kB\nThreads:\t7\nVmSwap:\tbroken\n")
    mem = procfs.parse_status(text)
    assert (mem.hwm_kb, mem.rss_kb, mem.anon_kb, mem.threads) == (70840, 67152, 30064, 7)
    assert procfs.parse_status("Name:\tx\n") == procfs.ProcMemory(0, 0, 0, 0)


def test_own_process_is_measured() -> None:
    before = procfs.cpu_seconds(os.getpid())
    sum(i * i for i in range(300_000))  # some CPU time
    assert procfs.cpu_seconds(os.getpid()) >= before
    mem = procfs.memory(os.getpid())
    assert mem.hwm_kb >= mem.rss_kb > 1000 and mem.threads >= 1


def test_a_gone_process_is_a_clear_error() -> None:
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    with pytest.raises(BenchError, match=f"process {child.pid} is gone"):
        procfs.cpu_seconds(child.pid)


def test_the_bare_holder_only_imports_the_robots_libraries() -> None:
    holder = procfs.spawn_bare_holder()
    try:
        mem = procfs.memory(holder.pid)
    finally:
        procfs.stop_bare_holder(holder)
    assert holder.returncode == 0
    assert mem.hwm_kb > 10_000  # numpy and cv2 at least


def test_sections_resolve_names_aliases_and_commas() -> None:
    chosen = sections.resolve(["memory", "tick,ready", "CPU"])
    assert [s.name for s in chosen] == ["tick", "realtime", "ready"]  # the bench's order
    with pytest.raises(BenchError, match="no bench section 'nosuch'"):
        sections.resolve(["nosuch"])
    with pytest.raises(BenchError, match="needs a section"):
        sections.resolve([" , "])
    everything = [s.name for s in sections.resolve(None)]
    assert everything[0] == "tick" and "growth" in everything and "learning" in everything


def test_a_missing_optional_section_says_what_is_missing() -> None:
    missing = sections.Section("nope", "", "robotd.bench.no_such_module", 1, 1)
    assert not missing.available()
    with pytest.raises(BenchError, match=r"robotd\.bench\.no_such_module"):
        missing.load()
    file_missing = sections.Section("nope", "", "file:/nonexistent/bench.py", 1, 1)
    with pytest.raises(BenchError, match=r"/nonexistent/bench\.py"):
        file_missing.load()


def test_deep_size_counts_what_is_reachable_once() -> None:
    shared = list(range(1000))
    alone = growth.deep_size(shared)
    assert alone > 8 * 1000
    assert growth.deep_size([shared, shared]) < alone + 200  # the list once, not twice
    assert growth.deep_size({"f": len}) < 1000  # functions and types are code, not data


def test_growth_child_samples_memory_and_tables() -> None:
    fractions: list[float] = []
    result = growth.measure(400, 100, 200, progress=fractions.append)
    assert [s["tick"] for s in result["samples"]] == [100, 200, 300, 400]
    assert result["baseline_tick"] == 200
    assert fractions[-1] == pytest.approx(1.0)
    last = result["samples"][-1]
    assert last["rss_kb"] > 10_000 and last["hwm_kb"] >= last["rss_kb"]
    assert set(last["q_states"]) >= {"push", "turn", "plan"}
    assert result["largest_ltm"] <= result["max_ltm_edges"]
    assert [t["name"] for t in result["targets"]] == [
        "RSS growth 200..400 ticks", "RSS growth beyond the tables' own",
        "largest LTM / max_ltm_edges"]
    assert last["tables_kb"] > 0 and last["snapshot_kb"] > 0
    # the tables' bytes only where the growth is read (measuring them disturbs the heap)
    assert [s["tables_kb"] is not None for s in result["samples"]] == [False, True, False, True]
    assert result["unexplained_growth_kb"] == (result["rss_growth_kb"]
                                               - result["tables_growth_kb"]
                                               - result["snapshot_growth_kb"])
    assert "LTM edges" in growth.format_table(result)
    with pytest.raises(ValueError, match="every <= baseline < ticks"):
        growth.measure(100, 50, 100)


def test_realtime_measures_a_real_daemon_and_stops_it() -> None:
    result = realtime.measure(1.0, settle_s=0.3, sim_ticks=15)
    assert result["exit_code"] == 0 and result["tables_saved"]
    assert 5 <= result["ticks"] <= 16  # ~10 Hz for ~1 s
    assert 0 < result["cpu_pct"] < 100
    assert result["daemon"]["hwm_kb"] > result["bare_imports"]["hwm_kb"] > 0
    assert result["simulator_cpu_ms_per_tick"] > 0
    assert result["robot_cpu_pct"] == pytest.approx(result["cpu_pct"]
                                                    - result["simulator_cpu_pct"])
    assert 0 < result["daemon"]["anon_kb"] < result["daemon"]["rss_kb"]
    assert result["ratio_anon"] == pytest.approx(result["daemon"]["anon_kb"]
                                                 / result["bare_imports"]["anon_kb"])
    text = realtime.format_table(result)
    assert "SIGTERM: exit 0" in text and "of which anonymous" in text


def test_ready_times_the_daemon_and_the_bare_imports_side_by_side() -> None:
    pytest.importorskip("systemd.daemon")
    result = ready.measure(1)
    assert result["repeats"] == 1
    assert result["daemon_ms"] > 0 and result["bare_ms"] > 0
    assert result["ratio"] == pytest.approx(result["daemon_ms"] / result["bare_ms"])
    assert 0 < result["simulator_ms"] < result["daemon_ms"]
    assert result["robot_ratio"] == pytest.approx(
        (result["daemon_ms"] - result["simulator_ms"]) / result["bare_ms"])
    # The robot's own daemon (serial backend, emulated board apart, a recorded camera) said
    # READY=1 too, and is reported beside the simulated one.
    assert result["robot_daemon_ms"] > result["bare_ms"] / 2
    assert result["robot_daemon_ratio"] == pytest.approx(
        result["robot_daemon_ms"] / result["bare_ms"])
    assert [t["name"].split("(")[-1] for t in result["targets"]] == [
        "with simulator)", "simulated, less the simulator)", "robot: serial board, camera)"]
    assert "serial://PTY" in ready.format_table(result)
