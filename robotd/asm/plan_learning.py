"""Learning the reactive behaviour plan: DBMs discovered by SPQL (paper III.B).

The plan fails, and the robot explores, in the three cases of III.B:

(i) ``no_dbm``: the task's SBM has no DBM at all;
(ii) ``no_match``: none of its DBMs is released by the situation;
(iii) ``repeated``: the DBM selected has already fired ``repeat_limit`` times since the task's
goal was last reached (its knowledge is wrong here); the exploration then avoids its pattern.

Exploring is steps 1-5 of III.B:

1. a perception filter is chosen at random among the task's situation filters that are
   released (they are designed mutually exclusive, so this is the situation itself);
2. an LTM element for it, an action pattern, is chosen by reliability (``Q(pf, pattern)``
   of the SPQL learner): with ``choice = "best"`` the most reliable (among equals the least
   tried, then at random), with ``"weighted"`` at random in proportion to reliability; or,
   with probability ``plan_epsilon``, any other;
3. the pair is performed for a fixed period (``explore_period_s``), or until the situation
   changes or the pattern gives up (the brain times it);
4. the reliabilities are updated by SPQL: the past filter is ``s``, the past pattern ``a``,
   the current filter ``s'``, and the reward is 1 when ``s'`` is the task's goal; a firing
   that left the situation as it was goes to a terminal ``failed`` state instead.  The
   learner's states are ``(task, filter)`` pairs: a reliability is the chance of reaching
   *this* task's goal, so what a charging exploration did facing the box (step 1 may pick
   any released filter) does not lower the box-pushing DBMs' reliabilities, nor the reverse;
5. repeated until the task is done or the trial times out.

Every performed pattern is such an experience, whether exploration or a DBM fired it, so the
LTM keeps learning while the plan works.  After each update the LTM elements are
consolidated into DBMs: a filter's most reliable pattern becomes a DBM once its reliability
exceeds ``dbm_threshold`` and it has been tried ``min_count`` times (one lucky success is
no knowledge); a DBM whose pattern another one beats (above the threshold, by
``REPLACE_MARGIN``) is replaced, and a learned one whose reliability fell below half the
threshold after the task's goal was first reached is removed (a designed one stays: its
pattern may still be learning, as in the daemon, where both learn at once).  One DBM per
filter and task keeps the trees as small as Fig. 13(b), and lets a case (iii) exploration
correct wrong knowledge.
A DBM's reliability and count follow the LTM once its pair has been tried (a designed DBM
keeps its own until then).
Where a DBM hangs (:func:`arrange`): under the DBM whose pattern most often led to its filter
(the LTM edge ``(pf0, pattern0) -> pf``), or just below the SBM when the task most often
faced that filter on being selected (the SBM reported the failure there).
"""

from __future__ import annotations

import random
from collections import Counter
from collections.abc import Callable, Collection, Sequence
from typing import Literal

from robotd.asm.motivation import DBM, SBM
from robotd.learn.base import TabularLearner

FAILURES = ("no_dbm", "no_match", "repeated")
#: the plan learner's terminal state of a firing that changed nothing (see ``observe``)
FAILED = "failed"
#: how much more reliable another pattern must be to replace a filter's DBM: patterns that
#: work alike (two that keep still on the dock) must not swap places at every update
REPLACE_MARGIN = 0.05
#: the least weight of a pattern in the "weighted" choice of step 2
WEIGHT_FLOOR = 1e-3

#: a state of the plan learner: (the task's SBM name, a perception filter name)
PlanState = tuple[str, str]


def plan_state(sbm: SBM, pf: str) -> PlanState:
    """The plan learner's state for ``pf`` met while ``sbm`` is the task."""
    return (sbm.name, pf)


