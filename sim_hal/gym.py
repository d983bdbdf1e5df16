"""A Gymnasium env of the push-box-into-goal task, registered as ``robotd/PBIG-v0``.

Importing this module registers the env (Gymnasium is the optional extra ``gym``)::

    import gymnasium
    import sim_hal.gym  # noqa: F401  (registers robotd/PBIG-v0)
    env = gymnasium.make("robotd/PBIG-v0", obs="state")

**Actions**: ``Discrete(n)``, the daemon's primitive motor actions (``robotd.config``'s
``[actions.primitives]``, the paper's Fig. 8a names; ``actions=`` an ``ActionsConfig`` for
other ones, e.g. ``load_config(path).actions``), in their order; the built-in nine are moveF,
moveFFL, moveFFR, moveFL, moveFR, turnL, turnR, turnLL, turnRR.  Each is held for its own
``duration_s`` (0.5 s each, built in) of simulated time, or for ``action_duration_s`` if that
is given, so one step is one primitive action.  The head stays at pan 0, the default tilt.
A step after the episode terminated raises ``ResetNeeded`` (a loop that forgot to reset would
count the same success again and again).

**Observations** (``obs=``):

* ``"image"`` (default): the head camera's frame, ``uint8`` (height, width, 3), RGB (or BGR with
  ``bgr=True``, as the HAL camera gives it to robotd's vision), 160 x 120 by default;
* ``"state"``: a ``float32`` vector, in the robot's frame: box distance (m), cos and sin of the
  box's bearing, goal distance, cos and sin of the goal's bearing, then the robot's x, y (m),
  cos and sin of its heading, and the battery's charge fraction (names in :data:`STATE_NAMES`);
* ``"dict"``: both, as ``{"image": ..., "state": ...}``.

**Rewards**: +1 when the box's centre enters the goal (the episode terminates), ``-escape_penalty``
(default -1) when the robot or the box leaves the playground (terminates too), else 0.  The
time limit is the registration's ``max_episode_steps`` (240 steps, 120 s, as the daemon's
``episode_timeout_s``): truncation, Gymnasium style.  ``info`` holds the true state
(:meth:`sim_hal.world.World.ground_truth`, less its episode counter).

``reset(seed=..., options=...)`` takes the world's reset options (``start``: 1, 2 or 0 for
random, the default here; ``robot_pose``; ``box_pose``; ``battery``).  ``render()`` with
``render_mode="rgb_array"`` returns the camera's view as RGB.
"""

from __future__ import annotations

import math
from typing import Any, SupportsFloat

import gymnasium
import numpy as np
import numpy.typing as npt
from gymnasium import spaces

from robotd.config import ActionsConfig
from robotd.hal.bundle import Outcome
from robotd.hal.camera_model import PinholeCamera
from sim_hal.errors import SimInputError
from sim_hal.layout import GOAL, RANDOM_START
from sim_hal.physics import PhysicsParams
from sim_hal.render import Renderer, RenderParams
from sim_hal.world import World, WorldParams

ENV_ID = "robotd/PBIG-v0"
MAX_EPISODE_STEPS = 240
STATE_NAMES = ("box_distance_m", "box_bearing_cos", "box_bearing_sin", "goal_distance_m",
               "goal_bearing_cos", "goal_bearing_sin", "robot_x_m", "robot_y_m",
               "robot_heading_cos", "robot_heading_sin", "charge_fraction")
_STATE_LOW = np.array([0, -1, -1, 0, -1, -1, -1.5, -1.5, -1, -1, 0], dtype=np.float32)
_STATE_HIGH = np.array([6, 1, 1, 6, 1, 1, 3.5, 3.5, 1, 1, 1], dtype=np.float32)
OBS_MODES = ("image", "state", "dict")

Observation = Any  # an image array, a state vector, or a dict of both


