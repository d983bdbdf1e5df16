"""``robotd plan show``: the plan as text or dot, before learning (config) and after (tables)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from robotd.asm.plans import chain
from robotd.cli import main
from robotd.persist import TableSet, TableStore, write_tables_file

LEARNED = {
    "box-pushing": [d.to_plain() for d in chain(("objects_lost", "search"),
                                               ("box_seen", "move-to-the-position"),
                                               reliability=0.8)],
    "battery-charging": [d.to_plain() for d in chain(("charger_lost", "search-charger"),
                                                    ("charger_seen", "approach-charger"),
                                                    reliability=0.9)],
}


def tables_file(path: Path, plan: dict[str, object] | None = None) -> Path:
    write_tables_file(path, TableSet({}, plan if plan is not None else LEARNED, {"x": 1},
                                     robot_id="test"))
    return path


def innate_config(tmp_path: Path) -> Path:
    path = tmp_path / "robotd.toml"
    path.write_text('[asm]\nplan = "innate"\n')
    return path


def run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def test_text_before_learning_from_the_config(tmp_path: Path, capsys) -> None:
    code, out, _ = run(["plan", "show", "--config", str(innate_config(tmp_path))], capsys)
    assert code == 0
    assert "plan 'innate' (before learning" in out
    assert "SBM box-pushing" in out and "SBM battery-charging" in out
    assert out.count("(no DBMs)") == 2
    assert "inhibited by battery-charging x1.5" in out
    code, out, _ = run(["plan", "show"], capsys)  # the built-in default: designed trees
    assert "objects_lost -> search" in out and "      in_position -> turn" in out


def test_text_after_learning_from_a_tables_file_and_a_state_dir(tmp_path: Path,
                                                                capsys) -> None:
    config = str(innate_config(tmp_path))
    path = tables_file(tmp_path / "t.rbt")
    code, out, _ = run(["plan", "show", "--config", config, "--tables", str(path)], capsys)
    assert code == 0
    assert "plan learned" in out and "(no DBMs)" not in out
    lines = out.splitlines()
    seen = next(i for i, line in enumerate(lines) if "box_seen -> move-to-the-position" in line)
    lost = next(i for i, line in enumerate(lines) if "objects_lost -> search " in line)
    assert seen == lost + 1
    assert lines[seen].index("box_seen") > lines[lost].index("objects_lost")  # a child
    assert "reliability 0.800" in out
    state = tmp_path / "state"
    store = TableStore(state)
    store.save(TableSet({}, LEARNED, {"x": 1}, robot_id="r"))
    store.close()
    code, out2, _ = run(["plan", "show", "--config", config, "--state-dir", str(state)],
                        capsys)
    assert code == 0 and out2.splitlines()[1:] == out.splitlines()[1:]


def test_dot(tmp_path: Path, capsys) -> None:
    path = tables_file(tmp_path / "t.rbt")
    code, out, _ = run(["plan", "show", "--dot", "--tables", str(path)], capsys)
    assert code == 0
    assert out.startswith("digraph plan {") and out.rstrip().endswith("}")
    assert out.count("shape=box") == 2 and out.count("shape=ellipse") == 4
    assert "arrowhead=tee" in out  # the inhibition between the SBMs
    assert 'label="box_seen\\n-> move-to-the-position' in out
    edges = [line for line in out.splitlines() if "->" in line and "label" not in line]
    assert len(edges) == 4  # SBM -> first DBM, DBM -> child, twice
    dot = subprocess.run(["dot", "-Tsvg"], input=out, capture_output=True, text=True,
                         check=False) if Path("/usr/bin/dot").exists() else None
    if dot is not None:
        assert dot.returncode == 0, dot.stderr


def test_names_are_quoted_in_dot(tmp_path: Path, capsys) -> None:
    odd = {"box-pushing": [{"pf": 'we"ird\\', "action_pattern": "x", "reliability": 0.5,
                            "count": 1, "children": []}]}
    path = tables_file(tmp_path / "t.rbt", odd)
    code, out, _ = run(["plan", "show", "--dot", "--tables", str(path)], capsys)
    assert code == 0 and 'we\\"ird\\\\' in out


@pytest.mark.parametrize(("args", "message"), [
    (["--tables", "missing.rbt"], "no such tables file"),
    (["--state-dir", "empty"], "no learned tables there yet"),
    (["--tables", "t.rbt", "--state-dir", "empty"], "not both"),
    (["--tables", "garbage.rbt"], "not a robotd tables file"),
    (["--tables", "other.rbt"], "SBMs this config does not have"),
])
def test_bad_input_is_one_line(tmp_path: Path, capsys, monkeypatch, args, message) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "empty").mkdir()
    (tmp_path / "garbage.rbt").write_bytes(b"hello")
    tables_file(tmp_path / "t.rbt")
    tables_file(tmp_path / "other.rbt", {"dancing": []})
    code, out, err = run(["plan", "show", *args], capsys)
    assert code == 2 and out == ""
    assert err.startswith("robotd: error: ") and message in err and err.count("\n") == 1


def test_plan_show_imports_neither_numpy_nor_opencv(tmp_path: Path) -> None:
    path = tables_file(tmp_path / "t.rbt")
    code = ("import sys\nfrom robotd.cli import main\n"
            f"assert main(['plan', 'show', '--tables', {str(path)!r}]) == 0\n"
            "assert main(['plan', 'show', '--dot']) == 0\n"
            "heavy = {'numpy', 'cv2'} & set(sys.modules)\n"
            "assert not heavy, heavy\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            check=False)
    assert result.returncode == 0, result.stderr


def test_an_sbm_the_tables_have_no_tree_for_is_named_as_the_configs(tmp_path: Path,
                                                                    capsys) -> None:
    path = tmp_path / "box-only.rbt"
    write_tables_file(path, TableSet({}, {"box-pushing": LEARNED["box-pushing"]}, {"x": 1},
                                     robot_id="r"))
    code, out, _ = run(["plan", "show", "--tables", str(path)], capsys)  # designed config
    assert code == 0
    assert "; battery-charging from the config (not in the tables)" in out.splitlines()[0]
