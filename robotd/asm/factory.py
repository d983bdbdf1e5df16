"""Build the daemon's brain from the config."""

from __future__ import annotations

from robotd.asm.brain import AsmBrain
from robotd.config import Config


def build_brain(config: Config, *, mode: str) -> AsmBrain:
    """The ASM the config describes, in ``mode`` (learn or run)."""
    return AsmBrain(config, mode=mode)
