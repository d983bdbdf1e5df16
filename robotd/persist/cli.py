"""``robotd tables inspect|export|import|diff``: the handlers the CLI parser calls.

Each takes the parsed arguments and returns the exit code (0); bad input raises a
:class:`~robotd.errors.TableError`, which the CLI prints as one line and exits 2 with.
These commands must start fast on the robot: nothing here imports numpy or OpenCV.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
import time
from collections.abc import Mapping
from typing import Any, cast

from robotd.config import Config, is_robot_id, load_config
from robotd.errors import UsageError
from robotd.persist.diff import diff_tables
from robotd.persist.format import read_file
from robotd.persist.summary import file_summary
from robotd.persist.transfer import ImportMode, export_tables, import_tables


def _jsonable(value: Any) -> Any:
    """JSON has no NaN, infinity or bytes: null and hex instead."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, bytes):
        return value.hex()
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    return value


def _print_json(value: Any) -> None:
    print(json.dumps(_jsonable(value), indent=2, sort_keys=False))


def _utc(seconds: float) -> str:
    try:
        return time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime(seconds))
    except (OverflowError, OSError, ValueError):  # a file's time no calendar can show
        return f"{seconds!r} s since the epoch (out of range)"


def _compact(value: Any, limit: int = 100) -> str:
    text = json.dumps(_jsonable(value), separators=(", ", ": "), ensure_ascii=False)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def cmd_inspect(args: argparse.Namespace) -> int:
    """Header, sizes, learned counts and signature of one tables file."""
    summary = file_summary(read_file(args.file))
    if args.json:
        _print_json(summary)
        return 0
    sizes = summary["bytes"]
    migrated = (f" (migrated from version {summary['migrated_from']})"
                if summary["migrated_from"] else "")
    lines = [
        f"file        {summary['file']}: {sizes['file']} bytes (header {sizes['header']}, "
        f"meta {sizes['meta']}, body {sizes['body']})",
        f"format      version {summary['format_version']}{migrated}, body CRC-32 "
        f"{summary['checksums']['body_crc32']}",
        f"robot       {summary['robot'] or '(not set)'}",
        f"generation  {summary['generation']}",
        f"created     {_utc(summary['created_s'])}",
        f"saved       {_utc(summary['saved_s'])}",
        f"signature   sha256 {summary['signature_sha256']}",
    ]
    width = max((len(key) for key in summary["signature"]), default=0) + 2
    lines += [f"  {key:<{width}}{_compact(value)}" for key, value in summary["signature"].items()]
    lines.append(f"learners    {len(summary['learners'])}")
    for name, counts in summary["learners"].items():
        lines.append(
            f"  {name}: {counts['kind'] or '?'}, {counts['n_actions'] or '?'} actions; "
            f"{counts['states']} states, {counts['pairs_visited']} state-action pairs "
            f"visited, {counts['visits']} visits; LTM {counts['ltm_edges']} edges, "
            f"{counts['ltm_observations']} observations")
        if counts["params"]:
            lines.append(f"    params {_compact(counts['params'])}")
    plan = summary["plan"]
    lines.append(f"plan        {plan['sbms']} SBMs, {plan['nodes']} DBM nodes, depth "
                 f"{plan['depth']}, {plan['count']} counts")
    for entry in summary["history"]:
        lines.append(f"history     {entry.get('op', '?')} from robot {entry.get('robot', '?')!r}"
                     f" generation {entry.get('generation', '?')}"
                     + (f" at {_utc(entry['at_s'])}"
                        if isinstance(entry.get("at_s"), int | float)
                        and math.isfinite(entry["at_s"]) else ""))
    print("\n".join(lines))
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    """Copy a robot's newest intact tables to a file, also while its daemon runs."""
    result = export_tables(args.state_dir, args.output, force=args.force)
    header = result.file.header
    if result.from_backup:
        print("robotd: warning: the current tables file is damaged; exported the previous "
              "generation", file=sys.stderr)
    if args.output != "-":
        print(f"exported generation {header.generation} of robot "
              f"{result.file.tables.robot_id or '(not set)'} ({result.file.file_bytes} bytes) "
              f"from {result.file.source} to {args.output}")
    return 0


def robot_signature(config: Config) -> dict[str, Any]:
    """The state and action spaces a robot with ``config`` learns in (its tables' signature).

    Lazily: the robot's ASM needs numpy, which the other tables commands never load.
    """
    from robotd.asm.brain import AsmBrain

    return AsmBrain(config).signature()


