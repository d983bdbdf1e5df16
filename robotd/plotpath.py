"""Where a ``--plot OUT.png`` goes: checked before a long run starts, not after it.

matplotlib is the optional ``plot`` extra (``pip install 'robotd[plot]'``, Debian's
python3-matplotlib); its absence is said up front too.
"""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path

from robotd.errors import UsageError


def check_plot_path(path: str) -> Path:
    """The output path, checked (PNG, folder exists and is writable, matplotlib present)."""
    out = Path(path)
    if out.suffix.lower() != ".png" or not out.stem:
        raise UsageError(f"--plot {path}: the plot is a PNG; give a file name ending in .png")
    check_output_file("--plot", path)
    if importlib.util.find_spec("matplotlib") is None:
        raise UsageError("--plot needs matplotlib: pip install 'robotd[plot]' "
                         "(on Debian: apt install python3-matplotlib)")
    return out


def check_output_file(option: str, path: str) -> Path:
    """A file a run will write at its end (``--save-tables F``): its folder must exist now."""
    out = Path(path)
    if out.is_dir():
        raise UsageError(f"{option} {path}: is a folder; give a file name")
    if not out.parent.is_dir():
        raise UsageError(f"{option} {path}: no folder {out.parent}")
    if not os.access(out.parent, os.W_OK):
        raise UsageError(f"{option} {path}: cannot write in {out.parent}")
    return out
