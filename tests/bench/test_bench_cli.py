"""``robotd bench`` as a user runs it: a quick smoke run, and bad arguments refused up front."""

from __future__ import annotations

import importlib.util
import json
import subprocess
from pathlib import Path

import pytest


def _bench(robotd_cmd: list[str], env: dict[str, str], *args: str, timeout: float = 120
           ) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*robotd_cmd, "bench", *args], capture_output=True, text=True,
                          env=env, timeout=timeout, check=False)


def test_quick_tick_section_gives_one_json_document(robotd_cmd: list[str],
                                                    subprocess_env: dict[str, str]) -> None:
    result = _bench(robotd_cmd, subprocess_env, "--quick", "--only", "tick", "--json")
    assert result.returncode == 0, result.stderr
    assert result.stderr == ""  # no progress bar off a terminal
    doc = json.loads(result.stdout)
    assert doc["schema"] == "robotd.bench/1" and doc["quick"] is True
    assert list(doc["sections"]) == ["tick"]
    tick = doc["sections"]["tick"]
    assert tick["status"] == "ok"
    stages = tick["result"]["stages"]
    assert set(stages) == {"camera", "vision", "filters", "asm", "learn", "telemetry",
                           "hal_write", "total"}
    assert 0 < stages["vision"]["p50_ms"] < stages["total"]["p50_ms"] * 1.01
    assert tick["result"]["ticks"] == 600 and tick["result"]["frames"] >= 590
    assert tick["result"]["simulator"]["p50_ms"] > 0  # measured, and not in the tick
    assert tick["result"]["ratio_tick_to_bare"] > 0
    paced = tick["result"]["paced"]
    assert paced["ticks"] == 30 and paced["pace_s"] == 0.1
    assert paced["stages"]["total"]["cpu_p50_ms"] > 0
    names = {t["name"] for t in doc["targets"]}
    assert {"tick p50 (wall)", "tick p99 (wall)", "tick / bare vision kernels"} <= names
    assert doc["machine"]["cores"] >= 1 and "numpy" in doc["libraries"]


def test_table_for_people_and_the_plot(robotd_cmd: list[str], subprocess_env: dict[str, str],
                                       tmp_path: Path) -> None:
    out = tmp_path / "bench.png"
    plot = importlib.util.find_spec("matplotlib") is not None  # the optional extra
    # The cheapest section (the tick section's figures are checked above, from JSON).
    result = _bench(robotd_cmd, subprocess_env, "--quick", "--only=asm",
                    *(["--plot", str(out)] if plot else []))
    assert result.returncode == 0, result.stderr
    assert "target" in result.stdout and "== asm:" in result.stdout
    assert "machine: " in result.stdout and "robotd bench:" in result.stdout
    if plot:
        assert f"plot: {out}" in result.stdout
        assert out.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize(("args", "message"), [
    (("--only", "nosuch"), "no bench section 'nosuch'"),
    (("--only", "tick", "--plot", "out.txt"), "the plot is a PNG"),
    (("--only", "tick", "--plot", "/nonexistent/dir/out.png"), "no folder /nonexistent/dir"),
])
def test_bad_arguments_are_refused_before_anything_runs(
        robotd_cmd: list[str], subprocess_env: dict[str, str], args: tuple[str, ...],
        message: str) -> None:
    result = _bench(robotd_cmd, subprocess_env, "--quick", *args, timeout=30)
    assert result.returncode == 2
    assert result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("robotd: error: ") and message in lines[0]
