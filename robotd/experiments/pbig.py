"""``robotd experiment pbig``: learning the action patterns of the PBIG task (paper Table I).

Per seed: a fresh robot (no knowledge) runs ``--trials`` trials, alternating between the
``--starts`` initial positions of Fig. 9 (the simulator's start 1 and 2); each trial is one
push-box-into-goal episode with the pre-designed DBM tree (search -> move-to-the-position ->
turn -> push), the three latter patterns learning online with the chosen learner.  Escapes
from the playground are failures and are excluded from learning (the learners roll the trial
back).  Then the learned patterns are evaluated in run mode (no exploration, no learning)
from every start; ``steps_per_pattern`` is the mean number of primitive actions each pattern
took in the evaluation episodes that succeeded, and ``total_steps`` their sum over the three
learned patterns: the rows of Table I.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
from pathlib import Path
from typing import Any

from robotd.asm.brain import AsmBrain
from robotd.asm.pbig import LEARNED_PBIG
from robotd.config import Config, load_config, with_overrides
from robotd.errors import UsageError
from robotd.experiments.episodes import EpisodeResult, SimRunner
from robotd.experiments.progress import Progress
from robotd.experiments.seeds import check_seeds, run_seeds
from robotd.experiments.simurl import experiment_url
from robotd.plotpath import check_output_file, check_plot_path

TRIAL_TIMEOUT_S = 300.0  # a learning trial's time limit (simulated)
EVAL_TIMEOUT_S = 120.0
EVAL_REPEATS = 2  # evaluation episodes per start


def _experiment_config(config: Config, learner: str) -> Config:
    # The DBM tree of IV.D is pre-designed: only the action patterns learn here.
    return with_overrides(config, learn={"learner": learner},
                          asm={"plan": "pbig", "learn_plan": False})


def _load_tables(path: str, brain: AsmBrain) -> list[dict[str, Any]]:
    """Load ``path`` into ``brain``; the history that tables learned on from it carry."""
    from robotd.persist import check_signature, read_file
    from robotd.persist.transfer import history_after

    file = read_file(path)
    tables = file.tables
    check_signature(brain.signature(), tables.signature, path)
    brain.load_state_dict({"tables": dict(tables.tables), "plan": dict(tables.plan)})
    # What is learned from here on holds FILE's experience: as if imported by replace, so
    # that merging the result into a robot that holds FILE is refused (docs/tables.md).
    return history_after(file, path)


def run_seed(config: Config, *, learner: str, trials: int, starts: int, seed: int,
             tables: str | None = None, learn: bool = True, save_tables: str | None = None,
             force: bool = False) -> dict[str, Any]:
    """One robot, from scratch (or from ``tables``), through the trials and the evaluation."""
    config = _experiment_config(config, learner)
    config = with_overrides(config, run={"seed": seed})
    brain = AsmBrain(config, mode="learn" if learn and learner != "hand" else "run",
                     seed=seed)
    history: list[dict[str, Any]] = []
    if tables is not None:
        history = _load_tables(tables, brain)
    url = experiment_url(config, seed=seed, battery=1.0, drain=0.01)
    trial_results: list[EpisodeResult] = []
    eval_results: list[EpisodeResult] = []
    with SimRunner(config, brain, hal_url=url) as runner:
        for trial in range(trials):
            start = 1 + trial % starts if starts <= 2 else 0
            trial_results.append(runner.episode(timeout_s=TRIAL_TIMEOUT_S,
                                                options={"start": start}))
        brain.set_mode("run")
        for start in range(1, min(starts, 2) + 1):
            for _ in range(EVAL_REPEATS):
                result = runner.episode(timeout_s=EVAL_TIMEOUT_S, options={"start": start})
                result.extra["start"] = start
                eval_results.append(result)
    if save_tables is not None:
        from robotd.persist import TableSet, write_tables_file

        state = brain.state_dict()
        learned = TableSet(state["tables"], state["plan"], brain.signature(),
                           robot_id=f"sim-{seed}", history=history)
        write_tables_file(save_tables, learned, force=force)
    return _summarise(learner, seed, trial_results, eval_results, starts)


def _mean_steps(results: list[EpisodeResult], names: tuple[str, ...]) -> dict[str, float]:
    ok = [r for r in results if r.outcome == "success"] or results
    return {name: statistics.fmean(r.steps.get(name, 0) for r in ok) for name in names}


def _summarise(learner: str, seed: int, trials: list[EpisodeResult],
               evals: list[EpisodeResult], starts: int = 2) -> dict[str, Any]:
    names = ("search", *LEARNED_PBIG)
    per_pattern = _mean_steps(evals, names)
    curve = [{"trial": i + 1, "outcome": r.outcome,
              "steps": {n: r.steps.get(n, 0) for n in names},
              "total_steps": sum(r.steps.get(n, 0) for n in LEARNED_PBIG),
              "duration_s": round(r.duration_s, 1)} for i, r in enumerate(trials)]
    successes = sum(r.outcome == "success" for r in evals)
    last = trials[-max(1, min(len(trials), starts)):]  # the last trial from each start
    last_steps = {n: statistics.fmean(r.steps.get(n, 0) for r in last) for n in names}
    return {
        "learner": learner,
        "seed": seed,
        "trials": len(trials),
        "success_rate": successes / len(evals) if evals else 0.0,
        "trial_success_rate": (sum(r.outcome == "success" for r in trials) / len(trials)
                               if trials else 0.0),
        "escapes": sum(r.outcome == "escape" for r in trials),
        "steps_per_pattern": {n: round(v, 2) for n, v in per_pattern.items()},
        "total_steps": round(sum(per_pattern[n] for n in LEARNED_PBIG), 2),
        "last_trials": {"steps_per_pattern": {n: round(v, 2) for n, v in last_steps.items()},
                        "total_steps": round(sum(last_steps[n] for n in LEARNED_PBIG), 2),
                        "success_rate": statistics.fmean(r.outcome == "success"
                                                         for r in last)},
        "learning_curve": curve,
        "evaluation": [r.as_dict() for r in evals],
    }


def _median_report(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Medians over seeds, with every seed's figures kept."""
    first = runs[0]
    names = list(first["steps_per_pattern"])
    report: dict[str, Any] = {
        "learner": first["learner"],
        "trials": first["trials"],
        "seeds": [r["seed"] for r in runs],
        "success_rate": statistics.median(r["success_rate"] for r in runs),
        "trial_success_rate": statistics.median(r["trial_success_rate"] for r in runs),
        "steps_per_pattern": {n: statistics.median(r["steps_per_pattern"][n] for r in runs)
                              for n in names},
        "total_steps": statistics.median(r["total_steps"] for r in runs),
        "last_trials": {
            "steps_per_pattern": {n: statistics.median(r["last_trials"]["steps_per_pattern"][n]
                                                       for r in runs) for n in names},
            "total_steps": statistics.median(r["last_trials"]["total_steps"] for r in runs),
            "success_rate": statistics.median(r["last_trials"]["success_rate"] for r in runs)},
        "learning_curve": [
            {"trial": t + 1,
             "total_steps": statistics.median(r["learning_curve"][t]["total_steps"]
                                              for r in runs),
             "success_rate": statistics.fmean(r["learning_curve"][t]["outcome"] == "success"
                                              for r in runs)}
            for t in range(first["trials"])],
        "escapes": sum(r["escapes"] for r in runs),  # over every seed's trials
        "per_seed": [{**{k: r[k] for k in ("seed", "success_rate", "trial_success_rate",
                                            "total_steps", "steps_per_pattern", "escapes")},
                      "learning_curve": [{k: c[k] for k in ("trial", "outcome", "total_steps")}
                                         for c in r["learning_curve"]],
                      "evaluation": [e["outcome"] for e in r["evaluation"]]} for r in runs],
    }
    return report


