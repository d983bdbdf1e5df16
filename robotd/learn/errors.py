"""The one error the learners raise for bad input (parameters, actions, rewards, tables)."""

from __future__ import annotations

from robotd.errors import RobotdError


class LearnError(RobotdError, ValueError):
    """A learner was given a parameter, action, reward, state or table it cannot use.

    It is a :class:`~robotd.errors.RobotdError` (the CLI prints it as one line and exits 2) and a
    :class:`ValueError`, so code that knows nothing of robotd can still catch it the usual way.
    """