class PlanLearner:
    """The SPQL learner of PF -> action pattern links, and the DBMs it grows."""

    def __init__(self, learner: TabularLearner, patterns: Sequence[str], *, seed: int,
                 dbm_threshold: float = 0.5, repeat_limit: int = 3,
                 epsilon: float = 0.1, min_count: int = 1,
                 choice: Literal["best", "weighted"] = "best") -> None:
        if learner.n_actions != len(patterns):
            raise ValueError("the plan learner needs one action per action pattern")
        self.learner = learner
        self.patterns = tuple(patterns)
        self._index = {name: i for i, name in enumerate(self.patterns)}
        self.dbm_threshold = dbm_threshold
        self.repeat_limit = repeat_limit
        self.epsilon = epsilon
        self.min_count = min_count
        if choice not in ("best", "weighted"):
            raise ValueError(f"choice must be 'best' or 'weighted', not {choice!r}")
        self.choice = choice
        self._rng = random.Random(seed)
        self.failures: Counter[str] = Counter({name: 0 for name in FAILURES})
        self.explorations = 0
        #: (sbm, pf) -> how often the task faced ``pf`` on being selected
        self.entries: Counter[tuple[str, str]] = Counter()
        self.changes = 0

    # --- failures and exploration (steps 1-3) ---------------------------------------------

    def failure(self, sbm: SBM, selected: DBM | None, repeats: int) -> str | None:
        """Which failure of III.B this selection is, if any."""
        if not sbm.dbms:
            return "no_dbm"
        if selected is None:
            return "no_match"
        if repeats >= self.repeat_limit:
            return "repeated"
        return None

    def _allowed(self, sbm: SBM) -> list[int]:
        """The action indices of the patterns ``sbm``'s DBMs may fire."""
        if not sbm.repertoire:
            return list(range(len(self.patterns)))
        return [self._index[n] for n in sbm.repertoire if n in self._index]

    def explore(self, sbm: SBM, released_situations: Sequence[str], *,
                avoid: Collection[str] = ()) -> tuple[str, str]:
        """Steps 1 and 2: a released filter at random, a pattern for it by reliability.

        The patterns are ``sbm``'s repertoire but ``avoid``: those known not to help here now
        (the failing DBM's of case (iii), one already in its reward state, the one explored
        last that left the situation as it was), unless that leaves none.
        """
        if not released_situations:
            raise ValueError("exploring needs a released perception filter")
        pf = released_situations[self._rng.randrange(len(released_situations))]
        values = self.learner.q_values(plan_state(sbm, pf))
        allowed = self._allowed(sbm) or list(range(len(self.patterns)))
        candidates = [i for i in allowed if self.patterns[i] not in avoid] or allowed
        if self._rng.random() < self.epsilon:
            action = candidates[self._rng.randrange(len(candidates))]
        elif self.choice == "weighted":
            # Every pattern keeps a chance (a floor), however unreliable it has proved so far.
            weights = [max(float(values[i]), WEIGHT_FLOOR) for i in candidates]
            action = self._rng.choices(candidates, weights=weights)[0]
        else:
            best = max(values[i] for i in candidates)
            ties = [i for i in candidates if values[i] == best]
            if len(ties) > 1:  # the least tried first: every pattern gets its chance
                visits = self.learner.visits(plan_state(sbm, pf))
                fewest = min(visits[i] for i in ties)
                ties = [i for i in ties if visits[i] == fewest]
            action = ties[self._rng.randrange(len(ties))]
        self.explorations += 1
        return pf, self.patterns[action]

    def enter(self, sbm: SBM, pf: str | None) -> None:
        """The task was selected facing ``pf`` (its situation then)."""
        if pf is not None and pf != sbm.goal:
            self.entries[(sbm.name, pf)] += 1

    # --- learning (step 4) and DBM growth -------------------------------------------------

    def observe(self, sbm: SBM, past_pf: str, pattern: str, current_pf: str,
                done: bool) -> None:
        """Step 4: one SPQL update, then grow (or prune) the DBMs of ``sbm``.

        A firing that ended on its own and left the situation as it was (it gave up, ran its
        period, or reached its own end to no effect) is a failed one: the transition goes to
        the terminal, unrewarded :data:`FAILED` rather than back to ``past_pf``, whose value
        would otherwise keep the failing pattern's own value up (``gamma max Q(s, .)``).
        """
        action = self._index[pattern]
        past = plan_state(sbm, past_pf)
        if current_pf == past_pf:
            self.learner.update(past, action, 0.0, (sbm.name, FAILED), True)
        else:
            self.learner.update(past, action, 1.0 if done else 0.0,
                                plan_state(sbm, current_pf), done)
        self.changes += 1
        self.consolidate(sbm)

    def reliability(self, sbm: SBM, pf: str, pattern: str) -> float:
        """``Q((task, pf), pattern)``: the reliability of the LTM element for ``sbm``."""
        return self.learner.q_values(plan_state(sbm, pf))[self._index[pattern]]

    def consolidate(self, sbm: SBM) -> bool:
        """Make the reliable LTM elements of ``sbm``'s filters DBMs; True if the tree changed."""
        changed = False
        allowed = self._allowed(sbm)
        if not allowed:
            return False
        # Values mean something once the goal has been reached: before, every one is ~0.
        informed = plan_state(sbm, sbm.goal) in getattr(self.learner, "goals", ())
        for pf in sbm.situations:
            values = self.learner.q_values(plan_state(sbm, pf))
            visits = self.learner.visits(plan_state(sbm, pf))
            best = max(allowed, key=lambda i: (values[i], -i))
            # The best pattern is knowledge once it is above the threshold and tried enough.
            known = values[best] > self.dbm_threshold and visits[best] >= self.min_count
            for _, node, _ in list(sbm.all_dbms()):
                if node.pf != pf:
                    continue
                index = self._index.get(node.pattern)
                if index is None:
                    continue  # a pattern this learner does not know: keep it as it is
                tried = visits[index] > 0
                if tried:  # a designed DBM keeps its own values until its pair is tried
                    node.reliability = values[index]
                    node.count = visits[index]
                replaced = (known and index != best
                            and values[best] > node.reliability + REPLACE_MARGIN)
                failed = (not node.designed and tried and informed
                          and visits[index] >= self.min_count
                          and node.reliability < self.dbm_threshold / 2)
                if replaced or failed:
                    remove(sbm, node)  # a better pattern replaces it, or it proved wrong
                    changed = True
            # One DBM per filter and task: a new one only where none is left (one within the
            # margin of the best keeps its place).
            if known and not any(node.pf == pf for _, node, _ in sbm.all_dbms()):
                sbm.dbms.append(DBM(pf, self.patterns[best], values[best], visits[best]))
                changed = True
        if changed:
            arrange(sbm, self._link_count)
            self.changes += 1
        return changed

    def _link_count(self, sbm: SBM, parent: DBM | None, child: DBM) -> int:
        """How often ``parent``'s pattern (None: the SBM's selection) led to ``child.pf``."""
        if parent is None:
            return self.entries[(sbm.name, child.pf)]
        ltm = getattr(self.learner, "ltm", None)
        index = self._index.get(parent.pattern)
        if ltm is None or index is None or parent.pf == child.pf:
            return 0
        return int(ltm.count(plan_state(sbm, parent.pf), index, plan_state(sbm, child.pf)))


