"""Every ``robotd ...`` subcommand: parse the arguments, call the handler, report errors.

This module stays thin and light: it imports only argparse at start, and each handler's module
only when its command runs, so ``robotd --version`` or ``robotd tables inspect`` never pays for
OpenCV.  A handler takes the parsed arguments and returns the exit code; bad input raises a
:class:`~robotd.errors.RobotdError`, which becomes one line on stderr and its exit code.
"""

from __future__ import annotations

import argparse
import gc
import importlib
import logging
import os
import sys
from collections.abc import Callable, Sequence
from typing import Any, cast

from robotd._version import __version__
from robotd.errors import RobotdError
from robotd.logs import stop_logging

Handler = Callable[[argparse.Namespace], int]


def _terminal_columns() -> int:
    """``shutil.get_terminal_size().columns``, without importing shutil (see :class:`_Parser`)."""
    try:
        columns = int(os.environ.get("COLUMNS", "0"))
    except ValueError:
        columns = 0
    if columns <= 0:
        try:
            columns = os.get_terminal_size(sys.__stdout__.fileno()).columns  # type: ignore[union-attr]
        except (AttributeError, ValueError, OSError):
            columns = 80  # not a terminal: shutil's fallback
    return columns


def _help_formatter(prog: str) -> argparse.HelpFormatter:
    return argparse.HelpFormatter(prog, width=_terminal_columns() - 2)  # argparse's margin


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors exit 2 with one line (argparse's own contract).

    Its help formatter is given the terminal's width: without one, argparse imports shutil
    for it (and shutil bz2, lzma and zlib) at the first ``add_argument``, ~2.5 ms of every
    ``robotd run``'s start.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", _help_formatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


def _handler(target: str) -> Handler:
    """A handler given as ``module:function``, imported when the command runs."""

    def run(args: argparse.Namespace) -> int:
        module_name, _, attr = target.partition(":")
        function = cast(Handler, getattr(importlib.import_module(module_name), attr))
        return function(args)

    return run


def _add_config_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", metavar="F",
                        help="TOML config (default /etc/robotd/robotd.toml, else built-ins)")


def _add_hal_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--hal", metavar="URL",
                        help="robot backend, e.g. sim://pbig?seed=3 or serial:///dev/ttyUSB0")
    parser.add_argument("--camera", metavar="URL",
                        help="camera backend, if not the robot's own (v4l2:///dev/video0, "
                             "file:///path/run.mp4, sim://)")


def _add_run_command(run: argparse.ArgumentParser) -> None:
    _add_config_args(run)
    _add_hal_args(run)
    run.add_argument("--state-dir", metavar="D", type=_state_dir,
                     help="where the learned tables live")
    run.add_argument("--ticks", type=int, metavar="N", help="stop cleanly after N ticks")
    run.add_argument("--fast", action="store_true", help="run on simulated time (no sleeping)")
    run.add_argument("--seed", type=int, metavar="S", help="seed of every random choice")
    run.add_argument("--mode", choices=("learn", "run"), help="learn online, or only act")
    run.add_argument("--telemetry", metavar="ENDPOINT", help="ZeroMQ PUB endpoint to bind")
    run.add_argument("--control", metavar="ENDPOINT", help="ZeroMQ control endpoint to bind")
    run.add_argument("--robot-id", metavar="ID", help="robot id (default: config, else host)")
    run.add_argument("--log-level", choices=("debug", "info", "warning", "error"))
    run.set_defaults(handler=_handler("robotd.daemon:cmd_run"))


def _add_watch_command(watch: argparse.ArgumentParser) -> None:
    watch.add_argument("endpoints", nargs="*", metavar="ENDPOINT", default=[],
                       help="telemetry endpoints (default tcp://127.0.0.1:5555)")
    watch.add_argument("--state-dir", action="append", metavar="D", type=_state_dir,
                       help="also the daemon running on this state directory (its "
                            "endpoints.json; repeatable)")
    watch.add_argument("--topic", action="append", metavar="T",
                       help="only this topic (repeatable)")
    watch.add_argument("--json", action="store_true", help="one JSON object per message")
    watch.add_argument("--count", type=int, metavar="N", help="stop after N messages")
    watch.add_argument("--timeout", type=float, metavar="S",
                       help="give up after S seconds without a message")
    watch.set_defaults(handler=_handler("robotd.watch:cmd_watch"))


