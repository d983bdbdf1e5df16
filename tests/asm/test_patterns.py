"""The action pattern layer: primitives held for their duration, rewards, learning, giving up."""

from __future__ import annotations

import dataclasses

import msgpack
import pytest

from robotd.asm.filters import PbigGeometry, pbig_filters
from robotd.asm.gaze import GazeController
from robotd.asm.layer import ActionPatternLayer, PatternStatus
from robotd.asm.pattern import HandPattern, LearnedPattern, Mirror
from robotd.asm.pbig import PbigStates, SteeringRules, build_patterns
from robotd.asm.primitives import PrimitiveSet
from robotd.asm.search import SearchPattern
from robotd.config import ActionsConfig, AsmConfig
from robotd.learn import SPQL, QLearning
from robotd.vision.statespace import BearingStates

from asm_helpers import BANDS, BEARINGS, percept

PRIMITIVES = PrimitiveSet.from_config(ActionsConfig())
GEO = PbigGeometry(AsmConfig())


def make_layer(patterns, *, learning: bool = True, step_limit: int = 5,
               failure_trigger: str = "entry") -> ActionPatternLayer:
    gaze = GazeController(pan_min_deg=-90, pan_max_deg=90, tilt_deg=-20, dwell_s=0.6)
    return ActionPatternLayer(PRIMITIVES, patterns, gaze, learning=learning,
                              step_limit=step_limit, failure_trigger=failure_trigger)


def test_primitives_follow_the_config_order_and_validate() -> None:
    assert PRIMITIVES.names[0] == "moveF"
    assert PRIMITIVES.has("turnL") and not PRIMITIVES.has("fly")
    with pytest.raises(KeyError, match="no primitive action 'fly'"):
        PRIMITIVES.index("fly")
    assert PRIMITIVES.signature()["moveF"] == [200.0, 200.0, 0.5]


def test_a_primitive_is_held_for_its_duration_then_a_new_one_is_chosen() -> None:
    choices = iter(["turnL", "moveF", "moveF"])
    pattern = HandPattern("p", lambda p: 0, lambda p: False, lambda p, s: next(choices))
    layer = make_layer({"p": pattern})
    layer.fire("p", percept(0.0))
    first = layer.tick(percept(0.0))
    assert first.boundary and first.command.action == "turnL"
    assert first.command.left_mm_s < 0 < first.command.right_mm_s
    held = layer.tick(percept(0.3))
    assert not held.boundary and held.command.action == "turnL"
    assert layer.tick(percept(0.5)).command.action == "moveF"
    assert layer.steps["p"] == 2


def test_reaching_the_reward_state_rewards_the_last_tuple_and_stops() -> None:
    learner = SPQL(n_actions=len(PRIMITIVES), seed=0)
    reached = {"now": False}
    pattern = LearnedPattern("p", lambda p: "s" if not reached["now"] else "g",
                             lambda p: reached["now"], learner)
    layer = make_layer({"p": pattern})
    layer.fire("p", percept(0.0))
    layer.tick(percept(0.0))
    reached["now"] = True
    out = layer.tick(percept(0.6))
    assert out.status is PatternStatus.REACHED
    assert out.command.action == "stop" and out.command.left_mm_s == 0
    assert learner.n_steps == 1 and max(learner.q_values("s")) > 0
    assert layer.rewards["p"] == 1


def test_a_firing_let_go_of_in_its_reward_state_is_still_rewarded() -> None:
    # An exploring plan fires another pattern the moment the situation changes, mid-primitive,
    # and the change is usually this pattern reaching its reward state.
    for let_go in ("fire", "idle", "end_episode"):
        learner = SPQL(n_actions=len(PRIMITIVES), seed=0)
        reached = {"now": False}
        pattern = LearnedPattern("p", lambda p, r=reached: "g" if r["now"] else "s",
                                 lambda p, r=reached: r["now"], learner)
        other = LearnedPattern("q", lambda p: "x", lambda p: False,
                               SPQL(n_actions=len(PRIMITIVES), seed=1))
        layer = make_layer({"p": pattern, "q": other})
        layer.fire("p", percept(0.0))
        layer.tick(percept(0.0))  # a primitive under way
        reached["now"] = True
        if let_go == "fire":
            layer.fire("q", percept(0.2))  # before the primitive's boundary
        elif let_go == "idle":
            layer.idle(percept(0.2))
        else:
            layer.end_episode(True, percept(0.2))
        assert layer.rewards["p"] == 1, let_go
        assert learner.n_steps == 1 and max(learner.q_values("s")) > 0, let_go
        assert learner.rewards.mean("g") == 1.0, let_go


