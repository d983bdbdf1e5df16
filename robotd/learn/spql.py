"""Shortest Path-based Q-Learning (SPQL, the paper's Fig. 3), and the variant robotd uses.

Each step does the Q-learning backup and records the transition in the long-term memory (LTM,
:mod:`robotd.learn.ltm`) and the reward of entering the next state
(:mod:`robotd.learn.rewards`).  When a reward exceeds ``reward_threshold``, the next state is a
goal ``g``; Dijkstra over the LTM finds the shortest path from every remembered state to the
goal, and the Q values of the (state, action) pairs on those paths are raised.  How, is the
``variant``:

``"path"`` (the default: it learns fastest, docs/learning.md has the measurements)
    Every goal seen so far is kept.  An edge costs ``-ln(gamma) - ln(reliability)``, so the
    shortest path from ``s`` is the most probable, least discounted way to a goal.  Then, in
    Dijkstra's order (nearest the goals first), every state on the tree has each action it has
    tried backed up through the LTM's model,
    ``Q(s, a) += eta [sum_s' p(s'|s, a) (R(s') + gamma max_a' Q(s', a')) - Q(s, a)]``,
    with ``p`` the edges' reliabilities, ``R`` the mean reward of entering ``s'`` and no future
    after a terminal ``s'``.  On a deterministic problem that sets every pair on the tree to
    ``R gamma^(hops-1)`` in one pass, where a Q-learning backup moves the reward one state per
    episode; on a noisy one it is the expected value, not the best case.  The other tried
    actions are backed up too (``sweep=True``) because the most probable path is not always
    the best policy in expectation: backing up only the tree's pair made that pair's value
    exact while its rivals kept their Q-learning underestimates, and on the slippery maze 6 of
    20 seeds then kept a worse route for 300 episodes (docs/learning.md has the figures).

``"bound"`` (measured, not recommended)
    The same tree, but ``Q(s, a)`` is raised (never lowered) a fraction ``eta`` toward the
    path's lower bound ``R gamma^(hops-1) prod(reliability)``, which counts every transition
    off the path as worth nothing.  As good on deterministic problems, poor on noisy ones.  A
    bound only for rewards that are 0 but at the goals (the common convention): step costs
    on the way are not in it, so with them it overestimates.

``"paper"`` (Fig. 3, literally)
    Shortest paths in hops to this goal; ``Q(s, a) <- (1 + eta) Q(s, a)`` on them.  A product
    cannot raise a value that is still 0, and from ``q_init = 0`` only the pairs Q-learning has
    already reached are > 0, so the boost sharpens what the backups found without spreading it.
    A safety clamp keeps repeated boosts below ``max reward / (1 - gamma)``, and a value the
    product would lower (a negative one, with step costs) is left as it is: the paper's
    rewards are positive, and a boost that lowers the path's values steers away from it.

(Fig. 3 prints the backup as ``Q += alpha [gamma max Q(s', .) - Q]``, without the reward;
with it a reward could never enter Q, so this is read as the usual ``r + gamma max Q``.)
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any, Literal

from robotd.learn.base import TabularLearner, check_int, check_number
from robotd.learn.codec import State, decode_state, encode_state
from robotd.learn.errors import LearnError
from robotd.learn.explore import Exploration
from robotd.learn.ltm import LTM, ShortestPaths
from robotd.learn.rewards import EntryRewards

Variant = Literal["path", "bound", "paper"]

#: the default ``eta`` of each variant
DEFAULT_ETA: dict[str, float] = {"path": 1.0, "bound": 1.0, "paper": 0.5}

#: hop cost standing in for -ln(0) when gamma = 0 (exp(-1000) is 0 in a double)
_MAX_HOP_COST = 1000.0


class SPQL(TabularLearner):
    """Shortest Path-based Q-Learning.

    Args:
        variant: ``"path"`` (model backup along the shortest paths; the default), ``"bound"``
            (raise toward the path's lower bound) or ``"paper"`` (multiply by ``1 + eta``).
        eta: the boost.  ``"path"``/``"bound"``: the fraction of the way to the path's value
            moved per pass, in (0, 1] (default 1: the value is what the model says, moving only
            part of the way just needs more passes).  ``"paper"``: the factor ``1 + eta``,
            >= 0 (default 0.5).
        reward_threshold: a reward above this makes its next state a goal (default 0.5, for
            the convention of reward 1 at the goal and 0 elsewhere).
        max_ltm_edges: the LTM's bound, >= 1 (default 20000: ~6 MB, and a pass over all of
            it within a few ticks' budget on the target; see the benchmark).
        reliability_weighted: cost edges by ``-ln(reliability)`` as well as by the discount
            (default True; the paper variant counts hops only).
        min_boost: paths worth less than this are not followed farther (default 1e-6: ~270
            hops at gamma = 0.95, and on certain edges), which bounds a pass on a huge memory.
        sweep: ``"path"`` backs up every action a state on the tree has tried (default True);
            False: only the tree's own pair.
        (others): as :class:`~robotd.learn.base.TabularLearner`.
    """

    kind = "spql"

    def __init__(self, n_actions: int, *, alpha: float = 0.1, gamma: float = 0.95,
                 epsilon: float = 0.1, seed: int | None = 0, exploration: Exploration = "epsilon",
                 temperature: float = 0.1, q_init: float = 0.0, variant: Variant = "path",
                 eta: float | None = None, reward_threshold: float = 0.5,
                 max_ltm_edges: int = 20000, reliability_weighted: bool = True,
                 min_boost: float = 1e-6, sweep: bool = True) -> None:
        super().__init__(n_actions, alpha=alpha, gamma=gamma, epsilon=epsilon, seed=seed,
                         exploration=exploration, temperature=temperature, q_init=q_init)
        if variant not in DEFAULT_ETA:
            raise LearnError(f"variant = {variant!r}: must be 'path', 'bound' or 'paper'")
        self.variant: Variant = variant
        if eta is None:
            eta = DEFAULT_ETA[variant]
        if variant == "paper":
            self.eta = check_number("eta", eta, lambda x: 0 <= x < math.inf,
                                    ">= 0 and finite for variant 'paper'")
        else:
            self.eta = check_number("eta", eta, lambda x: 0 < x <= 1,
                                    f"in (0, 1] for variant {variant!r}")
        self.reward_threshold = check_number("reward_threshold", reward_threshold,
                                             math.isfinite, "finite")
        self.max_ltm_edges = check_int("max_ltm_edges", max_ltm_edges, 1)
        if not isinstance(reliability_weighted, bool):
            raise LearnError(f"reliability_weighted = {reliability_weighted!r}: must be a bool")
        self.reliability_weighted = reliability_weighted
        if not isinstance(sweep, bool):
            raise LearnError(f"sweep = {sweep!r}: must be a bool")
        self.sweep = sweep
        self.min_boost = check_number("min_boost", min_boost, lambda x: 0 < x < 1, "in (0, 1)")
        self.ltm = LTM(self.max_ltm_edges)
        self.rewards = EntryRewards()
        self._goals: dict[State, None] = {}  # an ordered set: Dijkstra's ties stay seeded
        self._goals_added: list[State] | None = None
        #: shortest-path passes run, and the edges they examined (work, not undone)
        self.n_path_runs = 0
        self.n_relaxations = 0

    def params(self) -> dict[str, Any]:
        """The constructor's parameters."""
        return {**super().params(), "variant": self.variant, "eta": self.eta,
                "reward_threshold": self.reward_threshold, "max_ltm_edges": self.max_ltm_edges,
                "reliability_weighted": self.reliability_weighted, "min_boost": self.min_boost,
                "sweep": self.sweep}

    @property
    def goals(self) -> list[State]:
        """Every state a reward above the threshold was received on entering, oldest first."""
        return list(self._goals)

    # --- learning -----------------------------------------------------------------------------

    def _learn(self, state: State, action: int, reward: float, next_state: State,
               done: bool) -> None:
        self._backup(state, action, reward, next_state, done)
        self.ltm.add(state, action, next_state)
        self.rewards.add(next_state, reward, done)
        if reward > self.reward_threshold:
            if next_state not in self._goals:
                self._goals[next_state] = None
                if self._goals_added is not None:
                    self._goals_added.append(next_state)
            if self.variant == "paper":
                self._boost_paper(next_state)
            else:
                self._boost_paths()

    def _hop_cost(self) -> float:
        gamma = self.gamma
        return min(-math.log(gamma), _MAX_HOP_COST) if gamma > 0 else _MAX_HOP_COST

    def shortest_paths(self) -> ShortestPaths:
        """The shortest paths to every known goal (what the next pass of the boost will use).

        A goal's start cost makes ``exp(-cost)`` of a state ``k`` hops away
        ``R gamma^(k-1) prod(reliability)``: the reward comes on the last hop, which is not
        discounted.  A goal whose mean reward is not positive (a threshold below 0, a goal
        that stopped paying) starts at cost 0 for ``"path"``, whose backups use the real
        rewards, and is no goal at all for ``"bound"``: there is no positive value to raise
        anything toward.
        """
        hop_cost = self._hop_cost()
        sources: dict[State, float] = {}
        for goal in self._goals:
            mean = self.rewards.mean(goal)
            if mean > 0:
                sources[goal] = -math.log(mean) - hop_cost
            elif self.variant == "path":
                sources[goal] = 0.0
        if not sources:
            return ShortestPaths([], {}, {}, 0)
        return self.ltm.shortest_paths(sources, hop_cost, weighted=self.reliability_weighted,
                                       max_cost=-math.log(self.min_boost))

    def _boost_paths(self) -> None:
        paths = self.shortest_paths()
        self.n_path_runs += 1
        self.n_relaxations += paths.relaxations
        if self.variant == "bound":
            self._raise_to_bounds(paths)
            return
        table, eta, gamma, ltm, rewards = self._table, self.eta, self.gamma, self.ltm, \
            self.rewards
        mean, is_terminal, max_value = rewards.mean, rewards.is_terminal, table.max_value
        actions = range(self.n_actions)
        tree = paths.tree
        for state in paths.order:  # nearest the goals first: successors are done before
            edge = tree.get(state)
            if edge is None:
                continue  # a goal
            q_row: list[float] | None = None
            for action in actions if self.sweep else (edge[0],):
                outcomes = ltm.outcomes(state, action)
                if not outcomes:
                    continue  # never tried here: no model to back up through
                target = 0.0
                for probability, next_state in outcomes:
                    future = 0.0 if is_terminal(next_state) else gamma * max_value(next_state)
                    target += probability * (mean(next_state) + future)
                if q_row is None:
                    q_row, _ = table.rows(state)
                q_row[action] += eta * (target - q_row[action])
                self.n_updates += 1

    def _raise_to_bounds(self, paths: ShortestPaths) -> None:
        table, eta = self._table, self.eta
        for state in paths.order:
            edge = paths.tree.get(state)
            if edge is None:
                continue  # a goal
            action = edge[0]
            target = math.exp(-paths.cost[state])
            row = table.get(state)
            current = self.q_init if row is None else row[action]
            if target > current:
                q_row, _ = table.rows(state)
                q_row[action] = current + eta * (target - current)
                self.n_updates += 1

    def _boost_paper(self, goal: State) -> None:
        paths = self.ltm.shortest_paths({goal: 0.0}, hop_cost=1.0, weighted=False)
        self.n_path_runs += 1
        self.n_relaxations += paths.relaxations
        best_reward = max(self.rewards.mean(g) for g in self._goals)
        ceiling = max(best_reward, 0.0) / max(1.0 - self.gamma, 1e-3)
        factor = 1.0 + self.eta
        for state, (action, _) in paths.tree.items():
            q_row, _ = self._table.rows(state)
            # A boost raises or does nothing: (1 + eta) Q would lower a negative value (step
            # costs), steering the greedy policy off the very path it means to favour.
            boosted = min(factor * q_row[action], ceiling)
            if boosted > q_row[action]:
                q_row[action] = boosted
                self.n_updates += 1

    # --- episodes -----------------------------------------------------------------------------

    def _begin_extra(self) -> None:
        self.ltm.begin()
        self.rewards.begin()
        self._goals_added = []

    def _commit_extra(self) -> None:
        self.ltm.commit()
        self.rewards.commit()
        self._goals_added = None

    def _rollback_extra(self) -> None:
        self.ltm.rollback()
        self.rewards.rollback()
        for goal in self._goals_added or ():
            del self._goals[goal]
        self._goals_added = None

    # --- plain data ---------------------------------------------------------------------------

    def _export_extra(self) -> dict[str, Any]:
        added = set(self._goals_added or ())
        rewards, terminals = self.rewards.export()
        return {"ltm": self.ltm.export(),
                "goals": [encode_state(goal) for goal in self._goals if goal not in added],
                "rewards": rewards, "terminals": terminals}

    def _parse_extra(self, data: Mapping[str, Any]) -> Callable[[], None]:
        ltm = LTM.parse(data.get("ltm", []), self.n_actions)
        rewards = EntryRewards.parse(data.get("rewards", []), data.get("terminals", []))
        rows = data.get("goals", [])
        if not isinstance(rows, list):
            raise LearnError(f"goals: expected a list, got {type(rows).__name__}")
        goals = dict.fromkeys(decode_state(goal, f"goals[{i}]") for i, goal in enumerate(rows))

        def install() -> None:
            self.ltm.replace(ltm)
            self.rewards = rewards
            self._goals = goals

        return install