def _add_record_command(record: argparse.ArgumentParser) -> None:
    record.add_argument("file", metavar="FILE")
    record.add_argument("endpoints", nargs="*", metavar="ENDPOINT", default=[],
                        help="telemetry endpoints (default tcp://127.0.0.1:5555)")
    record.add_argument("--state-dir", action="append", metavar="D", type=_state_dir,
                        help="also the daemon running on this state directory (its "
                             "endpoints.json; repeatable)")
    record.add_argument("--count", type=int, metavar="N", help="stop after N messages")
    record.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    record.add_argument("--force", action="store_true", help="overwrite FILE if it exists")
    record.set_defaults(handler=_handler("robotd.watch:cmd_record"))


def _state_dir(value: str) -> str:
    """A ``--state-dir``: not empty (an unset shell variable must not mean "here")."""
    if not value:
        raise argparse.ArgumentTypeError("must not be empty (a state directory's path)")
    return value


def _add_ctl_options(parser: argparse.ArgumentParser, *, defaults: bool) -> None:
    """``robotd ctl``'s options, given before the request or after it (``status --json``).

    On ``ctl`` itself with their defaults; on each request's parser without any (SUPPRESS),
    so that a request's parser leaves what was given before the request as it was.
    """
    def default(value: object) -> object:
        return value if defaults else argparse.SUPPRESS

    parser.add_argument("--endpoint", metavar="E", default=default(None),
                        help="the control endpoint (default: --state-dir's running daemon, "
                             "else tcp://127.0.0.1:5556)")
    parser.add_argument("--state-dir", metavar="D", type=_state_dir, default=default(None),
                        help="ask the daemon running on this state directory (its "
                             "endpoints.json)")
    parser.add_argument("--server-key", metavar="FILE", default=default(None),
                        help="a CURVE server's public key file")
    parser.add_argument("--client-key", metavar="FILE", default=default(None),
                        help="this client's CURVE secret key file (authorised on the robot)")
    parser.add_argument("--timeout", type=float, metavar="S", default=default(5.0),
                        help="give up after S seconds without a reply (default 5)")
    parser.add_argument("--json", action="store_true", default=default(False),
                        help="the reply as one JSON document")


def _add_ctl_command(ctl: argparse.ArgumentParser) -> None:
    _add_ctl_options(ctl, defaults=True)
    options = _Parser(add_help=False)
    _add_ctl_options(options, defaults=False)
    ctl_sub = ctl.add_subparsers(dest="cmd", metavar="REQUEST", required=True,
                                 parser_class=_Parser)
    ctl_sub.add_parser("status", help="the daemon's state", parents=[options])
    ctl_sub.add_parser("pause", help="stop the wheels and the learning until resume",
                       parents=[options])
    ctl_sub.add_parser("resume", help="go on after a pause", parents=[options])
    mode = ctl_sub.add_parser("mode", help="learn (learning online) or run (no learning)",
                              parents=[options])
    mode.add_argument("mode", choices=("learn", "run"))
    ctl_sub.add_parser("save", help="save the tables now (on the daemon's state directory)",
                       parents=[options])
    export = ctl_sub.add_parser("export", help="copy the daemon's current tables to a file",
                                parents=[options])
    export.add_argument("-o", "--output", required=True, metavar="FILE")
    export.add_argument("--force", action="store_true", help="overwrite FILE if it exists")
    ctl.set_defaults(handler=_handler("robotd.ctl:cmd_ctl"))