def test_run_mode_does_not_learn_and_takes_the_most_reliable_tuple() -> None:
    learner = SPQL(n_actions=len(PRIMITIVES), seed=0)
    for _ in range(5):
        learner.update("s", PRIMITIVES.index("turnR"), 1.0, "g", True)
    pattern = LearnedPattern("p", lambda p: "s", lambda p: False, learner)
    layer = make_layer({"p": pattern}, learning=False)
    layer.fire("p", percept(0.0))
    for t in range(4):
        assert layer.tick(percept(t * 0.5)).command.action == "turnR"
    assert learner.n_steps == 5


def test_a_pattern_gives_up_after_its_step_limit() -> None:
    pattern = HandPattern("p", lambda p: 0, lambda p: False, lambda p, s: "moveF")
    layer = make_layer({"p": pattern}, step_limit=3)
    layer.fire("p", percept(0.0))
    statuses = [layer.tick(percept(t * 0.5)).status for t in range(5)]
    assert statuses[:3] == [PatternStatus.RUNNING] * 3
    assert statuses[3] is PatternStatus.GAVE_UP
    assert layer.steps["p"] == 3


def test_an_escape_discards_the_firing_in_progress_but_not_a_finished_one() -> None:
    learner = SPQL(n_actions=len(PRIMITIVES), seed=0)
    done = {"now": False}
    pattern = LearnedPattern("p", lambda p: "g" if done["now"] else "s",
                             lambda p: done["now"], learner, keep_memory_of_failures=False)
    layer = make_layer({"p": pattern}, step_limit=100)
    layer.fire("p", percept(0.0))
    for t in range(3):
        layer.tick(percept(t * 0.5))
    done["now"] = True
    assert layer.tick(percept(1.5)).status is PatternStatus.REACHED  # this firing is kept
    kept = learner.state_dict()["q"]
    done["now"] = False
    layer.fire("p", percept(2.0))  # a second firing, then the trial fails
    for t in range(3):
        layer.tick(percept(2.0 + t * 0.5))
    layer.end_episode(keep=False)
    assert learner.state_dict()["q"] == kept and learner.n_discarded == 1
    assert learner.n_episodes == 1


def test_search_sweeps_the_head_and_stands_still_then_turns() -> None:
    search = SearchPattern("search", ("box", "goal"), pan_min_deg=-90, pan_max_deg=90,
                           tilt_deg=-20, pan_speed_deg_s=120, turn_steps=2)
    layer = make_layer({"search": search}, step_limit=100)
    layer.fire("search", percept(0.0))
    pans = []
    actions = []
    for t in range(60):
        out = layer.tick(percept(t * 0.1))
        pans.append(out.command.pan_deg)
        actions.append(out.command.action)
    # sampled every 0.1 s at 120 deg/s: within one 12 deg step of each limit
    assert max(pans) == pytest.approx(90, abs=12) and min(pans) == pytest.approx(-90, abs=12)
    assert actions[0] == "stop" and "turnL" in actions
    found = percept(6.0, box=(10.0, 1.0), goal=(-20.0, 2.0))
    assert search.reached(found)
    assert layer.tick(found).status is PatternStatus.REACHED


def test_gaze_alternates_between_the_objects_it_is_given() -> None:
    gaze = GazeController(pan_min_deg=-90, pan_max_deg=90, tilt_deg=-20, dwell_s=0.6)
    p = percept(0.0, box=(30.0, 1.0), goal=(-120.0, 2.0))
    assert gaze.head(p, ("box", "goal")) == (30.0, -20)
    later = percept(0.7, box=(30.0, 1.0), goal=(-120.0, 2.0))
    assert gaze.head(later, ("box", "goal")) == (-90.0, -20)  # clamped to the head's range


