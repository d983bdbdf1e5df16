"""Import-cost guards: the commands that need no vision never import OpenCV or numpy.

On the robot (Debian i386) ``import cv2`` alone costs ~110 MB of RSS and ~0.4 s here, seconds
on a C3 from a CF card; numpy ~0.1 s and ~10 MB.  Each command runs in a fresh interpreter
(the way a user runs it) whose exit hook writes the names of the heavy modules it loaded to a
file, so the command's own output and exit code are untouched.  See bench/startup.py for the
time and memory each command costs.
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
import textwrap
from collections.abc import Sequence
from pathlib import Path

import pytest

WATCHED = ("cv2", "numpy", "zmq", "msgpack", "sim_hal", "robotd.learn", "robotd.vision")
DEAD = "tcp://127.0.0.1:9"  # the discard port: nothing answers, a subscriber just waits

# Runs robotd's main() (or imports the modules named) and records the watched modules loaded.
_PROBE = textwrap.dedent("""
    import atexit, json, sys
    out, watched, mode, *args = sys.argv[1:]
    watched = set(watched.split(","))
    def record():
        loaded = sorted(m for m in sys.modules if m in watched)
        with open(out, "w") as f:
            json.dump(loaded, f)
    atexit.register(record)
    if mode == "modules":
        import importlib
        for name in args:
            importlib.import_module(name)
    else:
        from robotd.cli import main
        sys.exit(main(args))
""")


def _loaded(tmp_path: Path, env: dict[str, str], mode: str, args: Sequence[str],
            watched: Sequence[str] = WATCHED,
            ) -> tuple[list[str], subprocess.CompletedProcess[str]]:
    out = tmp_path / "loaded.json"
    out.unlink(missing_ok=True)
    result = subprocess.run([sys.executable, "-c", _PROBE, str(out), ",".join(watched), mode,
                             *args],
                            capture_output=True, text=True, env=env, timeout=60, check=False)
    assert out.exists(), f"the probe did not finish: {result.stderr}"
    return json.loads(out.read_text()), result


def _command(tmp_path: Path, env: dict[str, str],
             *argv: str) -> tuple[list[str], subprocess.CompletedProcess[str]]:
    return _loaded(tmp_path, env, "command", argv)


@pytest.fixture(scope="module")
def state_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A state directory with the tables a short run of the daemon wrote."""
    state = tmp_path_factory.mktemp("state")
    result = subprocess.run(
        [sys.executable, "-m", "robotd", "run", "--hal", "sim://pbig", "--fast", "--ticks", "30",
         "--state-dir", str(state), "--telemetry", "tcp://127.0.0.1:*",
         "--control", "tcp://127.0.0.1:*", "--log-level", "warning"],
        capture_output=True, text=True, timeout=120, check=False)
    assert result.returncode == 0, result.stderr
    assert (state / "tables.rbt").exists()
    return state


def test_the_package_and_the_cli_import_nothing_heavy(tmp_path: Path,
                                                      subprocess_env: dict[str, str]) -> None:
    loaded, result = _loaded(tmp_path, subprocess_env, "modules",
                             ["robotd", "robotd.cli", "robotd.errors", "robotd.config"])
    assert result.returncode == 0, result.stderr
    assert loaded == []


@pytest.mark.parametrize("argv", [["--version"], ["--help"], ["watch", "--help"],
                                  ["record", "--help"], ["tables", "--help"]])
def test_version_and_help_load_no_heavy_module(argv: list[str], tmp_path: Path,
                                               subprocess_env: dict[str, str]) -> None:
    loaded, result = _command(tmp_path, subprocess_env, *argv)
    assert result.returncode == 0, result.stderr
    assert loaded == []


def test_watch_uses_zmq_and_msgpack_only(tmp_path: Path, subprocess_env: dict[str, str]) -> None:
    loaded, result = _command(tmp_path, subprocess_env, "watch", DEAD, "--count", "1",
                              "--timeout", "0.1")
    assert result.returncode == 1
    assert result.stderr.strip() == "robotd: error: no telemetry for 0.1 s"
    assert loaded == ["msgpack", "zmq"]


