"""Learning curves for the bench's plot: steps per episode of each learner, same seeds.

The learning section (:mod:`robotd.bench.learning`) reports episodes-to-near-optimal and the
work spent; the plot also shows *how* each learner gets there.  :func:`learning_curves` trains
each learner of :data:`robotd.bench.learning.LEARNERS` (their default settings) for a fixed
number of episodes on one standard problem with the same seeds, and returns the median over
the seeds of the steps of each episode.
"""

from __future__ import annotations

import statistics
from typing import Any

MAX_STEPS = 20_000  # per episode, as in the learning section


def learning_curves(env_name: str = "four-rooms", *, episodes: int = 40,
                    seeds: int = 5) -> dict[str, Any]:
    """Median steps per episode, per learner (see the module docstring)."""
    from robotd.bench.learning import LEARNERS
    from robotd.learn.envs import standard_envs
    from robotd.learn.evaluate import optimal_steps, run_episode

    env = next((e for e in standard_envs() if e.name == env_name), None)
    if env is None:
        raise ValueError(f"no standard problem named {env_name!r}")
    curves: dict[str, list[float]] = {}
    for name, make in LEARNERS.items():
        runs: list[list[int]] = []
        for seed in range(seeds):
            agent = make(env.n_actions, seed)
            env.reset(seed=seed)
            runs.append([run_episode(env, agent, MAX_STEPS) for _ in range(episodes)])
        curves[name] = [float(statistics.median(column)) for column in zip(*runs, strict=True)]
    return {"env": env_name, "optimal_steps": optimal_steps(env), "seeds": seeds,
            "episodes": episodes, "steps": curves}
