"""Run the robot's pipeline through simulated episodes, as the experiments need.

The same :class:`~robotd.pipeline.Pipeline` as the daemon (camera rendering, vision, the
logical sensors, the ASM and its learning) on simulated time, with the arena's verdicts as
episode ends and a time limit per episode.  No sockets, no disk.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import field
from typing import Any

from robotd.asm.brain import AsmBrain
from robotd.clock import SimClock
from robotd.config import Config
from robotd.errors import HalError
from robotd.hal.bundle import Hal, Outcome
from robotd.hal.registry import create_hal, hal_settings
from robotd.pipeline import Pipeline
from robotd.records import record


@record
class EpisodeResult:
    """One episode: how it ended, how long it took, what each pattern did."""

    outcome: str
    duration_s: float
    ticks: int
    steps: dict[str, int]
    activations: dict[str, int]
    rewards: dict[str, int]
    patterns_fired: int
    extra: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        """Plain data for ``--json``."""
        return {"outcome": self.outcome, "duration_s": round(self.duration_s, 2),
                "ticks": self.ticks, "steps": dict(self.steps),
                "activations": dict(self.activations), "rewards": dict(self.rewards),
                "patterns_fired": self.patterns_fired, **self.extra}


class SimRunner:
    """A simulated robot with a brain, run episode by episode on simulated time."""

    def __init__(self, config: Config, brain: AsmBrain, *, hal_url: str) -> None:
        if not hal_url.startswith("sim://"):
            raise HalError(f"experiments run on the simulator, not on {hal_url!r}")
        self.config = config
        self.clock = SimClock()
        self.hal: Hal = create_hal(hal_url, hal_settings(config, self.clock))
        self.brain = brain
        self.pipeline: Pipeline | None = None

    def __enter__(self) -> SimRunner:
        self.hal.open()
        self.pipeline = Pipeline(self.config, self.hal, self.brain)
        return self

    def __exit__(self, *exc: object) -> None:
        self.hal.close()

    def episode(self, *, timeout_s: float, options: dict[str, Any] | None = None,
                seed: int | None = None, until: Any = None) -> EpisodeResult:
        """Reset the arena (``options`` as ``World.reset``) and run one episode.

        ``until(brain, sensed)`` may end the episode early with an outcome string (the plan
        experiment's "both tasks satisfied"); otherwise it ends on the arena's verdict (success
        or escape) or after ``timeout_s`` of simulated time.
        """
        assert self.pipeline is not None and self.hal.arena is not None
        self.hal.drive.stop()
        self.hal.arena.reset(seed=seed, options=options)
        self.pipeline.reset_episode()
        brain = self.brain
        brain.layer.reset_counts()
        fired_before = brain.patterns_fired
        start_s = self.clock.monotonic()
        period_s = self.config.tick.period_s
        ticks = 0
        outcome: Outcome | None = None
        label: str | None = None
        while True:
            now_s = self.clock.monotonic()
            sensed = self.pipeline.sense_and_decide(now_s)
            ticks += 1
            if sensed.outcome is not None:
                outcome = sensed.outcome
            elif until is not None:
                label = until(brain, sensed)
                if label is not None:
                    outcome = Outcome.SUCCESS
            if outcome is None and now_s - start_s >= timeout_s:
                outcome = Outcome.TIMEOUT
            if outcome is not None:
                break
            self.pipeline.act(sensed.command)
            self.clock.sleep_until(now_s + period_s)
        self.hal.drive.stop()
        layer = brain.layer
        result = EpisodeResult(
            outcome=label or outcome.value,
            duration_s=self.clock.monotonic() - start_s,
            ticks=ticks,
            steps=dict(layer.steps),
            activations=dict(layer.activations),
            rewards=dict(Counter(layer.rewards)),
            patterns_fired=brain.patterns_fired - fired_before,
        )
        brain.end_episode(outcome)
        return result
