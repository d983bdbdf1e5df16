"""The action pattern layer: runs the fired pattern, one primitive motor action at a time.

The reactive plan layer *fires* an action pattern; this layer then performs it.  At each
primitive boundary (when the current primitive's duration has elapsed) it reads the pattern's
sensory state, rewards the pattern if the percept is its reward state (and, in learning mode,
lets it learn from the transition just completed), and chooses the next primitive (run mode:
the most reliable tuple; learning mode: by the exploration strategy).  Between boundaries it
only holds the wheels at the primitive's speeds.  The head follows the pattern's own wishes
(``search`` sweeps it) or the gaze controller.
"""

from __future__ import annotations

import enum
from collections import Counter
from collections.abc import Hashable, Mapping

from robotd.asm.gaze import GazeController
from robotd.asm.pattern import ActionPattern
from robotd.asm.percept import Percept
from robotd.asm.primitives import STOP, Primitive, PrimitiveSet
from robotd.asm.types import MotorCommand
from robotd.records import record


class PatternStatus(enum.Enum):
    """How the fired pattern stands after a tick."""

    IDLE = "idle"  # nothing fired
    RUNNING = "running"
    REACHED = "reached"  # its reward state: done, rewarded
    GAVE_UP = "gave_up"  # ran ``step_limit`` primitives without reaching it: a failure


@record(frozen=True, slots=True)
class LayerTick:
    """This tick's command and the pattern's status; ``boundary`` marks a new primitive."""

    command: MotorCommand
    status: PatternStatus
    boundary: bool


GAZE_OBJECTS = {
    "search-charger": ("charger",),
    "approach-charger": ("charger",),
    "dock": ("charger",),
}
DEFAULT_GAZE = ("box", "goal")


def _box_in_front(percept: Percept) -> bool:
    """Whether the box is what the bumper presses on (touching, within 45 deg ahead)."""
    return percept.band("box") == 0 and abs(percept.bearing_deg("box")) <= 45.0