def run_experiment(config: Config, *, learner: str, trials: int, starts: int, seed: int,
                   seeds: int = 1, tables: str | None = None, learn: bool = True,
                   save_tables: str | None = None, workers: int | None = None,
                   progress: Progress | None = None, force: bool = False) -> dict[str, Any]:
    """Every seed (in parallel processes when there are several), and the medians."""
    if seeds == 1:
        run = run_seed(config, learner=learner, trials=trials, starts=starts, seed=seed,
                       tables=tables, learn=learn, save_tables=save_tables, force=force)
        if progress is not None:
            progress.advance()
        return run
    # Several seeds write no tables (which seed's would they be?).
    runs = run_seeds(run_seed, seed=seed, seeds=seeds, workers=workers, progress=progress,
                     config=config, learner=learner, trials=trials, starts=starts,
                     tables=tables, learn=learn)
    return _median_report(runs)


def _plot(report: dict[str, Any], path: str) -> None:
    import matplotlib  # checked by check_plot_path before the run

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    curve = report["learning_curve"]
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot([c["trial"] for c in curve], [c["total_steps"] for c in curve], marker="o",
            label=report["learner"])
    ax.set_xlabel("trial")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_ylabel("primitive steps of the learned patterns")
    ax.set_title("PBIG: learning the action patterns")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _print_table(report: dict[str, Any]) -> None:
    rows = report["steps_per_pattern"]
    print(f"learner {report['learner']}: {report['trials']} trials, "
          f"success rate {report['success_rate']:.2f}")
    for name, steps in rows.items():
        print(f"  {name:22s} {steps:7.1f} steps")
    print(f"  {'total (learned three)':22s} {report['total_steps']:7.1f} steps")


