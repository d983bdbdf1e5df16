"""Moving tables between robots: export a consistent copy, import by replacing or merging.

As PX4 separates ``param load`` (replace everything) from ``param import`` (take the other
values into the current set), an import here either replaces this robot's tables (the
replaced file stays as the previous generation) or merges the file into them by visit counts
(:mod:`robotd.persist.merge`).  Either way the file must be intact, of a format this robotd
reads, and learned in the same state and action spaces as the tables already here.
"""

from __future__ import annotations

import os
import stat
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal

from robotd.errors import TableError
from robotd.persist.format import TableFile, TableSet, encode, read_file
from robotd.persist.fsutil import publish
from robotd.persist.merge import MergeReport, merge_tables
from robotd.persist.signature import check_signature
from robotd.persist.store import LOCK_NAME, TABLES_NAME, SaveResult, TableStore
from robotd.records import record

ImportMode = Literal["replace", "merge"]


@record(frozen=True)
class ExportResult:
    """What an export copied."""

    file: TableFile
    output: str
    from_backup: bool  # the current file was damaged; the previous generation was exported


def export_tables(state_dir: str | os.PathLike[str], output: str, *,
                  force: bool = False) -> ExportResult:
    """Copy the newest intact tables of ``state_dir`` to ``output`` (``-``: standard output).

    Works while the daemon runs: it reads without locking or moving anything, and a file
    opened at any moment is one whole generation.  The copy is written atomically.  An
    existing ``output`` is overwritten only with ``force``, and never one of the state
    directory's own files (its ``tables.rbt.prev`` is the generation to fall back on).
    """
    store = TableStore(state_dir)
    if not store.state_dir.is_dir():
        raise TableError(f"{store.state_dir}: no such state directory")
    target: Path | None = None
    if output != "-":
        if Path(output).resolve().parent == store.state_dir.resolve():
            raise TableError(f"{output}: is in the state directory {store.state_dir}; the "
                             "daemon's files there are its own (export to another folder)")
        target = check_tables_output(output, force=force, stdout_hint=True)
    else:
        check_stdout_for_tables()
    loaded, data, from_backup = store.read_current()  # the very bytes that were verified
    if target is None:
        write_tables_stdout(data)
    else:
        publish_tables(data, target, output)
    return ExportResult(file=loaded, output=output, from_backup=from_backup)


def check_stdout_for_tables() -> None:
    """TableError if standard output is a terminal: a tables file is binary."""
    if sys.stdout.isatty():
        raise TableError("-o -: standard output is a terminal, and a tables file is binary; "
                         "redirect it (> FILE, | ssh ...) or give -o FILE")


def write_tables_stdout(data: bytes) -> None:
    """Write a tables file's bytes to standard output; TableError if not all of them went."""
    try:
        sys.stdout.buffer.write(data)
        sys.stdout.buffer.flush()
    except OSError as exc:  # a closed pipe, a full device: the copy is not whole
        if isinstance(exc, BrokenPipeError):  # nothing more can go out there
            from robotd.cli import detach_stdout

            detach_stdout()
        raise TableError(f"standard output: the export was not written whole: "
                         f"{exc.strerror or exc}") from None


def publish_tables(data: bytes, target: Path, name: str | os.PathLike[str]) -> None:
    """Write a tables file's bytes atomically to ``target``, readable by all.

    ``target`` comes from :func:`check_tables_output`; a failure is a TableError naming
    ``name``.
    """
    try:
        publish(data, target, mode=0o644)
    except OSError as exc:
        raise TableError(f"{os.fspath(name)}: cannot write: {exc.strerror or exc}") from None