def test_pbig_geometry_and_filters() -> None:
    filters = pbig_filters(AsmConfig())

    def released(p) -> list[str]:
        return [n for n, f in filters.items() if f.value(p) >= f.threshold]

    assert released(percept(box=(None, None), goal=(5.0, 2.0))) == ["objects_lost"]
    assert released(percept(box=(40.0, 0.5), goal=(-10.0, 1.5))) == ["box_seen"]
    assert released(percept(box=(30.0, 0.5), goal=(33.0, 1.5))) == ["in_position"]
    assert released(percept(box=(2.0, 0.4), goal=(-1.0, 1.5))) == ["facing"]
    assert released(percept(box=(2.0, 0.2), goal=(-1.0, 1.5), box_in_goal=True)) == [
        "box_in_goal"]
    # the box behind the goal is not "in position"
    assert not GEO.aligned(percept(box=(2.0, 2.0), goal=(1.0, 1.0)))


def test_facing_holds_while_pushing_a_box_that_slips_along_the_bumper() -> None:
    geo = PbigGeometry(AsmConfig())
    assert geo.facing(percept(box=(2.0, 0.15), goal=(-1.0, 1.5)))  # touching, straight ahead
    # The box slid: 16 deg off straight ahead, still on the line to the goal (gap 14 deg).
    assert geo.facing(percept(box=(16.0, 0.15), goal=(2.0, 1.5)))
    # Off the line: no longer facing (nor in position).
    assert not geo.facing(percept(box=(30.0, 0.15), goal=(2.0, 1.5)))
    # Not touching, the facing tolerance is the facing one: 16 deg off is not facing.
    geo.reset()
    assert geo.facing(percept(box=(2.0, 0.5), goal=(-1.0, 1.5)))
    assert not geo.facing(percept(box=(16.0, 0.5), goal=(2.0, 1.5)))


PHI = BearingStates(AsmConfig().phi_edges_deg)
STATES = PbigStates(BEARINGS, PHI)


def test_pattern_states_are_plain_and_mark_unknowns() -> None:
    state = STATES.move_to(percept(box=(0.0, 0.2), goal=(None, None)))
    assert state == (BEARINGS.centre_index, -1, BANDS.index(0.2))
    assert msgpack.unpackb(msgpack.packb(state)) == list(state)
    behind = STATES.move_to(percept(box=(30.0, 0.5), goal=(31.0, 1.5)))
    assert behind[1] == PHI.centre_index  # phi 0: the goal right behind the box
    assert STATES.turn(percept(box=(-30.0, 0.5))) == (BEARINGS.index(-30.0),)
    assert STATES.push(percept(box=(0.0, 0.2), goal=(0.0, 0.5)))[2] == BANDS.index(0.5)


def test_hand_rules_turn_toward_the_box_and_circle_to_get_behind_it() -> None:
    rules = SteeringRules(BEARINGS, PHI)
    left = percept(box=(25.0, 0.5), goal=(28.0, 1.5))
    assert rules.turn(left, STATES.turn(left)) == "turnL"
    right = percept(box=(-25.0, 0.5), goal=(-28.0, 1.5))
    assert rules.turn(right, STATES.turn(right)) == "turnR"
    # goal left of the box: the robot must move right to get onto the goal-box line
    p = percept(box=(0.0, 0.5), goal=(40.0, 1.5))
    assert rules.move_to_position(p, STATES.move_to(p)) in ("moveFR", "turnR", "moveFFR")
    p = percept(box=(0.0, 0.5), goal=(-40.0, 1.5))
    assert rules.move_to_position(p, STATES.move_to(p)) in ("moveFL", "turnL", "moveFFL")
    straight = percept(box=(0.0, 0.3), goal=(0.0, 1.5))
    assert rules.push(straight, STATES.push(straight)) == "moveF"


