"""The ASM as the daemon drives it: the reactive plan layer over the action pattern layer.

Each tick: the percept -> perception filter values -> Eq. 1 (the task) -> Eq. 2 (the DBM)
-> the action pattern layer performs the fired pattern -> a motor command.  Patterns change
only at primitive boundaries, and a running pattern is only pre-empted when the task changes
or when the stimulus that fired it has gone (for ``preempt_boundaries`` boundaries in a row):
a reactive plan, not a flickering one.  Plan failures (III.B) start the plan learner.

Learning happens in two places, both by SPQL by default: the learned action patterns' tuples
(in the layer) and the PF -> pattern links behind the DBMs (:mod:`robotd.asm.plan_learning`).
``state_dict()`` is everything learned as plain data; telemetry only reads the brain.
"""

from __future__ import annotations

import dataclasses
import logging
from collections import Counter
from collections.abc import Mapping
from typing import Any

from robotd.asm.drives import Drives
from robotd.asm.filters import PbigGeometry, PerceptionFilter, all_filters
from robotd.asm.gaze import GazeController
from robotd.asm.layer import ActionPatternLayer, PatternStatus
from robotd.asm.learners import make_learner
from robotd.asm.motivation import DBM, SBM, ReactivePlan
from robotd.asm.pattern import LearnedPattern
from robotd.asm.pbig import CHARGE_PATTERNS, LEARNED_PBIG, PBIG_PATTERNS, build_patterns
from robotd.asm.percept import Percept
from robotd.asm.plan_learning import PlanLearner
from robotd.asm.plans import CHARGED, build_plan
from robotd.asm.primitives import PrimitiveSet
from robotd.asm.types import MotorCommand, Observation
from robotd.config import Config, mirror_primitive
from robotd.errors import TableError
from robotd.hal.bundle import Outcome
from robotd.learn import LearnError
from robotd.vision.statespace import bearing_states, state_space

ALL_PATTERNS = (*PBIG_PATTERNS, *CHARGE_PATTERNS)
PATTERN_STATES = {
    "move-to-the-position": "(box.bearing, phi, box.distance)",
    "turn": "(box.bearing,)",
    "push": "(box.bearing, phi, goal.distance)",
}
#: the plan learner's states (see :mod:`robotd.asm.plan_learning`)
PLAN_STATES = "(sbm, perception filter)"


