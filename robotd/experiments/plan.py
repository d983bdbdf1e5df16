"""``robotd experiment plan``: learning the DBMs of two tasks (paper IV.E, Table II).

Per seed: one robot with the two SBMs of IV.E innately defined and no DBM (plan ``innate``),
the action patterns assumed learned (the hand-coded ones, learner ``hand``), runs ``--trials``
trials in the simulator; the DBMs (and the SPQL tables behind them) persist from trial to
trial.  The scenario (docs/experiments.md says why each number is what it is):

* every trial starts from the same place (the simulator's start 1: the robot south-west of
  the box, facing north-east; the charger on the east wall) with the battery at
  ``BATTERY_START`` of its charge, below the point where the charging SBM takes over, so the
  robot must first charge and then push the box: both tasks are needed in every trial;
* the battery runs ``DRAIN`` times faster than the real pack (drain and charge alike, the
  simulator's ``drain=``), so that charging takes about a minute and a half and a full
  charge lasts for a box-pushing run with some exploring, but not for ever;
* a trial is complete when both tasks have been satisfied (the charging SBM's goal
  ``charged`` was released, and the box is in the goal, in either order); it fails on an
  escape from the playground or after ``TRIAL_TIMEOUT_S`` of simulated time.

A trial's ``action_patterns`` is the number of action patterns it started (a pattern that
goes on running as the plan moves to the next DBM, as ``dock`` does from ``charger_near`` to
``docked``, is one).  The paper's Table II: 45, 12, 8, 7, 7.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from collections import Counter
from dataclasses import field
from typing import Any

from robotd.asm.brain import AsmBrain
from robotd.asm.plan_cli import trees_text
from robotd.asm.plans import CHARGED
from robotd.config import Config, load_config, with_overrides
from robotd.errors import HalError, UsageError
from robotd.experiments.episodes import SimRunner
from robotd.experiments.progress import Progress
from robotd.experiments.seeds import check_seeds, run_seeds
from robotd.experiments.simurl import experiment_url
from robotd.hal.bundle import Outcome
from robotd.records import record

BATTERY_START = 0.4  # charge fraction at the start of every trial
DRAIN = 10.0  # the simulator's battery time-lapse factor
ROBOT_POSE = (0.30, 0.40, 90.0)  # x_m, y_m, heading_deg: south-west, facing north
BOX_POSE = (1.00, 1.05, 0.0)  # the middle of the playground, 0.8 m south of the goal
TRIAL_TIMEOUT_S = 1800.0  # a trial's time limit (simulated)
PLAYGROUND_M = 2.0  # the simulator's playground (docs/simulator.md)
GOAL_X_M = (0.75, 1.25)  # the goal's span along the north wall
WALL_MARGIN_M = 0.16  # a box centre this near a wall touches it (half its side, and some)


@record(frozen=True)
class Scenario:
    """The knobs of one run (the defaults are the documented experiment)."""

    battery: float = BATTERY_START
    drain: float = DRAIN
    robot_pose: tuple[float, float, float] = ROBOT_POSE
    box_pose: tuple[float, float, float] = BOX_POSE
    timeout_s: float = TRIAL_TIMEOUT_S

    def url(self, config: Config, seed: int) -> str:
        """The simulator URL of a seed (the config's simulator parameters, and this protocol's)."""
        return experiment_url(config, seed=seed, battery=self.battery, drain=self.drain)

    def options(self) -> dict[str, Any]:
        """The arena's reset options of a trial."""
        return {"robot_pose": self.robot_pose, "box_pose": self.box_pose,
                "battery": self.battery}

    def as_dict(self) -> dict[str, Any]:
        """Plain data for ``--json``."""
        return {"battery_start": self.battery, "drain": self.drain,
                "robot_pose": list(self.robot_pose), "box_pose": list(self.box_pose),
                "trial_timeout_s": self.timeout_s, "plan": "innate", "learner": "hand"}


@record
class TrialResult:
    """One trial: did both tasks get done, and how many action patterns did it take."""

    trial: int
    outcome: str
    satisfied: bool
    box_in_goal: bool
    charged: bool
    action_patterns: int
    explorations: int
    failures: dict[str, int]
    task_switches: int
    duration_s: float
    dbms: int
    box_put_back: int = 0
    activations: dict[str, int] = field(default_factory=dict)
    tasks: list[str] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        """Plain data for ``--json``."""
        return {"trial": self.trial, "outcome": self.outcome, "satisfied": self.satisfied,
                "box_in_goal": self.box_in_goal, "charged": self.charged,
                "action_patterns": self.action_patterns, "explorations": self.explorations,
                "failures": dict(self.failures), "task_switches": self.task_switches,
                "duration_s": round(self.duration_s, 1), "dbms": self.dbms,
                "box_put_back": self.box_put_back,
                "activations": dict(self.activations), "tasks": list(self.tasks)}


