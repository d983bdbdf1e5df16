"""The simulator's one error: bad simulator input, for the CLI and for Python callers alike."""

from __future__ import annotations

from robotd.errors import HalError


class SimInputError(HalError, ValueError):
    """A bad reset option, env argument or world parameter.

    A :class:`~robotd.errors.HalError` (the CLI prints its one line, exit code 2) and a
    :class:`ValueError` (what Gymnasium code and other Python callers expect).
    """
