"""robotd.heap: the C heap's free pages go back to the kernel."""

from __future__ import annotations

import subprocess
import sys

import pytest

from robotd import heap

# In a fresh interpreter, so that the heap holds only what the check allocates.  Blocks of
# 4000 bytes come from glibc's heap (not Python's small-object allocator, not mmap); one kept
# at the end holds the top, so free() alone cannot shrink the heap, only malloc_trim can.
_CHILD = """
from robotd import heap

def anon_kb():
    for line in open("/proc/self/status"):
        if line.startswith("RssAnon:"):
            return int(line.split()[1])
    raise SystemExit("no RssAnon")

blocks = [bytes(4000) for _ in range(20000)]  # ~80 MB
keep = bytes(4000)
del blocks
before = anon_kb()
released = heap.release_free_memory()
print(released, before, anon_kb())
"""


def test_release_is_a_no_op_where_the_c_library_has_no_trim(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(heap, "_trim", [None])
    assert heap.release_free_memory() is False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc, needs glibc")
def test_freed_pages_in_the_middle_of_the_heap_are_given_back() -> None:
    result = subprocess.run([sys.executable, "-c", _CHILD], capture_output=True, text=True,
                            timeout=60, check=True)
    released, before_kb, after_kb = result.stdout.split()
    if heap._malloc_trim() is None:
        pytest.skip("this C library has no malloc_trim")
    assert released == "True"
    assert int(before_kb) - int(after_kb) > 40_000  # most of the ~80 MB freed
