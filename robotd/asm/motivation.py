"""Behaviour motivations: SBMs that pick the task (Eq. 1), DBM trees that pick the pattern (Eq. 2).

A static behaviour motivation (SBM) links a task to its context.  Each tick every SBM ``i`` is
valued by the paper's Eq. 1,

    V_SBM_i(t+1) = sum_j g_j IS_j(t) + sum_k g_k PF_k(t) - sum_l V_SBM_l I_il + w_i V_DBM_m(t)

with the internal states (drives) ``IS_j`` and perception filters ``PF_k`` it relates to (each
with a gain ``g``: 1 for a drive, negative for the task's consummatory stimulus), the
inhibitory gains ``I_il`` by which the other SBMs ``l`` of its level suppress it, and the
feedback of its best DBM ``m`` (the highest-valued DBM under it whose stimulus is released)
weighted by ``w_i``.  A motivation is never negative (values are clamped at zero).  The SBM of
highest value is the task (a tie keeps the task there is).

Two choices the paper leaves open, and why:

* The SBMs are updated *in place*, in their order: SBM ``i`` sees the values of the SBMs before
  it already at ``t+1``.  Mutual inhibition only gives hysteresis when the loop gain
  ``I_il I_li`` exceeds 1, and with such gains the synchronous form of Eq. 1 can fall into a
  two-tick cycle (both SBMs high, both suppressed, both high, ...), which flips the task every
  tick.  In place, the value of the second SBM is a monotone function of its own last value
  for two SBMs, so it converges without oscillating; the fixed points, and so the switching
  points, are the same.
* ``V_DBM_m`` is the best value among the *released* DBMs (those whose stimulus is present):
  the feedback says "this task knows what to do here", which a DBM for an absent stimulus
  does not.

A dynamic behaviour motivation (DBM) links a stimulus (a perception filter) with an action
pattern; DBMs form trees under each SBM, valued by Eq. 2,

    V_DBM_i = V_DBM_parent + V_PF_i - epsilon

(the parent of a top-level DBM is its SBM), so a DBM deeper in a learned sequence, whose
stimuli along the way are present, outranks a shallow one, and among equals the shallower
wins by ``epsilon``.  The highest-valued DBM under the task whose filter is released fires
its action pattern (ties: the more reliable).

A plan is plain data: the SBMs come from the config (:mod:`robotd.asm.plans`), the DBM trees
from the config's starting plan and from the learned tables (``{sbm: [node, ...]}``, nodes
``{pf, action_pattern, reliability, count, children}``).  Nothing here imports numpy, so
``robotd plan show`` stays light.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import field
from typing import Any

from robotd.records import record

DBM_EPSILON = 0.001  # the paper's example value of the constant of Eq. 2
SETTLE_STEPS = 50  # Eq. 1 iterations from rest at most (it settles in a few)


@record
class DBM:
    """A dynamic behaviour motivation: when ``pf`` is released, fire ``pattern``."""

    pf: str
    pattern: str
    reliability: float = 0.0
    count: int = 0
    children: list[DBM] = field(default_factory=list)
    value: float = 0.0  # Eq. 2, as last evaluated (transient, not stored)
    #: from the designer's plan: plan learning may replace it by a pattern that has proved
    #: better, but never drops it for a low reliability (its pattern may be learning still)
    designed: bool = False

    def walk(self, depth: int = 0) -> Iterator[tuple[int, DBM]]:
        """This node and its descendants, depth first, with their depths."""
        stack = [(depth, self)]
        while stack:
            level, node = stack.pop()
            yield level, node
            stack.extend((level + 1, c) for c in reversed(node.children))

    def contains(self, other: DBM) -> bool:
        """Whether ``other`` is this node or one of its descendants."""
        return any(node is other for _, node in self.walk())

    def to_plain(self) -> dict[str, Any]:
        """Plain data, the shape robotd.persist.schema checks (the value is not kept)."""
        plain: dict[str, Any] = {"pf": self.pf, "action_pattern": self.pattern,
                                 "reliability": float(self.reliability),
                                 "count": int(self.count),
                                 "children": [c.to_plain() for c in self.children]}
        if self.designed:
            plain["designed"] = True
        return plain

    @classmethod
    def from_plain(cls, data: Mapping[str, Any]) -> DBM:
        """The inverse of :meth:`to_plain` (iterative: a damaged file's tree may be deep)."""
        root = cls._node(data)
        stack = [(root, data)]
        while stack:
            node, plain = stack.pop()
            for child_plain in plain.get("children", []):
                child = cls._node(child_plain)
                node.children.append(child)
                stack.append((child, child_plain))
        return root

    @classmethod
    def _node(cls, data: Mapping[str, Any]) -> DBM:
        if not isinstance(data, Mapping):
            raise ValueError(f"a DBM node must be a map, got {type(data).__name__}")
        try:
            pf, pattern = data["pf"], data["action_pattern"]
        except KeyError as exc:
            raise ValueError(f"a DBM node lacks {exc.args[0]!r}") from None
        if not isinstance(pf, str) or not isinstance(pattern, str):
            raise ValueError("a DBM node's pf and action_pattern must be names")
        designed = data.get("designed", False)
        if not isinstance(designed, bool):
            raise ValueError("a DBM node's designed must be true or false")
        return cls(pf, pattern, float(data.get("reliability", 0.0)),
                   int(data.get("count", 0)), designed=designed)


@record
class SBM:
    """A static behaviour motivation: one task, its Eq. 1 terms and its DBM tree.

    ``situations`` are the task's perception filters, designed mutually exclusive: the one
    released names the task's situation (the plan learner's state) and releases its DBMs.
    ``goal`` is the filter that ends the task's learned sequence (its consummatory stimulus;
    the plan learner's reward state).  ``drive_gains`` and ``pf_gains`` are the IS and PF
    terms of Eq. 1, ``inhibition`` maps another SBM's name to ``I_il``.
    """

    name: str
    drive_gains: dict[str, float]
    pf_gains: dict[str, float]
    situations: tuple[str, ...]
    goal: str
    inhibition: dict[str, float] = field(default_factory=dict)
    feedback_weight: float = 0.05  # w_i
    dbms: list[DBM] = field(default_factory=list)
    repertoire: tuple[str, ...] = ()  # the patterns its DBMs may fire (empty: any)
    value: float = 0.0  # Eq. 1, as last evaluated

    def all_dbms(self) -> Iterator[tuple[int, DBM, DBM | None]]:
        """(depth, node, parent) for every DBM under this SBM, depth first."""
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

    def parent_of(self, target: DBM) -> DBM | None:
        """The DBM ``target`` hangs under (None: directly under the SBM, or not in the tree)."""
        for _, node, parent in self.all_dbms():
            if node is target:
                return parent
        return None

    def detach(self, target: DBM) -> None:
        """Take ``target`` (with its subtree) out of the tree."""
        parent = self.parent_of(target)
        siblings = self.dbms if parent is None else parent.children
        siblings[:] = [n for n in siblings if n is not target]

    def trees_plain(self) -> list[dict[str, Any]]:
        """The DBM tree as plain data (the tables' ``plan[name]``)."""
        return [d.to_plain() for d in self.dbms]


@record(frozen=True, slots=True)
class Selection:
    """The outcome of one evaluation: the task, and the DBM to fire (None: no DBM applies)."""

    task: SBM
    dbm: DBM | None


class ReactivePlan:
    """The SBMs of one level and their DBM trees, evaluated by Eq. 1 and Eq. 2."""

    def __init__(self, sbms: list[SBM], *, epsilon: float = DBM_EPSILON) -> None:
        if not sbms:
            raise ValueError("a plan needs at least one SBM")
        names = [s.name for s in sbms]
        if len(set(names)) != len(names):
            raise ValueError(f"duplicate SBM names in {names}")
        for sbm in sbms:
            unknown = set(sbm.inhibition) - set(names)
            if unknown:
                raise ValueError(f"SBM {sbm.name!r} is inhibited by unknown SBMs "
                                 f"{sorted(unknown)}")
        self.sbms = sbms
        self.epsilon = epsilon
        self._by_name = {s.name: s for s in sbms}
        self.task: SBM | None = None  # the winner of the last evaluation

    def sbm(self, name: str) -> SBM:
        """The SBM of that name."""
        try:
            return self._by_name[name]
        except KeyError:
            raise KeyError(f"no SBM {name!r}") from None

    def reset(self) -> None:
        """Forget the motivations' values (a new episode starts from rest)."""
        for sbm in self.sbms:
            sbm.value = 0.0
        self.task = None

    def evaluate(self, drives: Mapping[str, float], pf_values: Mapping[str, float],
                 released: frozenset[str] | set[str]) -> Selection:
        """One step of Eq. 1 for every SBM (in place), then Eq. 2 under the winner.

        The first evaluation after :meth:`reset` starts from rest: the SBM of the strongest
        input (its IS, PF and feedback terms) gets a head start, and Eq. 1 is iterated until
        it settles, so the first task is the one the situation calls for, not the first SBM
        in the list.
        """
        if self.task is None:
            self._settle(drives, pf_values, released)
        self._step(drives, pf_values, released)
        task = self.task if self.task is not None else self.sbms[0]
        for sbm in self.sbms:
            if sbm.value > task.value:
                task = sbm
        self.task = task
        dbm = self._best_dbm(task, task.value, pf_values, released) if task.dbms else None
        return Selection(task, dbm)

    def _settle(self, drives: Mapping[str, float], pf_values: Mapping[str, float],
                released: frozenset[str] | set[str]) -> None:
        for sbm in self.sbms:
            sbm.value = 0.0
        self._step(drives, pf_values, released, inhibit=False)  # the inputs alone
        strongest = max(self.sbms, key=lambda s: s.value)
        for sbm in self.sbms:
            if sbm is not strongest:
                sbm.value = 0.0
        for _ in range(SETTLE_STEPS):
            before = [s.value for s in self.sbms]
            self._step(drives, pf_values, released)
            if all(abs(s.value - b) < 1e-9 for s, b in zip(self.sbms, before, strict=True)):
                break

    def _step(self, drives: Mapping[str, float], pf_values: Mapping[str, float],
              released: frozenset[str] | set[str], *, inhibit: bool = True) -> None:
        by_name = self._by_name
        for sbm in self.sbms:
            value = 0.0
            for name, gain in sbm.drive_gains.items():
                value += gain * drives.get(name, 0.0)
            for name, gain in sbm.pf_gains.items():
                value += gain * pf_values.get(name, 0.0)
            if inhibit:
                for other, gain in sbm.inhibition.items():
                    value -= gain * by_name[other].value
            if sbm.feedback_weight and sbm.dbms:
                best = self._best_dbm(sbm, sbm.value, pf_values, released)
                if best is not None:
                    value += sbm.feedback_weight * best.value
            sbm.value = value if value > 0.0 else 0.0

    def _best_dbm(self, sbm: SBM, sbm_value: float, pf_values: Mapping[str, float],
                  released: frozenset[str] | set[str]) -> DBM | None:
        """Eq. 2 down the tree from ``sbm_value``; the best released DBM, if any."""
        epsilon = self.epsilon
        best: DBM | None = None
        stack: list[tuple[DBM, float]] = [(d, sbm_value) for d in sbm.dbms]
        while stack:
            node, parent_value = stack.pop()
            value = parent_value + pf_values.get(node.pf, 0.0) - epsilon
            node.value = value
            if node.pf in released and (best is None or value > best.value or (
                    value == best.value and node.reliability > best.reliability)):
                best = node
            if node.children:
                stack.extend((c, value) for c in node.children)
        return best

    def trees_plain(self) -> dict[str, list[dict[str, Any]]]:
        """Every SBM's DBM tree as plain data (the tables' ``plan``)."""
        return {s.name: s.trees_plain() for s in self.sbms}

    def load_trees(self, trees: Mapping[str, Any]) -> None:
        """Replace the DBM trees of the SBMs named in ``trees`` (others keep theirs).

        Everything is parsed before anything changes, so a bad tree leaves the plan as it was.
        """
        parsed: dict[str, list[DBM]] = {}
        for name, nodes in trees.items():
            if name not in self._by_name:
                continue  # a tree of a task this robot's config does not have
            if not isinstance(nodes, list):
                raise ValueError(f"the DBM tree of {name!r} must be a list")
            parsed[name] = [DBM.from_plain(node) for node in nodes]
        for name, dbms in parsed.items():
            self._by_name[name].dbms = dbms

    def dbm_count(self) -> int:
        """How many DBMs the plan holds."""
        return sum(1 for s in self.sbms for _ in s.all_dbms())
