"""What can be wrong with a tables file, split by what the daemon should do about it.

A *corrupt* file (truncated, bit-flipped, not a tables file at all) is damage: the store moves
it aside and falls back to the backup.  An *incompatible* file is intact but must not be used
here (a newer format, tables learned with other state or action spaces): nothing is moved or
overwritten, the user decides.  Both are :class:`~robotd.errors.TableError`, so the CLI prints
one line and exits 2.
"""

from __future__ import annotations

from robotd.errors import TableError


class CorruptTableError(TableError):
    """The file is damaged or is not a tables file."""


class IncompatibleTableError(TableError):
    """The file is intact but cannot be used by this robotd or on this robot."""


class SignatureMismatchError(IncompatibleTableError):
    """The tables were learned in other state or action spaces than this robot's."""


class StateDirLockedError(TableError):
    """Another process (a running daemon) holds the state directory."""
