"""Learning the reactive behaviour plan: DBMs discovered by SPQL (paper III.B).

When the plan fails — (i) the task's SBM has no DBM, (ii) none of its DBMs matches the
situation, (iii) a DBM was selected ``repeat_limit`` times in a row without the task being
done — the robot explores:

1. a perception filter is chosen at random among the task's released filters;
2. an LTM element for it — an action pattern — is chosen by its reliability (the SPQL
   learner's ``Q(pf, pattern)``, with the learner's exploration strategy);
3. the pattern is performed for a fixed period (until its reward state, or
   ``explore_steps`` primitive actions);
4. the reliabilities are updated by SPQL: the past filter is ``s``, the past pattern ``a``,
   the current filter ``s'``; the reward is 1 when the task is done;
5. repeated until time-out or the task is done.

Every performed pattern, whether a DBM or the exploration fired it, is such an experience, so
the LTM keeps learning while the plan works.  After each update, LTM elements whose
reliability exceeds ``dbm_threshold`` *and* that are the most reliable element of their
filter are made DBMs: under the DBM whose pattern led to that filter (the LTM edge
``(pf0, pattern0) -> pf``), or just below the SBM if none did.  Keeping only the best element
of a filter keeps the trees as small as Fig. 13(b); a looser rule would also keep patterns
that merely do no harm.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from robotd.asm.motivation import DBM, SBM
from robotd.learn.base import TabularLearner


class PlanLearner:
    """The SPQL learner of PF -> action pattern links, and the DBMs it grows."""

    def __init__(self, learner: TabularLearner, patterns: Sequence[str], *, seed: int,
                 dbm_threshold: float = 0.5, repeat_limit: int = 3) -> None:
        if learner.n_actions != len(patterns):
            raise ValueError("the plan learner needs one action per action pattern")
        self.learner = learner
        self.patterns = tuple(patterns)
        self.dbm_threshold = dbm_threshold
        self.repeat_limit = repeat_limit
        self._rng = np.random.default_rng(seed)
        self.failures = {"no_dbm": 0, "no_match": 0, "repeated": 0}
        self.changes = 0

    def failure(self, sbm: SBM, selected: DBM | None, repeats: int) -> str | None:
        """Which failure of III.B this selection is, if any."""
        if not sbm.dbms:
            return "no_dbm"
        if selected is None:
            return "no_match"
        if repeats >= self.repeat_limit:
            return "repeated"
        return None

    def explore(self, task_released: Sequence[str], *, avoid: str | None = None
                ) -> tuple[str, str]:
        """Steps 1 and 2: a released filter at random, a pattern for it by reliability."""
        pf = task_released[int(self._rng.integers(len(task_released)))]
        action = self.learner.act(pf, explore=True)
        if avoid is not None and self.patterns[action] == avoid and len(self.patterns) > 1:
            # Case (iii): the pattern the failing DBM keeps firing is not the answer now.
            values = self.learner.q_values(pf)
            values[action] = float("-inf")
            best = max(range(len(values)), key=lambda i: (values[i], -i))
            action = best if self._rng.random() >= 0.5 else int(
                self._rng.integers(len(self.patterns)))
        return pf, self.patterns[action]

    def observe(self, sbm: SBM, past_pf: str, pattern: str, current_pf: str,
                done: bool) -> None:
        """Step 4: one SPQL update, then grow the DBMs that became reliable."""
        action = self.patterns.index(pattern)
        self.learner.update(past_pf, action, 1.0 if done else 0.0, current_pf, done)
        self.changes += 1
        self.consolidate(sbm)

    def consolidate(self, sbm: SBM) -> None:
        """Make the reliable LTM elements of ``sbm``'s filters DBMs (see the module doc)."""
        for pf in sbm.filters:
            values = self.learner.q_values(pf)
            best = max(range(len(values)), key=lambda i: (values[i], -i))
            reliability = values[best]
            pattern = self.patterns[best]
            existing = sbm.find(pf, pattern)
            if existing is not None:
                existing.reliability = reliability
                existing.count = int(self.learner.visits(pf)[best])
                continue
            if reliability <= self.dbm_threshold:
                continue
            node = DBM(pf, pattern, reliability, int(self.learner.visits(pf)[best]))
            parent = self._parent_for(sbm, pf)
            (parent.children if parent is not None else sbm.dbms).append(node)
            self.changes += 1

    def _parent_for(self, sbm: SBM, pf: str) -> DBM | None:
        """The DBM whose pattern, performed in its filter, was seen to lead to ``pf``."""
        ltm = getattr(self.learner, "ltm", None)
        if ltm is None:
            return None
        best: tuple[int, DBM] | None = None
        for _, node, _ in sbm.all_dbms():
            if node.pf == pf:
                continue
            count = ltm.count(node.pf, self.patterns.index(node.pattern), pf)
            if count > 0 and (best is None or count > best[0]):
                best = (count, node)
        return None if best is None else best[1]
