"""Build the tabular learner the config names, for one action pattern or for the plan."""

from __future__ import annotations

from typing import Any

from robotd.config import LearnConfig
from robotd.errors import ConfigError
from robotd.learn import SPQL, DynaQ, LearnError, QLearning
from robotd.learn.base import TabularLearner


def make_learner(config: LearnConfig, n_actions: int, *, seed: int,
                 kind: str | None = None) -> TabularLearner:
    """A learner of ``kind`` (default: the configured one) with the configured parameters."""
    kind = kind or config.learner
    common: dict[str, Any] = {"alpha": config.alpha, "gamma": config.gamma,
                              "epsilon": config.epsilon, "seed": seed,
                              "exploration": config.exploration,
                              "temperature": config.temperature}
    if config.q_init is not None:
        common["q_init"] = config.q_init
    try:
        if kind == "spql":
            extra: dict[str, Any] = {"variant": config.spql_variant, "sweep": config.spql_sweep,
                                     "reward_threshold": config.reward_threshold,
                                     "max_ltm_edges": config.max_ltm_edges}
            if config.eta is not None:
                extra["eta"] = config.eta
            return SPQL(n_actions, **common, **extra)
        if kind == "dyna":
            return DynaQ(n_actions, **common, planning_steps=config.planning_steps)
        if kind == "q":
            return QLearning(n_actions, **common)
    except LearnError as exc:
        raise ConfigError(f"[learn] {exc}") from None
    raise ConfigError(f"[learn] learner = {kind!r}: no such learner")
