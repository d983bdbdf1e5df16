"""Format versions, and the registry of migrations that bring an older file up to date.

Version 1 is the first format; there is no older one, so the registry is empty.  When version
N+1 changes what the meta or body maps hold, its author registers one function::

    @MIGRATIONS.register(from_version=N)
    def _n_to_n_plus_1(document: Document) -> Document:
        ...  # rewrite document["meta"] / document["body"] from the N layout to N+1

and raises ``FORMAT_VERSION``.  Loading a version-N file then runs every step from N to the
current version in order; a missing step is an incompatible file, never a guess.  The
framing (the fixed header fields, then meta, then body) never changes between versions:
later versions only append header fields (see docs/tables.md).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from robotd.persist.errors import IncompatibleTableError

FORMAT_VERSION = 1

Document = dict[str, Any]
"""A decoded file: ``{"meta": {...}, "body": {...}}``, plain data."""

Migration = Callable[[Document], Document]


class Migrations:
    """The steps from each older format version to the next, up to ``current_version``."""

    def __init__(self, current_version: int) -> None:
        if current_version < 1:
            raise ValueError(f"format versions start at 1, not {current_version}")
        self.current_version = current_version
        self._steps: dict[int, Migration] = {}

    def register(self, from_version: int) -> Callable[[Migration], Migration]:
        """Decorator: ``fn`` rewrites a ``from_version`` document into ``from_version + 1``."""
        if not 1 <= from_version < self.current_version:
            raise ValueError(f"a migration must start at a version in [1, "
                             f"{self.current_version}), not {from_version}")
        if from_version in self._steps:
            raise ValueError(f"a migration from version {from_version} is already registered")

        def add(fn: Migration) -> Migration:
            self._steps[from_version] = fn
            return fn

        return add

    def oldest_readable(self) -> int:
        """The oldest version from which an unbroken chain of steps reaches the current one."""
        version = self.current_version
        while version - 1 in self._steps:
            version -= 1
        return version

    def upgrade(self, document: Document, from_version: int, source: str) -> Document:
        """Run every step from ``from_version`` to the current version."""
        if from_version < self.oldest_readable():
            raise IncompatibleTableError(
                f"{source}: format version {from_version} is older than this robotd can "
                f"migrate (it reads versions {self.oldest_readable()} to "
                f"{self.current_version})")
        for version in range(from_version, self.current_version):
            step = self._steps[version]
            try:
                document = step(document)
            except (KeyError, TypeError, ValueError, IndexError) as exc:
                raise IncompatibleTableError(
                    f"{source}: cannot migrate from format version {version} to "
                    f"{version + 1}: {type(exc).__name__}: {exc}") from None
        return document


MIGRATIONS = Migrations(FORMAT_VERSION)
"""The migrations of this robotd (none yet: version 1 is the first)."""