def _add_replay_command(replay: argparse.ArgumentParser) -> None:
    replay.add_argument("file", metavar="FILE")
    replay.add_argument("--publish", metavar="ENDPOINT", help="re-publish on this endpoint")
    replay.add_argument("--speed", type=float, help="time scale when publishing (default 1)")
    replay.add_argument("--json", action="store_true", help="one JSON object per message")
    replay.set_defaults(handler=_handler("robotd.watch:cmd_replay"))


def _add_hal_command(hal: argparse.ArgumentParser) -> None:
    hal_sub = hal.add_subparsers(dest="hal_command", metavar="SUBCOMMAND", required=True,
                                 parser_class=_Parser)
    check = hal_sub.add_parser("check", help="self-test every device, one line per check")
    _add_config_args(check)
    _add_hal_args(check)
    check.add_argument("--json", action="store_true")
    check.add_argument("--log-level", choices=("debug", "info", "warning", "error"),
                       default="warning", help="what the backends log on stderr (default "
                       "warning: a board's refusals, reconnects)")
    check.set_defaults(handler=_handler("robotd.hal.check:cmd_check"))


def _add_plan_command(plan: argparse.ArgumentParser) -> None:
    plan_sub = plan.add_subparsers(dest="plan_command", metavar="SUBCOMMAND", required=True,
                                   parser_class=_Parser)
    show = plan_sub.add_parser("show", help="print the plan as text or Graphviz dot")
    _add_config_args(show)
    show.add_argument("--state-dir", metavar="D", type=_state_dir,
                      help="show the learned plan of this robot")
    show.add_argument("--tables", metavar="FILE", help="show the plan in a tables file")
    show.add_argument("--dot", action="store_true", help="Graphviz dot instead of text")
    show.set_defaults(handler=_handler("robotd.asm.plan_cli:cmd_plan_show"))


def _add_tables_command(tables: argparse.ArgumentParser) -> None:
    tables_sub = tables.add_subparsers(dest="tables_command", metavar="SUBCOMMAND",
                                       required=True, parser_class=_Parser)
    inspect = tables_sub.add_parser("inspect", help="header, sizes, counts and signature")
    inspect.add_argument("file", metavar="FILE")
    inspect.add_argument("--json", action="store_true")
    inspect.set_defaults(handler=_handler("robotd.persist.cli:cmd_inspect"))
    export = tables_sub.add_parser("export", help="a consistent copy of a robot's tables")
    export.add_argument("--state-dir", metavar="D", type=_state_dir, required=True)
    export.add_argument("-o", "--output", metavar="FILE", required=True,
                        help="where the copy goes (- for standard output)")
    export.add_argument("--force", action="store_true", help="overwrite FILE if it exists")
    export.set_defaults(handler=_handler("robotd.persist.cli:cmd_export"))
    imp = tables_sub.add_parser("import", help="load another robot's tables")
    imp.add_argument("file", metavar="FILE")
    imp.add_argument("--state-dir", metavar="D", type=_state_dir, required=True)
    imp.add_argument("--robot-id", metavar="ID",
                     help="whose tables D holds (default: the config's [robot] id, else "
                          "the robot of D's tables)")
    imp.add_argument("--mode", choices=("replace", "merge"), required=True,
                     help="replace D's tables by FILE's, or add FILE's experience to them")
    _add_config_args(imp)
    imp.set_defaults(handler=_handler("robotd.persist.cli:cmd_import"))
    diff = tables_sub.add_parser("diff", help="what differs between two tables files")
    diff.add_argument("a", metavar="A")
    diff.add_argument("b", metavar="B")
    diff.add_argument("--json", action="store_true")
    diff.set_defaults(handler=_handler("robotd.persist.cli:cmd_diff"))


