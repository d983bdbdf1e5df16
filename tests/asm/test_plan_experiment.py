"""``robotd experiment plan`` (Table II): a short real run learns; the report's shape; bad input."""

from __future__ import annotations

import json
from typing import Any

import pytest

from robotd.cli import main
from robotd.config import Config
from robotd.experiments import plan as experiment
from robotd.experiments.plan import Scenario, median_report, run_seed

SEED = 7


@pytest.fixture(scope="module")
def short_run() -> dict[str, Any]:
    # The documented scenario: three trials of about 200 simulated seconds each.
    return run_seed(Config(), trials=3, seed=SEED, scenario=Scenario())


def test_a_short_run_learns_dbms_that_replace_exploring(short_run) -> None:
    trials = short_run["trials"]
    assert [t["trial"] for t in trials] == [1, 2, 3]
    assert short_run["plan_before"] == {"box-pushing": [], "battery-charging": []}
    after = short_run["plan_after"]
    assert after["box-pushing"] and after["battery-charging"]  # both tasks learned DBMs
    assert all(t["satisfied"] for t in trials)
    assert trials[0]["failures"]["no_dbm"] > 0  # case (i) started the learning
    assert trials[0]["dbms"] < trials[-1]["dbms"]
    # With no DBM every firing of trial 1 is an exploration; by trial 3 the DBMs do the work.
    assert trials[0]["explorations"] >= trials[0]["action_patterns"]
    assert trials[-1]["explorations"] < trials[0]["explorations"]
    assert trials[-1]["action_patterns"] <= 7  # paper Table II, trial 5
    for t in trials:
        assert t["box_in_goal"] and t["charged"]
        assert "battery-charging" in t["tasks"] and "box-pushing" in t["tasks"]
        assert t["tasks"][0] == "battery-charging"  # the battery starts low
    json.dumps(short_run)  # plain data all through


def test_the_median_report_over_seeds() -> None:
    def run(seed: int, counts: list[int], ok: list[bool]) -> dict[str, Any]:
        return {"seed": seed, "scenario": {}, "plan_before": {}, "plan_after": {"s": seed},
                "trials": [{"trial": i + 1, "action_patterns": n, "satisfied": s,
                            "outcome": "success" if s else "timeout", "duration_s": 10.0,
                            "explorations": 2 * n, "dbms": i,
                            "task_switches": 1}
                           for i, (n, s) in enumerate(zip(counts, ok, strict=True))]}

    report = median_report([run(0, [40, 10, 7], [True] * 3), run(1, [50, 8, 6], [True] * 3),
                            run(2, [30, 12, 9], [True, False, True])])
    assert report["seeds"] == [0, 1, 2]
    assert [t["action_patterns"] for t in report["trials"]] == [40, 10, 7]
    assert [t["explorations"] for t in report["trials"]] == [80, 20, 14]
    assert [t["dbms"] for t in report["trials"]] == [0, 1, 2]
    assert report["per_seed"][1]["explorations"] == [100, 16, 12]
    assert [t["satisfied"] for t in report["trials"]] == [True, False, True]
    assert report["trials"][1]["satisfied_rate"] == pytest.approx(2 / 3)
    assert [p["plan_after"] for p in report["per_seed"]] == [{"s": 0}, {"s": 1}, {"s": 2}]


def test_the_command_prints_table_ii_or_one_json_document(monkeypatch, capsys,
                                                          short_run) -> None:
    calls = []

    def fake(config: Config, **kwargs: Any) -> dict[str, Any]:
        calls.append(kwargs)
        return short_run

    monkeypatch.setattr(experiment, "run_experiment", fake)
    assert main(["experiment", "plan", "--trials", "3", "--seed", str(SEED), "--json"]) == 0
    out = capsys.readouterr().out
    document = json.loads(out)
    assert [t["action_patterns"] for t in document["trials"]] == [
        t["action_patterns"] for t in short_run["trials"]]
    assert calls[-1]["trials"] == 3 and calls[-1]["seed"] == SEED and calls[-1]["seeds"] == 1
    assert main(["experiment", "plan", "--trials", "3"]) == 0
    text = capsys.readouterr().out
    assert text.startswith(f"Table II (seed {SEED})")
    assert "paper                 45     12      8" in text
    assert "explorations" in text
    assert "before learning:" in text and "after learning:" in text


@pytest.mark.parametrize(("args", "message"), [
    (["--trials", "0"], "--trials"), (["--trials", "101"], "--trials"),
    (["--seeds", "0"], "--seeds"), (["--seed", "-1"], "--seed"),
])
def test_bad_arguments_are_one_line(capsys, args: list[str], message: str) -> None:
    assert main(["experiment", "plan", *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("robotd: error: ") and message in err and err.count("\n") == 1


def test_the_seed_comes_from_the_config_unless_given(monkeypatch, tmp_path, short_run) -> None:
    calls: list[dict[str, Any]] = []
    monkeypatch.setattr(experiment, "run_experiment",
                        lambda config, **kwargs: calls.append(kwargs) or short_run)
    config = tmp_path / "seeded.toml"
    config.write_text("[run]\nseed = 7\n")
    assert main(["experiment", "plan", "--config", str(config), "--json"]) == 0
    assert main(["experiment", "plan", "--config", str(config), "--seed", "3", "--json"]) == 0
    assert main(["experiment", "plan", "--json"]) == 0  # the built-in [run] seed, 0
    assert [c["seed"] for c in calls] == [7, 3, 0]