def check_tables_output(output: str | os.PathLike[str], *, force: bool,
                        stdout_hint: bool = False) -> Path:
    """Where a tables file for ``output`` may be written; TableError if nowhere.

    The file is written to a temporary name and renamed over the target, which replaces
    whatever is there: so only a regular file may be overwritten (and only with ``force``),
    never a device, a FIFO or a socket, and never a state directory's own files (a running
    daemon's newest generation would be lost).  A symbolic link is followed: the file it
    names is replaced, and the link stays.
    """
    name = os.fspath(output)
    path = Path(output)
    try:
        info = os.stat(path)  # follows links: what a write would reach
    except FileNotFoundError:
        info = None
    except OSError as exc:
        raise TableError(f"{name}: cannot write: {exc.strerror or exc}") from None
    if info is not None:
        if stat.S_ISDIR(info.st_mode):
            raise TableError(f"{name}: is a directory; give a file name")
        if not stat.S_ISREG(info.st_mode):
            hint = " (-o - writes to standard output)" if stdout_hint else ""
            raise TableError(f"{name}: is not a regular file (a device, a FIFO or a socket): "
                             f"a tables file is written only to a file of its own{hint}")
    real = path.resolve()
    folder = real.parent
    in_store = (folder / LOCK_NAME).exists() or (folder / TABLES_NAME).exists()
    if in_store and (real.name.startswith(TABLES_NAME) or real.name == LOCK_NAME):
        raise TableError(f"{name}: is a file of the state directory {folder}: the "
                         "daemon's own (tables import takes a file into a robot)")
    if info is not None and not force:
        raise TableError(f"{name}: exists; give --force to overwrite it")
    return real


def history_entry(op: ImportMode, incoming: TableFile,
                  path: str | os.PathLike[str]) -> dict[str, Any]:
    """The history entry of tables taken in from ``incoming`` (read from ``path``)."""
    return {"op": op, "robot": incoming.tables.robot_id,
            "generation": incoming.header.generation, "saved_s": incoming.header.saved_s,
            "created_s": incoming.header.created_s, "at_s": time.time(),
            "file": os.path.basename(os.fspath(path))}