def cmd_pbig(args: argparse.Namespace) -> int:
    """``robotd experiment pbig``."""
    if args.trials < 1 or args.trials > 1000:
        raise UsageError(f"--trials must be in [1, 1000], got {args.trials}")
    if args.starts < 1:
        raise UsageError(f"--starts must be at least 1, got {args.starts}")
    if args.tables is not None and not Path(args.tables).is_file():
        raise UsageError(f"{args.tables}: no such tables file")
    if args.starts > 2:
        raise UsageError(f"--starts must be 1 or 2 (the initial positions of Fig. 9), got "
                         f"{args.starts}")
    # What is written at the end is checked now: a long run must not be lost to a typo.
    if args.plot:
        check_plot_path(args.plot)
    if args.save_tables is not None:
        if args.seeds > 1:
            raise UsageError("--save-tables keeps one robot's tables: give it with one seed "
                             f"(--seeds 1), not {args.seeds}")
        check_output_file("--save-tables", args.save_tables)
        from robotd.persist.transfer import check_tables_output

        check_tables_output(args.save_tables, force=args.force)
    config = load_config(args.config)
    # The command line over the config file: [learn] learner and [run] seed are the defaults.
    learner = args.learner if args.learner is not None else config.learn.learner
    seed = args.seed if args.seed is not None else config.run.seed
    check_seeds(seed, args.seeds)
    if args.no_learn and args.tables is None and learner != "hand":
        raise UsageError("--no-learn needs --tables FILE (or --learner hand)")
    progress = Progress(args.seeds, f"pbig/{learner}")
    report = run_experiment(config, learner=learner, trials=args.trials,
                            starts=args.starts, seed=seed, seeds=args.seeds,
                            tables=args.tables, learn=not args.no_learn,
                            save_tables=args.save_tables, progress=progress,
                            force=args.force)
    progress.close()
    if args.plot:
        _plot(report, args.plot)
    if args.json:
        json.dump(report, sys.stdout, indent=1, default=_json_default)
        sys.stdout.write("\n")
    else:
        _print_table(report)
    return 0


def _json_default(value: object) -> object:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return str(value)
