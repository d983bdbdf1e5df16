"""One simulated robot's session: the world, the clock, and the world's lazy advance.

The devices of one ``sim://`` robot share a :class:`SimSession`.  Nothing runs in the
background: whenever a device is read or commanded, :meth:`SimSession.sync` advances the world
(in its fixed physics substeps) up to the clock's ``monotonic()``, so the same code runs in real
time (``RealClock``) and in simulated time (``SimClock``, ``--fast``).  On the way it handles
the two events that must happen at their own instants, not when someone next looks:

* the motor board's command watchdog: wheels stop ``watchdog_s`` after the last command;
* the camera's exposures, every ``1 / fps`` seconds: the world's view at the last exposure is
  kept (a few floats) so the frame, rendered only if somebody asks for it, shows the world as
  it was at its time stamp.
"""

from __future__ import annotations

import math
from dataclasses import field

from robotd.clock import Clock
from robotd.records import record
from sim_hal.world import SceneState, World, WorldParams


@record(frozen=True)
class SessionParams:
    """The session's settings besides the world's."""

    world: WorldParams = field(default_factory=WorldParams)
    seed: int = 0
    watchdog_s: float = 0.3  # 0 disables the watchdog
    camera_fps: float = 15.0


class SimSession:
    """The world behind one simulated robot, advanced lazily to the clock."""

    def __init__(self, params: SessionParams, clock: Clock) -> None:
        self.params = params
        self.clock = clock
        self._world: World | None = None
        self._users = 0
        self._base_s = 0.0  # clock time at which the world's episode time was zero
        self._synced_s = 0.0  # episode time the world has been stepped to
        self._watchdog_at: float | None = None  # clock time the wheels stop
        self._camera_t0: float | None = None  # clock time of exposure 0
        self._exposed = -1  # index of the newest exposure snapshot
        self._snapshot: SceneState | None = None
        self._encoder_carry_mm = (0.0, 0.0)  # wheel distances of earlier episodes

    # --- lifecycle -----------------------------------------------------------------------

    @property
    def world(self) -> World:
        """The world, created (and its episode time started) on first use."""
        if self._world is None:
            self._world = World(self.params.world, seed=self.params.seed)
            self._base_s = self.clock.monotonic()
            self._synced_s = 0.0
        return self._world

    def acquire(self) -> None:
        """A device opens."""
        _ = self.world
        self._users += 1

    def release(self) -> None:
        """A device closes."""
        self._users = max(self._users - 1, 0)

    # --- time ------------------------------------------------------------------------------

    def sync(self) -> float:
        """Advance the world to the clock's now, handling the events on the way; returns now."""
        world = self.world
        now = self.clock.monotonic()
        while True:
            event = self._next_event(now)
            if event is None:
                break
            at, kind = event
            self._advance(world, at)
            if kind == "watchdog":
                world.set_wheel_speeds(0.0, 0.0)
                self._watchdog_at = None
            else:
                self._exposed = self._exposure_index(at)
                self._snapshot = world.scene()
        self._advance(world, now)
        return now

    def _next_event(self, now: float) -> tuple[float, str] | None:
        best: tuple[float, str] | None = None
        if self._watchdog_at is not None and self._watchdog_at <= now:
            best = (self._watchdog_at, "watchdog")
        if self._camera_t0 is not None:
            newest = self._exposure_index(now)
            if newest > self._exposed:  # only the newest exposure matters: older ones drop
                at = self._camera_t0 + newest / self.params.camera_fps
                if best is None or at < best[0]:
                    best = (at, "exposure")
        return best

    def _exposure_index(self, at_s: float) -> int:
        assert self._camera_t0 is not None
        return math.floor((at_s - self._camera_t0) * self.params.camera_fps + 1e-9)

    def _advance(self, world: World, clock_s: float) -> None:
        target = clock_s - self._base_s
        if target > self._synced_s:
            world.step(target - self._synced_s)
            self._synced_s = target

    # --- devices' helpers ---------------------------------------------------------------------

    def command_wheels(self, left_mm_s: float, right_mm_s: float) -> None:
        """A wheel command from the drive: re-arms the watchdog."""
        now = self.sync()
        self.world.set_wheel_speeds(left_mm_s, right_mm_s)
        if self.params.watchdog_s > 0:
            moving = left_mm_s != 0.0 or right_mm_s != 0.0
            self._watchdog_at = now + self.params.watchdog_s if moving else None

    def encoders_mm(self) -> tuple[float, float]:
        """Wheel distances since the session began, across episodes."""
        left, right = self.world.encoders_mm()
        return left + self._encoder_carry_mm[0], right + self._encoder_carry_mm[1]

    def start_camera(self) -> None:
        """The camera opens: exposures from now on, every 1/fps."""
        self._camera_t0 = self.sync()
        self._exposed = 0
        self._snapshot = None

    def stop_camera(self) -> None:
        """The camera closes: no more exposures."""
        self._camera_t0 = None
        self._snapshot = None

    def take_snapshot(self) -> tuple[int, float, SceneState] | None:
        """The newest exposure not yet taken: (index, clock stamp, view), else ``None``."""
        self.sync()
        snapshot, self._snapshot = self._snapshot, None
        if snapshot is None or self._camera_t0 is None:
            return None
        return (self._exposed, self._camera_t0 + self._exposed / self.params.camera_fps,
                snapshot)

    def reset_episode(self, seed: int | None, options: dict[str, object] | None) -> None:
        """A new episode of the world; the encoders and the camera's clock carry on."""
        now = self.sync()
        world = self.world
        left, right = self.encoders_mm()
        world.reset(seed=seed, options=options)
        self._encoder_carry_mm = (left, right)
        self._base_s = now
        self._synced_s = 0.0
        self._watchdog_at = None
        self._snapshot = None  # the exposure in flight showed the old episode
