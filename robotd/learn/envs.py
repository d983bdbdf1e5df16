"""Small standard tabular problems for tests and the benchmark: grid mazes and a chain.

They follow Gymnasium's shape without depending on it: ``reset(seed=None) -> state`` re-seeds
the one Generator all randomness comes from, ``step(action) -> (state, reward, done)``.  Each
also gives its exact model, ``transitions(state, action) -> [(probability, next_state, reward,
done), ...]``, so a policy can be evaluated exactly (:mod:`robotd.learn.evaluate`).  The reward
convention is the common one: 1 on entering the goal (which ends the episode), 0 elsewhere.
Time limits are the caller's business, as in Gymnasium's wrappers.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np

from robotd.learn.errors import LearnError

#: (probability, next state, reward, terminal)
Outcome = tuple[float, int, float, bool]

# Grid actions: 0 up, 1 right, 2 down, 3 left (as (row, column) steps).
_MOVES = ((-1, 0), (0, 1), (1, 0), (0, -1))


class DiscreteEnv(Protocol):
    """What the benchmark needs of a problem."""

    name: str
    n_actions: int
    start: int
    goal: int

    def reset(self, seed: int | None = None) -> int:
        """Start an episode (re-seeding first if ``seed`` is given); return the start state."""
        ...

    def step(self, action: int) -> tuple[int, float, bool]:
        """Take ``action``; return (next state, reward, terminal)."""
        ...

    def states(self) -> list[int]:
        """Every state."""
        ...

    def transitions(self, state: int, action: int) -> list[Outcome]:
        """The exact outcomes of ``action`` in ``state``."""
        ...


class GridWorld:
    """A maze on a grid: ``#`` wall, ``S`` start, ``G`` goal, anything else free.

    States are cell indices ``row * width + column``.  Moving into a wall or off the grid stays
    put.  With ``slip > 0`` the intended move is replaced, with that probability, by one of the
    two perpendicular moves (half each): a slippery floor, or a noisy motor.
    """

    n_actions = 4

    def __init__(self, layout: Sequence[str], slip: float = 0.0, name: str = "grid",
                 seed: int | None = None) -> None:
        rows = [row for row in layout if row]
        if not rows or any(len(row) != len(rows[0]) for row in rows):
            raise LearnError(f"{name}: the layout must be a non-empty rectangle")
        if not 0 <= slip < 1:
            raise LearnError(f"{name}: slip = {slip!r}: must be in [0, 1)")
        self.name = name
        self.height, self.width = len(rows), len(rows[0])
        self.slip = slip
        cells = "".join(rows)
        if cells.count("S") != 1 or cells.count("G") != 1:
            raise LearnError(f"{name}: the layout needs exactly one S and one G")
        self.start, self.goal = cells.index("S"), cells.index("G")
        self._free = [cell != "#" for cell in cells]
        # The outcome of each move from each cell, computed once.
        self._next = [[self._move(state, move) for move in range(4)]
                      for state in range(len(cells))]
        self._rng = np.random.default_rng(seed)
        self._state = self.start

    def _move(self, state: int, move: int) -> int:
        row, column = divmod(state, self.width)
        d_row, d_column = _MOVES[move]
        row, column = row + d_row, column + d_column
        if 0 <= row < self.height and 0 <= column < self.width \
                and self._free[row * self.width + column]:
            return row * self.width + column
        return state

    def reset(self, seed: int | None = None) -> int:
        """Put the agent on the start cell."""
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self._state = self.start
        return self._state

    def step(self, action: int) -> tuple[int, float, bool]:
        """Move; reward 1 and done on entering the goal."""
        move = action
        if self.slip and self._rng.random() < self.slip:
            move = (action + (1 if self._rng.random() < 0.5 else 3)) % 4
        self._state = self._next[self._state][move]
        done = self._state == self.goal
        return self._state, 1.0 if done else 0.0, done

    def states(self) -> list[int]:
        """Every free cell except the goal (terminal: nothing is decided there)."""
        return [s for s, free in enumerate(self._free) if free and s != self.goal]

    def transitions(self, state: int, action: int) -> list[Outcome]:
        """The intended move with probability 1 - slip, each perpendicular one slip / 2."""
        moves = [(1.0 - self.slip, action)]
        if self.slip:
            moves += [(self.slip / 2, (action + 1) % 4), (self.slip / 2, (action + 3) % 4)]
        outcomes: list[Outcome] = []
        for probability, move in moves:
            next_state = self._next[state][move]
            done = next_state == self.goal
            outcomes.append((probability, next_state, 1.0 if done else 0.0, done))
        return outcomes


class Chain:
    """States ``0..length-1`` in a line; one action steps right, the other steps left.

    Which action is "right" alternates (action 0 in even states, action 1 in odd ones), so no
    fixed action, nor a tie-break toward action 0, solves it.  Start at 0, goal at
    ``length - 1``.  A random walk needs about ``length**2`` steps to get there, and nothing but
    the goal gives a hint: the classic test of how far a reward spreads.
    """

    n_actions = 2

    def __init__(self, length: int = 20, name: str = "chain") -> None:
        if length < 2:
            raise LearnError(f"{name}: length = {length!r}: must be >= 2")
        self.name = name
        self.length = length
        self.start, self.goal = 0, length - 1
        self._state = 0

    def reset(self, seed: int | None = None) -> int:
        """Back to state 0 (the chain is deterministic: the seed changes nothing)."""
        self._state = 0
        return 0

    def _move(self, state: int, action: int) -> int:
        return min(state + 1, self.goal) if action == state % 2 else max(state - 1, 0)

    def step(self, action: int) -> tuple[int, float, bool]:
        """Step right or left; reward 1 and done at the end."""
        self._state = self._move(self._state, action)
        done = self._state == self.goal
        return self._state, 1.0 if done else 0.0, done

    def states(self) -> list[int]:
        """Every state but the goal."""
        return list(range(self.length - 1))

    def transitions(self, state: int, action: int) -> list[Outcome]:
        """One certain outcome."""
        next_state = self._move(state, action)
        done = next_state == self.goal
        return [(1.0, next_state, 1.0 if done else 0.0, done)]


#: Sutton & Barto's Dyna maze (2nd ed., Fig. 8.2): 6 x 9, shortest path 14 steps.
DYNA_MAZE = (
    ".......#G",
    "..#....#.",
    "S.#....#.",
    "..#......",
    ".....#...",
    ".........",
)

#: Sutton, Precup & Singh's four rooms (1999), corner to corner: 13 x 13 with the outer wall.
FOUR_ROOMS = (
    "#############",
    "#S    #     #",
    "#     #     #",
    "#           #",
    "#     #     #",
    "#     #     #",
    "## ####     #",
    "#     ### ###",
    "#     #     #",
    "#     #     #",
    "#           #",
    "#     #    G#",
    "#############",
)

#: an open 10 x 10 room, corner to corner (18 steps)
OPEN_ROOM = ("S" + "." * 9, *["." * 10] * 8, "." * 9 + "G")


def standard_envs() -> list[DiscreteEnv]:
    """The benchmark's problems: open room, Dyna maze, four rooms, slippery maze, chain."""
    return [
        GridWorld(OPEN_ROOM, name="open-10x10"),
        GridWorld(DYNA_MAZE, name="dyna-maze"),
        GridWorld(FOUR_ROOMS, name="four-rooms"),
        GridWorld(DYNA_MAZE, slip=0.2, name="slippery-maze"),
        Chain(20, name="chain-20"),
    ]