def test_record_and_replay_use_zmq_and_msgpack_only(tmp_path: Path,
                                                    subprocess_env: dict[str, str]) -> None:
    recording = tmp_path / "empty.rec"
    loaded, result = _command(tmp_path, subprocess_env, "record", str(recording), DEAD,
                              "--duration", "0.1")
    assert result.returncode == 0, result.stderr
    assert loaded == ["msgpack", "zmq"]
    loaded, result = _command(tmp_path, subprocess_env, "replay", str(recording))
    assert result.returncode == 0, result.stderr
    assert "cv2" not in loaded and "numpy" not in loaded


@pytest.mark.parametrize("which", ["inspect", "diff", "export", "import"])
def test_tables_commands_use_msgpack_only(which: str, state_dir: Path, tmp_path: Path,
                                          subprocess_env: dict[str, str]) -> None:
    tables = str(state_dir / "tables.rbt")
    argv = {
        "inspect": ["tables", "inspect", tables, "--json"],
        "diff": ["tables", "diff", tables, tables],
        "export": ["tables", "export", "--state-dir", str(state_dir),
                   "-o", str(tmp_path / "copy.rbt")],
        "import": ["tables", "import", tables, "--state-dir", str(tmp_path / "other"),
                   "--mode", "merge"],
    }[which]
    loaded, result = _command(tmp_path, subprocess_env, *argv)
    assert result.returncode == 0, result.stderr
    assert loaded == ["msgpack"]


@pytest.mark.parametrize("argv", [["plan", "show"], ["plan", "show", "--dot"]])
def test_plan_show_needs_neither_numpy_nor_the_learners(argv: list[str], tmp_path: Path,
                                                        subprocess_env: dict[str, str]) -> None:
    if importlib.util.find_spec("robotd.asm.plan_cli") is None:
        pytest.xfail("robotd.asm.plan_cli (the `plan show` handler) has not landed yet")
    loaded, result = _command(tmp_path, subprocess_env, *argv)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip()
    assert not {"cv2", "numpy", "robotd.learn", "zmq", "sim_hal"} & set(loaded), loaded


def test_the_plans_module_is_light(tmp_path: Path, subprocess_env: dict[str, str]) -> None:
    # What `plan show` builds on (robotd/asm/plans.py promises it imports no numpy).
    loaded, result = _loaded(tmp_path, subprocess_env, "modules", ["robotd.asm.plans"])
    assert result.returncode == 0, result.stderr
    assert loaded == []


def test_the_guard_itself_sees_a_heavy_import(tmp_path: Path,
                                              subprocess_env: dict[str, str]) -> None:
    # A guard that cannot fail proves nothing: the daemon's modules do load numpy and cv2.
    loaded, result = _loaded(tmp_path, subprocess_env, "modules", ["robotd.vision.extract"])
    assert result.returncode == 0, result.stderr
    assert {"cv2", "numpy", "robotd.vision"} <= set(loaded)


# What the daemon's start does not need: type-annotation helpers, the key suggester of a
# config error, argparse's terminal-width helper (shutil), CURVE's keys (robotd.curve, only
# for a CURVE socket), the tables' transfer tools (docs/performance.md, start to READY=1).
START_TRIMS = ("numpy.typing", "difflib", "shutil", "robotd.curve", "robotd.persist.transfer",
               "robotd.persist.merge", "robotd.persist.diff", "robotd.persist.summary")


def test_the_daemon_starts_without_the_modules_only_tools_need(
        tmp_path: Path, subprocess_env: dict[str, str]) -> None:
    loaded, result = _loaded(
        tmp_path, subprocess_env, "command",
        ["run", "--hal", "sim://pbig", "--fast", "--ticks", "30", "--state-dir",
         str(tmp_path / "state"), "--telemetry", "tcp://127.0.0.1:*", "--control",
         "tcp://127.0.0.1:*", "--log-level", "warning"],
        watched=(*START_TRIMS, "numpy", "robotd.persist.store"))
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "state" / "tables.rbt").exists()  # it did load and save tables
    assert loaded == ["numpy", "robotd.persist.store"]


def test_a_config_error_still_suggests_the_key(tmp_path: Path,
                                               subprocess_env: dict[str, str]) -> None:
    config = tmp_path / "robotd.toml"
    config.write_text("[tick]\nrat_hz = 5\n")
    loaded, result = _loaded(tmp_path, subprocess_env, "command",
                             ["run", "--config", str(config)], watched=START_TRIMS)
    assert result.returncode != 0
    assert "unknown key 'rat_hz' (did you mean rate_hz?)" in result.stderr
    assert loaded == ["difflib"]  # imported when needed (and the probe does see it)