def history_after(incoming: TableFile, path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """The history of tables that start as ``incoming``'s and go on learning elsewhere."""
    return [*incoming.tables.history, history_entry("replace", incoming, path)]


def _held(history: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The imports whose experience tables still hold: the last replace, the merges since."""
    held: list[dict[str, Any]] = []
    for entry in history:
        if entry.get("op") == "replace":
            held = [entry]
        elif entry.get("op") == "merge":
            held.append(entry)
    return held


def _same_file(entry: dict[str, Any], robot: object, generation: object,
               saved_s: object) -> bool:
    return (entry.get("robot") == robot and entry.get("generation") == generation
            and entry.get("saved_s") == saved_s)


def _refuse_second_merge(current: TableFile, incoming: TableFile,
                         path: str | os.PathLike[str]) -> None:
    # Merging the same experience twice would count every one of its visits twice.
    name = os.fspath(path)
    if incoming.header.created_s == current.header.created_s:
        # One lineage (the store keeps ``created_s`` from save to save): an earlier or later
        # generation of these very tables, or this one, holds the same experience.
        raise TableError(f"{name}: is generation {incoming.header.generation} of the tables "
                         f"in {current.source} themselves (now at generation "
                         f"{current.header.generation}); merging would count their "
                         "experience twice (--mode replace goes back to it)")
    # The experience D holds: the file of its last replace, and what was merged since.
    held = _held(current.tables.history)
    for entry in held:
        if _same_file(entry, incoming.tables.robot_id, incoming.header.generation,
                      incoming.header.saved_s):
            how = "merged into" if entry.get("op") == "merge" else "the base of"
            raise TableError(f"{name}: generation {incoming.header.generation} of "
                             f"robot {incoming.tables.robot_id!r} is already {how} "
                             f"{current.source}; merging it again would count its "
                             "experience twice")
    # What FILE holds by way of imports: D's own experience (it went to another robot and
    # comes back), or a file D holds too.  D's own experience is what it saved since its
    # tables began (a replace import starts them anew; the store keeps created_s across it);
    # a file is D's when its lineage (``created_s``, in entries since it was recorded) is
    # D's, else when its robot is D's.
    robot = current.tables.robot_id
    replaced = [e for e in current.tables.history if e.get("op") == "replace"]
    since_s = replaced[-1].get("at_s") if replaced else current.header.created_s
    for entry in _held(incoming.tables.history):
        saved_s = entry.get("saved_s")
        lineage = entry.get("created_s")
        mine = (lineage == current.header.created_s if lineage is not None
                else bool(robot) and entry.get("robot") == robot)
        own = (mine and isinstance(saved_s, (int, float))
               and isinstance(since_s, (int, float)) and saved_s >= since_s)
        shared = any(_same_file(kept, entry.get("robot"), entry.get("generation"), saved_s)
                     for kept in held)
        if own or shared:
            whose = "these very tables" if own else "it"
            raise TableError(f"{name}: holds generation {entry.get('generation')} of robot "
                             f"{entry.get('robot')!r} (taken into robot "
                             f"{incoming.tables.robot_id!r} by {entry.get('op')} from "
                             f"{entry.get('file', '?')}), and {current.source} holds "
                             f"{whose} already; merging would count that experience twice")


def write_tables_file(path: str | os.PathLike[str], tables: TableSet, *,
                      generation: int = 1, force: bool = False) -> int:
    """Write ``tables`` as a standalone tables file (atomically); returns its size in bytes.

    For tools that produce tables outside a state directory (``experiment pbig
    --save-tables``); ``tables import`` takes such a file into a robot.  An existing file
    is overwritten only with ``force`` (:func:`check_tables_output` says what never is).
    """
    target = check_tables_output(path, force=force)
    now_s = time.time()
    data = encode(tables, generation=generation, created_s=now_s, saved_s=now_s)
    publish_tables(data, target, target)
    return len(data)


@record(frozen=True)
class ImportResult:
    """What an import did."""

    saved: SaveResult
    mode: ImportMode
    replaced_generation: int | None  # the generation kept as the backup, if there was one
    merge: MergeReport | None
    events: list[tuple[str, dict[str, Any]]]  # what loading the state dir found (damage)


def import_tables(path: str | os.PathLike[str], state_dir: str | os.PathLike[str],
                  mode: ImportMode, robot_id: str | None, *,
                  expected_signature: Mapping[str, Any] | None = None) -> ImportResult:
    """Take the tables in ``path`` into ``state_dir`` (see the module doc).

    ``robot_id`` is the robot the state directory belongs to (None: the robot of the tables
    already there, else ``""``, which the daemon's first save fills in with its own); the
    file's own robot is kept in the history.  Refused while a daemon holds the state
    directory: its next save would silently overwrite what was imported.  With
    ``expected_signature`` (the robot's, from its config) a file learned in other spaces than
    the robot's is refused also where D holds no tables yet, before anything changes (the
    daemon would refuse it at its start).
    """
    incoming = read_file(path)
    with TableStore(state_dir) as store:
        store.lock()
        store.check_writable()
        found = store.load()
        current = found.file
        if robot_id is None:
            robot_id = current.tables.robot_id if current is not None else ""
        if current is not None:
            check_signature(current.tables.signature, incoming.tables.signature,
                            os.fspath(path))
        elif expected_signature is not None:  # nothing in D to compare with: the robot's
            check_signature(expected_signature, incoming.tables.signature, os.fspath(path))
        history = [*(current.tables.history if current else []),
                   history_entry(mode, incoming, path)]
        if mode == "merge" and current is not None:
            _refuse_second_merge(current, incoming, path)
        report = None
        if mode == "merge" and current is not None:
            try:
                merged, report = merge_tables(current.tables, incoming.tables)
            except TableError as exc:  # which file could not be merged, not only where
                raise type(exc)(f"{os.fspath(path)}: {exc}") from None
            result = TableSet(tables=merged.tables, plan=merged.plan,
                              signature=merged.signature, robot_id=robot_id, history=history)
        else:
            result = TableSet(tables=incoming.tables.tables, plan=incoming.tables.plan,
                              signature=incoming.tables.signature, robot_id=robot_id,
                              history=history)
        saved = store.save(result)
    return ImportResult(saved=saved, mode=mode, merge=report,
                        replaced_generation=None if current is None
                        else current.header.generation, events=found.events)
