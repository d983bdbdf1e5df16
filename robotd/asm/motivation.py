"""Behaviour motivations: SBMs that pick the task (Eq. 1), DBM trees that pick the pattern (Eq. 2).

Static behaviour motivations (SBM) link a task to its context: each is valued by

    V_SBM_i(t+1) = sum_j IS_j(t) + sum_k PF_k(t) - sum_l V_SBM_l(t) I_il + w_i V_DBM_m(t)   (1)

with the internal states (drives) ``IS_j`` and perception filters ``PF_k`` it relates to, the
inhibitory gains ``I_il`` by which the other SBMs ``l`` of its level suppress it, and the
feedback of its best DBM ``m`` (the highest-valued DBM under it whose stimulus is present)
weighted by ``w_i``.  Values are clamped at zero (a motivation is never negative).  The SBM of
highest value is the task.  Mutual inhibition makes the choice sticky: the winner suppresses
the others, so a drive must rise well past the switching point before it takes over, and fall
well below it before it lets go (hysteresis).

Dynamic behaviour motivations (DBM) link a stimulus (a perception filter) with an action
pattern.  They form trees under each SBM; a DBM is valued by

    V_DBM_i = V_DBM_parent + V_PF_i - epsilon                                             (2)

(the parent of a top-level DBM is its SBM), so a DBM deeper in a learned sequence, whose
stimuli along the way are present, outranks a shallow one.  The highest-valued DBM whose
perception filter is released fires its action pattern.

A plan is plain data (:meth:`ReactivePlan.to_plain`), loaded from the config's defaults and
from the learned tables, and printed by ``robotd plan show``.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

DBM_EPSILON = 0.001  # the paper's example value of the constant of Eq. 2


@dataclass
class DBM:
    """A dynamic behaviour motivation: when ``pf`` is released, fire ``pattern``."""

    pf: str
    pattern: str
    reliability: float = 0.0
    count: int = 0
    children: list[DBM] = field(default_factory=list)
    value: float = 0.0  # Eq. 2, as last evaluated

    def walk(self, depth: int = 0) -> Iterator[tuple[int, DBM]]:
        """This node and its descendants, depth first, with their depths."""
        yield depth, self
        for child in self.children:
            yield from child.walk(depth + 1)

    def to_plain(self) -> dict[str, Any]:
        """Plain data (the value is transient and not kept)."""
        return {"pf": self.pf, "action_pattern": self.pattern,
                "reliability": float(self.reliability), "count": int(self.count),
                "children": [c.to_plain() for c in self.children]}

    @classmethod
    def from_plain(cls, data: Mapping[str, Any]) -> DBM:
        """The inverse of :meth:`to_plain`."""
        return cls(str(data["pf"]), str(data["action_pattern"]),
                   float(data.get("reliability", 0.0)), int(data.get("count", 0)),
                   [cls.from_plain(c) for c in data.get("children", [])])


@dataclass
class SBM:
    """A static behaviour motivation: one task, its drives, filters, gains and DBM tree."""

    name: str
    drives: tuple[str, ...]
    filters: tuple[str, ...]
    goal: str  # the perception filter that means the task is done
    inhibition: dict[str, float] = field(default_factory=dict)  # l -> I_il
    feedback_weight: float = 0.3  # w_i
    dbms: list[DBM] = field(default_factory=list)
    value: float = 0.0  # Eq. 1, as last evaluated

    def all_dbms(self) -> Iterator[tuple[int, DBM, DBM | None]]:
        """(depth, node, parent) for every DBM under this SBM."""
        stack: list[tuple[int, DBM, DBM | None]] = [(0, d, None) for d in reversed(self.dbms)]
        while stack:
            depth, node, parent = stack.pop()
            yield depth, node, parent
            stack.extend((depth + 1, c, node) for c in reversed(node.children))

    def find(self, pf: str, pattern: str) -> DBM | None:
        """The DBM linking ``pf`` to ``pattern`` anywhere in the tree, if there is one."""
        for _, node, _ in self.all_dbms():
            if node.pf == pf and node.pattern == pattern:
                return node
        return None

    def to_plain(self) -> dict[str, Any]:
        """Plain data."""
        return {"name": self.name, "drives": list(self.drives), "filters": list(self.filters),
                "goal": self.goal, "inhibition": dict(self.inhibition),
                "feedback_weight": self.feedback_weight,
                "dbms": [d.to_plain() for d in self.dbms]}

    @classmethod
    def from_plain(cls, data: Mapping[str, Any]) -> SBM:
        """The inverse of :meth:`to_plain`."""
        return cls(str(data["name"]), tuple(data["drives"]), tuple(data["filters"]),
                   str(data["goal"]), {str(k): float(v) for k, v in data["inhibition"].items()},
                   float(data["feedback_weight"]),
                   [DBM.from_plain(d) for d in data.get("dbms", [])])


@dataclass(frozen=True, slots=True)
class Selection:
    """The outcome of one evaluation: the task, and the DBM to fire (None: no DBM applies)."""

    task: SBM
    dbm: DBM | None
    released: tuple[str, ...]


class ReactivePlan:
    """The SBMs of one level and their DBM trees, evaluated by Eq. 1 and Eq. 2."""

    def __init__(self, sbms: list[SBM], *, epsilon: float = DBM_EPSILON) -> None:
        if not sbms:
            raise ValueError("a plan needs at least one SBM")
        names = [s.name for s in sbms]
        if len(set(names)) != len(names):
            raise ValueError(f"duplicate SBM names in {names}")
        self.sbms = sbms
        self.epsilon = epsilon

    def sbm(self, name: str) -> SBM:
        """The SBM of that name."""
        for sbm in self.sbms:
            if sbm.name == name:
                return sbm
        raise KeyError(f"no SBM {name!r}")

    def evaluate(self, drives: Mapping[str, float], pf_values: Mapping[str, float],
                 released: frozenset[str]) -> Selection:
        """One step of Eq. 1 for every SBM, then Eq. 2 under the winner."""
        previous = {s.name: s.value for s in self.sbms}
        best_dbm_value = {s.name: self._value_dbms(s, pf_values, released) for s in self.sbms}
        for sbm in self.sbms:
            value = sum(drives.get(j, 0.0) for j in sbm.drives)
            value += sum(pf_values.get(k, 0.0) for k in sbm.filters)
            value -= sum(previous[other] * gain for other, gain in sbm.inhibition.items()
                         if other in previous)
            value += sbm.feedback_weight * best_dbm_value[sbm.name]
            sbm.value = max(0.0, value)
        task = max(self.sbms, key=lambda s: s.value)
        self._value_dbms(task, pf_values, released)
        chosen: DBM | None = None
        for _, node, _ in task.all_dbms():
            if node.pf in released and (chosen is None or node.value > chosen.value or (
                    node.value == chosen.value and node.reliability > chosen.reliability)):
                chosen = node
        return Selection(task, chosen, tuple(sorted(released)))

    def _value_dbms(self, sbm: SBM, pf_values: Mapping[str, float],
                    released: frozenset[str]) -> float:
        """Eq. 2 down the tree; returns the best value among released DBMs (0 if none)."""
        best = 0.0
        stack: list[tuple[DBM, float]] = [(d, sbm.value) for d in sbm.dbms]
        while stack:
            node, parent_value = stack.pop()
            node.value = parent_value + pf_values.get(node.pf, 0.0) - self.epsilon
            if node.pf in released:
                best = max(best, node.value)
            stack.extend((c, node.value) for c in node.children)
        return best

    def to_plain(self) -> dict[str, Any]:
        """Plain data: the whole plan."""
        return {"epsilon": self.epsilon, "sbms": [s.to_plain() for s in self.sbms]}

    @classmethod
    def from_plain(cls, data: Mapping[str, Any]) -> ReactivePlan:
        """The inverse of :meth:`to_plain`."""
        return cls([SBM.from_plain(s) for s in data["sbms"]],
                   epsilon=float(data.get("epsilon", DBM_EPSILON)))

    def dbm_count(self) -> int:
        """How many DBMs the plan holds."""
        return sum(1 for s in self.sbms for _ in s.all_dbms())
