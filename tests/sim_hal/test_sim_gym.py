"""The Gymnasium env robotd/PBIG-v0."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sim_hal.gym as pbig
from robotd.config import ActionsConfig, PrimitiveActionConfig
from robotd.errors import HalError


@pytest.mark.parametrize("obs", pbig.OBS_MODES)
def test_the_env_passes_gymnasiums_checker(obs: str) -> None:
    env = gymnasium.make(pbig.ENV_ID, obs=obs, width_px=64, height_px=48,
                         render_mode="rgb_array")
    check_env(env.unwrapped)
    env.close()
    env.close()


def test_registration_spaces_and_time_limit() -> None:
    pbig.register()  # again: nothing happens
    spec = gymnasium.spec(pbig.ENV_ID)
    assert spec.max_episode_steps == pbig.MAX_EPISODE_STEPS
    env = gymnasium.make(pbig.ENV_ID, obs="state", max_episode_steps=3)
    assert env.action_space == gymnasium.spaces.Discrete(len(ActionsConfig().primitives))
    assert env.unwrapped.action_names[:2] == ("moveF", "moveFFL")  # type: ignore[attr-defined]
    assert env.observation_space.shape == (len(pbig.STATE_NAMES),)
    env.reset(seed=0)
    results = [env.step(6) for _ in range(3)]  # turnL on the spot: never ends by itself
    assert [r[3] for r in results] == [False, False, True]
    assert not any(r[2] for r in results)
    env.close()


def test_pushing_the_box_into_the_goal_earns_plus_one() -> None:
    env = gymnasium.make(pbig.ENV_ID, obs="state", slip=0.0)
    env.reset(seed=1, options={"start": 1, "robot_pose": (1.0, 1.2, 90.0),
                               "box_pose": (1.0, 1.45, 0.0)})
    total, steps, terminated = 0.0, 0, False
    while not terminated and steps < 20:
        _, reward, terminated, truncated, info = env.step(0)  # moveF
        total += float(reward)
        steps += 1
    assert terminated and not truncated
    assert total == 1.0
    assert info["outcome"] == "success"
    with pytest.raises(gymnasium.error.ResetNeeded):  # not the same success again
        env.step(0)
    env.reset(seed=1)
    env.step(0)  # a reset starts over
    env.close()


def test_each_primitive_is_held_for_its_own_duration() -> None:
    actions = ActionsConfig(primitives={
        "moveF": PrimitiveActionConfig(200.0, 200.0),
        "creep": PrimitiveActionConfig(100.0, 100.0, duration_s=0.25),
    })
    env = pbig.PBIGEnv(obs="state", slip=0.0, actions=actions)
    assert env.action_space == gymnasium.spaces.Discrete(2)
    moved = []
    for action in (0, 1):
        env.reset(seed=1, options={"start": 1, "robot_pose": (1.0, 0.8, 90.0),
                                   "box_pose": (0.3, 1.7, 0.0)})
        before = env.world.ground_truth()["robot"]
        env.step(action)
        after = env.world.ground_truth()["robot"]
        moved.append(float(np.hypot(after["x_m"] - before["x_m"], after["y_m"] - before["y_m"])))
        assert env.world.time_s == pytest.approx((0.5, 0.25)[action], abs=0.02)
    assert moved[1] == pytest.approx(moved[0] / 4, rel=0.3)  # half the speed, half the time
    # one duration for all, when given
    env = pbig.PBIGEnv(obs="state", actions=actions, action_duration_s=1.0)
    env.reset(seed=1)
    env.step(1)
    assert env.world.time_s == pytest.approx(1.0, abs=0.02)
    env.close()


def test_escaping_costs_the_penalty() -> None:
    env = gymnasium.make(pbig.ENV_ID, obs="state", escape_penalty=2.5)
    env.reset(seed=1, options={"robot_pose": (1.0, 0.2, -90.0)})
    for _ in range(20):
        _, reward, terminated, _, info = env.step(0)
        if terminated:
            break
    assert terminated
    assert reward == -2.5
    assert info["outcome"] == "escape"
    env.close()


def test_the_state_vector_describes_the_scene() -> None:
    env = gymnasium.make(pbig.ENV_ID, obs="state")
    obs, _ = env.reset(seed=0, options={"robot_pose": (1.0, 0.5, 90.0),
                                        "box_pose": (1.5, 1.0, 0.0)})
    state = dict(zip(pbig.STATE_NAMES, obs.tolist(), strict=True))
    assert state["box_distance_m"] == pytest.approx(np.hypot(0.5, 0.5), abs=1e-5)
    assert state["box_bearing_sin"] == pytest.approx(-np.sqrt(0.5), abs=1e-5)  # to the right
    assert state["goal_bearing_cos"] == pytest.approx(1.0, abs=1e-5)  # straight ahead
    assert state["charge_fraction"] == 1.0
    env.close()


def test_images_are_rgb_or_bgr_and_the_same_for_a_seed() -> None:
    rgb_env = gymnasium.make(pbig.ENV_ID, width_px=64, height_px=48)
    bgr_env = gymnasium.make(pbig.ENV_ID, width_px=64, height_px=48, bgr=True)
    rgb, _ = rgb_env.reset(seed=4)
    bgr, _ = bgr_env.reset(seed=4)
    assert rgb.shape == (48, 64, 3) and rgb.dtype == np.uint8
    assert np.array_equal(rgb, bgr[:, :, ::-1])
    again, _ = rgb_env.reset(seed=4)
    assert np.array_equal(again, rgb)
    other, _ = rgb_env.reset(seed=5)
    assert not np.array_equal(other, rgb)
    rgb_env.close()
    bgr_env.close()


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"obs": "pixels"}, "obs='pixels'"),
    ({"render_mode": "human"}, "render_mode"),
    ({"action_duration_s": 0.0}, "action_duration_s"),
    ({"width_px": 0}, "image size"),
    ({"noise": -1.0}, "noise_sigma"),
    ({"start": 7}, "start"),
])
def test_bad_arguments_are_value_errors(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError, match=message) as info:
        pbig.PBIGEnv(**kwargs)  # type: ignore[arg-type]
    assert isinstance(info.value, HalError)


def test_bad_actions_and_steps_before_reset_are_refused() -> None:
    env = pbig.PBIGEnv(obs="state")
    with pytest.raises(gymnasium.error.ResetNeeded):
        env.step(0)
    env.reset(seed=0)
    n = len(ActionsConfig().primitives)
    with pytest.raises(ValueError, match=f"action {n}"):
        env.step(n)
    with pytest.raises(ValueError, match="action True"):  # a bool is not an action index
        env.step(True)  # type: ignore[arg-type]
    env.close()


def test_a_refused_reset_changes_nothing() -> None:
    env = pbig.PBIGEnv(obs="state")
    with pytest.raises(ValueError):
        env.reset(seed=0, options={"bogus": 1})
    with pytest.raises(gymnasium.error.ResetNeeded):  # a refused first reset starts nothing
        env.step(0)
    first, _ = env.reset(seed=0)
    twin = pbig.PBIGEnv(obs="state")
    assert np.array_equal(first, twin.reset(seed=0)[0])
    # A refused reset in the middle leaves the episode, and the generator, as they were:
    # its seed does not take effect.
    env.step(1)
    twin.step(1)
    with pytest.raises(ValueError):
        env.reset(seed=7, options={"bogus": 1})
    a, *_ = env.step(2)
    b, *_ = twin.step(2)
    assert np.array_equal(a, b)
    c, _ = env.reset()
    d, _ = twin.reset()
    assert np.array_equal(c, d)
    env.close()
    twin.close()
