"""Reactive plan learning (III.B): failures, exploration, SPQL updates and where DBMs grow."""

from __future__ import annotations

from collections import Counter
from typing import Literal

import pytest

from robotd.asm.motivation import DBM, SBM, ReactivePlan
from robotd.asm.plan_learning import PlanLearner, arrange, remove
from robotd.learn import SPQL

PATTERNS = ("p0", "p1", "p2", "p3")
#: the scripted world: (situation, pattern) -> next situation; anything else stays put
WORLD = {("a", "p1"): "b", ("b", "p2"): "c", ("c", "p3"): "g"}


def make(seed: int = 0, *, epsilon: float = 0.1, min_count: int = 2,
         repertoire: tuple[str, ...] = (), choice: Literal["best", "weighted"] = "best",
         ) -> tuple[PlanLearner, SBM, ReactivePlan]:
    learner = SPQL(len(PATTERNS), alpha=0.5, gamma=0.8, epsilon=epsilon, seed=seed,
                   q_init=0.01)
    plan_learner = PlanLearner(learner, PATTERNS, seed=seed, dbm_threshold=0.3,
                               repeat_limit=3, epsilon=epsilon, min_count=min_count,
                               choice=choice)
    sbm = SBM("task", {"d": 1.0}, {}, ("a", "b", "c"), "g", repertoire=repertoire)
    return plan_learner, sbm, ReactivePlan([sbm])


def trial(plan_learner: PlanLearner, sbm: SBM, plan: ReactivePlan, *,
          world: dict[tuple[str, str], str] = WORLD, start: str = "a",
          limit: int = 200) -> int:
    """Run the plan from ``start`` to the goal as the brain does; the patterns fired."""
    situation = start
    plan_learner.enter(sbm, situation)
    repeats: Counter[tuple[str, str]] = Counter()
    last_no_progress: tuple[str, str] | None = None
    fired = 0
    while situation != sbm.goal and fired < limit:
        selection = plan.evaluate({"d": 1.0}, {situation: 1.0}, {situation})
        dbm = selection.dbm
        key = (dbm.pf, dbm.pattern) if dbm else ("", "")
        failure = plan_learner.failure(sbm, dbm, repeats[key])
        if dbm is not None and failure is None:
            pf, pattern = dbm.pf, dbm.pattern
            repeats[key] += 1
        else:
            avoid = set()
            if failure == "repeated" and dbm is not None:
                avoid.add(dbm.pattern)
                repeats[key] = 0
            if last_no_progress and last_no_progress[0] == situation:
                avoid.add(last_no_progress[1])
            pf, pattern = plan_learner.explore(sbm, [situation], avoid=avoid)
        fired += 1
        after = world.get((situation, pattern), situation)
        plan_learner.observe(sbm, pf, pattern, after, after == sbm.goal)
        last_no_progress = (pf, pattern) if after == pf else None
        situation = after
    return fired


def links(sbm: SBM) -> list[tuple[int, str, str, str | None]]:
    return [(depth, n.pf, n.pattern, p.pf if p else None) for depth, n, p in sbm.all_dbms()]


def test_the_three_failure_cases() -> None:
    plan_learner, sbm, _ = make()
    assert plan_learner.failure(sbm, None, 0) == "no_dbm"  # (i)
    dbm = DBM("a", "p1")
    sbm.dbms = [dbm]
    assert plan_learner.failure(sbm, None, 0) == "no_match"  # (ii)
    assert plan_learner.failure(sbm, dbm, 2) is None
    assert plan_learner.failure(sbm, dbm, 3) == "repeated"  # (iii): repeat_limit = 3


def test_learning_a_chain_cuts_the_patterns_fired_to_the_shortest_sequence() -> None:
    plan_learner, sbm, plan = make()
    counts = [trial(plan_learner, sbm, plan) for _ in range(6)]
    assert counts[0] > 3
    assert counts[-1] == 3  # a -> p1 -> b -> p2 -> c -> p3 -> g
    assert counts[0] >= 2 * counts[-1]
    # The DBMs form the sequence, each under the one whose pattern led to its filter.
    assert links(sbm) == [(0, "a", "p1", None), (1, "b", "p2", "a"), (2, "c", "p3", "b")]
    reliabilities = [n.reliability for _, n, _ in sbm.all_dbms()]
    assert reliabilities == sorted(reliabilities)  # nearer the goal, more reliable
    assert all(r > plan_learner.dbm_threshold for r in reliabilities)


def test_a_filter_the_task_starts_in_hangs_just_below_the_sbm() -> None:
    plan_learner, sbm, plan = make(seed=3)
    for start in ("a", "b", "b", "b", "a", "b", "b", "b"):
        trial(plan_learner, sbm, plan, start=start)
    # The task was entered at b more often than p1 ever led there from a.
    top = [(n.pf, n.pattern) for n in sbm.dbms]
    assert ("b", "p2") in top