class AsmBrain:
    """The two-layered action selection mechanism, learning online in ``learn`` mode."""

    preempt_boundaries = 2

    def __init__(self, config: Config, *, mode: str = "learn", learner: str | None = None,
                 plan: str | None = None, seed: int | None = None) -> None:
        self.config = config
        self.mode = mode
        asm = config.asm
        self.learner_kind = learner or config.learn.learner
        self.plan_kind = plan or asm.plan
        seed = config.run.seed if seed is None else seed
        self.primitives = PrimitiveSet.from_config(config.actions)
        self.bearings = bearing_states(config.filter)
        self.geometry = PbigGeometry(asm)
        self.filters: dict[str, PerceptionFilter] = all_filters(asm, self.geometry)
        self.repertoires = self._repertoires(asm.pattern_actions)
        learners = None
        if self.learner_kind != "hand":
            learners = {name: make_learner(config.learn, len(self.repertoires[name]),
                                           seed=seed * 100 + i)
                        for i, name in enumerate(LEARNED_PBIG)}
        pt = config.pantilt
        self.patterns = build_patterns(asm, self.bearings, pan_min_deg=pt.pan_min_deg,
                                       pan_max_deg=pt.pan_max_deg,
                                       tilt_deg=config.camera.tilt_deg, learners=learners,
                                       repertoires=self.repertoires, geo=self.geometry,
                                       keep_memory_of_failures=(
                                           config.learn.keep_memory_of_failures),
                                       mirrored=asm.mirror_patterns,
                                       mirrored_primitive=self._mirrored_primitives(config))
        gaze = GazeController(pan_min_deg=pt.pan_min_deg, pan_max_deg=pt.pan_max_deg,
                              tilt_deg=config.camera.tilt_deg, dwell_s=asm.gaze_dwell_s)
        self.layer = ActionPatternLayer(self.primitives, self.patterns, gaze,
                                        learning=mode == "learn",
                                        step_limit=asm.pattern_step_limit,
                                        reflex_steps=asm.bump_reflex_steps,
                                        failure_reward=asm.failure_reward,
                                        failure_trigger=asm.failure_trigger)
        self.plan: ReactivePlan = build_plan(self.plan_kind, asm)
        plan_kind = "spql" if self.learner_kind == "hand" else self.learner_kind
        # The plan learner has its own step size and discount, and SPQL's full boost (eta
        # None): its transitions are a few long firings, not noisy primitive steps.
        plan_params = dataclasses.replace(config.learn, alpha=asm.plan_alpha,
                                          gamma=asm.plan_gamma, epsilon=asm.plan_epsilon,
                                          eta=None)
        self.plan_learner = PlanLearner(
            make_learner(plan_params, len(ALL_PATTERNS), seed=seed * 100 + 99,
                         kind=plan_kind),
            ALL_PATTERNS, seed=seed * 100 + 98, dbm_threshold=asm.dbm_threshold,
            repeat_limit=asm.repeat_limit, epsilon=asm.plan_epsilon,
            min_count=asm.dbm_min_count, choice=asm.plan_explore_choice)
        self.drives = Drives(asm)
        self.task: SBM | None = None
        self.fired_by: DBM | None = None  # None: fired by exploration (or nothing)
        self.fired_pf: str | None = None  # the filter the pattern was fired in
        self.fired_task: str | None = None
        self.fired_pattern: str | None = None
        self._fired_at_s = 0.0
        self._no_progress: tuple[str, str] | None = None  # (pf, pattern) of the last firing
        self._stale = 0
        self._repeats: Counter[tuple[str, str, str]] = Counter()  # (task, pf, pattern)
        self._last_percept: Percept | None = None
        self._pf_values: dict[str, float] = {}
        self._last_command = MotorCommand(0.0, 0.0, 0.0, config.camera.tilt_deg, "stop")
        self.patterns_fired = 0
        self.episodes = 0
        self.outcomes: Counter[str] = Counter()
        self._changes_base = 0
        self.episodic = True

    def _mirrored_primitives(self, config: Config) -> dict[int, int]:
        """Primitive index -> its mirror image's, for those that have one.

        ``Config`` checked that the learned repertoires are closed under it.
        """
        result: dict[int, int] = {}
        for name in self.primitives.names:
            twin = mirror_primitive(config.actions.primitives, name)
            if twin is not None:
                result[self.primitives.index(name)] = self.primitives.index(twin)
        return result

    def _repertoires(self, named: dict[str, tuple[str, ...]]) -> dict[str, tuple[int, ...]]:
        """Each learned pattern's primitive indices (``Config`` checked the names)."""
        result: dict[str, tuple[int, ...]] = {}
        for name in LEARNED_PBIG:
            actions = named.get(name, self.primitives.names)
            result[name] = tuple(self.primitives.index(a) for a in actions)
        return result

    def set_episodic(self, episodic: bool) -> None:
        """Whether trials end (the simulator's arena says so) and can be discarded.

        Without an arena (the real robot) nothing ends a trial, so learning is committed as
        it happens instead of being journaled for a verdict that never comes.
        """
        if episodic == self.episodic:
            return
        self.episodic = episodic
        self.layer.commit()
        self.layer.episodic = episodic

    # --- the tick -----------------------------------------------------------------------------

    def step(self, obs: Observation) -> MotorCommand:
        """One tick of the ASM."""
        percept = Percept.from_observation(obs)
        self._last_percept = percept
        values = {name: f.value(percept) for name, f in self.filters.items()}
        self._pf_values = values
        released = frozenset(n for n, f in self.filters.items() if values[n] >= f.threshold)
        drives = self.drives.values(percept, "box_in_goal" in released)
        selection = self.plan.evaluate(drives, values, released)
        layer = self.layer
        if layer.status is not PatternStatus.RUNNING or layer.at_boundary(percept.now_s):
            self._decide(percept, selection.task, selection.dbm, released)
        out = layer.tick(percept)
        self._last_command = out.command
        return out.command

    def pf_value(self, name: str) -> float:
        """A perception filter's value in the last tick (0 before the first, or unknown)."""
        return self._pf_values.get(name, 0.0)

    def _task_pf(self, task: SBM, released: frozenset[str]) -> str | None:
        """The filter naming the task's situation (the plan learner's state); goal first."""
        if task.goal in released:
            return task.goal
        for name in task.situations:
            if name in released:
                return name
        return None

    def _decide(self, percept: Percept, task: SBM, dbm: DBM | None,
                released: frozenset[str]) -> None:
        """At a primitive boundary (or with nothing running): keep the firing, or choose anew.

        A DBM's firing runs until its pattern ends (its reward state, or it gives up), or until
        its stimulus has been gone for ``preempt_boundaries`` boundaries; an exploration runs
        its fixed period (step 3) at most: it ends sooner when the situation changes or the
        pattern ends.  A task switch ends either at once.
        """
        entering = self.task is None or task is not self.task
        self.task = task
        if not entering and self.fired_pf is not None and self._firing_continues(
                percept, released):
            return
        self._stale = 0
        # A task switch cuts the firing short and teaches nothing, unless the firing reached
        # its task's goal: that is why the task let go (its goal's PF term), and the reward
        # must reach the plan learner, or a task satisfied before another never learns.
        self._finish_firing(percept, released,
                            interrupted=entering and not self._fired_goal_reached(released))
        situation = self._task_pf(task, released)
        if entering:
            self.plan_learner.enter(task, situation)
        if situation == task.goal:
            self.layer.idle(percept)  # done; Eq. 1 moves on as the goal's PF term lets go
            self.fired_by = None
            return
        key = (task.name, dbm.pf, dbm.pattern) if dbm is not None else None
        repeats = self._repeats[key] if key else 0
        useless = dbm is not None and self._done_already(dbm.pattern, percept)
        if useless:  # its pattern has nothing left to do here: as if it had failed again
            repeats = self.plan_learner.repeat_limit
        failure = self.plan_learner.failure(task, dbm, repeats)
        learning_plan = self.mode == "learn" and self.config.asm.learn_plan
        if dbm is not None and not useless and (failure is None or not learning_plan
                                                or situation is None):
            self._fire(percept, dbm.pattern, dbm.pf, dbm, task)  # run mode keeps to its plan
            return
        if situation is None or not learning_plan:
            self.layer.idle(percept)
            self.fired_by = None
            return
        assert failure is not None
        self.plan_learner.failures[failure] += 1
        avoid: set[str] = set()
        if failure == "repeated" and dbm is not None and key is not None:
            avoid.add(dbm.pattern)
            self._repeats[key] = 0
        if self._no_progress is not None and self._no_progress[0] == situation:
            avoid.add(self._no_progress[1])
        avoid.update(n for n in self.plan_learner.patterns if self._done_already(n, percept))
        pf, pattern = self.plan_learner.explore(task, self._explore_pfs(task, situation,
                                                                          released),
                                                avoid=avoid)
        self._fire(percept, pattern, pf, None, task)

    def _fired_goal_reached(self, released: frozenset[str]) -> bool:
        """Whether the task of the firing in progress has its goal released."""
        if self.fired_task is None:
            return False
        return self.plan.sbm(self.fired_task).goal in released

    def _explore_pfs(self, task: SBM, situation: str, released: frozenset[str]
                     ) -> list[str]:
        """Step 1's candidates: the task's situation, or every released filter but the ends.

        The ends: each task's goal, and ``charged`` (the charging task's consummation).
        """
        if self.config.asm.plan_explore_pfs == "situation":
            return [situation]
        goals = {sbm.goal for sbm in self.plan.sbms}
        return sorted(n for n in released if n not in goals and n != CHARGED) or [situation]

    def _done_already(self, pattern: str, percept: Percept) -> bool:
        """Whether a pattern is in its reward state already (firing it would do nothing)."""
        known = self.patterns.get(pattern)
        return known is None or known.reached(percept)

    def _firing_continues(self, percept: Percept, released: frozenset[str]) -> bool:
        """Whether the firing in progress goes on (see :meth:`_decide`)."""
        status = self.layer.status
        if status is PatternStatus.GAVE_UP or self.layer.active != self.fired_pattern:
            return False
        if status is not PatternStatus.RUNNING:
            return False  # reached its reward state
        if self.fired_by is None:  # an exploration: its fixed period, in its situation
            return (percept.now_s - self._fired_at_s < self.config.asm.explore_period_s
                    and self.fired_pf in released)
        if self.fired_by.pf in released:
            self._stale = 0
            return True
        self._stale += 1
        return self._stale < self.preempt_boundaries

    def _fire(self, percept: Percept, pattern: str, pf: str, dbm: DBM | None,
              task: SBM) -> None:
        # The same pattern still running goes on (the layer does not restart it), so a DBM
        # chain that keeps a pattern across filters (charger_near -> docked: dock) is one use.
        self.layer.fire(pattern, percept)
        self.fired_by = dbm
        self.fired_pf = pf
        self.fired_pattern = pattern
        self.fired_task = task.name
        self._fired_at_s = percept.now_s
        self.patterns_fired += 1
        if dbm is not None:
            self._repeats[(task.name, dbm.pf, dbm.pattern)] += 1

    def _finish_firing(self, percept: Percept, released: frozenset[str], *,
                       interrupted: bool = False) -> None:
        """A firing ends: the plan learner's step 4 (past PF, pattern -> current PF).

        ``interrupted``: cut short from outside (a task switch, the end of a trial), which
        teaches nothing about the pattern.
        """
        if self.fired_pf is None or self.fired_task is None or self.fired_pattern is None:
            return
        if interrupted:
            self.fired_pf = None
            return
        sbm = self.plan.sbm(self.fired_task)
        current = self._task_pf(sbm, released)
        done = current == sbm.goal
        if done:
            for key in [k for k in self._repeats if k[0] == sbm.name]:
                del self._repeats[key]
        if self.mode == "learn" and self.config.asm.learn_plan and current is not None:
            self.plan_learner.observe(sbm, self.fired_pf, self.fired_pattern, current, done)
        # A pattern that left its situation as it was is not the one to try there next.
        self._no_progress = (self.fired_pf, self.fired_pattern) if current == self.fired_pf \
            else None
        self.fired_pf = None

    # --- episodes -----------------------------------------------------------------------------

    def end_episode(self, outcome: Outcome) -> None:
        """Reward the last pattern on success; discard the trial's learning on an escape."""
        keep = outcome is not Outcome.ESCAPE
        percept = self._last_percept
        if percept is not None and outcome is Outcome.SUCCESS:
            percept = dataclasses.replace(percept, box_in_goal=True)
        if percept is not None and keep:
            released = frozenset(n for n, f in self.filters.items()
                                 if f.value(percept) >= f.threshold)
            self._finish_firing(percept, released, interrupted=outcome is not Outcome.SUCCESS)
        self.layer.end_episode(keep, percept if keep else None)
        self.outcomes[outcome.value] += 1
        self.episodes += 1
        self.reset()

    def commit_episode(self) -> None:
        """Keep what the episode in progress has taught so far (a shutdown is no escape)."""
        self.layer.commit()

    def reset(self) -> None:
        """Forget the episode in progress (not what was learned)."""
        self.layer.reset()
        self.geometry.reset()
        self.drives.reset()
        self.task = None
        self.fired_by = None
        self.fired_pf = None
        self.fired_task = None
        self.fired_pattern = None
        self._no_progress = None
        self._stale = 0
        self._repeats.clear()
        self.plan.reset()
        # The robot is stopped at a reset: telemetry must not show the last episode's action.
        self._last_command = MotorCommand(0.0, 0.0, 0.0, self.config.camera.tilt_deg, "stop")

    def set_mode(self, mode: str) -> None:
        """``learn`` or ``run``."""
        if mode not in ("learn", "run"):
            raise ValueError(f"mode must be 'learn' or 'run', got {mode!r}")
        self.mode = mode
        self.layer.learning = mode == "learn"

    # --- what was learned ---------------------------------------------------------------------

    def learned_patterns(self) -> dict[str, LearnedPattern]:
        """The action patterns that have tables."""
        return {n: p for n, p in self.patterns.items() if isinstance(p, LearnedPattern)}

    def changes(self) -> int:
        """Grows with every learning update (for debounced saving)."""
        total = self._changes_base + self.plan_learner.changes
        for pattern in self.learned_patterns().values():
            total += pattern.learner.n_steps
        return total

    def state_dict(self) -> dict[str, Any]:
        """Tables (one learner per learned pattern, one for the plan) and the plan."""
        tables = {name: p.learner.state_dict() for name, p in self.learned_patterns().items()}
        tables["plan"] = self.plan_learner.learner.state_dict()
        trees = {sbm.name: [d.to_plain() for d in sbm.dbms] for sbm in self.plan.sbms}
        return {"tables": tables, "plan": trees}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore learned tables and DBM trees (what is missing keeps its current value).

        The SBMs themselves (drives, filters, gains) come from the config; the tables carry
        the DBM trees under them, by SBM name.
        """
        try:
            tables = state.get("tables", {})
            self.layer.suspend_journal()  # a learner loads only between episodes
            learners = [(name, p.learner) for name, p in self.learned_patterns().items()]
            for name, learner in [*learners, ("plan", self.plan_learner.learner)]:
                if name in tables:
                    _warn_of_another_kind(name, tables[name], learner.kind)
            for name, learner in learners:
                if name in tables:
                    learner.load_state_dict(tables[name])
            self.layer.resume_journal()
            if "plan" in tables:
                self.plan_learner.learner.load_state_dict(tables["plan"])
            trees = state.get("plan", {})
            for sbm in self.plan.sbms:
                if sbm.name in trees:
                    sbm.dbms = [DBM.from_plain(node) for node in trees[sbm.name]]
        except (LearnError, KeyError, TypeError, ValueError) as exc:
            raise TableError(f"the tables do not fit this robot's ASM: {exc}") from None
        self._changes_base += 1

    def signature(self) -> dict[str, Any]:
        """The state and action spaces the tables are learned in."""
        labels = tuple(self.config.vision.objects)
        return {
            "state_space": state_space(self.config.filter, labels).as_dict(),
            "pattern_states": PATTERN_STATES,
            "plan_states": PLAN_STATES,
            "phi_edges_deg": list(self.config.asm.phi_edges_deg),
            "move_to_edges_deg": [list(self.config.asm.move_to_bearing_edges_deg),
                                  list(self.config.asm.move_to_phi_edges_deg)],
            "primitives": self.primitives.signature(),
            "repertoires": {n: [self.primitives.names[i] for i in r]
                            for n, r in self.repertoires.items()},
            "patterns": list(ALL_PATTERNS),
            "filters": sorted(self.filters),
        }

    def telemetry(self) -> dict[str, dict[str, Any]]:
        """The ``asm`` and ``learn`` topics' fields."""
        dbm = self.fired_by
        asm = {
            "sbm": {s.name: round(s.value, 4) for s in self.plan.sbms},
            "task": self.task.name if self.task else None,
            "dbm": None if dbm is None else {"pf": dbm.pf, "action_pattern": dbm.pattern,
                                             "value": round(dbm.value, 4)},
            "exploring": self.fired_by is None and self.layer.active is not None,
            "action_pattern": self.layer.active,
            "status": self.layer.status.value,
            "primitive": self._last_command.action,
            "pf": {k: v for k, v in self._pf_values.items() if v > 0},
        }
        learn = {
            "mode": self.mode,
            "learner": self.learner_kind,
            "episodes": self.episodes,
            "outcomes": dict(self.outcomes),
            "steps": dict(self.layer.steps),
            "rewards": {k: float(v) for k, v in self.layer.rewards.items()},
            "patterns_fired": self.patterns_fired,
            "table_states": {n: p.table_size() for n, p in self.learned_patterns().items()},
            "ltm_edges": {n: len(getattr(p.learner, "ltm", ())) for n, p in
                          self.learned_patterns().items()},
            "dbms": self.plan.dbm_count(),
            "plan_failures": dict(self.plan_learner.failures),
        }
        return {"asm": asm, "learn": learn}


def _warn_of_another_kind(name: str, table: Any, kind: str) -> None:
    """Tables of another learner load as Q values alone: say what is left behind.

    The parts only their own kind keeps (SPQL's LTM and goals, Dyna-Q's model) are dropped,
    and are gone from the state directory once two saves have replaced the file.
    """
    stored = table.get("kind") if isinstance(table, Mapping) else None
    if isinstance(stored, str) and stored != kind:
        logging.getLogger("robotd.asm").warning(
            "tables.%s were learned by %s and load into %s ([learn] learner): only their Q "
            "values are used, and what else %s kept is not saved again", name, stored, kind,
            stored)
