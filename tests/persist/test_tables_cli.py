"""``robotd tables inspect|export|import|diff``: output, exit codes, one-line errors."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from robotd.cli import main
from robotd.persist import TableSet, TableStore, encode, read_file, write_tables_file

from .tables_helpers import SIGNATURE, loaded, make_tables, plain, rewrite_header


@pytest.fixture(autouse=True)
def robot_spaces(monkeypatch: pytest.MonkeyPatch) -> None:
    # The robots of these tests learn in the helpers' spaces (SIGNATURE), whatever their
    # config: an import given --config checks the file against them.
    monkeypatch.setattr("robotd.persist.cli.robot_signature", lambda config: SIGNATURE)


@pytest.fixture
def robot_a(tmp_path: Path) -> Path:
    store = TableStore(tmp_path / "a")
    store.save(make_tables(1))
    store.save(make_tables(2))
    return tmp_path / "a"


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def _config(tmp_path: Path, robot_id: str = "robot-b") -> str:
    path = tmp_path / "robotd.toml"
    path.write_text(f'[robot]\nid = "{robot_id}"\n')
    return str(path)


def test_inspect_text(robot_a: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = _run(capsys, "tables", "inspect", str(robot_a / "tables.rbt"))
    assert (code, err) == (0, "")
    assert "generation  2" in out
    assert "robot       robot-a" in out
    assert '  actions   ["moveF", "moveFFL", "moveFFR", "turnL", "turnR"]' in out
    assert "  approach: spql, 5 actions; 6 states" in out
    assert "plan        2 SBMs, 4 DBM nodes, depth 2" in out


def test_inspect_shows_a_time_no_calendar_can_show_as_a_number(
        robot_a: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    data = (robot_a / "tables.rbt").read_bytes()
    for created_s in (1e300, -1e18):  # (a NaN is refused as damage)
        odd = tmp_path / "odd.rbt"
        odd.write_bytes(rewrite_header(data, created_s=created_s))
        code, out, err = _run(capsys, "tables", "inspect", str(odd))
        assert (code, err) == (0, "")
        assert f"created     {created_s!r} s since the epoch (out of range)" in out


def test_inspect_json(robot_a: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _run(capsys, "tables", "inspect", str(robot_a / "tables.rbt"), "--json")
    summary = json.loads(out)
    assert code == 0
    assert summary["generation"] == 2 and summary["format_version"] == 1
    assert summary["signature"] == SIGNATURE
    assert summary["learners"]["approach"]["ltm_edges"] == 12
    assert summary["bytes"]["file"] == os.path.getsize(robot_a / "tables.rbt")


def test_export_copies_the_newest_generation(
        robot_a: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out_file = tmp_path / "export.rbt"
    code, out, _ = _run(capsys, "tables", "export", "--state-dir", str(robot_a),
                        "-o", str(out_file))
    assert code == 0 and "exported generation 2 of robot robot-a" in out
    assert out_file.read_bytes() == (robot_a / "tables.rbt").read_bytes()


def test_export_of_a_damaged_robot_exports_the_backup_and_warns(
        robot_a: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (robot_a / "tables.rbt").write_bytes(b"junk")
    code, _, err = _run(capsys, "tables", "export", "--state-dir", str(robot_a),
                        "-o", str(tmp_path / "e.rbt"))
    assert code == 0 and "exported the previous generation" in err
    assert read_file(tmp_path / "e.rbt").header.generation == 1
    assert sorted(os.listdir(robot_a)) == ["tables.rbt", "tables.rbt.prev"]  # nothing moved


def test_import_replace_into_an_empty_robot_then_merge(
        robot_a: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    export = tmp_path / "a.rbt"
    main(["tables", "export", "--state-dir", str(robot_a), "-o", str(export)])
    robot_b = tmp_path / "b"
    config = _config(tmp_path)
    code, out, _ = _run(capsys, "tables", "import", str(export), "--state-dir", str(robot_b),
                        "--mode", "replace", "--config", config)
    assert code == 0 and "generation 1" in out
    imported = loaded(TableStore(robot_b).load(expected_signature=SIGNATURE)).tables
    assert imported.tables == plain(make_tables(2).tables)
    assert imported.robot_id == "robot-b"
    assert imported.history[-1]["robot"] == "robot-a"
    assert imported.history[-1]["op"] == "replace"

    other = tmp_path / "c.rbt"
    other.write_bytes(encode(make_tables(7, robot_id="robot-c"), generation=4, created_s=0.0,
                             saved_s=1.0))
    code, out, _ = _run(capsys, "tables", "import", str(other), "--state-dir", str(robot_b),
                        "--mode", "merge", "--config", config)
    assert code == 0 and "merged" in out and "kept as" in out
    merged = loaded(TableStore(robot_b).load()).tables
    visits = sum(sum(row[2]) for row in merged.tables["approach"]["q"])
    assert visits == sum(sum(row[2]) for t in (make_tables(2), make_tables(7))
                         for row in t.tables["approach"]["q"])
    # The replaced tables are the backup.
    assert read_file(robot_b / "tables.rbt.prev").tables.tables == imported.tables

    # The same experience twice would count it twice: refused.
    code, _, err = _run(capsys, "tables", "import", str(other), "--state-dir", str(robot_b),
                        "--mode", "merge", "--config", config)
    assert code == 2 and "already merged" in err and err.count("\n") == 1


def test_a_standalone_file_imports_into_a_robot(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    size = write_tables_file(tmp_path / "learned.rbt", make_tables(5, robot_id="sim"))
    assert size == os.path.getsize(tmp_path / "learned.rbt")
    code, _, _ = _run(capsys, "tables", "import", str(tmp_path / "learned.rbt"), "--state-dir",
                      str(tmp_path / "robot"), "--mode", "merge", "--config", _config(tmp_path))
    assert code == 0
    assert loaded(TableStore(tmp_path / "robot").load()).tables.tables == plain(
        make_tables(5).tables)


def test_export_to_standard_output(robot_a: Path,
                                   capsysbinary: pytest.CaptureFixture[bytes]) -> None:
    assert main(["tables", "export", "--state-dir", str(robot_a), "-o", "-"]) == 0
    out, err = capsysbinary.readouterr()
    assert out == (robot_a / "tables.rbt").read_bytes() and err == b""


def test_export_refuses_to_put_binary_on_a_terminal(
        robot_a: Path, capsysbinary: pytest.CaptureFixture[bytes],
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sys.stdout, "isatty", lambda: True)
    assert main(["tables", "export", "--state-dir", str(robot_a), "-o", "-"]) == 2
    out, err = capsysbinary.readouterr()
    assert out == b"" and b"standard output is a terminal" in err


def test_import_into_a_damaged_robot_warns_and_keeps_the_damaged_file(
        robot_a: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    export = tmp_path / "a.rbt"
    main(["tables", "export", "--state-dir", str(robot_a), "-o", str(export)])
    (robot_a / "tables.rbt").write_bytes(b"junk")
    capsys.readouterr()
    code, _, err = _run(capsys, "tables", "import", str(export), "--state-dir", str(robot_a),
                        "--mode", "replace", "--config", _config(tmp_path))
    assert code == 0
    assert "robotd: warning: " in err and "moved aside to tables.rbt.corrupt-" in err
    assert any(name.startswith("tables.rbt.corrupt-") for name in os.listdir(robot_a))


def test_import_refuses_another_signature_saying_what_differs(
        robot_a: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    alien = tmp_path / "alien.rbt"
    tables = make_tables(3)
    alien.write_bytes(encode(TableSet(
        tables=tables.tables, plan=tables.plan,
        signature={**SIGNATURE, "actions": ["moveF", "turnL"]}), generation=1,
        created_s=0.0, saved_s=0.0))
    before = (robot_a / "tables.rbt").read_bytes()
    code, out, err = _run(capsys, "tables", "import", str(alien), "--state-dir", str(robot_a),
                          "--mode", "replace", "--config", _config(tmp_path))
    assert code == 2 and out == ""
    assert err.startswith(f"robotd: error: {alien}: learned in other state/action spaces")
    assert "actions: ['moveFFL', 'moveFFR', 'turnR'] only here" in err
    assert err.count("\n") == 1
    assert (robot_a / "tables.rbt").read_bytes() == before


def test_import_refuses_a_newer_format(
        robot_a: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    newer = tmp_path / "newer.rbt"
    newer.write_bytes(rewrite_header((robot_a / "tables.rbt").read_bytes(), version=2))
    code, _, err = _run(capsys, "tables", "import", str(newer), "--state-dir", str(robot_a),
                        "--mode", "replace", "--config", _config(tmp_path))
    assert code == 2 and "format version 2 is newer than this robotd reads" in err


def test_import_is_refused_while_a_daemon_holds_the_state_dir(
        robot_a: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    export = tmp_path / "a.rbt"
    main(["tables", "export", "--state-dir", str(robot_a), "-o", str(export)])
    capsys.readouterr()
    with TableStore(robot_a) as daemon_store:
        daemon_store.lock()
        code, _, err = _run(capsys, "tables", "import", str(export), "--state-dir",
                            str(robot_a), "--mode", "merge", "--config", _config(tmp_path))
    assert code == 2 and "in use by another robotd process" in err


def test_diff(robot_a: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    current, previous = robot_a / "tables.rbt", robot_a / "tables.rbt.prev"
    code, out, _ = _run(capsys, "tables", "diff", str(current), str(current))
    assert code == 0 and out.rstrip().endswith("the learned tables are identical")
    code, out, _ = _run(capsys, "tables", "diff", str(previous), str(current))
    assert code == 1 and "learner approach:" in out and "the learned tables differ" in out
    code, out, _ = _run(capsys, "tables", "diff", str(previous), str(current), "--json")
    result = json.loads(out)
    assert code == 1 and result["identical"] is False
    assert result["learners"]["approach"]["q"]["states_both"] >= 0


BAD_FILES = {
    "empty": (b"", "empty file"),
    "wrong magic": (b"PK\x03\x04" + bytes(300), "not a robotd tables file"),
    "random bytes": (bytes(range(256)) * 3, "not a robotd tables file"),
}


@pytest.mark.parametrize("command", ["inspect", "diff", "import"])
@pytest.mark.parametrize("kind", ["empty", "wrong magic", "random bytes", "truncated",
                                  "bit-flipped", "huge length", "newer version",
                                  "missing", "directory"])
def test_bad_files_are_one_line_and_exit_2(
        robot_a: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
        command: str, kind: str) -> None:
    good = (robot_a / "tables.rbt").read_bytes()
    bad = tmp_path / "bad.rbt"
    expected = {
        "truncated": (good[:len(good) // 2], "truncated"),
        "bit-flipped": (good[:200] + bytes([good[200] ^ 4]) + good[201:], "damaged"),
        "huge length": (rewrite_header(good, body_bytes=2**62), "the header announces"),
        "newer version": (rewrite_header(good, version=3), "format version 3 is newer"),
        "missing": (None, "cannot read: No such file or directory"),
        "directory": (None, "is a directory"),
        **BAD_FILES,
    }[kind]
    data, message = expected
    if data is not None:
        bad.write_bytes(data)
    elif kind == "directory":
        bad.mkdir()
    argv = {"inspect": ["tables", "inspect", str(bad)],
            "diff": ["tables", "diff", str(robot_a / "tables.rbt"), str(bad)],
            "import": ["tables", "import", str(bad), "--state-dir", str(robot_a),
                       "--mode", "merge", "--config", _config(tmp_path)]}[command]
    before = sorted(os.listdir(robot_a))
    code, out, err = _run(capsys, *argv)
    assert code == 2 and out == ""
    assert err.startswith(f"robotd: error: {bad}: ") and message in err, err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert sorted(os.listdir(robot_a)) == before


def test_export_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = _run(capsys, "tables", "export", "--state-dir", str(tmp_path / "none"),
                        "-o", str(tmp_path / "x.rbt"))
    assert code == 2 and "no such state directory" in err
    (tmp_path / "out").mkdir()
    code, _, err = _run(capsys, "tables", "export", "--state-dir", str(tmp_path),
                        "-o", str(tmp_path / "out" / "x.rbt"))
    assert code == 2 and "no tables file" in err


def test_export_never_overwrites_the_state_dirs_files_nor_a_file_without_force(
        robot_a: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    prev = robot_a / "tables.rbt.prev"
    prev.write_bytes((robot_a / "tables.rbt").read_bytes())
    before = {p.name: p.read_bytes() for p in robot_a.iterdir() if p.is_file()}
    for target in (prev, robot_a / "tables.rbt", robot_a / "copy.rbt"):
        code, _, err = _run(capsys, "tables", "export", "--state-dir", str(robot_a),
                            "-o", str(target), "--force")
        assert code == 2 and "is in the state directory" in err
    assert {p.name: p.read_bytes() for p in robot_a.iterdir() if p.is_file()} == before
    out = tmp_path / "copy.rbt"
    out.write_bytes(b"mine")
    code, _, err = _run(capsys, "tables", "export", "--state-dir", str(robot_a), "-o", str(out))
    assert code == 2 and "exists; give --force" in err and out.read_bytes() == b"mine"
    code, _, _ = _run(capsys, "tables", "export", "--state-dir", str(robot_a), "-o", str(out),
                      "--force")
    assert code == 0 and out.read_bytes() == (robot_a / "tables.rbt").read_bytes()


def test_export_writes_only_to_a_regular_file_and_follows_a_link(
        robot_a: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    to_fifo = tmp_path / "to-fifo"
    to_fifo.symlink_to(fifo)
    for target in (fifo, to_fifo):  # renamed over, a FIFO (or a device) would be replaced
        code, _, err = _run(capsys, "tables", "export", "--state-dir", str(robot_a),
                            "-o", str(target), "--force")
        assert code == 2 and "is not a regular file" in err and "-o -" in err
    assert fifo.is_fifo() and to_fifo.is_symlink()
    real = tmp_path / "real.rbt"
    real.write_bytes(b"old")
    link = tmp_path / "link.rbt"
    link.symlink_to(real)
    code, _, _ = _run(capsys, "tables", "export", "--state-dir", str(robot_a), "-o", str(link),
                      "--force")
    assert code == 0 and link.is_symlink()  # the link stays, the file it names is new
    assert real.read_bytes() == (robot_a / "tables.rbt").read_bytes()


def test_tables_written_outside_a_store_never_replace_a_robots_files(
        robot_a: Path, tmp_path: Path) -> None:
    from robotd.errors import TableError

    before = {p.name: p.read_bytes() for p in robot_a.iterdir() if p.is_file()}
    for name in ("tables.rbt", "tables.rbt.prev"):
        with pytest.raises(TableError, match="state directory"):
            write_tables_file(robot_a / name, make_tables(9), force=True)
    assert {p.name: p.read_bytes() for p in robot_a.iterdir() if p.is_file()} == before
    mine = tmp_path / "mine.rbt"
    mine.write_bytes(b"mine")
    with pytest.raises(TableError, match="exists; give --force"):
        write_tables_file(mine, make_tables(9))
    assert mine.read_bytes() == b"mine"
    write_tables_file(mine, make_tables(9), force=True)
    assert read_file(mine).tables.robot_id == make_tables(9).robot_id


def test_merging_a_robots_own_tables_back_is_refused(
        robot_a: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    own = tmp_path / "own.rbt"
    assert _run(capsys, "tables", "export", "--state-dir", str(robot_a), "-o", str(own))[0] == 0
    before = (robot_a / "tables.rbt").read_bytes()
    for source in (own, robot_a / "tables.rbt"):
        code, _, err = _run(capsys, "tables", "import", str(source), "--state-dir",
                            str(robot_a), "--mode", "merge", "--config", _config(tmp_path))
        assert code == 2 and "count their experience twice" in err
    assert (robot_a / "tables.rbt").read_bytes() == before
    other = tmp_path / "other"  # a second robot that took these tables as its own
    assert _run(capsys, "tables", "import", str(own), "--state-dir", str(other), "--mode",
                "replace", "--config", _config(tmp_path))[0] == 0
    code, _, err = _run(capsys, "tables", "import", str(own), "--state-dir", str(other),
                        "--mode", "merge", "--config", _config(tmp_path))
    assert code == 2 and "already the base of" in err
    with pytest.raises(SystemExit) as info:  # no default: replace and merge differ too much
        _run(capsys, "tables", "import", str(own), "--state-dir", str(robot_a))
    assert info.value.code == 2 and "required: --mode" in capsys.readouterr().err


def test_a_robots_own_tables_back_through_another_robot_are_refused(
        robot_a: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    own = tmp_path / "own.rbt"
    assert _run(capsys, "tables", "export", "--state-dir", str(robot_a), "-o", str(own))[0] == 0
    x = tmp_path / "x"  # robot X takes A's tables, learns on (one more save), and exports
    assert _run(capsys, "tables", "import", str(own), "--state-dir", str(x), "--mode",
                "replace", "--config", _config(tmp_path, "robot-x"))[0] == 0
    store = TableStore(x, robot_id="robot-x")
    store.save(loaded(store.load()).tables)
    store.close()
    from_x = tmp_path / "from-x.rbt"
    assert _run(capsys, "tables", "export", "--state-dir", str(x), "-o", str(from_x))[0] == 0
    before = (robot_a / "tables.rbt").read_bytes()
    code, _, err = _run(capsys, "tables", "import", str(from_x), "--state-dir", str(robot_a),
                        "--mode", "merge", "--config", _config(tmp_path, "robot-a"))
    assert code == 2 and "holds these very tables already" in err, err
    assert (robot_a / "tables.rbt").read_bytes() == before
    # B, which merged in what X was given too, cannot take X's tables either
    b = tmp_path / "b"
    TableStore(b).save(make_tables(7, robot_id="robot-b"))
    assert _run(capsys, "tables", "import", str(own), "--state-dir", str(b), "--mode",
                "merge", "--config", _config(tmp_path, "robot-b"))[0] == 0
    code, _, err = _run(capsys, "tables", "import", str(from_x), "--state-dir", str(b),
                        "--mode", "merge", "--config", _config(tmp_path, "robot-b"))
    assert code == 2 and "generation 2 of robot 'robot-a'" in err and "holds it" in err, err
    # A robot that has replaced its tables since holds its old experience no more
    fresh = tmp_path / "fresh.rbt"
    write_tables_file(fresh, make_tables(4, robot_id="robot-z"))
    assert _run(capsys, "tables", "import", str(fresh), "--state-dir", str(robot_a), "--mode",
                "replace", "--config", _config(tmp_path, "robot-a"))[0] == 0
    code, out, err = _run(capsys, "tables", "import", str(from_x), "--state-dir",
                          str(robot_a), "--mode", "merge", "--config",
                          _config(tmp_path, "robot-a"))
    assert code == 0 and "merged" in out, err


def test_the_command_line_starts_light_and_fails_cleanly(robot_a: Path, tmp_path: Path) -> None:
    # A real process: no traceback, exit 2, and neither numpy nor OpenCV imported.
    bad = tmp_path / "bad.rbt"
    bad.write_bytes(b"\x89RBT\r\n\x1a\n" + bytes(50))
    probe = ("import sys, runpy; sys.argv = ['robotd', 'tables', 'inspect', sys.argv[1]]\n"
             "try:\n    runpy.run_module('robotd', run_name='__main__')\n"
             "except SystemExit as e:\n"
             "    print('heavy:', sorted(m for m in ('numpy', 'cv2') if m in sys.modules),"
             " file=sys.stderr)\n    raise\n")
    env = {k: v for k, v in os.environ.items() if k != "ROBOTD_DEBUG"}
    for path, code in ((robot_a / "tables.rbt", 0), (bad, 2)):
        proc = subprocess.run([sys.executable, "-c", probe, str(path)], capture_output=True,
                              text=True, env=env, timeout=60, check=False)
        assert proc.returncode == code, proc.stderr
        assert "heavy: []" in proc.stderr
        assert "Traceback" not in proc.stderr


def test_a_file_replaced_away_since_may_be_merged_again(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    x, y = tmp_path / "x.rbt", tmp_path / "y.rbt"
    write_tables_file(x, make_tables(3, robot_id="robot-x"))
    write_tables_file(y, make_tables(5, robot_id="robot-y"), generation=2)
    d = tmp_path / "d"
    for source in (x, y):  # D is now y's experience alone
        assert _run(capsys, "tables", "import", str(source), "--state-dir", str(d), "--mode",
                    "replace", "--config", _config(tmp_path))[0] == 0
    code, out, err = _run(capsys, "tables", "import", str(x), "--state-dir", str(d),
                          "--mode", "merge", "--config", _config(tmp_path))
    assert code == 0 and "merged" in out, err
    code, _, err = _run(capsys, "tables", "import", str(y), "--state-dir", str(d),
                        "--mode", "merge", "--config", _config(tmp_path))
    assert code == 2 and "already the base of" in err


def test_import_keeps_the_robot_the_state_dir_belongs_to(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # Without --robot-id or a configured [robot] id, D stays its robot's (not this host's).
    robot = tmp_path / "r1"
    TableStore(robot).save(make_tables(1, robot_id="r1"))
    other = tmp_path / "other.rbt"
    write_tables_file(other, make_tables(5, robot_id="r2"))
    code, _, err = _run(capsys, "tables", "import", str(other), "--state-dir", str(robot),
                        "--mode", "replace", "--config", str(tmp_path / "none.toml"))
    assert code == 2 and "cannot read the config" in err  # (a missing --config is an error)
    empty = tmp_path / "empty.toml"
    empty.write_text("")
    code, _, _ = _run(capsys, "tables", "import", str(other), "--state-dir", str(robot),
                      "--mode", "replace", "--config", str(empty))
    assert code == 0
    assert loaded(TableStore(robot).load()).tables.robot_id == "r1"
    code, _, _ = _run(capsys, "tables", "import", str(tmp_path / "r1" / "tables.rbt.prev"),
                      "--state-dir", str(robot), "--mode", "replace", "--config", str(empty),
                      "--robot-id", "r9")
    assert code == 0
    assert loaded(TableStore(robot).load()).tables.robot_id == "r9"
    before = (robot / "tables.rbt").read_bytes()
    for bad in ("y" * 65, "r\x01"):  # ids a daemon would refuse as its own
        code, _, err = _run(capsys, "tables", "import", str(other), "--state-dir", str(robot),
                            "--mode", "replace", "--config", str(empty), "--robot-id", bad)
        assert code == 2 and "at most 64 printable characters" in err
    assert (robot / "tables.rbt").read_bytes() == before


def test_a_merge_that_cannot_be_made_names_the_file(
        robot_a: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from dataclasses import replace

    from .tables_helpers import make_learner

    theirs = make_tables(7, robot_id="robot-q")
    q_tables = replace(theirs, tables={**theirs.tables, "approach": make_learner(7, kind="q")})
    other = tmp_path / "q.rbt"
    write_tables_file(other, q_tables)
    before = (robot_a / "tables.rbt").read_bytes()
    code, _, err = _run(capsys, "tables", "import", str(other), "--state-dir", str(robot_a),
                        "--mode", "merge", "--config", _config(tmp_path))
    assert code == 2 and f"{other}: " in err and "cannot merge: kind is" in err
    assert (robot_a / "tables.rbt").read_bytes() == before


def test_an_import_into_an_empty_robot_must_fit_its_config(
        robot_a: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.undo()  # the robot's own spaces, from its config: not the helpers'
    empty = tmp_path / "empty"
    code, _, err = _run(capsys, "tables", "import", str(robot_a / "tables.rbt"), "--state-dir",
                        str(empty), "--mode", "replace", "--config", _config(tmp_path))
    assert code == 2 and "learned in other state/action spaces than this robot's" in err
    assert not (empty / "tables.rbt").exists()  # nothing imported: the daemon would refuse
    # without --config there is no robot to compare with (the daemon checks at its start)
    assert _run(capsys, "tables", "import", str(robot_a / "tables.rbt"), "--state-dir",
                str(empty), "--mode", "replace")[0] == 0