def test_a_dbm_needs_evidence_and_reliability() -> None:
    plan_learner, sbm, _ = make(min_count=2)
    plan_learner.observe(sbm, "c", "p3", "g", True)
    assert sbm.dbms == []  # one success may be luck
    plan_learner.observe(sbm, "c", "p3", "g", True)
    assert [(n.pf, n.pattern) for n in sbm.dbms] == [("c", "p3")]
    plan_learner.observe(sbm, "b", "p0", "b", False)
    plan_learner.observe(sbm, "b", "p0", "b", False)
    assert sbm.find("b", "p0") is None  # tried, but it leads nowhere


def test_a_better_pattern_replaces_a_filter_dbm_and_a_designed_one_waits_for_evidence() -> None:
    plan_learner, sbm, _ = make(min_count=1)
    designed = DBM("b", "p0", reliability=1.0)
    sbm.dbms = [designed]
    plan_learner.observe(sbm, "c", "p3", "g", True)
    assert designed.reliability == 1.0  # (b, p0) not tried yet: kept as designed
    world = {("b", "p0"): "b", ("b", "p2"): "c", ("c", "p3"): "g"}
    for _ in range(3):
        for pattern in ("p0", "p2"):
            after = world[("b", pattern)]
            plan_learner.observe(sbm, "b", pattern, after, False)
        plan_learner.observe(sbm, "c", "p3", "g", True)
    assert sbm.find("b", "p0") is None
    assert sbm.find("b", "p2") is not None


@pytest.mark.parametrize("designed", [True, False])
def test_a_designed_dbm_is_never_dropped_for_a_low_reliability_only_replaced(
        designed: bool) -> None:
    plan_learner, sbm, _ = make(min_count=1)
    node = DBM("b", "p0", reliability=1.0, designed=designed)
    sbm.dbms = [node]
    plan_learner.observe(sbm, "c", "p3", "g", True)  # the goal is known: values mean something
    for _ in range(4):  # its pattern fails, and nothing better is known for "b" yet
        plan_learner.observe(sbm, "b", "p0", "b", False)
    assert node.reliability < plan_learner.dbm_threshold / 2
    assert (sbm.find("b", "p0") is not None) is designed
    if designed:
        for _ in range(3):  # a pattern that works there replaces it
            plan_learner.observe(sbm, "b", "p2", "c", False)
            plan_learner.observe(sbm, "c", "p3", "g", True)
        assert sbm.find("b", "p0") is None and sbm.find("b", "p2") is not None


def test_designed_survives_the_tables() -> None:
    node = DBM("b", "p0", 0.5, 3, [DBM("c", "p3")], designed=True)
    plain = node.to_plain()
    assert plain["designed"] is True and "designed" not in plain["children"][0]
    back = DBM.from_plain(plain)
    assert back.designed and not back.children[0].designed
    with pytest.raises(ValueError, match="designed"):
        DBM.from_plain({**plain, "designed": "yes"})


def test_one_dbm_per_filter_a_near_tie_keeps_the_one_in_place() -> None:
    # A pattern barely better (within REPLACE_MARGIN) neither replaces the filter's DBM nor
    # joins it; and a designed DBM not tried yet is replaced by a clearly better learned
    # one, never doubled.
    plan_learner, sbm, _ = make(min_count=2)
    state = ("task", "b")
    q_row, visits = plan_learner.learner._table.rows(state)  # type: ignore[attr-defined]
    q_row[1], visits[1] = 0.40, 3
    plan_learner.consolidate(sbm)
    assert [(n.pf, n.pattern) for _, n, _ in sbm.all_dbms()] == [("b", "p1")]
    q_row[2], visits[2] = 0.43, 3  # better by less than the margin
    plan_learner.consolidate(sbm)
    assert [(n.pf, n.pattern) for _, n, _ in sbm.all_dbms()] == [("b", "p1")]
    q_row[2] = 0.60  # now clearly better: it takes the place
    plan_learner.consolidate(sbm)
    assert [(n.pf, n.pattern) for _, n, _ in sbm.all_dbms()] == [("b", "p2")]

    plan_learner, sbm, _ = make(min_count=2)
    sbm.dbms = [DBM("b", "p0", reliability=0.5)]  # designed, untried
    q_row, visits = plan_learner.learner._table.rows(state)  # type: ignore[attr-defined]
    q_row[1], visits[1] = 0.52, 3  # learned, not better than the design by the margin
    plan_learner.consolidate(sbm)
    assert [(n.pf, n.pattern) for _, n, _ in sbm.all_dbms()] == [("b", "p0")]
    q_row[1] = 0.8
    plan_learner.consolidate(sbm)
    assert [(n.pf, n.pattern) for _, n, _ in sbm.all_dbms()] == [("b", "p1")]


