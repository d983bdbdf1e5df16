"""The tabular benchmark's pieces, run small (the full run is bench/tabular.py)."""

from __future__ import annotations

import json

from robotd.bench import learning
from robotd.learn.envs import Chain, GridWorld


def test_compare_gives_one_row_per_problem_and_learner():
    envs = [Chain(6, name="chain-6"), GridWorld(["S..", "..G"], name="tiny")]
    rows = learning._compare(learning.LEARNERS, seeds=2, max_episodes=30, envs=envs)
    assert [(r["env"], r["learner"]) for r in rows] == [
        (env.name, name) for env in envs for name in learning.LEARNERS]
    for row in rows:
        assert row["runs"] == 2 and 0 <= row["reached"] <= 2
        assert row["episodes"] is None or 1 <= row["episodes"] <= 30
        assert row["env_steps"] > 0 and row["value_updates"] > 0 and row["cpu_ms"] >= 0
    spql = next(r for r in rows if r["env"] == "tiny" and r["learner"] == "spql")
    assert spql["episodes"] == 1


def test_dijkstra_section_measures_a_full_memory():
    figures = learning._dijkstra(600, repeats=2)
    assert figures["edges"] == 600
    assert figures["states_reached"] > 50 and figures["relaxations"] >= 600
    # Times are reported, not compared: a test asserts behaviour, the bench reports figures.
    assert figures["dijkstra_ms"] > 0 and figures["boost_ms"] > 0


def test_format_table_renders_a_result_and_the_result_is_json():
    result = {
        "settings": {"seeds": 2, "max_episodes": 30, "max_steps": 100, "tolerance": 0.1,
                     "stable": 3, "quick": True},
        "tabular": learning._compare({"spql": learning.LEARNERS["spql"]}, 1, 5,
                                     [Chain(4, name="c4")]),
        "variants": [{"env": "c4", "learner": "never", "optimal_steps": 3.0, "episodes": None,
                      "reached": 0, "runs": 1, "env_steps": 10.0, "value_updates": 10.0,
                      "cpu_ms": 0.1}],
        "dijkstra": learning._dijkstra(200, repeats=1),
        "step_us": learning._step_cost(200, repeats=1),
        "table_us": learning._table_backends(200, repeats=1),
        "wall_s": 1.0,
    }
    text = learning.format_table(result)
    assert "c4 (optimum 3.0 steps)" in text and ">30" in text and "Dijkstra" in text
    assert json.loads(json.dumps(result, allow_nan=False)) == result