def experiment_config(config: Config, seed: int) -> Config:
    """The config of the experiment: hand-coded patterns, the innate plan, the seed."""
    return with_overrides(config, learn={"learner": "hand"}, asm={"plan": "innate"},
                          run={"seed": seed})


def box_stuck(truth: dict[str, Any]) -> bool:
    """Whether the box lies against the west, north or east wall outside the goal.

    No action pattern can get a box off a wall (the robot only pushes), so an experimenter
    puts it back (:func:`run_trial`); the south side is open (a box there escapes).
    """
    x_m, y_m = float(truth["box"]["x_m"]), float(truth["box"]["y_m"])
    in_goal_span = GOAL_X_M[0] <= x_m <= GOAL_X_M[1]
    return (x_m < WALL_MARGIN_M or x_m > PLAYGROUND_M - WALL_MARGIN_M
            or (y_m > PLAYGROUND_M - WALL_MARGIN_M and not in_goal_span))


def _put_box_back(runner: SimRunner, scenario: Scenario) -> bool:
    """Put a stuck box back at its start, the robot and the battery as they are."""
    arena = runner.hal.arena
    assert arena is not None
    truth = arena.ground_truth()
    if not box_stuck(truth):
        return False
    robot = truth["robot"]
    pose = (float(robot["x_m"]), float(robot["y_m"]), float(robot["heading_deg"]))
    try:
        arena.reset(options={"robot_pose": pose, "box_pose": scenario.box_pose,
                             "battery": "keep"})
    except HalError:
        return False  # the robot stands where the box goes: next time
    return True


def run_trial(runner: SimRunner, brain: AsmBrain, trial: int, scenario: Scenario
              ) -> TrialResult:
    """One trial, until both tasks are satisfied, an escape, or the time limit.

    Unlike :meth:`SimRunner.episode` a trial does not end when the box enters the goal: the
    arena's verdict latches, and the charging task may still be to do.  Once a simulated
    second the experimenter looks: a box stuck against a wall is put back (``box_put_back``
    counts it; the robot is not told, and goes on as it was).
    """
    assert runner.pipeline is not None and runner.hal.arena is not None
    pipeline, arena, clock = runner.pipeline, runner.hal.arena, runner.clock
    runner.hal.drive.stop()
    arena.reset(options=scenario.options())
    pipeline.reset_episode()
    layer, learner = brain.layer, brain.plan_learner
    layer.reset_counts()
    explored, failures = learner.explorations, Counter(learner.failures)
    start_s = clock.monotonic()
    period_s = runner.config.tick.period_s
    box_done = charged = False
    outcome: Outcome | None = None
    tasks: list[str] = []
    put_back = ticks = 0
    look_every = max(1, round(1.0 / period_s))
    while True:
        now_s = clock.monotonic()
        ticks += 1
        if not box_done and ticks % look_every == 0 and _put_box_back(runner, scenario):
            put_back += 1
        sensed = pipeline.sense_and_decide(now_s)
        if brain.task is not None and (not tasks or tasks[-1] != brain.task.name):
            tasks.append(brain.task.name)
        box_done = box_done or sensed.outcome is Outcome.SUCCESS
        charged = charged or brain.pf_value(CHARGED) >= 0.5
        if sensed.outcome is Outcome.ESCAPE:
            outcome = Outcome.ESCAPE
        elif box_done and charged:
            outcome = Outcome.SUCCESS
        elif now_s - start_s >= scenario.timeout_s:
            outcome = Outcome.TIMEOUT
        if outcome is not None:
            break
        pipeline.act(sensed.command)
        clock.sleep_until(now_s + period_s)
    runner.hal.drive.stop()
    brain.end_episode(outcome)
    now = Counter(learner.failures)
    return TrialResult(
        trial=trial, outcome=outcome.value, satisfied=box_done and charged,
        box_in_goal=box_done, charged=charged,
        action_patterns=sum(layer.activations.values()),
        explorations=learner.explorations - explored,
        failures={k: now[k] - failures[k] for k in now},
        task_switches=max(0, len(tasks) - 1), duration_s=clock.monotonic() - start_s,
        dbms=brain.plan.dbm_count(), box_put_back=put_back,
        activations=dict(layer.activations), tasks=tasks)


def run_seed(config: Config, *, trials: int, seed: int,
             scenario: Scenario | None = None) -> dict[str, Any]:
    """One robot from no DBMs through ``trials`` trials; the trees before and after."""
    scenario = scenario or Scenario()
    config = experiment_config(config, seed)
    brain = AsmBrain(config, mode="learn", seed=seed)
    before = brain.plan.trees_plain()
    with SimRunner(config, brain, hal_url=scenario.url(config, seed)) as runner:
        results = [run_trial(runner, brain, trial, scenario) for trial in range(1, trials + 1)]
    return {"seed": seed, "scenario": scenario.as_dict(),
            "trials": [r.as_dict() for r in results],
            "plan_before": before, "plan_after": brain.plan.trees_plain(),
            "plan_failures": dict(brain.plan_learner.failures),
            "sbms": [s.name for s in brain.plan.sbms]}


