"""One robot's tables in its state directory: the current file, the previous generation.

::

    /var/lib/robotd/tables.rbt                        the newest generation
    /var/lib/robotd/tables.rbt.prev                   the one before it
    /var/lib/robotd/tables.rbt.corrupt-20260509T0735Z  a damaged file, moved aside (never deleted)
    /var/lib/robotd/tables.lock                       held by the running daemon (flock)

A save writes ``tables.rbt.tmp`` and syncs it, hard-links the current file to ``.prev``
(so ``tables.rbt`` exists at every instant, and a copy made at any moment is one whole
generation), renames the temporary file over ``tables.rbt`` and syncs the folder.  A process
killed at any point leaves the old generation or the new one, never a mix.

Loading takes the current file, else the previous generation.  A damaged file is moved aside
under a time-stamped name, logged and reported as an event (``on_event(kind, detail)``, which
the daemon forwards to telemetry); an intact file that cannot be used here (newer format,
other state/action spaces) is refused with the reason and left where it is.
"""

from __future__ import annotations

import contextlib
import dataclasses
import errno
import fcntl
import logging
import os
import time
from collections.abc import Callable, Mapping
from dataclasses import field
from pathlib import Path
from typing import Any, TypeVar

from robotd.errors import TableError
from robotd.persist.errors import (
    CorruptTableError,
    IncompatibleTableError,
    StateDirLockedError,
)
from robotd.persist.format import (
    PackedTables,
    TableFile,
    TableSet,
    decode,
    encode,
    peek_generation,
    read_bytes,
    read_header,
)
from robotd.persist.fsutil import fsync_dir, move_aside, write_durably
from robotd.persist.migrations import MIGRATIONS, Migrations
from robotd.persist.signature import check_signature
from robotd.records import record

log = logging.getLogger("robotd.persist")
_Checked = TypeVar("_Checked")

EventFn = Callable[[str, dict[str, Any]], None]
"""``on_event(kind, detail)``: kinds are ``tables_corrupt``, ``tables_backup_used``,
``tables_fresh`` and (from the autosaver) ``tables_save_failed``; see docs/tables.md."""

TABLES_NAME = "tables.rbt"
LOCK_NAME = "tables.lock"


@record(frozen=True)
class SaveResult:
    """What one save wrote."""

    path: str
    generation: int
    file_bytes: int
    duration_s: float
    events: list[tuple[str, dict[str, Any]]] = field(default_factory=list)


@record(frozen=True)
class LoadResult:
    """What :meth:`TableStore.load` found: a file, or nothing (fresh tables), and the events."""

    file: TableFile | None
    events: list[tuple[str, dict[str, Any]]] = field(default_factory=list)

    @property
    def tables(self) -> TableSet | None:
        """The loaded tables, or ``None`` when the robot starts with fresh ones."""
        return None if self.file is None else self.file.tables

    @property
    def path(self) -> str | None:
        """The file the tables came from, or ``None``."""
        return None if self.file is None else self.file.source

    @property
    def used_backup(self) -> bool:
        """Whether the previous generation was loaded because the current one was unusable."""
        return any(kind == "tables_backup_used" for kind, _ in self.events)