class ActionPatternLayer:
    """Performs the fired action pattern; counts its primitive steps."""

    def __init__(self, primitives: PrimitiveSet, patterns: Mapping[str, ActionPattern],
                 gaze: GazeController, *, learning: bool, step_limit: int,
                 reflex_steps: int = 0, failure_reward: float = 0.0,
                 failure_trigger: str = "entry") -> None:
        self.primitives = primitives
        self.patterns = dict(patterns)
        self.gaze = gaze
        self.learning = learning
        self.step_limit = step_limit
        self.active: str | None = None
        self.status = PatternStatus.IDLE
        #: primitive actions performed per pattern since :meth:`reset_counts`
        self.steps: Counter[str] = Counter()
        self.activations: Counter[str] = Counter()
        #: self-generated reward collected per pattern (1 each time its reward state is reached)
        self.rewards: Counter[str] = Counter()
        #: firings that ended in the pattern's failure state
        self.failures: Counter[str] = Counter()
        self._current: Primitive = STOP
        self._until_s = float("-inf")
        self._pending: tuple[Hashable, int] | None = None  # (state, action) awaiting s'
        self._steps_this_firing = 0
        #: journal each firing of a learned pattern, so that an escape during it can be
        #: discarded (the simulator's episodes); off on the real robot, where nothing ends
        self.episodic = True
        self._journaled: ActionPattern | None = None
        #: the bump reflex (see :meth:`_reflex`): steps it lasts, steps left, its turn
        self.reflex_steps = reflex_steps
        self._reflex_left = 0
        self._reflex_turn = "turnL"
        self.reflexes = 0
        #: the reward of a transition into a pattern's failure state (see :meth:`_boundary`)
        self.failure_reward = failure_reward
        if failure_trigger not in ("state", "entry"):
            raise ValueError(f"failure_trigger {failure_trigger!r}: must be 'state' or 'entry'")
        self.failure_trigger = failure_trigger
        self._failure_armed = True  # "entry": the firing has been out of its failure state

    def _open_journal(self, pattern: ActionPattern) -> None:
        if self.learning and self.episodic and pattern.learned:
            pattern.begin_episode()
            self._journaled = pattern

    def _close_journal(self, keep: bool) -> None:
        pattern, self._journaled = self._journaled, None
        if pattern is not None:
            pattern.end_episode(keep)

    def commit(self) -> None:
        """Keep what the firing in progress has taught so far (and go on journaling it)."""
        self.suspend_journal()
        self.resume_journal()

    def suspend_journal(self) -> None:
        """Keep the firing's changes and stop journaling (e.g. to load tables)."""
        self._close_journal(True)

    def resume_journal(self) -> None:
        """Journal the running firing again from here on."""
        if self.active is not None and self.status is PatternStatus.RUNNING:
            self._open_journal(self.patterns[self.active])

    def reset(self) -> None:
        """Stop and forget the firing in progress (a new episode)."""
        self.active = None
        self.status = PatternStatus.IDLE
        self._current = STOP
        self._until_s = float("-inf")
        self._pending = None
        self._steps_this_firing = 0
        self._reflex_left = 0
        self.gaze.reset()
        for pattern in self.patterns.values():
            pattern.reset()

    def reset_counts(self) -> None:
        """Zero the step and activation counters."""
        self.steps.clear()
        self.activations.clear()
        self.rewards.clear()
        self.failures.clear()

    def at_boundary(self, now_s: float) -> bool:
        """Whether the current primitive has run its course (a new one is due)."""
        return now_s >= self._until_s

    def fire(self, name: str, percept: Percept) -> None:
        """Make ``name`` the active pattern (a no-op if it already is and still running)."""
        if name not in self.patterns:
            raise KeyError(f"no action pattern {name!r}")
        if name == self.active and self.status is PatternStatus.RUNNING:
            return
        self._close_firing(percept)
        self._close_journal(True)
        if self.active is not None and self.active != name:
            self.patterns[self.active].reset()
        self.active = name
        self.status = PatternStatus.RUNNING
        self._open_journal(self.patterns[name])
        self._steps_this_firing = 0
        self._failure_armed = (self.failure_trigger == "state"
                               or not self.patterns[name].failed(percept))
        self._until_s = float("-inf")  # choose at once
        self.activations[name] += 1

    def idle(self, percept: Percept) -> None:
        """Stop performing anything (the plan has nothing to fire)."""
        self._close_firing(percept)
        self._close_journal(True)
        self.active = None
        self.status = PatternStatus.IDLE
        self._current = STOP
        self._until_s = float("-inf")

    def _close_firing(self, percept: Percept) -> None:
        """The plan moves on mid-primitive: the last step still earns its reward if it got there.

        An exploring plan lets go of a pattern as soon as its situation changes, which is
        usually *because* the pattern reached its reward state (move-to brought the robot
        into position); without this, that transition was learned as unrewarded.
        """
        if (self.active is not None and self.status is PatternStatus.RUNNING
                and self._pending is not None and self.patterns[self.active].reached(percept)):
            self.rewards[self.active] += 1
            self._close_pending(percept, reached=True)
        else:
            self._close_pending(percept, reached=False)

    def _close_pending(self, percept: Percept, *, reached: bool, failed: bool = False) -> None:
        if self._pending is None or self.active is None:
            self._pending = None
            return
        pattern = self.patterns[self.active]
        state, action = self._pending
        self._pending = None
        if self.learning and pattern.learned:
            reward = 1.0 if reached else self.failure_reward if failed else 0.0
            pattern.learn(state, action, reward, pattern.state(percept), reached or failed)

    def tick(self, percept: Percept) -> LayerTick:
        """Hold the current primitive, or, at a boundary, reward, learn and choose anew."""
        boundary = False
        if self.active is not None and self.status is PatternStatus.RUNNING and (
                percept.now_s >= self._until_s):
            boundary = True
            self._boundary(percept, self.patterns[self.active])
        return LayerTick(self._command(percept), self.status, boundary)

    def _boundary(self, percept: Percept, pattern: ActionPattern) -> None:
        if pattern.reached(percept):
            self.rewards[pattern.name] += 1
            self._close_pending(percept, reached=True)
            self._close_journal(True)  # a successful sequence: it is the pattern now (IV.D)
            self.status = PatternStatus.REACHED
            self._current = STOP
            self._until_s = float("-inf")
            return
        # A failure is what this firing's own primitive led to: a pattern fired in its failure
        # state (move-to, started touching the box) acts first, or it would give up at once,
        # be fired again at once, and the robot would stand there for the rest of the trial.
        # With ``failure_trigger = "entry"`` a firing that started in its failure state (a
        # push that lost the line hands move-to a robot against the box) fails only once it
        # has left it and runs into it again: it did not run into the box, and every one of its
        # first primitives failing would teach nothing (each action ends the firing at once).
        failed = pattern.failed(percept)
        if not failed:
            self._failure_armed = True
        if self._steps_this_firing > 0 and failed and self._failure_armed:
            self._close_pending(percept, reached=False, failed=True)
            self._close_journal(True)
            self.failures[pattern.name] += 1
            self.status = PatternStatus.GAVE_UP
            self._current = STOP
            self._until_s = float("-inf")
            return
        self._close_pending(percept, reached=False)
        if self._reflex(percept):
            return
        if self._steps_this_firing >= self.step_limit:
            self._close_journal(True)  # no escape: what it saw and did stays learned
            self.status = PatternStatus.GAVE_UP
            self._current = STOP
            self._until_s = float("-inf")
            return
        state = pattern.state(percept)
        choice = pattern.choose(percept, state, explore=self.learning)
        if isinstance(choice, int):
            self._current = self.primitives[choice]
            self._pending = (state, choice)
        elif choice == STOP.name:
            self._current = STOP
        else:
            index = self.primitives.index(choice)
            self._current = self.primitives[index]
        self._until_s = percept.now_s + self._current.duration_s
        self._steps_this_firing += 1
        self.steps[pattern.name] += 1

    def _reflex(self, percept: Percept) -> bool:
        """The bump reflex: turn away on the spot from whatever blocks the robot.

        Pressed against a wall (the bumper closed, and not by the box in front), every
        forward primitive only pushes harder, and a pattern still learning would spend its
        trial in the corner; so, like an animal's withdrawal reflex, the layer turns the robot
        away for ``reflex_steps`` steps before the pattern chooses again.  The reflex's steps
        count as the pattern's steps but teach it nothing.
        """
        if self.reflex_steps <= 0:
            return False
        if self._reflex_left == 0:
            if not percept.bumped or _box_in_front(percept):
                return False
            left, right = percept.bumpers
            self._reflex_turn = "turnR" if left and not right else "turnL"
            self._reflex_left = self.reflex_steps
            self.reflexes += 1
        self._reflex_left -= 1
        self._current = self.primitives[self.primitives.index(self._reflex_turn)]
        self._until_s = percept.now_s + self._current.duration_s
        self._steps_this_firing += 1
        if self.active is not None:
            self.steps[self.active] += 1
        return True

    def _command(self, percept: Percept) -> MotorCommand:
        primitive = self._current
        head = None
        if self.active is not None:
            head = self.patterns[self.active].head(percept)
        if head is None:
            objects = GAZE_OBJECTS.get(self.active or "", DEFAULT_GAZE)
            head = self.gaze.head(percept, objects)
        return MotorCommand(primitive.left_mm_s, primitive.right_mm_s, head[0], head[1],
                            primitive.name)

    def end_episode(self, keep: bool, percept: Percept | None = None) -> None:
        """A trial ended: close the last transition, keep or discard the firing in progress.

        Only the firing under way when the trial failed is discarded (``keep=False``): the
        firings before it reached their reward states or ended without a failure, and what
        they taught stays, as the paper learns each pattern from its own successful sequence.
        """
        if percept is not None and self.active is not None:
            reached = self.patterns[self.active].reached(percept)
            if reached and self._pending is not None and self.status is PatternStatus.RUNNING:
                self.rewards[self.active] += 1  # the success that ends a trial counts too
            self._close_pending(percept, reached=reached)
        else:
            self._pending = None
        self._close_journal(keep)
