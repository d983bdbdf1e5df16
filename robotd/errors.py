"""The exceptions robotd raises for bad input, each with the exit code the CLI returns.

Every user-facing failure (a malformed config, a corrupt table file, an image that is not an
image, a device URL that names no backend) is one of these, carrying a one-line message that
says what and where.  The CLI prints the message and exits with ``exit_code``; a traceback is
only ever printed for a bug, and only with ``ROBOTD_DEBUG=1``.
"""

from __future__ import annotations


class RobotdError(Exception):
    """Base class of every error robotd reports to a user."""

    exit_code: int = 2


class UsageError(RobotdError):
    """A command line that parses but asks for something impossible."""


class ConfigError(RobotdError):
    """The configuration file or a value in it is invalid."""


class HalError(RobotdError):
    """A HAL URL or device could not be resolved or opened."""


class TableError(RobotdError):
    """A learned-tables file is unreadable, corrupt or incompatible."""


class VisionInputError(RobotdError):
    """An image given to a vision tool is not a usable camera frame."""


class CheckFailedError(RobotdError):
    """A self-test (``robotd hal check``) found a failing device."""

    exit_code = 1
