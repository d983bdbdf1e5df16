"""Task switching through the whole brain as the battery runs down and is charged up again.

The charging SBM must win when the battery is low and box pushing when it is high, and the
mutual inhibition of Eq. 1 must keep the choice from flickering while the reading jumps by the
load's sag (the simulator's pack reads up to 0.1 lower while both wheels drive).
"""

from __future__ import annotations

import math

import pytest

from robotd.asm.brain import AsmBrain
from robotd.asm.types import Observation
from robotd.config import Config, with_overrides

from asm_helpers import obj

SAG = 0.06  # the reading's swing between standing and driving


def observation(now_s: float, battery: float, *, charging: bool = False,
                box_in_goal: bool = False) -> Observation:
    states = {"box": obj("box", 20.0, 0.8), "goal": obj("goal", 35.0, 1.6),
              "charger": obj("charger", None)}
    return Observation(now_s, states, {k: s.bearing_deg for k, s in states.items()},
                       frozenset(("box", "goal")), battery, charging, 0.0, -20.0,
                       {"box_in_goal": box_in_goal})


def sweep(brain: AsmBrain, *, dock_on_the_way_up: bool = False
          ) -> list[tuple[float, str]]:
    """Down from full to 0.1 and back, sagging like a loaded pack; (charge, task) switches."""
    true_levels = [1.0 - i * 0.002 for i in range(451)] + [0.1 + i * 0.002 for i in range(451)]
    switches: list[tuple[float, str]] = []
    task = None
    for tick, level in enumerate(true_levels):
        up = tick > 450
        charging = dock_on_the_way_up and up
        # The load comes and goes with the primitives: a square wave of the sag.
        reading = level - SAG * (0.5 + 0.5 * math.copysign(1.0, math.sin(tick * 0.7)))
        if charging:
            reading = level + 0.1375  # the charging current lifts the terminal voltage
        brain.step(observation(tick * 0.1, min(reading, 1.0), charging=charging))
        assert brain.task is not None
        if brain.task.name != task:
            switches.append((round(level, 3), brain.task.name))
            task = brain.task.name
    return switches


def brain_for(plan: str, **asm: object) -> AsmBrain:
    config = with_overrides(Config(), learn={"learner": "hand"}, asm={"plan": plan, **asm})
    return AsmBrain(config, mode="run", seed=1)


@pytest.mark.parametrize("plan", ["innate", "designed"])
def test_charging_wins_when_low_box_pushing_when_high_without_oscillating(plan: str) -> None:
    switches = sweep(brain_for(plan))
    assert [task for _, task in switches] == ["box-pushing", "battery-charging", "box-pushing"]
    down, up = switches[1][0], switches[2][0]
    assert 0.3 < down < 0.65  # takes over when the battery runs low ...
    assert up > down + 3 * SAG  # ... and lets go only well above: hysteresis wider than sag


def test_on_the_dock_charging_holds_until_charged() -> None:
    switches = sweep(brain_for("innate"), dock_on_the_way_up=True)
    assert [task for _, task in switches] == ["box-pushing", "battery-charging", "box-pushing"]
    charged = Config().asm.charged_fraction
    assert switches[2][0] + 0.1375 >= charged - 0.005  # let go when the reading is "charged"


def test_weak_inhibition_flickers_with_the_sag() -> None:
    # The same sweep with I < 1: one switching point, crossed back and forth by the sag.
    switches = sweep(brain_for("innate", inhibition_gain=0.5))
    assert len(switches) > 5


def test_a_task_satisfied_first_still_rewards_the_firing_that_did_it() -> None:
    # Box pushing goes first (the battery is fine), explores, and the box reaches the goal:
    # the task lets go at once, and the firing that got there must still reach the plan
    # learner as a success, though the switch to charging cuts it short.
    config = with_overrides(Config(), learn={"learner": "hand"}, asm={"plan": "innate"})
    brain = AsmBrain(config, mode="learn", seed=1)
    now_s = 0.0
    for _ in range(20):
        brain.step(observation(now_s, 0.7))
        now_s += 0.1
    assert brain.task is not None and brain.task.name == "box-pushing"
    assert brain.fired_task == "box-pushing"
    for _ in range(20):
        brain.step(observation(now_s, 0.7, box_in_goal=True))
        now_s += 0.1
    assert brain.task.name == "battery-charging"
    assert ("box-pushing", "box_in_goal") in brain.plan_learner.learner.goals


def test_tables_of_another_learner_load_with_a_warning_of_what_is_left_behind(
        caplog: pytest.LogCaptureFixture) -> None:
    from robotd.asm.brain import AsmBrain
    from robotd.config import Config, with_overrides

    spql = AsmBrain(with_overrides(Config(), learn={"learner": "spql"}), mode="learn", seed=0)
    learner = spql.learned_patterns()["turn"].learner
    learner.update((1,), 0, 0.0, (2,), False)
    learner.update((2,), 1, 1.0, (5,), True)
    tables = spql.state_dict()
    q = AsmBrain(with_overrides(Config(), learn={"learner": "q"}), mode="learn", seed=0)
    with caplog.at_level("WARNING", logger="robotd.asm"):
        q.load_state_dict(tables)
    warned = [r.getMessage() for r in caplog.records if r.name == "robotd.asm"]
    assert any("tables.turn were learned by spql and load into q" in m for m in warned)
    assert q.learned_patterns()["turn"].learner.q_values((2,)) == learner.q_values((2,))
    caplog.clear()
    with caplog.at_level("WARNING", logger="robotd.asm"):
        spql.load_state_dict(tables)  # its own kind: nothing to say
    assert not [r for r in caplog.records if r.name == "robotd.asm"]


def test_the_brain_mirrors_its_learned_patterns_when_the_config_says_so() -> None:
    from robotd.asm.brain import AsmBrain
    from robotd.config import Config, with_overrides

    plain = AsmBrain(Config(), mode="learn", seed=0)
    assert all(p.mirror is None for p in plain.learned_patterns().values())
    brain = AsmBrain(with_overrides(Config(), asm={"mirror_patterns": ["turn", "push"]}),
                     mode="learn", seed=0)
    assert brain.learned_patterns()["move-to-the-position"].mirror is None
    push = brain.learned_patterns()["push"]
    assert push.mirror is not None
    names = brain.primitives.names
    twins = {names[a]: names[push.mirror.primitive[a]] for a in push.actions}
    assert twins == {"moveF": "moveF", "moveFFL": "moveFFR", "moveFFR": "moveFFL"}
