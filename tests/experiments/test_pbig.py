"""``robotd experiment pbig`` as a user runs it: the JSON document, bad input, and moving a
robot's tables to another robot, which then does the task as well without learning."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

SMALL = "[camera]\nwidth_px = 160\nheight_px = 120\n"  # a quarter of the pixels: a faster test


def robotd(*args: str, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "robotd", *args], capture_output=True,
                          text=True, timeout=timeout)


@pytest.fixture
def small_config(tmp_path: Path) -> Path:
    path = tmp_path / "small.toml"
    path.write_text(SMALL)
    return path


@pytest.mark.parametrize(("args", "message"), [
    (["--trials", "0"], "--trials must be in [1, 1000]"),
    (["--seeds", "0"], "--seeds must be at least 1"),
    (["--seed", "-1"], "--seed must be in [0, 4294967295]"),
    # a seed the tables could not store would lose the run at its end (or later, in a save)
    (["--seed", "18446744073709551615"], "--seed must be in [0, 4294967295]"),
    (["--seed", "4294967295", "--seeds", "2"], "the seeds would run past 4294967295"),
    (["--no-learn"], "--no-learn needs --tables FILE"),
    (["--tables", "/nonexistent.rbt"], "no such tables file"),
    (["--learner", "sarsa"], "invalid choice"),
    (["--starts", "3"], "--starts must be 1 or 2"),
    # what a run writes at its end is checked before it starts
    (["--plot", "/nonexistent/dir/x.png"], "no folder /nonexistent/dir"),
    (["--plot", "x.txt"], "the plot is a PNG"),
    (["--save-tables", "/nonexistent/dir/x.rbt"], "no folder /nonexistent/dir"),
    (["--save-tables", "x.rbt", "--seeds", "2"], "--save-tables keeps one robot's tables"),
])
def test_bad_arguments_are_one_line_and_exit_2(args: list[str], message: str) -> None:
    result = robotd("experiment", "pbig", *args, timeout=60)
    assert result.returncode == 2
    assert message in result.stderr and "Traceback" not in result.stderr


def test_save_tables_never_replaces_a_file_unasked_nor_a_robots_own(tmp_path: Path) -> None:
    mine = tmp_path / "mine.rbt"
    mine.write_bytes(b"mine")
    state_dir = tmp_path / "robot"
    state_dir.mkdir()
    (state_dir / "tables.lock").write_bytes(b"")
    for target, extra, message in ((mine, [], "exists; give --force"),
                                   (state_dir / "tables.rbt", ["--force"], "state directory")):
        result = robotd("experiment", "pbig", "--save-tables", str(target), *extra,
                        timeout=60)
        assert result.returncode == 2, result.stderr
        assert message in result.stderr and "Traceback" not in result.stderr
    assert mine.read_bytes() == b"mine" and not (state_dir / "tables.rbt").exists()


def test_tables_learned_by_one_robot_do_the_task_on_another(tmp_path: Path,
                                                            small_config: Path) -> None:
    learned = tmp_path / "a.rbt"
    first = robotd("experiment", "pbig", "--config", str(small_config), "--learner", "spql",
                   "--trials", "2", "--starts", "1", "--seed", "5", "--json",
                   "--save-tables", str(learned))
    assert first.returncode == 0, first.stderr
    report = json.loads(first.stdout)
    for key in ("learner", "trials", "success_rate", "steps_per_pattern", "total_steps",
                "learning_curve"):
        assert key in report
    assert report["learner"] == "spql" and report["trials"] == 2
    assert 0.0 <= report["success_rate"] <= 1.0
    assert set(report["steps_per_pattern"]) >= {"move-to-the-position", "turn", "push"}
    assert report["total_steps"] == pytest.approx(sum(
        report["steps_per_pattern"][n] for n in ("move-to-the-position", "turn", "push")),
        abs=0.02)

    # Robot B: an empty state directory, the tables imported from robot A's export.
    state_b = tmp_path / "robot-b"
    imported = robotd("tables", "import", str(learned), "--state-dir", str(state_b),
                      "--mode", "replace", timeout=60)
    assert imported.returncode == 0, imported.stderr
    exported = tmp_path / "b.rbt"
    assert robotd("tables", "export", "--state-dir", str(state_b), "-o", str(exported),
                  timeout=60).returncode == 0

    def no_learn(tables: Path) -> dict:
        run = robotd("experiment", "pbig", "--config", str(small_config), "--learner", "spql",
                     "--trials", "1", "--starts", "1", "--seed", "9", "--json", "--tables",
                     str(tables), "--no-learn")
        assert run.returncode == 0, run.stderr
        return json.loads(run.stdout)

    on_a, on_b = no_learn(learned), no_learn(exported)
    assert on_b["success_rate"] == on_a["success_rate"]
    assert on_b["steps_per_pattern"] == on_a["steps_per_pattern"]
    assert [e["steps"] for e in on_b["evaluation"]] == [e["steps"] for e in on_a["evaluation"]]

    # Learning on from A's tables: the result holds A's experience, and says so, so robot B
    # (A's tables its base) cannot merge it in (it would count A's experience twice).
    further = tmp_path / "c.rbt"
    run = robotd("experiment", "pbig", "--config", str(small_config), "--learner", "spql",
                 "--trials", "1", "--starts", "1", "--seed", "6", "--tables", str(learned),
                 "--save-tables", str(further))
    assert run.returncode == 0, run.stderr
    from robotd.persist import read_file

    history = read_file(further).tables.history
    assert [(e["op"], e["file"]) for e in history] == [("replace", "a.rbt")]
    merged = robotd("tables", "import", str(further), "--state-dir", str(state_b), "--mode",
                    "merge", timeout=60)
    assert merged.returncode == 2 and "count that experience twice" in merged.stderr


def test_learner_and_seed_come_from_the_config_unless_given(monkeypatch, tmp_path: Path,
                                                            capsys) -> None:
    from robotd.cli import main
    from robotd.experiments import pbig

    calls: list[dict] = []

    def fake(config, **kwargs):
        calls.append(kwargs)
        return {"learner": kwargs["learner"]}

    monkeypatch.setattr(pbig, "run_experiment", fake)
    monkeypatch.setattr(pbig, "_print_table", lambda report: None)
    config = tmp_path / "q.toml"
    config.write_text('[learn]\nlearner = "q"\n[run]\nseed = 7\n')
    assert main(["experiment", "pbig", "--config", str(config)]) == 0
    assert main(["experiment", "pbig", "--config", str(config), "--learner", "dyna",
                 "--seed", "2"]) == 0
    assert main(["experiment", "pbig"]) == 0  # the built-ins: spql, seed 0
    assert [(c["learner"], c["seed"]) for c in calls] == [("q", 7), ("dyna", 2), ("spql", 0)]
    # --no-learn without tables is refused for the config's learner too
    assert main(["experiment", "pbig", "--config", str(config), "--no-learn"]) == 2
    assert "--no-learn needs --tables FILE" in capsys.readouterr().err
