"""The command line: names, exit codes, and that light commands stay light."""

from __future__ import annotations

import subprocess
import sys

import pytest

from robotd import __version__
from robotd.cli import build_parser, main


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    assert capsys.readouterr().out.strip() == f"robotd {__version__}"


def test_no_command_prints_help_and_fails(capsys: pytest.CaptureFixture[str]) -> None:
    assert main([]) == 2
    assert "COMMAND" in capsys.readouterr().err


def test_usage_errors_exit_2_with_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["run", "--ticks", "many"])
    assert info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "invalid int value" in err[0]


@pytest.mark.parametrize("command", [
    ["run"], ["ctl", "status"], ["plan", "show"], ["tables", "export", "-o", "f"],
    ["tables", "import", "f", "--mode", "merge"],
])
def test_an_empty_state_dir_is_refused_not_taken_for_a_default(
        command: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    # `--state-dir "$UNSET"`: not the config's default folder, nor the current one
    with pytest.raises(SystemExit) as info:
        main([*command, "--state-dir", ""])
    assert info.value.code == 2
    assert "--state-dir: must not be empty" in capsys.readouterr().err


def test_other_empty_run_options_are_refused_by_the_config(
        tmp_path, capsys: pytest.CaptureFixture[str]) -> None:
    for option, key in (("--hal", "[hal] url"), ("--telemetry", "[telemetry] endpoint"),
                        ("--control", "[control] endpoint")):
        code = main(["run", "--fast", "--ticks", "1", "--state-dir", str(tmp_path), option, ""])
        err = capsys.readouterr().err
        assert code == 2 and f"{key} = '': must" in err and f"(given as {option})" in err
    code = main(["run", "--fast", "--ticks", "1", "--state-dir", str(tmp_path), "--seed", "-1"])
    err = capsys.readouterr().err
    assert code == 2 and "[run] seed = -1: must be in" in err and "(given as --seed)" in err


@pytest.mark.parametrize("command", [
    ["run"], ["watch"], ["record", "f"], ["replay", "f"], ["hal", "check"], ["plan", "show"],
    ["tables", "inspect", "f"], ["tables", "export", "--state-dir", "d", "-o", "f"],
    ["tables", "import", "f", "--state-dir", "d", "--mode", "merge"], ["tables", "diff", "a", "b"],
    ["experiment", "pbig"], ["experiment", "plan"], ["vision", "detect", "i"],
    ["vision", "inspect", "i", "-o", "o.png"], ["bench"],
])
def test_every_documented_command_parses(command: list[str]) -> None:
    args = build_parser().parse_args(command)
    assert callable(args.handler)
    # main builds only the command it is given: the same arguments, the same defaults
    alone = build_parser(command[0]).parse_args(command)
    assert {k: v for k, v in vars(alone).items() if k != "handler"} == \
        {k: v for k, v in vars(args).items() if k != "handler"}


def test_a_parser_for_one_command_has_only_that_command(
        capsys: pytest.CaptureFixture[str]) -> None:
    build_parser("tables").parse_args(["tables", "inspect", "f"])
    with pytest.raises(SystemExit):
        build_parser("tables").parse_args(["run"])
    assert "invalid choice: 'run'" in capsys.readouterr().err
    with pytest.raises(SystemExit) as info:  # an unknown command: every command is listed
        main(["bogus"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "invalid choice: 'bogus'" in err and "'run'" in err and "'bench'" in err


def test_python_m_robotd_and_version_do_not_import_cv2_or_numpy() -> None:
    code = ("import sys, runpy; sys.argv = ['robotd', '--version']\n"
            "try:\n    runpy.run_module('robotd', run_name='__main__')\n"
            "except SystemExit:\n    pass\n"
            "print(sorted(m for m in ('cv2', 'numpy', 'zmq', 'serial') if m in sys.modules))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            timeout=60, check=True)
    assert result.stdout.strip().splitlines() == [f"robotd {__version__}", "[]"]


def _run_help(columns: int, monkeypatch: pytest.MonkeyPatch,
              capsys: pytest.CaptureFixture[str]) -> list[str]:
    monkeypatch.setenv("COLUMNS", str(columns))
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    return capsys.readouterr().out.splitlines()


def test_help_fits_the_terminal_width(monkeypatch: pytest.MonkeyPatch,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    narrow = _run_help(60, monkeypatch, capsys)
    wide = _run_help(160, monkeypatch, capsys)
    assert max(len(line) for line in narrow) <= 60
    assert max(len(line) for line in wide) > 80  # the width is used, not a fixed 80
    assert len(narrow) > len(wide)


def test_a_run_that_fails_to_start_leaves_the_collector_as_it_was(tmp_path) -> None:
    import gc

    assert gc.isenabled()
    assert main(["run", "--config", str(tmp_path / "missing.toml")]) != 0
    assert gc.isenabled()  # `robotd run` turns it off for its start only


def test_robotd_run_ticks_with_the_collector_on(tmp_path, monkeypatch: pytest.MonkeyPatch) -> None:
    import gc

    from robotd import daemon as daemon_module

    seen: list[bool] = []
    setup, tick = daemon_module.Daemon.setup, daemon_module.Daemon.tick

    def recording_setup(self: daemon_module.Daemon) -> None:
        seen.append(gc.isenabled())  # the start: off
        setup(self)

    def recording_tick(self: daemon_module.Daemon) -> None:
        seen.append(gc.isenabled())  # every tick: on
        tick(self)

    monkeypatch.setattr(daemon_module.Daemon, "setup", recording_setup)
    monkeypatch.setattr(daemon_module.Daemon, "tick", recording_tick)
    assert main(["run", "--hal", "sim://pbig", "--fast", "--ticks", "3", "--state-dir",
                 str(tmp_path / "state"), "--telemetry", "tcp://127.0.0.1:*", "--control",
                 "tcp://127.0.0.1:*", "--log-level", "warning"]) == 0
    assert seen[0] is False and len(seen) >= 4 and all(seen[1:])
    assert gc.isenabled()


def test_a_caller_that_runs_without_the_collector_keeps_it_off(tmp_path) -> None:
    import gc

    gc.disable()
    try:
        assert main(["run", "--hal", "sim://pbig", "--fast", "--ticks", "2", "--state-dir",
                     str(tmp_path / "state"), "--telemetry", "tcp://127.0.0.1:*", "--control",
                     "tcp://127.0.0.1:*", "--log-level", "warning"]) == 0
        assert not gc.isenabled()  # not turned on at READY=1, nor after
    finally:
        gc.enable()


def test_a_ctrl_c_while_the_modules_load_exits_130_without_a_traceback() -> None:
    # The KeyboardInterrupt is raised by the import of robotd.cli itself.
    code = ("import sys, builtins\n"
            "real = builtins.__import__\n"
            "def interrupted(name, *args, **kwargs):\n"
            "    if name == 'robotd.cli':\n"
            "        raise KeyboardInterrupt\n"
            "    return real(name, *args, **kwargs)\n"
            "builtins.__import__ = interrupted\n"
            "from robotd.__main__ import entry\n"
            "sys.exit(entry())\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 130
    assert "Traceback" not in result.stderr