def test_build_patterns_hand_or_learned() -> None:
    hand = build_patterns(AsmConfig(), BEARINGS, pan_min_deg=-90, pan_max_deg=90, tilt_deg=-20,
                          learners=None)
    assert not any(p.learned for p in hand.values())
    learners = {n: SPQL(n_actions=len(PRIMITIVES), seed=i)
                for i, n in enumerate(("move-to-the-position", "turn", "push"))}
    learned = build_patterns(AsmConfig(), BEARINGS, pan_min_deg=-90, pan_max_deg=90,
                             tilt_deg=-20, learners=learners)
    assert {n for n, p in learned.items() if p.learned} == set(learners)
    assert {"search", "search-charger", "approach-charger", "dock"} <= set(learned)


def test_the_bump_reflex_turns_away_from_a_wall_but_not_from_the_box() -> None:
    pattern = HandPattern("p", lambda p: 0, lambda p: False, lambda p, s: "moveF")
    layer = make_layer({"p": pattern}, step_limit=100)
    layer.reflex_steps = 2
    layer.fire("p", percept(0.0))
    assert layer.tick(percept(0.0)).command.action == "moveF"
    wall = dataclasses.replace(percept(0.5, box=(120.0, 1.0)), bumpers=(True, False))
    actions = [layer.tick(dataclasses.replace(wall, now_s=0.5 + 0.5 * i)).command.action
               for i in range(2)]
    free = percept(1.5, box=(120.0, 1.0))
    actions.append(layer.tick(free).command.action)
    assert actions == ["turnR", "turnR", "moveF"]  # left switch: turn right, 2 steps
    assert layer.steps["p"] == 4 and layer.reflexes == 1
    box = dataclasses.replace(percept(2.0, box=(5.0, 0.2)), bumpers=(True, True))
    assert layer.tick(box).command.action == "moveF"  # pushing the box is no bump


def test_a_failure_state_ends_the_firing_as_a_terminal_transition_without_reward() -> None:
    learner = SPQL(n_actions=len(PRIMITIVES), seed=0, q_init=0.5)
    pattern = LearnedPattern("p", lambda p: "s" if p.band("box") != 0 else "hit",
                             lambda p: False, learner)
    pattern.failure_fn = lambda p: p.band("box") == 0
    layer = make_layer({"p": pattern})
    layer.fire("p", percept(0.0, box=(0.0, 1.0)))
    action = layer.tick(percept(0.0, box=(0.0, 1.0))).command.action
    out = layer.tick(percept(0.5, box=(0.0, 0.1)))
    assert out.status is PatternStatus.GAVE_UP and layer.failures["p"] == 1
    # done=True: no bootstrapping from "hit", so the tried action falls below the untried
    values = learner.q_values("s")
    tried = PRIMITIVES.index(action)
    assert values[tried] < 0.5 and all(v == 0.5 for i, v in enumerate(values) if i != tried)


def test_a_pattern_fired_in_its_failure_state_acts_before_it_can_fail() -> None:
    # failure_trigger = "state" (the default is "entry": such a firing would not fail at all)
    learner = SPQL(n_actions=len(PRIMITIVES), seed=0, q_init=0.5)
    pattern = LearnedPattern("p", lambda p: "s" if p.band("box") != 0 else "hit",
                             lambda p: False, learner)
    pattern.failure_fn = lambda p: p.band("box") == 0
    layer = make_layer({"p": pattern}, step_limit=100, failure_trigger="state")
    touching = percept(0.0, box=(0.0, 0.1))
    for i in range(3):  # fired again and again against the box, as a fixed plan would
        layer.fire("p", dataclasses.replace(touching, now_s=float(i)))
        out = layer.tick(dataclasses.replace(touching, now_s=float(i)))
        assert out.status is PatternStatus.RUNNING and out.command.action != "stop"
        out = layer.tick(dataclasses.replace(touching, now_s=i + 0.5))  # still touching
        assert out.status is PatternStatus.GAVE_UP
    assert layer.steps["p"] == 3 and layer.failures["p"] == 3
    assert learner.n_steps == 3  # each firing's one primitive was learned from (terminal)


def _failing_pattern(learner: SPQL) -> LearnedPattern:
    pattern = LearnedPattern("p", lambda p: "s" if p.band("box") != 0 else "hit",
                             lambda p: False, learner)
    pattern.failure_fn = lambda p: p.band("box") == 0
    return pattern