LinkCount = Callable[[SBM, "DBM | None", DBM], int]


def remove(sbm: SBM, node: DBM) -> None:
    """Take one DBM out of its tree; its children take its place under its parent."""
    parent = sbm.parent_of(node)
    siblings = sbm.dbms if parent is None else parent.children
    at = next(i for i, n in enumerate(siblings) if n is node)
    siblings[at:at + 1] = node.children
    node.children = []


def arrange(sbm: SBM, link_count: LinkCount) -> None:
    """Hang every DBM of ``sbm`` where its filter is most often reached from.

    Grown from the SBM outward (Prim's order): of the links from a node already in the tree
    (the SBM first) to one not yet in it, the most used is added next, so every DBM hangs
    under the DBM whose pattern most often led to its filter among those before it, or under
    the SBM.  A DBM nothing led to yet hangs under the SBM.  Siblings keep their order.
    """
    nodes = [node for _, node, _ in sbm.all_dbms()]
    for node in nodes:
        node.children = []
    placed: list[DBM | None] = [None]
    waiting = nodes[:]
    parent_of: dict[int, DBM | None] = {}
    while waiting:
        best: tuple[int, int, DBM | None, DBM] | None = None
        for order, node in enumerate(waiting):
            for parent in placed:
                count = link_count(sbm, parent, node)
                if best is None or count > best[0]:
                    best = (count, order, parent, node)
        assert best is not None
        _, _, parent, node = best
        if best[0] == 0:
            parent = None  # nothing led there yet: just below the SBM
        parent_of[id(node)] = parent
        placed.append(node)
        waiting.remove(node)
    sbm.dbms = []
    for node in nodes:
        parent = parent_of[id(node)]
        (sbm.dbms if parent is None else parent.children).append(node)
