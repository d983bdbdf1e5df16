"""Benchmark of the ASM tick: ``brain.step`` on observations recorded from the simulator.

``run(quick)`` first records the observations of a simulated run of the plan experiment's
scenario (the real pipeline: rendering, vision, grid filters), with the designed plan in run
mode, so that the box, the goal and the charger come and go as they do in a trial.  Then, in
one process and side by side (every configuration in turn within each repeat, so machine
noise falls on all alike), it replays them through:

* ``tick learned``: the whole ASM tick of a brain whose plan holds learned DBM trees (the
  designed trees of both tasks, as large as Fig. 13(b)), in run mode: percept, perception
  filters, Eq. 1 and Eq. 2, the action pattern layer; the target is <= 0.2 ms here;
* ``tick innate``: the same with the innate plan (no DBMs; failures idle in run mode);
* ``tick learning``: the learned plan in learn mode (plan failures explore, SPQL updates);
* ``plan``: Eq. 1 and Eq. 2 alone (``ReactivePlan.evaluate``) on the recorded filter values;
* ``filters``: the percept and the perception filter values alone.

Reported: microseconds per tick, the median over repeats, and each row's ratio to
``tick learned``.  ``format_table(result)`` renders it; ``python -m robotd.bench.asm``
prints it (``--quick`` for a smoke run).
"""

from __future__ import annotations

import statistics
import sys
import time
from collections.abc import Callable
from typing import Any

from robotd.asm.brain import AsmBrain
from robotd.asm.percept import Percept
from robotd.asm.types import Observation
from robotd.config import Config, with_overrides

TARGET_TICK_MS = 0.2


def _config(plan: str) -> Config:
    return with_overrides(Config(), learn={"learner": "hand"}, asm={"plan": plan},
                          run={"seed": 1})


def record_observations(sim_s: float, seed: int = 1) -> list[Observation]:
    """The observations of ``sim_s`` simulated seconds of the plan experiment's scenario."""
    from robotd.experiments.episodes import SimRunner
    from robotd.experiments.plan import Scenario

    scenario = Scenario(drain=40.0)  # charging quickly, so the box task comes in too
    config = _config("designed")
    brain = AsmBrain(config, mode="run", seed=seed)
    observations: list[Observation] = []
    with SimRunner(config, brain, hal_url=scenario.url(config, seed)) as runner:
        assert runner.pipeline is not None and runner.hal.arena is not None
        runner.hal.arena.reset(options=scenario.options())
        runner.pipeline.reset_episode()
        clock, period = runner.clock, config.tick.period_s
        start = clock.monotonic()
        while clock.monotonic() - start < sim_s:
            now = clock.monotonic()
            sensed = runner.pipeline.sense_and_decide(now)
            observations.append(sensed.observation)
            runner.pipeline.act(sensed.command)
            clock.sleep_until(now + period)
    return observations


def _brain(plan: str, mode: str) -> AsmBrain:
    brain = AsmBrain(_config("designed"), mode=mode, seed=1)
    if plan == "innate":
        brain.plan.load_trees({s.name: [] for s in brain.plan.sbms})
    return brain


def _time_per_item(function: Callable[[Any], object], items: list[Any]) -> float:
    start = time.perf_counter()
    for item in items:
        function(item)
    return (time.perf_counter() - start) / len(items) * 1e6


def run(quick: bool = False) -> dict[str, Any]:
    """Measure; see the module docstring.  Medians of microseconds per tick, and ratios."""
    observations = record_observations(40.0 if quick else 240.0)
    repeats = 3 if quick else 9
    filters = _brain("learned", "run").filters

    def perceive(obs: Observation) -> dict[str, float]:
        percept = Percept.from_observation(obs)
        return {name: f.value(percept) for name, f in filters.items()}

    filter_values = [perceive(obs) for obs in observations]
    plan = _brain("learned", "run").plan
    drives = {"push": 0.5, "battery": 0.6}

    def evaluate(values: dict[str, float]) -> object:
        return plan.evaluate(drives, values, {k for k, v in values.items() if v >= 0.5})

    samples: dict[str, list[float]] = {name: [] for name in
                                       ("tick learned", "tick innate", "tick learning",
                                        "plan", "filters")}
    for _ in range(repeats):
        for name, plan_kind, mode in (("tick learned", "learned", "run"),
                                      ("tick innate", "innate", "run"),
                                      ("tick learning", "learned", "learn")):
            brain = _brain(plan_kind, mode)
            samples[name].append(_time_per_item(brain.step, observations))
        samples["plan"].append(_time_per_item(evaluate, filter_values))
        samples["filters"].append(_time_per_item(perceive, observations))
    medians = {name: statistics.median(values) for name, values in samples.items()}
    base = medians["tick learned"]
    return {
        "ticks": len(observations),
        "repeats": repeats,
        "us_per_tick": {name: round(value, 2) for name, value in medians.items()},
        "ratio": {name: round(value / base, 3) for name, value in medians.items()},
        "target_ms": TARGET_TICK_MS,
        "within_target": base / 1000.0 <= TARGET_TICK_MS,
    }


def format_table(result: dict[str, Any]) -> str:
    """The result as a small table for a terminal."""
    lines = [f"ASM tick on {result['ticks']} recorded observations, median of "
             f"{result['repeats']} repeats",
             f"  {'row':14s} {'us/tick':>9s} {'ratio':>7s}"]
    for name, value in result["us_per_tick"].items():
        lines.append(f"  {name:14s} {value:9.1f} {result['ratio'][name]:7.2f}")
    verdict = "within" if result["within_target"] else "OVER"
    lines.append(f"  target: tick learned <= {result['target_ms']} ms ({verdict})")
    return "\n".join(lines)


if __name__ == "__main__":
    print(format_table(run(quick="--quick" in sys.argv[1:])))
