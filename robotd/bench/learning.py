"""Benchmark of the tabular learners: episodes, steps, value updates and CPU to near-optimal.

``run(quick)`` measures, in one process and side by side (every seed runs every learner in
turn, so machine noise falls on all of them alike):

* ``tabular``: on each problem of :func:`robotd.learn.envs.standard_envs`, for Q-learning,
  SPQL (the default variant) and Dyna-Q with the same seeds, the medians over the seeds of the
  episodes until the greedy policy is near-optimal (expected steps within 10 % of the optimum,
  computed exactly, for 3 evaluations in a row), and of the environment steps, value updates
  and CPU time spent until then.  A run that never got there counts as infinitely many
  episodes (and its totals at the episode limit).
* ``variants``: the same for SPQL's variants and settings (the evidence for the default).
* ``dijkstra``: one shortest-path pass over an LTM of 10k edges, and SPQL's whole boost, ms.
* ``step``: microseconds per ``act`` + ``update`` of each learner.
* ``table``: a Q-learning backup on dict-of-list rows against dict-of-numpy-array rows.

``format_table(result)`` renders it for a terminal; ``bench/tabular.py`` prints it.
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from robotd.learn import SPQL, DynaQ, QLearning, TabularLearner
from robotd.learn.envs import DiscreteEnv, GridWorld, standard_envs
from robotd.learn.evaluate import optimal_steps, train

Factory = Callable[[int, int], TabularLearner]  # (n_actions, seed) -> learner

#: the learners of the main table
LEARNERS: dict[str, Factory] = {
    "q-learning": lambda n, seed: QLearning(n_actions=n, seed=seed),
    "spql": lambda n, seed: SPQL(n_actions=n, seed=seed),
    "dyna-q": lambda n, seed: DynaQ(n_actions=n, seed=seed),
}

#: SPQL's variants and settings, against the default
VARIANTS: dict[str, Factory] = {
    "spql (path, default)": lambda n, seed: SPQL(n_actions=n, seed=seed),
    "path, eta=0.5": lambda n, seed: SPQL(n_actions=n, seed=seed, eta=0.5),
    "path, hops only": lambda n, seed: SPQL(n_actions=n, seed=seed, reliability_weighted=False),
    "path, tree pair only": lambda n, seed: SPQL(n_actions=n, seed=seed, sweep=False),
    "path, q_init=0.01": lambda n, seed: SPQL(n_actions=n, seed=seed, q_init=0.01),
    "bound": lambda n, seed: SPQL(n_actions=n, seed=seed, variant="bound"),
    "paper, eta=0.5": lambda n, seed: SPQL(n_actions=n, seed=seed, variant="paper"),
    "paper, eta=0.1": lambda n, seed: SPQL(n_actions=n, seed=seed, variant="paper", eta=0.1),
    "paper, q_init=0.01": lambda n, seed: SPQL(n_actions=n, seed=seed, variant="paper",
                                               q_init=0.01),
}

TOLERANCE = 0.1  # near-optimal: expected steps within 10 % of the optimum
STABLE = 3  # ... for this many evaluations in a row
MAX_STEPS = 20_000  # per episode (a time limit, not a terminal state)


def _median(values: list[float]) -> float:
    return float(statistics.median(values))


def _compare(factories: dict[str, Factory], seeds: int, max_episodes: int,
             envs: list[DiscreteEnv]) -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = []
    for env in envs:
        optimum = optimal_steps(env)
        runs: dict[str, list[Any]] = {name: [] for name in factories}
        for seed in range(seeds):
            for name, make in factories.items():
                agent = make(env.n_actions, seed)
                runs[name].append(train(env, agent, max_episodes=max_episodes,
                                        max_steps=MAX_STEPS, tolerance=TOLERANCE,
                                        stable=STABLE, optimum=optimum, seed=seed))
        for name, results in runs.items():
            episodes = _median([math.inf if r.episodes is None else float(r.episodes)
                                for r in results])
            rows.append({
                "env": env.name, "learner": name, "optimal_steps": optimum,
                # None: the median run never got there (JSON has no infinity)
                "episodes": None if math.isinf(episodes) else episodes,
                "reached": sum(r.episodes is not None for r in results), "runs": len(results),
                "env_steps": _median([r.env_steps for r in results]),
                "value_updates": _median([r.value_updates for r in results]),
                "cpu_ms": _median([r.cpu_s * 1e3 for r in results]),
            })
    return rows


def _big_ltm_agent(n_edges: int, seed: int) -> tuple[SPQL, int]:
    """An SPQL agent whose LTM holds ``n_edges`` edges of a noisy grid, and its goal."""
    side = max(2, math.isqrt(n_edges // 6))  # ~1.6 successors per (s, a) at slip 0.2
    env = GridWorld(["S" + "." * (side - 1), *["." * side] * (side - 2), "." * (side - 1) + "G"],
                    slip=0.2, seed=seed)
    agent = SPQL(n_actions=4, seed=seed, max_ltm_edges=2 * n_edges)  # no eviction here
    rng = np.random.default_rng(seed)
    states = env.states()
    # Random transitions from the model until the memory is full; the goal's reward last.
    while len(agent.ltm) < n_edges:
        for state in rng.choice(states, 64).tolist():
            action = int(rng.integers(4))
            outcomes = env.transitions(state, action)
            pick = rng.choice(len(outcomes), p=[p for p, *_ in outcomes])
            _, next_state, reward, done = outcomes[pick]
            if len(agent.ltm) >= n_edges:
                break
            if done:  # into the goal: remembered, but the boost is timed apart below
                agent.ltm.add(state, action, next_state)
            else:
                agent.update(state, action, reward, next_state, False)
    return agent, env.goal


def _dijkstra(n_edges: int, repeats: int) -> dict[str, Any]:
    agent, goal = _big_ltm_agent(n_edges, seed=1)
    # Make the goal known without running the boost, then time the pieces on their own.
    agent.rewards.add(goal, 1.0, True)
    agent._goals[goal] = None  # the bench reaches in: it times what update() would run
    paths_ms, boost_ms = [], []
    for _ in range(repeats):
        started = time.perf_counter()
        paths = agent.shortest_paths()
        paths_ms.append((time.perf_counter() - started) * 1e3)
        started = time.perf_counter()
        agent._boost_paths()
        boost_ms.append((time.perf_counter() - started) * 1e3)
    export_ms, load_ms = [], []
    for _ in range(max(3, repeats // 4)):
        started = time.perf_counter()
        data = agent.state_dict()
        export_ms.append((time.perf_counter() - started) * 1e3)
        fresh = SPQL(n_actions=4, max_ltm_edges=2 * n_edges)
        started = time.perf_counter()
        fresh.load_state_dict(data)
        load_ms.append((time.perf_counter() - started) * 1e3)
    return {"edges": len(agent.ltm), "states_reached": len(paths.order),
            "relaxations": paths.relaxations, "dijkstra_ms": _median(paths_ms),
            "boost_ms": _median(boost_ms), "state_dict_ms": _median(export_ms),
            "load_ms": _median(load_ms)}


def _interleaved(candidates: dict[str, Callable[[], None]], repeats: int,
                 per_call: int) -> dict[str, float]:
    """Median microseconds per unit of each candidate, repeats interleaved (noise is shared)."""
    times: dict[str, list[float]] = {name: [] for name in candidates}
    for _ in range(repeats):
        for name, candidate in candidates.items():
            started = time.process_time()
            candidate()
            times[name].append((time.process_time() - started) / per_call * 1e6)
    return {name: _median(values) for name, values in times.items()}


def _step_cost(steps: int, repeats: int) -> dict[str, float]:
    """Microseconds per act + update, on a fixed random walk of a 10 x 10 grid (no env cost)."""
    env = GridWorld(["S" + "." * 9, *["." * 10] * 8, "." * 9 + "G"])
    rng = np.random.default_rng(0)
    walk: list[tuple[int, int, int]] = []
    state = env.start
    for action in rng.integers(4, size=steps).tolist():
        next_state = env.transitions(state, action)[0][1]
        walk.append((state, action, next_state))
        state = next_state if next_state != env.goal else env.start

    def stepper(make: Factory) -> Callable[[], None]:
        def run_walk() -> None:
            agent = make(4, 0)
            for state, action, next_state in walk:
                agent.act(state)
                agent.update(state, action, 0.0, next_state, False)
        return run_walk

    return _interleaved({name: stepper(make) for name, make in LEARNERS.items()}, repeats,
                        steps)


def _table_backends(steps: int, repeats: int) -> dict[str, float]:
    """Q-learning backups on dict-of-list rows vs dict-of-numpy rows (us per backup)."""
    rng = np.random.default_rng(0)
    walk = list(zip(rng.integers(100, size=steps).tolist(), rng.integers(4, size=steps).tolist(),
                    rng.integers(100, size=steps).tolist(), strict=True))

    def on_lists() -> None:
        table: dict[int, list[float]] = {s: [0.0] * 4 for s in range(100)}
        for state, action, next_state in walk:
            row = table[state]
            row[action] += 0.1 * (0.95 * max(table[next_state]) - row[action])

    def on_numpy_rows() -> None:
        table: dict[int, np.ndarray] = {s: np.zeros(4) for s in range(100)}
        for state, action, next_state in walk:
            row = table[state]
            row[action] += 0.1 * (0.95 * table[next_state].max() - row[action])

    def on_dense_array() -> None:
        table = np.zeros((100, 4))
        for state, action, next_state in walk:
            table[state, action] += 0.1 * (0.95 * table[next_state].max()
                                           - table[state, action])

    return _interleaved({"dict of lists": on_lists, "dict of numpy rows": on_numpy_rows,
                         "dense numpy array": on_dense_array}, repeats, steps)


def run(quick: bool) -> dict[str, Any]:
    """All the figures; ``quick`` uses fewer seeds, episodes and repeats (a smoke run)."""
    seeds, max_episodes, repeats = (5, 100, 5) if quick else (20, 300, 21)
    envs = standard_envs()
    started = time.perf_counter()
    result: dict[str, Any] = {
        "settings": {"seeds": seeds, "max_episodes": max_episodes, "max_steps": MAX_STEPS,
                     "tolerance": TOLERANCE, "stable": STABLE, "quick": quick},
        "tabular": _compare(LEARNERS, seeds, max_episodes, envs),
        "variants": _compare(VARIANTS, seeds, max_episodes, envs),
        "dijkstra": _dijkstra(10_000, repeats),
        "step_us": _step_cost(10_000, 3 if quick else 9),
        "table_us": _table_backends(10_000, 3 if quick else 9),
    }
    result["wall_s"] = time.perf_counter() - started
    return result


def _format_rows(rows: list[dict[str, Any]], max_episodes: int) -> list[str]:
    lines = [f"{'problem':<15}{'learner':<22}{'episodes':>9}{'reached':>9}{'env steps':>11}"
             f"{'updates':>10}{'CPU ms':>9}"]
    env = None
    for row in rows:
        if row["env"] != env:
            env = row["env"]
            lines.append(f"{env} (optimum {row['optimal_steps']:.1f} steps)")
        episodes = f">{max_episodes}" if row["episodes"] is None else f"{row['episodes']:g}"
        lines.append(f"{'':<15}{row['learner']:<22}{episodes:>9}"
                     f"{row['reached']:>5}/{row['runs']:<3}{row['env_steps']:>11.0f}"
                     f"{row['value_updates']:>10.0f}{row['cpu_ms']:>9.1f}")
    return lines


def format_table(result: dict[str, Any]) -> str:
    """The figures of :func:`run` as text tables."""
    settings = result["settings"]
    lines = [f"Tabular learners: medians over {settings['seeds']} seeds (same seeds for every "
             f"learner); near-optimal = expected steps within {settings['tolerance']:.0%} of "
             f"the optimum, {settings['stable']} evaluations in a row; totals until then",
             ""]
    lines += _format_rows(result["tabular"], settings["max_episodes"])
    lines += ["", "SPQL variants (same seeds)", ""]
    lines += _format_rows(result["variants"], settings["max_episodes"])
    d = result["dijkstra"]
    lines += ["", f"Shortest-path pass over an LTM of {d['edges']} edges "
                  f"({d['states_reached']} states reached, {d['relaxations']} relaxations): "
                  f"Dijkstra {d['dijkstra_ms']:.1f} ms, whole boost {d['boost_ms']:.1f} ms "
                  f"(medians); state_dict {d['state_dict_ms']:.0f} ms, load "
                  f"{d['load_ms']:.0f} ms"]
    step, table = result["step_us"], result["table_us"]
    lines.append("Per step (act + update, medians): " + ", ".join(
        f"{name} {us:.1f} us" for name, us in step.items())
        + f"; Dyna-Q / SPQL = {step['dyna-q'] / step['spql']:.1f}x")
    base = table["dict of lists"]
    lines.append("One Q backup on (medians): " + ", ".join(
        f"{name} {us:.2f} us ({us / base:.1f}x)" for name, us in table.items()))
    lines.append(f"(measured in {result['wall_s']:.0f} s)")
    return "\n".join(lines)