def median_report(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Medians over the seeds, trial by trial, with every seed's figures kept."""
    first = runs[0]
    n_trials = len(first["trials"])
    trials = []
    for t in range(n_trials):
        rows = [r["trials"][t] for r in runs]
        trials.append({
            "trial": t + 1,
            "action_patterns": statistics.median(r["action_patterns"] for r in rows),
            "action_patterns_mean": round(statistics.fmean(r["action_patterns"] for r in rows),
                                          2),
            "explorations": statistics.median(r.get("explorations", 0) for r in rows),
            "dbms": statistics.median(r.get("dbms", 0) for r in rows),
            "satisfied": all(r["satisfied"] for r in rows),  # every seed's (not a median)
            "satisfied_rate": statistics.fmean(r["satisfied"] for r in rows),
            "duration_s": round(statistics.median(r["duration_s"] for r in rows), 1),
            "task_switches": statistics.median(r["task_switches"] for r in rows),
        })
    return {"seeds": [r["seed"] for r in runs], "scenario": first["scenario"],
            "trials": trials, "plan_before": first["plan_before"],
            "plan_after": first["plan_after"], "plan_after_seed": first["seed"],
            "per_seed": [{"seed": r["seed"],
                          "action_patterns": [t["action_patterns"] for t in r["trials"]],
                          "explorations": [t.get("explorations", 0) for t in r["trials"]],
                          "satisfied": [t["satisfied"] for t in r["trials"]],
                          "outcomes": [t["outcome"] for t in r["trials"]],
                          "dbms": [t.get("dbms", 0) for t in r["trials"]],
                          "duration_s": [t["duration_s"] for t in r["trials"]],
                          "task_switches": [t["task_switches"] for t in r["trials"]],
                          "plan_after": r["plan_after"]} for r in runs]}


def run_experiment(config: Config, *, trials: int, seed: int, seeds: int = 1,
                   scenario: Scenario | None = None, workers: int | None = None,
                   progress: Progress | None = None) -> dict[str, Any]:
    """Every seed (in parallel processes when there are several), and the medians."""
    if seeds == 1:
        run = run_seed(config, trials=trials, seed=seed, scenario=scenario)
        if progress is not None:
            progress.advance()
        return run
    runs = run_seeds(run_seed, seed=seed, seeds=seeds, workers=workers, progress=progress,
                     config=config, trials=trials, scenario=scenario)
    return median_report(runs)


def format_report(report: dict[str, Any]) -> str:
    """Table II and the trees before and after, for a terminal."""
    trials = report["trials"]
    seeds = report.get("seeds")
    head = f"{len(seeds)} seeds, medians" if seeds else f"seed {report['seed']}"
    lines = [f"Table II ({head}): action patterns per learning trial"]
    lines.append("  trial            " + "".join(f"{t['trial']:>7d}" for t in trials))
    lines.append("  action patterns  " + "".join(f"{t['action_patterns']:>7g}" for t in trials))
    if all("explorations" in t for t in trials):  # (documents of older versions lack it)
        lines.append("  explorations     " + "".join(f"{t['explorations']:>7g}"
                                                     for t in trials))
    lines.append("  both tasks done  " + "".join(
        f"{'yes' if t['satisfied'] else 'no':>7s}" for t in trials))
    lines.append("  paper            " + "".join(f"{n:>7d}" for n in (45, 12, 8, 7, 7)
                                                 [:len(trials)]))
    lines.append("")
    lines.append("before learning:")
    lines.append(trees_text(report["plan_before"], indent="  "))
    after_seed = report.get("plan_after_seed")
    lines.append("after learning:" if after_seed is None
                 else f"after learning (seed {after_seed}; every seed's in the JSON document):")
    lines.append(trees_text(report["plan_after"], indent="  "))
    return "\n".join(lines)


def cmd_plan(args: argparse.Namespace) -> int:
    """``robotd experiment plan``."""
    if not 1 <= args.trials <= 100:
        raise UsageError(f"--trials must be in [1, 100], got {args.trials}")
    config = load_config(args.config)
    seed = args.seed if args.seed is not None else config.run.seed  # [run] seed by default
    check_seeds(seed, args.seeds)
    progress = Progress(args.seeds, "plan")
    report = run_experiment(config, trials=args.trials, seed=seed, seeds=args.seeds,
                            progress=progress)
    progress.close()
    if args.json:
        json.dump(report, sys.stdout, indent=1)
        sys.stdout.write("\n")
    else:
        print(format_report(report))
    return 0
