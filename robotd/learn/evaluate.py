"""Exact evaluation of policies on a :class:`~robotd.learn.envs.DiscreteEnv`, and training runs.

"Near-optimal" in the benchmark means: the learner's greedy policy takes, in expectation, at
most ``1 + tolerance`` times the fewest expected steps from the start to the goal.  Both
figures are computed exactly from the environment's model (a linear solve, value iteration),
so a lucky rollout on a slippery floor cannot pass for a learned policy.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import field

import numpy as np

from robotd.learn.base import TabularLearner
from robotd.learn.envs import DiscreteEnv
from robotd.records import record


def optimal_steps(env: DiscreteEnv, tolerance: float = 1e-9) -> float:
    """The fewest expected steps from the start to a terminal state (value iteration)."""
    states = env.states()
    steps = dict.fromkeys(states, 0.0)
    for _ in range(100_000):
        change = 0.0
        for state in states:
            best = min(1.0 + sum(p * (0.0 if done else steps[s2])
                                 for p, s2, _, done in env.transitions(state, action))
                       for action in range(env.n_actions))
            change = max(change, abs(best - steps[state]))
            steps[state] = best
        if change < tolerance:
            break
    return steps[env.start]


def policy_steps(env: DiscreteEnv, policy: Callable[[int], int]) -> float:
    """The expected steps from the start to a terminal state under ``policy`` (inf: never)."""
    # The states the policy can reach, and where each goes.
    outcomes: dict[int, list[tuple[float, int, bool]]] = {}
    frontier = [env.start]
    while frontier:
        state = frontier.pop()
        if state in outcomes:
            continue
        outcomes[state] = [(p, s2, done) for p, s2, _, done in
                           env.transitions(state, policy(state)) if p > 0]
        frontier.extend(s2 for _, s2, done in outcomes[state] if not done)
    # Every one of them must still reach the goal, or the expected time is infinite.
    finishing = {state for state, outs in outcomes.items() if any(done for *_, done in outs)}
    grew = True
    while grew:
        grew = False
        for state, outs in outcomes.items():
            if state not in finishing and any(s2 in finishing for _, s2, _ in outs):
                finishing.add(state)
                grew = True
    if len(finishing) < len(outcomes):
        return math.inf
    index = {state: i for i, state in enumerate(outcomes)}
    matrix = np.eye(len(index))
    for state, outs in outcomes.items():
        for p, s2, done in outs:
            if not done:
                matrix[index[state], index[s2]] -= p
    steps = np.linalg.solve(matrix, np.ones(len(index)))
    return float(steps[index[env.start]])


def run_episode(env: DiscreteEnv, agent: TabularLearner, max_steps: int,
                seed: int | None = None) -> int:
    """One learning episode (until the goal or ``max_steps``); returns the steps taken."""
    state = env.reset(seed=seed)
    for step in range(1, max_steps + 1):
        action = agent.act(state)
        next_state, reward, done = env.step(action)
        agent.update(state, action, reward, next_state, done)
        if done:
            return step
        state = next_state
    return max_steps


@record
class Run:
    """One learner's training on one problem, to near-optimality (or the episode limit).

    ``episodes`` is the first episode after which the greedy policy was near-optimal and stayed
    so for ``stable`` evaluations in a row (None: never within ``max_episodes``); the other
    figures are the totals up to the end of that episode (or of the run).
    """

    episodes: int | None
    env_steps: int
    value_updates: int
    cpu_s: float
    curve: list[int] = field(default_factory=list)  # steps of each episode


def train(env: DiscreteEnv, agent: TabularLearner, *, max_episodes: int, max_steps: int,
          tolerance: float = 0.1, stable: int = 3, optimum: float | None = None,
          seed: int = 0) -> Run:
    """Train ``agent`` on ``env`` episode by episode, evaluating its greedy policy after each."""
    if optimum is None:
        optimum = optimal_steps(env)
    limit = optimum * (1.0 + tolerance)
    cpu_s = 0.0
    env_steps = 0
    curve: list[int] = []
    first_good: int | None = None
    at_first_good = (0, 0, 0.0)
    env.reset(seed=seed)
    for episode in range(1, max_episodes + 1):
        started = time.process_time()
        steps = run_episode(env, agent, max_steps)
        cpu_s += time.process_time() - started
        env_steps += steps
        curve.append(steps)
        if policy_steps(env, agent.greedy) <= limit:
            if first_good is None:
                first_good, at_first_good = episode, (env_steps, agent.n_updates, cpu_s)
            if episode - first_good + 1 >= stable:
                return Run(first_good, *at_first_good, curve=curve)
        else:
            first_good = None
    return Run(None, env_steps, agent.n_updates, cpu_s, curve=curve)