def test_explore_picks_the_most_reliable_least_tried_allowed_pattern() -> None:
    plan_learner, sbm, _ = make(epsilon=0.0, repertoire=("p1", "p2", "p3"))
    seen = {plan_learner.explore(sbm, ["a"])[1] for _ in range(30)}
    assert seen <= {"p1", "p2", "p3"}  # the repertoire only
    plan_learner.observe(sbm, "a", "p2", "a", False)
    picks = Counter(plan_learner.explore(sbm, ["a"])[1] for _ in range(40))
    assert picks["p2"] == 0  # tried and no better: the untried come first
    assert plan_learner.explore(sbm, ["a"], avoid={"p1", "p3"})[1] == "p2"
    # Avoiding everything falls back to the repertoire rather than to nothing.
    assert plan_learner.explore(sbm, ["a"], avoid=set(PATTERNS))[1] in ("p1", "p2", "p3")
    for _ in range(3):
        plan_learner.observe(sbm, "b", "p2", "c", False)
        plan_learner.observe(sbm, "c", "p3", "g", True)
    assert plan_learner.explore(sbm, ["b"])[1] == "p2"  # the reliable one, greedily
    with pytest.raises(ValueError):
        plan_learner.explore(sbm, [])
    assert plan_learner.explorations == 30 + 40 + 3


def test_the_weighted_choice_picks_in_proportion_to_reliability() -> None:
    plan_learner, sbm, _ = make(epsilon=0.0, choice="weighted")
    picks = Counter(plan_learner.explore(sbm, ["b"])[1] for _ in range(400))
    assert set(picks) == set(PATTERNS) and min(picks.values()) > 60  # all equal: uniform
    for _ in range(3):
        plan_learner.observe(sbm, "b", "p2", "c", False)
        plan_learner.observe(sbm, "c", "p3", "g", True)
        plan_learner.observe(sbm, "b", "p0", "b", False)  # p0 fails here
    values = [plan_learner.reliability(sbm, "b", p) for p in PATTERNS]
    picks = Counter(plan_learner.explore(sbm, ["b"])[1] for _ in range(2000))
    share = picks["p2"] / 2000
    assert share == pytest.approx(values[2] / sum(max(v, 1e-3) for v in values), abs=0.05)
    assert picks["p1"] > 0 and picks["p3"] > 0  # the others keep their chance
    assert picks["p0"] < picks["p1"]  # the one that failed, less than the untried
    with pytest.raises(ValueError):
        PlanLearner(plan_learner.learner, PATTERNS, seed=0, choice="roulette")  # type: ignore[arg-type]


def test_epsilon_explores_the_whole_repertoire() -> None:
    plan_learner, sbm, _ = make(epsilon=1.0)
    for _ in range(3):
        plan_learner.observe(sbm, "c", "p3", "g", True)
    picks = Counter(plan_learner.explore(sbm, ["c"])[1] for _ in range(200))
    assert set(picks) == set(PATTERNS)


def test_arrange_grows_from_the_sbm_and_never_makes_a_cycle() -> None:
    a, b, c = DBM("a", "x"), DBM("b", "y"), DBM("c", "z")
    sbm = SBM("s", {}, {}, ("a", "b", "c"), "g", dbms=[c, b, a])
    counts = {(None, "a"): 5, ("a", "b"): 4, ("b", "c"): 4, ("c", "a"): 9, ("c", "b"): 1}

    def link(_: SBM, parent: DBM | None, child: DBM) -> int:
        return counts.get((parent.pf if parent else None, child.pf), 0)

    arrange(sbm, link)
    assert links(sbm) == [(0, "a", "x", None), (1, "b", "y", "a"), (2, "c", "z", "b")]
    remove(sbm, b)
    assert links(sbm) == [(0, "a", "x", None), (1, "c", "z", "a")]
    lone = DBM("d", "w")
    sbm.dbms.append(lone)
    arrange(sbm, link)
    assert (0, "d", "w", None) in links(sbm)  # nothing led there: under the SBM


@pytest.mark.parametrize(("setting", "expected"), [
    ("situation", ["box_seen"]),
    # the paper's literal step 1: any released filter, but never a task's goal
    ("released", ["box_seen", "charger_seen"]),
])
def test_step_one_draws_from_the_configured_filters(setting: str, expected: list[str]) -> None:
    from robotd.asm.brain import AsmBrain
    from robotd.config import Config, with_overrides

    config = with_overrides(Config(), asm={"plan": "innate", "plan_explore_pfs": setting})
    brain = AsmBrain(config, mode="learn", seed=0)
    push = brain.plan.sbm("box-pushing")
    released = frozenset({"box_seen", "charger_seen", "charged", "docked"})
    assert brain._explore_pfs(push, "box_seen", released) == expected


def test_what_one_task_learns_facing_a_filter_leaves_the_other_tasks_reliabilities_alone() -> None:
    plan_learner, box, _ = make()
    charge = SBM("charge", {"d": 1.0}, {}, ("x", "b"), "h")
    for _ in range(5):
        plan_learner.observe(box, "b", "p2", "c", False)
        plan_learner.observe(box, "c", "p3", "g", True)
    learned = plan_learner.reliability(box, "b", "p2")
    assert learned > 0.3
    for _ in range(20):  # the charging task fires p2 facing "b" too, and it never helps there
        plan_learner.observe(charge, "b", "p2", "x", False)
    assert plan_learner.reliability(box, "b", "p2") == learned
    assert plan_learner.reliability(charge, "b", "p2") < 0.05
    assert {(d.pf, d.pattern) for _, d, _ in box.all_dbms()} == {("b", "p2"), ("c", "p3")}
