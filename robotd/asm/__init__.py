"""The two-layered Action Selection Mechanism: reactive behaviour plan over action patterns."""

from robotd.asm.types import Brain, MotorCommand, Observation

__all__ = ["Brain", "MotorCommand", "Observation"]
