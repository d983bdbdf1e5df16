"""robotd: the on-robot runtime of a small learning mobile robot.

The package root stays light (it must not import OpenCV or numpy): the public API lives in
the subpackages ``robotd.hal``, ``robotd.vision``, ``robotd.asm``, ``robotd.learn`` and
``robotd.persist``.
"""

from robotd._version import __version__

__all__ = ["__version__"]