def test_the_failure_reward_is_the_reward_of_the_terminal_transition() -> None:
    learner = SPQL(n_actions=len(PRIMITIVES), seed=0, q_init=0.0, alpha=0.5)
    gaze = GazeController(pan_min_deg=-90, pan_max_deg=90, tilt_deg=-20, dwell_s=0.6)
    layer = ActionPatternLayer(PRIMITIVES, {"p": _failing_pattern(learner)}, gaze,
                               learning=True, step_limit=5, failure_reward=-1.0)
    layer.fire("p", percept(0.0, box=(0.0, 1.0)))
    action = layer.tick(percept(0.0, box=(0.0, 1.0))).command.action
    out = layer.tick(percept(0.5, box=(0.0, 0.1)))
    assert out.status is PatternStatus.GAVE_UP and layer.failures["p"] == 1
    assert learner.q_values("s")[PRIMITIVES.index(action)] == pytest.approx(-0.5)


def test_failure_on_entry_lets_a_firing_that_starts_in_its_failure_state_leave_it() -> None:
    learner = SPQL(n_actions=len(PRIMITIVES), seed=0, q_init=0.5)
    gaze = GazeController(pan_min_deg=-90, pan_max_deg=90, tilt_deg=-20, dwell_s=0.6)
    layer = ActionPatternLayer(PRIMITIVES, {"p": _failing_pattern(learner)}, gaze,
                               learning=True, step_limit=100, failure_trigger="entry")
    touching = percept(0.0, box=(0.0, 0.1))
    layer.fire("p", touching)
    for i in range(4):  # against the box from the start: no failure, however long
        out = layer.tick(dataclasses.replace(touching, now_s=i * 0.5))
        assert out.status is PatternStatus.RUNNING
    assert layer.failures["p"] == 0
    layer.tick(percept(2.0, box=(0.0, 1.0)))  # it got away from the box ...
    out = layer.tick(percept(2.5, box=(0.0, 0.1)))  # ... and ran into it: that fails
    assert out.status is PatternStatus.GAVE_UP and layer.failures["p"] == 1


def test_failure_on_entry_still_fails_a_firing_that_starts_clear_of_the_box() -> None:
    learner = SPQL(n_actions=len(PRIMITIVES), seed=0, q_init=0.5)
    gaze = GazeController(pan_min_deg=-90, pan_max_deg=90, tilt_deg=-20, dwell_s=0.6)
    layer = ActionPatternLayer(PRIMITIVES, {"p": _failing_pattern(learner)}, gaze,
                               learning=True, step_limit=100, failure_trigger="entry")
    layer.fire("p", percept(0.0, box=(0.0, 1.0)))
    layer.tick(percept(0.0, box=(0.0, 1.0)))
    out = layer.tick(percept(0.5, box=(0.0, 0.1)))
    assert out.status is PatternStatus.GAVE_UP and layer.failures["p"] == 1


def test_the_failure_options_are_checked() -> None:
    gaze = GazeController(pan_min_deg=-90, pan_max_deg=90, tilt_deg=-20, dwell_s=0.6)
    with pytest.raises(ValueError, match="failure_trigger"):
        ActionPatternLayer(PRIMITIVES, {}, gaze, learning=True, step_limit=5,
                           failure_trigger="enter")
    with pytest.raises(ValueError, match="failure_reward"):
        AsmConfig(failure_reward=1.0)
    with pytest.raises(ValueError, match="failure_reward"):
        AsmConfig(failure_reward=float("nan"))
    assert AsmConfig().failure_reward == 0.0 and AsmConfig().failure_trigger == "entry"


# --- mirrored learning ------------------------------------------------------------------------

MOVE_STATES = PbigStates(BEARINGS, PHI, BearingStates(AsmConfig().move_to_bearing_edges_deg),
                         BearingStates(AsmConfig().move_to_phi_edges_deg))


@pytest.mark.parametrize("box_deg, goal_deg", [(0.0, 0.0), (3.0, 50.0), (-30.0, 10.0),
                                               (70.0, -100.0), (170.0, 175.0), (-8.0, None)])