class PBIGEnv(gymnasium.Env[Observation, np.int64]):
    """Push the box into the goal (see the module docstring)."""

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 2}  # noqa: RUF012

    def __init__(self, *, obs: str = "image", width_px: int = 160, height_px: int = 120,
                 hfov_deg: float = 60.0, action_duration_s: float | None = None, start: int = 0,
                 noise: float = 3.0, lighting: float = 1.0, slip: float = 1.0,
                 escape_penalty: float = 1.0, bgr: bool = False,
                 actions: ActionsConfig | None = None,
                 render_mode: str | None = None) -> None:
        if obs not in OBS_MODES:
            raise SimInputError(f"obs={obs!r} is not one of {', '.join(OBS_MODES)}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise SimInputError(f"render_mode={render_mode!r} is not None or 'rgb_array'")
        if action_duration_s is not None and not 0.01 <= action_duration_s <= 10.0:
            raise SimInputError(f"action_duration_s={action_duration_s} is not in [0.01, 10]")
        if not escape_penalty >= 0:
            raise SimInputError(f"escape_penalty={escape_penalty} must not be negative")
        primitives = (actions or ActionsConfig()).primitives
        self.action_names = tuple(primitives)
        self._wheel_speeds = [(p.left_mm_s, p.right_mm_s) for p in primitives.values()]
        # How long each is held: its own duration, unless one is given for all.
        self._durations_s = [float(action_duration_s) if action_duration_s is not None
                             else p.duration_s for p in primitives.values()]
        try:
            camera = PinholeCamera(width_px, height_px, hfov_deg)
            world_params = WorldParams(physics=PhysicsParams(slip=slip), lighting=lighting,
                                       start=start)
            render_params = RenderParams(noise_sigma=noise)
        except ValueError as exc:
            raise SimInputError(str(exc)) from None
        self.obs_mode = obs
        self.render_mode = render_mode
        self.action_duration_s = action_duration_s
        self.escape_penalty = float(escape_penalty)
        self._bgr = bool(bgr)
        self._camera = camera
        self._world_params = world_params
        self._render_params = render_params
        self._world: World | None = None  # built on the first reset
        self._terminated = False
        self._renderer: Renderer | None = None
        self.action_space = spaces.Discrete(len(self._wheel_speeds))
        image_space = spaces.Box(0, 255, (height_px, width_px, 3), np.uint8)
        state_space = spaces.Box(_STATE_LOW, _STATE_HIGH, dtype=np.float32)
        self.observation_space: spaces.Space[Any] = (
            image_space if obs == "image" else state_space if obs == "state"
            else spaces.Dict({"image": image_space, "state": state_space}))

    @property
    def world(self) -> World:
        """The simulated world (built at the first reset)."""
        if self._world is None:
            raise gymnasium.error.ResetNeeded("call reset() before using the env")
        return self._world

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[Observation, dict[str, Any]]:
        """Start an episode; the seed re-seeds the world's one ``np_random``.

        A refused reset (bad ``options``) changes nothing: not the episode, not the generator
        (its seed does not take effect), and before a first good reset there is still no
        episode to step.
        """
        # Gymnasium keeps the generator (and, in newer releases, its seed) in these.
        saved = {name: getattr(self, name) for name in ("_np_random", "_np_random_seed")
                 if hasattr(self, name)}
        world = self._world
        world_rng = world.np_random if world is not None else None
        try:
            super().reset(seed=seed)
            world_options = dict(options or {})
            world_options.setdefault("start", self._world_params.start)
            if self._world is None:
                # The world draws from the env's generator, so that there is one np_random.
                self._world = World(self._world_params, seed=0)
            self._world.np_random = self.np_random
            self._world.reset(options=world_options)
        except BaseException:
            for name, value in saved.items():
                setattr(self, name, value)
            self._world = world
            if world is not None and world_rng is not None:
                world.np_random = world_rng
            raise
        self._world.set_head_target(0.0, self._world_params.default_tilt_deg)
        self._terminated = False
        return self._observe(), self._info()

    def step(self, action: np.int64 | int,
             ) -> tuple[Observation, SupportsFloat, bool, bool, dict[str, Any]]:
        """Hold one primitive action for its duration (see the module docstring)."""
        world = self.world
        if self._terminated:
            raise gymnasium.error.ResetNeeded("the episode terminated: call reset() first")
        if isinstance(action, (bool, np.bool_)) or not self.action_space.contains(action):
            raise SimInputError(f"action {action!r} is not in {self.action_space}")
        index = int(action)
        left, right = self._wheel_speeds[index]
        world.set_wheel_speeds(left, right)
        world.step(self._durations_s[index])
        outcome = world.outcome()
        self._terminated = outcome is not None
        reward = (1.0 if outcome is Outcome.SUCCESS else
                  -self.escape_penalty if outcome is Outcome.ESCAPE else 0.0)
        return self._observe(), reward, outcome is not None, False, self._info()

    def render(self) -> npt.NDArray[np.uint8] | None:
        """The camera's view as RGB (``render_mode="rgb_array"``), else ``None``."""
        if self.render_mode != "rgb_array":
            return None
        return _to_rgb(self._frame())

    def close(self) -> None:
        """Release the renderer's buffers.  Idempotent."""
        self._renderer = None

    # --- observations ---------------------------------------------------------------------------

    def _info(self) -> dict[str, Any]:
        info = self.world.ground_truth()
        del info["episode"]  # a counter of resets: two runs from one seed must agree
        return info

    def _frame(self) -> npt.NDArray[np.uint8]:
        if self._renderer is None:
            self._renderer = Renderer(self._camera, self._render_params)
        return self._renderer.render(self.world.scene())

    def _image(self) -> npt.NDArray[np.uint8]:
        frame = self._frame()
        if self._bgr:
            return frame.copy()
        return _to_rgb(frame)

    def _state(self) -> npt.NDArray[np.float32]:
        world = self.world
        robot, box = world.robot_pose(), world.box_pose()
        goal_x, goal_y = GOAL.centre
        cos_h, sin_h = math.cos(robot.heading_rad), math.sin(robot.heading_rad)
        values: list[float] = []
        for x, y in ((box.x_m, box.y_m), (goal_x, goal_y)):
            dx, dy = x - robot.x_m, y - robot.y_m
            distance = math.hypot(dx, dy)
            bearing = math.atan2(dy, dx) - robot.heading_rad
            values += [distance, math.cos(bearing), math.sin(bearing)]
        values += [robot.x_m, robot.y_m, cos_h, sin_h, world.charge_fraction]
        state = np.clip(np.asarray(values, dtype=np.float32), _STATE_LOW, _STATE_HIGH)
        return state

    def _observe(self) -> Observation:
        if self.obs_mode == "image":
            return self._image()
        if self.obs_mode == "state":
            return self._state()
        return {"image": self._image(), "state": self._state()}


def _to_rgb(frame: npt.NDArray[np.uint8]) -> npt.NDArray[np.uint8]:
    """A new RGB array from a BGR frame (the renderer reuses its buffers)."""
    return np.ascontiguousarray(frame[:, :, ::-1])


def register() -> None:
    """Register ``robotd/PBIG-v0`` (done on import; calling it again does nothing)."""
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point="sim_hal.gym:PBIGEnv",
                           max_episode_steps=MAX_EPISODE_STEPS)


register()

__all__ = ["ENV_ID", "MAX_EPISODE_STEPS", "OBS_MODES", "RANDOM_START", "STATE_NAMES", "PBIGEnv",
           "register"]
