"""The file-system steps of a crash-safe save: durable writes, renames, never-overwriting moves.

A rename is atomic, but only durable once the folder holding it is synced; data written to a
file is only durable once the file is synced, and must be so *before* the rename publishes it
(otherwise a power cut can leave the new name pointing at an empty file).
"""

from __future__ import annotations

import errno
import os
import time
from pathlib import Path


def fsync_dir(folder: Path) -> None:
    """Make renames and creations in ``folder`` durable."""
    fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    try:
        os.fsync(fd)
    except OSError as exc:
        # Some file systems (and some FUSE mounts) cannot sync a directory; the data itself
        # was synced, so the save is as durable as that file system allows.
        if exc.errno not in (errno.EINVAL, errno.ENOTSUP, errno.EBADF):
            raise
    finally:
        os.close(fd)


def write_durably(path: Path, data: bytes, mode: int = 0o640) -> None:
    """Create or truncate ``path``, write all of ``data``, fsync it and close it."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | getattr(os, "O_CLOEXEC", 0),
                 mode)
    try:
        view = memoryview(data)
        while view:
            written = os.write(fd, view)
            view = view[written:]
        os.fsync(fd)
    finally:
        os.close(fd)


def publish(data: bytes, path: Path, *, mode: int = 0o640) -> None:
    """Atomically replace ``path`` by a file holding ``data`` (temp file, fsync, rename, fsync).

    A reader sees the old file or the new one, whole; after a crash, the same.  The temporary
    file lives next to ``path`` (a rename only is atomic within one file system).
    """
    tmp = path.with_name(path.name + ".tmp")
    try:
        write_durably(tmp, data, mode)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    fsync_dir(path.parent)


def move_aside(path: Path, tag: str, now_s: float | None = None) -> Path:
    """Rename ``path`` to ``<name>.<tag>-<UTC time>[-n]``, never over an existing file."""
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime(time.time() if now_s is None
                                                         else now_s))
    for n in range(1000):
        suffix = f".{tag}-{stamp}" + (f"-{n}" if n else "")
        target = path.with_name(path.name + suffix)
        try:
            # A hard link fails if the target exists: the move can never overwrite anything.
            os.link(path, target)
        except FileExistsError:
            continue
        except OSError as exc:
            if exc.errno not in (errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EXDEV,
                                 errno.EMLINK):
                raise
            if target.exists():  # no hard links here (FAT): check, then rename
                continue
            os.rename(path, target)
            fsync_dir(path.parent)
            return target
        os.unlink(path)
        fsync_dir(path.parent)
        return target
    raise FileExistsError(f"too many set-aside copies of {path}")