@pytest.mark.parametrize("box_m, goal_m", [(0.1, 0.9), (0.6, 2.5)])
def test_the_mirror_of_a_state_is_the_state_of_the_mirrored_scene(
        box_deg: float, goal_deg: float | None, box_m: float, goal_m: float) -> None:
    scene = percept(box=(box_deg, box_m), goal=(goal_deg, goal_m))
    mirrored = percept(box=(-box_deg, box_m),
                       goal=(None if goal_deg is None else -goal_deg, goal_m))
    for state, mirror in ((MOVE_STATES.move_to, MOVE_STATES.mirror_move_to),
                          (MOVE_STATES.turn, MOVE_STATES.mirror_turn),
                          (MOVE_STATES.push, MOVE_STATES.mirror_push)):
        assert mirror(state(scene)) == state(mirrored)
        assert mirror(mirror(state(scene))) == state(scene)


def test_unknown_bearings_mirror_to_unknown() -> None:
    assert MOVE_STATES.mirror_move_to((-1, -1, 2)) == (-1, -1, 2)
    assert MOVE_STATES.mirror_turn((-1,)) == (-1,)
    assert BEARINGS.mirror(0) == BEARINGS.size - 1
    assert BEARINGS.mirror(BEARINGS.centre_index) == BEARINGS.centre_index


def _mirrored_pattern(learner: QLearning) -> LearnedPattern:
    repertoire = tuple(PRIMITIVES.index(n) for n in ("moveF", "turnL", "turnR"))
    twins = {PRIMITIVES.index("moveF"): PRIMITIVES.index("moveF"),
             PRIMITIVES.index("turnL"): PRIMITIVES.index("turnR"),
             PRIMITIVES.index("turnR"): PRIMITIVES.index("turnL")}
    return LearnedPattern("turn", MOVE_STATES.turn, lambda p: False, learner, repertoire,
                          mirror=Mirror(MOVE_STATES.mirror_turn, twins))


def test_mirrored_learning_teaches_the_mirror_image_of_each_step() -> None:
    learner = QLearning(n_actions=3, alpha=0.5, seed=0)
    pattern = _mirrored_pattern(learner)
    left, centre = (BEARINGS.index(30.0),), (BEARINGS.centre_index,)
    right = (BEARINGS.index(-30.0),)
    # box on the left, turnL faces it: the box on the right, turnR faces it
    pattern.learn(left, PRIMITIVES.index("turnL"), 1.0, centre, True)
    assert learner.q_values(right)[2] == pytest.approx(learner.q_values(left)[1])
    assert learner.q_values(right)[2] > learner.q_values(right)[1]
    assert learner.n_updates == 2
    # a step that is its own mirror image is learned once, not twice as hard
    pattern.learn(centre, PRIMITIVES.index("moveF"), 1.0, centre, True)
    assert learner.n_updates == 3


def test_without_a_mirror_only_the_step_itself_is_learned() -> None:
    learner = QLearning(n_actions=len(PRIMITIVES), alpha=0.5, seed=0)
    pattern = LearnedPattern("turn", MOVE_STATES.turn, lambda p: False, learner)
    pattern.learn((BEARINGS.index(30.0),), PRIMITIVES.index("turnL"), 1.0,
                  (BEARINGS.centre_index,), True)
    assert learner.n_updates == 1
    assert max(learner.q_values((BEARINGS.index(-30.0),))) == learner.q_values(("never",))[0]


def test_a_mirror_needs_the_mirror_image_of_every_primitive_in_the_repertoire() -> None:
    repertoire = tuple(PRIMITIVES.index(n) for n in ("moveF", "turnL"))
    twins = {PRIMITIVES.index("moveF"): PRIMITIVES.index("moveF"),
             PRIMITIVES.index("turnL"): PRIMITIVES.index("turnR")}
    with pytest.raises(ValueError, match="mirror images of primitives"):
        LearnedPattern("turn", MOVE_STATES.turn, lambda p: False, QLearning(n_actions=2),
                       repertoire, mirror=Mirror(MOVE_STATES.mirror_turn, twins))
