"""Every thread's Python stack on stderr when the process dies of a fatal signal.

A crash in C code (an assertion in libzmq, a fault in OpenCV or a camera driver) otherwise
leaves one word in the journal ("Aborted", "Segmentation fault"); with :mod:`faulthandler` on,
the journal also says which thread was where.  Nothing runs until such a signal comes.
"""

from __future__ import annotations

import faulthandler


def enable_crash_tracebacks() -> None:
    """Turn :mod:`faulthandler` on (every thread), unless something turned it on already.

    Left as it is when on (``PYTHONFAULTHANDLER``, ``-X faulthandler``, a caller's own file).
    """
    if not faulthandler.is_enabled():
        faulthandler.enable(all_threads=True)