class TableStore:
    """The tables file of one robot in ``state_dir`` (see the module doc for the layout).

    ``on_event(kind, detail)`` hears of damaged files and fallbacks; ``detail`` is a map with
    at least ``message`` (one line for a human).  ``robot_id`` is written into saved tables
    whose :class:`TableSet` leaves it empty.
    """

    def __init__(self, state_dir: str | os.PathLike[str], *, robot_id: str = "",
                 on_event: EventFn | None = None, wall_clock: Callable[[], float] = time.time,
                 migrations: Migrations = MIGRATIONS) -> None:
        self.state_dir = Path(state_dir)
        self.robot_id = robot_id  # stamped on saved tables that name no robot
        self.main_path = self.state_dir / TABLES_NAME
        self.prev_path = self.state_dir / (TABLES_NAME + ".prev")
        self._on_event = on_event
        self._wall = wall_clock
        self._migrations = migrations
        self._generation = 0  # of the newest file known to be on disk
        self._created_s: float | None = None
        self._lock_fd: int | None = None

    @property
    def generation(self) -> int:
        """The newest generation known to be on disk (0: none yet)."""
        return self._generation

    # --- the state directory ---------------------------------------------------------------

    def check_writable(self) -> None:
        """Create the state directory if needed and prove a file can be written in it.

        Raises :class:`TableError` with the reason (read-only file system, permissions, not a
        directory), so the daemon fails at start instead of at its first save.  The probe is
        not synced: an fsync at every start waits on the card (1-5 ms on this disk), and a
        card that cannot sync any more fails the first save, which keeps the tables on disk.
        """
        self._ensure_dir()
        probe = self.state_dir / ".robotd-write-test"
        created = False
        try:
            fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_CLOEXEC, 0o640)
            created = True
            try:
                os.write(fd, b"robotd")
            finally:
                os.close(fd)
        except OSError as exc:
            raise TableError(f"{self.state_dir}: the state directory is not writable: "
                             f"{exc.strerror or exc}") from None
        finally:
            if created:  # also when the write failed (a full disk): leave nothing behind
                with contextlib.suppress(OSError):
                    probe.unlink()

    def _ensure_dir(self) -> None:
        try:
            self.state_dir.mkdir(parents=True, exist_ok=True)
        except FileExistsError:
            raise TableError(f"{self.state_dir}: not a directory") from None
        except OSError as exc:
            raise TableError(f"{self.state_dir}: cannot create the state directory: "
                             f"{exc.strerror or exc}") from None
        if not self.state_dir.is_dir():
            raise TableError(f"{self.state_dir}: not a directory")

    def lock(self) -> None:
        """Take the state directory for this process (the daemon, or an import).

        Raises :class:`StateDirLockedError` naming the holder's pid if another process has it.
        The lock goes with the process, also when it is killed.
        """
        if self._lock_fd is not None:
            return
        self._ensure_dir()
        path = self.state_dir / LOCK_NAME
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | getattr(os, "O_CLOEXEC", 0), 0o640)
        except OSError as exc:
            raise TableError(f"{path}: cannot open the lock file: "
                             f"{exc.strerror or exc}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip() or "?"
            os.close(fd)
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise StateDirLockedError(
                    f"{self.state_dir}: in use by another robotd process (pid {holder}); "
                    "stop the daemon first") from None
            raise TableError(f"{path}: cannot lock: {exc.strerror or exc}") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self._lock_fd = fd

    def unlock(self) -> None:
        """Release :meth:`lock` (idempotent)."""
        if self._lock_fd is not None:
            os.close(self._lock_fd)  # closing drops the flock
            self._lock_fd = None

    def close(self) -> None:
        """Release the lock; the store holds nothing else open (idempotent)."""
        self.unlock()

    def __enter__(self) -> TableStore:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    # --- loading ---------------------------------------------------------------------------

    def load(self, expected_signature: Mapping[str, Any] | None = None) -> LoadResult:
        """The newest usable tables: the current file, else the previous generation, else none.

        A damaged file is moved aside (event ``tables_corrupt``); falling back to the backup
        is event ``tables_backup_used``; finding neither usable after damage is
        ``tables_fresh``.  A file that is intact but newer than this robotd, or learned with
        another ``expected_signature``, raises :class:`IncompatibleTableError` and stays untouched.
        """
        self._ensure_dir()
        self._remove_stale_temps()
        events: list[tuple[str, dict[str, Any]]] = []
        main_missing = not self.main_path.exists()
        for path in (self.main_path, self.prev_path):
            if not path.exists():
                continue
            data = b""
            try:
                # Too large, a directory, a FIFO, a device: not a tables file, damaged as one.
                data = read_bytes(path)
                loaded = decode(data, str(path), self._migrations)
            except CorruptTableError as exc:
                self._generation = max(self._generation, peek_generation(data) or 0)
                moved = move_aside(path, "corrupt", self._wall())
                log.warning("%s; moved it aside to %s", exc, moved.name)
                self._emit(events, "tables_corrupt",
                           {"message": f"{exc}; moved aside to {moved.name}",
                            "file": str(path), "error": str(exc), "moved_to": str(moved)})
                continue
            if expected_signature is not None:
                check_signature(expected_signature, loaded.tables.signature, str(path))
            if path == self.prev_path:
                reason = ("the current file is missing" if main_missing
                          else "the current file was damaged")
                log.warning("loaded the previous generation %s (%s)", path, reason)
                self._emit(events, "tables_backup_used",
                           {"message": f"loaded the previous generation "
                                       f"{loaded.header.generation} from {path.name}: {reason}",
                            "file": str(path), "generation": loaded.header.generation,
                            "reason": reason})
            self._generation = max(self._generation, loaded.header.generation)
            self._created_s = loaded.header.created_s
            return LoadResult(file=loaded, events=events)
        if events:
            self._emit(events, "tables_fresh",
                       {"message": "no usable tables file; starting with fresh tables",
                        "reason": "no usable tables file"})
        return LoadResult(file=None, events=events)

    def read_current(self) -> tuple[TableFile, bytes, bool]:
        """The newest intact file, read-only (nothing is moved): for export while running.

        Returns the decoded file, its bytes, and whether it is the previous generation (the
        current one being damaged).  A save renames whole files into place, so a file
        opened at any moment is one complete generation.
        """
        return self._newest_intact(lambda data, source: decode(data, source, self._migrations))

    def read_bytes(self) -> bytes:
        """The bytes of the newest intact file (for the control command ``export``, on the tick).

        Intact by its checksums (header, meta data, body: ~1 ms for 500 KB) rather than by a
        whole decode (~20-30 ms for 10k LTM edges here, 10x that on the robot): a file that
        passes them is the very bytes a save (or the start, which decoded it) wrote; whoever
        imports them decodes them in full.
        """
        return self._newest_intact(
            lambda data, source: read_header(data, source, self._migrations))[1]

    def _newest_intact(self, check: Callable[[bytes, str], _Checked]
                       ) -> tuple[_Checked, bytes, bool]:
        problems: list[str] = []
        for path in (self.main_path, self.prev_path):
            if not path.exists():
                continue
            try:
                data = read_bytes(path)
                return check(data, str(path)), data, path == self.prev_path
            except CorruptTableError as exc:
                problems.append(str(exc))
        if problems:
            raise CorruptTableError("; ".join(problems))
        raise TableError(f"{self.state_dir}: no tables file ({TABLES_NAME}) to export")

    def _remove_stale_temps(self) -> None:
        # Left by a save that was killed before its rename: never a published generation.
        for name in (TABLES_NAME + ".tmp", TABLES_NAME + ".prev.tmp"):
            try:
                self._clear_temp(self.state_dir / name)
            except OSError as exc:  # the save will say so, with its reason, if it matters
                log.warning("cannot remove %s: %s", self.state_dir / name, exc.strerror or exc)

    # --- saving ----------------------------------------------------------------------------

    def save(self, tables: TableSet | PackedTables, *, notify: bool = True) -> SaveResult:
        """Write ``tables`` as the next generation; the current file becomes ``.prev``.

        Raises :class:`TableError` (unencodable data, an I/O error with its reason); the
        files on disk are then as they were.  Events (a damaged current file moved aside)
        are in the result, and also sent to ``on_event`` unless ``notify`` is false (the
        autosaver's thread passes them to the tick thread instead).
        """
        start_s = time.perf_counter()
        now_s = self._wall()
        self._ensure_dir()
        events: list[tuple[str, dict[str, Any]]] = []
        current_ok = self._check_current(events, notify)
        generation = self._generation + 1
        created_s = now_s if self._created_s is None else self._created_s
        if not tables.robot_id and self.robot_id:
            tables = (tables.with_robot_id(self.robot_id) if isinstance(tables, PackedTables)
                      else dataclasses.replace(tables, robot_id=self.robot_id))
        data = encode(tables, generation=generation, created_s=created_s, saved_s=now_s)
        tmp = self.main_path.with_name(self.main_path.name + ".tmp")
        prev_tmp = self.prev_path.with_name(self.prev_path.name + ".tmp")
        try:
            # Order matters: the new data is durable before any name changes, and the
            # current file is linked as the backup before it is replaced, so tables.rbt
            # names one whole generation at every instant.
            self._clear_temp(tmp)
            write_durably(tmp, data)
            if current_ok:
                self._clear_temp(prev_tmp)
                self._link_or_copy(self.main_path, prev_tmp)
                self._check_prev(events, notify)
                os.replace(prev_tmp, self.prev_path)
            os.replace(tmp, self.main_path)
            fsync_dir(self.state_dir)
        except OSError as exc:
            with contextlib.suppress(OSError):  # read-only: the clean-up fails as the save did
                tmp.unlink(missing_ok=True)
            with contextlib.suppress(OSError):
                prev_tmp.unlink(missing_ok=True)
            failed = exc.filename if isinstance(exc.filename, str) else self.main_path
            raise TableError(f"{failed}: cannot save the tables: "
                             f"{exc.strerror or exc}") from None
        self._generation, self._created_s = generation, created_s
        return SaveResult(path=str(self.main_path), generation=generation,
                          file_bytes=len(data), duration_s=time.perf_counter() - start_s,
                          events=events)

    def _check_prev(self, events: list[tuple[str, dict[str, Any]]], notify: bool) -> None:
        """Move aside what sits under the backup's name and is no file (a directory, a FIFO).

        ``os.replace`` cannot put the backup over it, and every save would fail for it; a
        damaged backup that is a file is simply replaced (the current file is intact).
        """
        prev = self.prev_path
        if prev.is_symlink() or not (prev.exists() and not prev.is_file()):
            return
        moved = move_aside(prev, "corrupt", self._wall())
        log.warning("%s is not a tables file; moved it aside to %s before saving", prev,
                    moved.name)
        detail = {"message": f"{prev} is not a tables file; moved aside to {moved.name} "
                             "before saving", "file": str(prev), "moved_to": str(moved)}
        self._emit(events, "tables_corrupt", detail, notify=notify)

    @staticmethod
    def _clear_temp(path: Path) -> None:
        """Remove a temporary name; whatever is not a file there is moved aside instead."""
        try:
            path.unlink(missing_ok=True)
        except (IsADirectoryError, PermissionError):  # a directory (EISDIR, or EPERM)
            move_aside(path, "stray")

    def _check_current(self, events: list[tuple[str, dict[str, Any]]], notify: bool) -> bool:
        """Whether the current file is intact (and so becomes the backup on save).

        A damaged or foreign current file is not what this store wrote last: it is moved
        aside (kept, never overwritten) and the backup stays as it is.
        """
        if not self.main_path.exists():
            return False
        data = b""
        try:
            data = read_bytes(self.main_path)
            header = read_header(data, str(self.main_path), self._migrations)
        except (CorruptTableError, IncompatibleTableError) as exc:
            self._generation = max(self._generation, peek_generation(data) or 0)
            tag = "corrupt" if isinstance(exc, CorruptTableError) else "incompatible"
            moved = move_aside(self.main_path, tag, self._wall())
            log.warning("%s; moved it aside to %s before saving", exc, moved.name)
            detail = {"message": f"{exc}; moved aside to {moved.name} before saving",
                      "file": str(self.main_path), "error": str(exc), "moved_to": str(moved)}
            self._emit(events, "tables_corrupt", detail, notify=notify)
            return False
        self._generation = max(self._generation, header.generation)
        if self._created_s is None:
            self._created_s = header.created_s
        return True

    @staticmethod
    def _link_or_copy(source: Path, target: Path) -> None:
        try:
            os.link(source, target)
        except OSError as exc:
            if exc.errno not in (errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EMLINK):
                raise
            write_durably(target, source.read_bytes())  # no hard links here (FAT): copy

    # --- events ----------------------------------------------------------------------------

    def _emit(self, events: list[tuple[str, dict[str, Any]]], kind: str,
              detail: dict[str, Any], *, notify: bool = True) -> None:
        """Record an event; tell ``on_event`` too unless the caller passes it on itself."""
        events.append((kind, detail))
        if notify:
            emit_event(self._on_event, kind, detail)


def emit_event(on_event: EventFn | None, kind: str, detail: dict[str, Any]) -> None:
    """Call ``on_event``; a failing callback is logged, never breaks the store."""
    if on_event is None:
        return
    try:
        on_event(kind, detail)
    except Exception:  # the telemetry hook must not stop a save
        log.exception("the on_event callback failed for %s", kind)