def _add_experiment_command(experiment: argparse.ArgumentParser) -> None:
    exp_sub = experiment.add_subparsers(dest="experiment_command", metavar="EXPERIMENT",
                                        required=True, parser_class=_Parser)
    pbig = exp_sub.add_parser("pbig", help="learn the action patterns of the PBIG task (Table I)")
    _add_config_args(pbig)
    pbig.add_argument("--learner", choices=("spql", "q", "dyna", "hand"),
                      help="default: the config's [learn] learner (spql)")
    pbig.add_argument("--trials", type=int, default=10)
    pbig.add_argument("--starts", type=int, default=2, help="initial positions (Fig. 9)")
    pbig.add_argument("--seed", type=int, help="default: the config's [run] seed (0)")
    pbig.add_argument("--seeds", type=int, default=1, metavar="N",
                      help="repeat over N seeds from --seed and report medians")
    pbig.add_argument("--tables", metavar="FILE", help="start from these learned tables")
    pbig.add_argument("--no-learn", action="store_true", help="use the tables, learn nothing")
    pbig.add_argument("--save-tables", metavar="FILE", help="write the learned tables here")
    pbig.add_argument("--force", action="store_true",
                      help="let --save-tables overwrite an existing file")
    pbig.add_argument("--json", action="store_true")
    pbig.add_argument("--plot", metavar="OUT.png", help="draw the learning curves")
    pbig.set_defaults(handler=_handler("robotd.experiments.pbig:cmd_pbig"))
    plan_exp = exp_sub.add_parser("plan", help="learn the DBMs of two tasks (Table II)")
    _add_config_args(plan_exp)
    plan_exp.add_argument("--trials", type=int, default=5)
    plan_exp.add_argument("--seed", type=int, help="default: the config's [run] seed (0)")
    plan_exp.add_argument("--seeds", type=int, default=1, metavar="N",
                          help="repeat over N seeds from --seed and report medians")
    plan_exp.add_argument("--json", action="store_true")
    plan_exp.set_defaults(handler=_handler("robotd.experiments.plan:cmd_plan"))


def _add_vision_command(vision: argparse.ArgumentParser) -> None:
    vision_sub = vision.add_subparsers(dest="vision_command", metavar="SUBCOMMAND",
                                       required=True, parser_class=_Parser)
    detect = vision_sub.add_parser("detect", help="the detections in one image")
    detect.add_argument("image", metavar="IMAGE")
    _add_config_args(detect)
    detect.add_argument("--pan", type=float, default=0.0, metavar="DEG",
                        help="pan angle of the head when the image was taken")
    detect.add_argument("--json", action="store_true")
    detect.set_defaults(handler=_handler("robotd.vision.tools:cmd_detect"))
    vinspect = vision_sub.add_parser("inspect", help="draw masks, blobs and bearings")
    vinspect.add_argument("image", metavar="IMAGE")
    vinspect.add_argument("-o", "--output", metavar="OUT.png", required=True)
    _add_config_args(vinspect)
    vinspect.add_argument("--pan", type=float, default=0.0, metavar="DEG")
    vinspect.set_defaults(handler=_handler("robotd.vision.tools:cmd_inspect"))
    calibrate = vision_sub.add_parser("calibrate", help="suggest an HSV range for an object")
    calibrate.add_argument("image", metavar="IMAGE")
    calibrate.add_argument("--object", required=True, metavar="LABEL")
    calibrate.add_argument("--roi", required=True, metavar="X,Y,W,H")
    _add_config_args(calibrate)
    calibrate.add_argument("--json", action="store_true")
    calibrate.set_defaults(handler=_handler("robotd.vision.tools:cmd_calibrate"))


def _add_bench_command(bench: argparse.ArgumentParser) -> None:
    bench.add_argument("--json", action="store_true",
                       help="one JSON document on stdout instead of the table")
    bench.add_argument("--plot", metavar="OUT.png",
                       help="also draw the tick-time distribution and the learning curves "
                            "(needs matplotlib, the plot extra)")
    bench.add_argument("--quick", action="store_true", help="fewer repeats (a smoke run)")
    bench.add_argument("--only", action="append", metavar="SECTION",
                       help="run only this section (repeatable, or comma-separated): tick, "
                            "vision, asm, telemetry, learning, persist, sim, realtime (cpu, "
                            "memory), growth, ready")
    bench.set_defaults(handler=_handler("robotd.bench:cmd_bench"))


