"""The primitive motor actions of the action pattern layer (the paper's Fig. 8a).

Names follow the paper: ``moveF`` forward, ``moveFFL`` forward and a little left, ``moveFL``
forward-left, ``turnL``/``turnR`` on the spot.  Each is a pair of wheel speeds
held for a duration; the set, the speeds and the durations come from ``[actions.primitives]``
in the config (defaults in robotd/config.py, documented in docs/asm.md).  The learned action
patterns choose among all of them by index; ``stop`` is an extra, internal action for the
hand-designed ``search`` pattern (which keeps the wheels still while the head sweeps).
"""

from __future__ import annotations

from robotd.config import ActionsConfig
from robotd.records import record


@record(frozen=True)
class Primitive:
    """One primitive motor action."""

    name: str
    left_mm_s: float
    right_mm_s: float
    duration_s: float


STOP = Primitive("stop", 0.0, 0.0, 0.5)


class PrimitiveSet:
    """The primitive actions in a fixed order: the action indices of the learners."""

    def __init__(self, primitives: tuple[Primitive, ...]) -> None:
        if len(primitives) < 2:
            raise ValueError("a primitive action set needs at least two actions")
        names = [p.name for p in primitives]
        if len(set(names)) != len(names):
            raise ValueError(f"duplicate primitive names in {names}")
        self.primitives = primitives
        self._index = {p.name: i for i, p in enumerate(primitives)}

    @classmethod
    def from_config(cls, config: ActionsConfig) -> PrimitiveSet:
        """The set configured in ``[actions.primitives]``, in the order given there."""
        return cls(tuple(Primitive(name, p.left_mm_s, p.right_mm_s, p.duration_s)
                         for name, p in config.primitives.items()))

    def __len__(self) -> int:
        return len(self.primitives)

    def __getitem__(self, index: int) -> Primitive:
        return self.primitives[index]

    @property
    def names(self) -> tuple[str, ...]:
        """The names, in index order."""
        return tuple(p.name for p in self.primitives)

    def index(self, name: str) -> int:
        """The index of a named primitive."""
        try:
            return self._index[name]
        except KeyError:
            raise KeyError(f"no primitive action {name!r} (have: {', '.join(self.names)})"
                           ) from None

    def has(self, name: str) -> bool:
        """Whether the set has a primitive of that name."""
        return name in self._index

    def signature(self) -> dict[str, list[float]]:
        """Name -> [left_mm_s, right_mm_s, duration_s]: part of the tables' signature."""
        return {p.name: [p.left_mm_s, p.right_mm_s, p.duration_s] for p in self.primitives}