def cmd_import(args: argparse.Namespace) -> int:
    """Replace this robot's tables by a file's, or merge the file's into them."""
    config = load_config(args.config)
    # What the store finds on the way (a damaged file moved aside) is printed once, below,
    # rather than also by the logging module's last-resort handler.
    store_log = logging.getLogger("robotd.persist")
    quiet, store_log.disabled = store_log.disabled, True
    try:
        # Whose D is: --robot-id, else the config's [robot] id, else the robot of D's tables
        # (not this host's name: an operator imports on a laptop as often as on the robot).
        robot_id = getattr(args, "robot_id", None) or config.robot.id or None
        if robot_id is not None and not is_robot_id(robot_id):
            # the rule of [robot] id: a daemon would refuse this id as its own
            raise UsageError(f"--robot-id {robot_id!r}: must be at most 64 printable "
                             "characters")
        # The robot's own config, given: the file must fit it (the daemon would refuse it at
        # its start).  Only then: the default config on a laptop is not the robot's.
        expected = robot_signature(config) if args.config is not None else None
        result = import_tables(args.file, args.state_dir, cast(ImportMode, args.mode),
                               robot_id, expected_signature=expected)
    finally:
        store_log.disabled = quiet
    for kind, detail in result.events:
        if kind != "tables_fresh":  # the import is what D starts with instead
            print(f"robotd: warning: {detail['message']}", file=sys.stderr)
    kept = ("" if result.replaced_generation is None else
            f"; generation {result.replaced_generation} kept as {result.saved.path}.prev")
    done = "merged" if result.merge is not None else "imported"
    print(f"{done} {args.file} into {result.saved.path}: generation "
          f"{result.saved.generation}, {result.saved.file_bytes} bytes{kept}")
    if result.merge is not None:
        m = result.merge
        print(f"  learners: {m.learners_merged} merged, {m.learners_added} added; states: "
              f"{m.states_merged} merged, {m.states_added} added; LTM edges: "
              f"{m.edges_merged} merged, {m.edges_added} added; DBM nodes: "
              f"{m.nodes_merged} merged, {m.nodes_added} added")
    return 0


def _describe_learner(name: str, change: Mapping[str, Any]) -> list[str]:
    if "only_in" in change:
        return [f"learner {name}: only in {change['only_in'].upper()}"]
    lines = [f"learner {name}:"]
    lines += [f"  {key}: {change[key][0]!r} in A, {change[key][1]!r} in B"
              for key in ("kind", "n_actions") if key in change]
    lines += [f"  params.{key}: {a!r} in A, {b!r} in B"
              for key, (a, b) in change.get("params", {}).items()]
    if "q" in change:
        q = change["q"]
        lines.append(f"  Q: {q['states_only_a']} states only in A, {q['states_only_b']} only "
                     f"in B, {q['states_both']} in both ({q['states_changed']} changed, best "
                     f"action differs in {q['greedy_changed']}, max |dQ| "
                     f"{q['max_abs_q_diff']:.4g}); visits {q['visits_a']} vs {q['visits_b']}")
    if "ltm" in change:
        ltm = change["ltm"]
        lines.append(f"  LTM: {ltm['edges_only_a']} edges only in A, {ltm['edges_only_b']} "
                     f"only in B, {ltm['edges_both']} in both ({ltm['edges_changed']} changed,"
                     f" max |d reliability| {ltm['max_abs_reliability_diff']:.4g}); "
                     f"observations {ltm['observations_a']} vs {ltm['observations_b']}")
    if "other_keys_changed" in change:
        lines.append(f"  other keys differ: {', '.join(change['other_keys_changed'])}")
    return lines


def cmd_diff(args: argparse.Namespace) -> int:
    """What differs between two tables files.

    Exit 0 if the learned tables are identical, 1 if they differ, 2 on trouble (diff(1)'s
    convention, for scripts).
    """
    file_a, file_b = read_file(args.a), read_file(args.b)
    result = diff_tables(file_a.tables, file_b.tables)
    code = 0 if result["identical"] else 1
    if args.json:
        _print_json({"a": args.a, "b": args.b, **result})
        return code
    lines = [f"A: {args.a} (robot {file_a.tables.robot_id!r}, generation "
             f"{file_a.header.generation})",
             f"B: {args.b} (robot {file_b.tables.robot_id!r}, generation "
             f"{file_b.header.generation})"]
    lines += [f"signature: {difference}" for difference in result.get("signature", [])]
    for name, change in result.get("learners", {}).items():
        lines += _describe_learner(name, change)
    plan = result.get("plan")
    if plan:
        for key, label in (("only_a", "only in A"), ("only_b", "only in B"),
                           ("changed", "changed")):
            if plan[key]:
                shown = ", ".join(plan[key][:8]) + (" ..." if len(plan[key]) > 8 else "")
                lines.append(f"plan: {len(plan[key])} DBM nodes {label}: {shown}")
    lines.append("the learned tables are identical" if result["identical"]
                 else "the learned tables differ")
    print("\n".join(lines))
    return code