#: every subcommand: its name, its one-line help, and what adds its arguments
_COMMANDS: dict[str, tuple[str, Callable[[argparse.ArgumentParser], None]]] = {
    "run": ("run the daemon", _add_run_command),
    "watch": ("live view of one robot's telemetry, or a fleet's", _add_watch_command),
    "record": ("record telemetry to a file", _add_record_command),
    "replay": ("print or re-publish a telemetry recording", _add_replay_command),
    "ctl": ("ask a running daemon: status, pause, resume, mode, save, export",
            _add_ctl_command),
    "hal": ("hardware bring-up", _add_hal_command),
    "plan": ("the reactive behaviour plan (SBM/DBM trees)", _add_plan_command),
    "tables": ("inspect, export, import and compare learned tables", _add_tables_command),
    "experiment": ("reproduce the paper's experiments", _add_experiment_command),
    "vision": ("colour segmentation tools for setting a robot up", _add_vision_command),
    "bench": ("the performance budget, side by side", _add_bench_command),
}


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The whole command line, or (``command``) only that subcommand's part of it.

    ``main`` builds only the subcommand it is given: twenty-odd parsers, each asking gettext
    for its messages, cost milliseconds that ``robotd run`` would spend before READY=1.
    """
    parser = _Parser(prog="robotd", description="The on-robot runtime of a small learning "
                     "mobile robot, and the tools to set it up, watch it and move its tables.")
    parser.add_argument("--version", action="version", version=f"robotd {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name, (help_text, add_arguments) in _COMMANDS.items():
        if command is None or name == command:
            add_arguments(sub.add_parser(name, help=help_text))
    return parser


def detach_stdout() -> None:
    """Point standard output at /dev/null (its reader went away): the exit's flush won't raise."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``robotd`` console script and of ``python -m robotd``."""
    argv = list(sys.argv[1:] if argv is None else argv)
    command = argv[0] if argv and argv[0] in _COMMANDS else None
    if command == "run" and "numpy" not in sys.modules:
        # OpenBLAS starts a thread per core at numpy's import, and they spin waiting for work:
        # the daemon's products are small (the polar grid's few hundred cells, never worth a
        # thread) and the spinning took a core from the start and from the tick's own threads.
        # (Only before numpy's import, where it has an effect: not for a caller in a process
        # that has numpy already.  The robot's one core has no BLAS threads anyway.  An
        # operator's value wins.)
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    parser = build_parser(command)
    args = parser.parse_args(argv)
    handler: Handler | None = getattr(args, "handler", None)
    if handler is None:
        parser.print_help(sys.stderr)
        return 2
    collecting = gc.isenabled()
    if command == "run":
        # What the daemon allocates before READY=1 (modules, its tables) lives as long as it
        # does: the cyclic collector would only walk it again and again (~70 young collections,
        # ~20 ms here, 10-15x that on the robot).  Daemon.setup freezes it and turns the
        # collector back on if it was on before (the `finally` below, if the start fails).
        args.collector_on_at_ready = collecting
        gc.disable()
    try:
        return handler(args)
    except RobotdError as exc:
        stop_logging()  # the log lines before it come first (they go through a thread)
        print(f"robotd: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        # `robotd watch | head`: the reader went away; that is not an error of ours.
        detach_stdout()
        return 0
    except Exception as exc:
        if os.environ.get("ROBOTD_DEBUG"):
            raise
        logging.getLogger("robotd").debug("unexpected error", exc_info=True)
        stop_logging()
        print(f"robotd: internal error: {type(exc).__name__}: {exc} "
              "(run with ROBOTD_DEBUG=1 for the traceback)", file=sys.stderr)
        return 1
    finally:
        if collecting:
            gc.enable()


if __name__ == "__main__":
    sys.exit(main())
