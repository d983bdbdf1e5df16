"""Giving the C heap's free pages back to the kernel after a burst of allocations.

A save makes large short-lived objects (the snapshot's rows, the packed body, the file's
bytes), and glibc's ``free`` returns memory to the kernel only from the top of its heap: the
pages freed in the middle stay resident, and each save, as the tables grow, leaves a little
more of them behind.  ``malloc_trim(0)`` also releases the free pages in the middle
(``madvise(MADV_DONTNEED)``): measured over 100k ticks of learning (``robotd bench --only
growth``, the same tables every run), the resident set grew +0.40 to +1.06 MB with a trim
after every save against +1.25 and +1.30 MB without (docs/performance.md, "Growth").

The trim walks the heap under glibc's arena locks, so it is called from the writer thread,
after a save, never from the tick; in a daemon 20k ticks into learning it takes 0.30 ms of
CPU (median of 52 saves, at most 0.53 ms) here, so a tick that allocates meanwhile waits at
most that long.  Where the C library has no ``malloc_trim`` (musl, macOS) it does nothing.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

log = logging.getLogger(__name__)

_trim: list[Callable[[int], int] | None] = []  # looked up once: [function] or [None]


def _malloc_trim() -> Callable[[int], int] | None:
    if not _trim:
        import ctypes  # at the first save, not at start (numpy has usually loaded it anyway)

        function = None
        try:
            # The process's own C library: the one that holds its heap.
            function = ctypes.CDLL(None).malloc_trim
            function.argtypes = [ctypes.c_size_t]
            function.restype = ctypes.c_int
        except (AttributeError, OSError):
            log.debug("this C library has no malloc_trim: freed heap pages stay resident")
        _trim.append(function)
    return _trim[0]


def release_free_memory() -> bool:
    """Return the C heap's free pages to the kernel; whether any were released.

    False also where the C library cannot (no ``malloc_trim``).  Thread-safe; it releases
    the GIL while glibc walks its arenas.
    """
    function = _malloc_trim()
    if function is None:
        return False
    return bool(function(0))
