"""Maze levels: the hashable numpy form curricula keep, and the JAX arrays the environment runs on.

Coordinates are ``(row, col)`` with row 0 at the top. A :class:`MazeLevel` uses *interior*
coordinates (0..12, outer wall excluded); :class:`LevelArrays` and the environment use *full-grid*
coordinates (0..14, outer wall included), i.e. interior + 1.

Directions follow MiniGrid's ``DIR_TO_VEC``: 0 = right (+col), 1 = down (+row), 2 = left, 3 = up.

Text rows (the format of ``data/maze_robustness_suite.json``): 13 strings of 13 characters,
``#`` wall, ``.`` free, ``A`` agent start, ``G`` goal.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

__all__ = [
    "INTERIOR_SIZE",
    "GRID_SIZE",
    "DIR_TO_VEC",
    "DIRECTION_NAMES",
    "DEFAULT_MAX_STEPS",
    "MazeLevel",
    "LevelArrays",
    "stack_levels",
    "parse_direction",
]

INTERIOR_SIZE = 13  # 13x13 free-able cells ...
GRID_SIZE = INTERIOR_SIZE + 2  # ... inside a 15x15 grid with the outer wall (paper Section 4.1)
DEFAULT_MAX_STEPS = 250  # T_max, Appendix "Implementation Details / MiniGrid"

# (d_row, d_col) per direction; MiniGrid's DIR_TO_VEC is (dx, dy) = (d_col, d_row) in the same order.
DIR_TO_VEC = np.array([(0, 1), (1, 0), (0, -1), (-1, 0)], dtype=np.int32)
DIRECTION_NAMES = ("right", "down", "left", "up")

_WALL, _FREE, _AGENT, _GOAL = "#", ".", "A", "G"


def parse_direction(direction: int | str) -> int:
    """A direction index 0..3 from an index or a name in :data:`DIRECTION_NAMES`."""
    if isinstance(direction, str):
        if direction not in DIRECTION_NAMES:
            raise ValueError(f"agent_dir must be one of {DIRECTION_NAMES} or 0..3, got {direction!r}")
        return DIRECTION_NAMES.index(direction)
    if not _is_int(direction) or not 0 <= int(direction) <= 3:
        raise ValueError(f"agent_dir must be 0..3 or one of {DIRECTION_NAMES}, got {direction!r}")
    return int(direction)


def _is_int(x: object) -> bool:
    """True for Python and numpy integers (not bools, not floats like 2.0 or strings)."""
    return isinstance(x, int | np.integer) and not isinstance(x, bool)


def _cell(pos: Sequence[int], name: str) -> tuple[int, int]:
    try:
        r, c = pos
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a (row, col) pair, got {pos!r}") from None
    if not (_is_int(r) and _is_int(c)):
        raise ValueError(f"{name} must hold two integers, got {pos!r}")
    r, c = int(r), int(c)
    if not (0 <= r < INTERIOR_SIZE and 0 <= c < INTERIOR_SIZE):
        raise ValueError(f"{name} {pos!r} is outside the {INTERIOR_SIZE}x{INTERIOR_SIZE} interior")
    return (r, c)


@dataclass(frozen=True, eq=False)
class MazeLevel:
    """One maze layout (numpy; immutable, hashable and compared by value).

    Attributes:
        walls: ``bool[13, 13]`` interior blocks (the outer wall is implicit).
        agent_pos: agent start ``(row, col)``, interior 0-based.
        agent_dir: start direction, 0 = right, 1 = down, 2 = left, 3 = up.
        goal_pos: goal ``(row, col)``, interior 0-based.
        max_steps: episode time limit T_max in steps (default 250, the paper's; the dcd robustness
            layouts use 450). The goal reward is ``1 - c * t / max_steps``.

    Raises:
        ValueError: wrong wall shape, a position outside the interior, start on the goal, start or goal
            on a wall, a bad direction or a non-positive ``max_steps``.
    """

    walls: np.ndarray
    agent_pos: tuple[int, int]
    agent_dir: int
    goal_pos: tuple[int, int]
    max_steps: int = DEFAULT_MAX_STEPS

    def __post_init__(self):
        walls = np.array(self.walls, dtype=bool)  # a private copy, so freezing cannot leak
        if walls.shape != (INTERIOR_SIZE, INTERIOR_SIZE):
            raise ValueError(f"walls must have shape ({INTERIOR_SIZE}, {INTERIOR_SIZE}), got {walls.shape}")
        walls.flags.writeable = False
        agent, goal = _cell(self.agent_pos, "agent_pos"), _cell(self.goal_pos, "goal_pos")
        if agent == goal:
            raise ValueError(f"agent_pos and goal_pos must differ, both are {agent}")
        if walls[agent]:
            raise ValueError(f"agent_pos {agent} is on a wall")
        if walls[goal]:
            raise ValueError(f"goal_pos {goal} is on a wall")
        if not _is_int(self.max_steps) or self.max_steps < 1:
            raise ValueError(f"max_steps must be an integer >= 1, got {self.max_steps!r}")
        object.__setattr__(self, "walls", walls)
        object.__setattr__(self, "agent_pos", agent)
        object.__setattr__(self, "goal_pos", goal)
        object.__setattr__(self, "agent_dir", parse_direction(self.agent_dir))
        object.__setattr__(self, "max_steps", int(self.max_steps))

    # --- value semantics (numpy arrays are neither hashable nor ==-comparable to a bool) -------
    def _key(self) -> tuple:
        return (self.walls.tobytes(), self.agent_pos, self.agent_dir, self.goal_pos, self.max_steps)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, MazeLevel):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    def __repr__(self) -> str:
        return (
            f"MazeLevel(blocks={self.num_blocks}, agent_pos={self.agent_pos}, agent_dir={self.agent_dir}, "
            f"goal_pos={self.goal_pos}, max_steps={self.max_steps})"
        )

    # --- queries and conversions ---------------------------------------------------------------
    @property
    def num_blocks(self) -> int:
        """Number of interior wall cells."""
        return int(self.walls.sum())

    def replace(self, **changes) -> MazeLevel:
        """A copy with some fields changed (validated again)."""
        fields = dict(
            walls=self.walls,
            agent_pos=self.agent_pos,
            agent_dir=self.agent_dir,
            goal_pos=self.goal_pos,
            max_steps=self.max_steps,
        )
        fields.update(changes)
        return MazeLevel(**fields)

    @classmethod
    def from_rows(
        cls,
        rows: Sequence[str],
        agent_dir: int | str = 0,
        max_steps: int = DEFAULT_MAX_STEPS,
        goal_pos: tuple[int, int] | None = None,
    ) -> MazeLevel:
        """Parse 13 text rows of 13 characters (``#`` wall, ``.`` free, ``A`` agent, ``G`` goal).

        Args:
            rows: the interior, top row first.
            agent_dir: start direction (0..3 or a name such as ``"right"``); default 0 = right.
            max_steps: episode time limit; default 250.
            goal_pos: interior ``(row, col)`` of the goal for rows without a ``G`` (the dcd SmallCorridor
                layout draws its goal from a list); must be ``None`` when the rows contain a ``G``.

        Raises:
            ValueError: wrong row count or length, an unknown character, or not exactly one ``A`` and
                one ``G`` (or ``goal_pos``).
        """
        if isinstance(rows, str) or not isinstance(rows, Sequence):
            raise ValueError(f"rows must be a list of {INTERIOR_SIZE} strings, got {type(rows).__name__}")
        if len(rows) != INTERIOR_SIZE:
            raise ValueError(f"expected {INTERIOR_SIZE} rows, got {len(rows)}")
        agents, goals = [], []
        walls = np.zeros((INTERIOR_SIZE, INTERIOR_SIZE), dtype=bool)
        for r, row in enumerate(rows):
            if not isinstance(row, str) or len(row) != INTERIOR_SIZE:
                raise ValueError(f"row {r} must be a string of {INTERIOR_SIZE} characters, got {row!r}")
            for c, ch in enumerate(row):
                if ch == _WALL:
                    walls[r, c] = True
                elif ch == _AGENT:
                    agents.append((r, c))
                elif ch == _GOAL:
                    goals.append((r, c))
                elif ch != _FREE:
                    raise ValueError(f"row {r} col {c}: unknown character {ch!r}; use '#', '.', 'A' or 'G'")
        if len(agents) != 1:
            raise ValueError(f"the rows must contain exactly one 'A' (agent start), found {len(agents)}")
        if goal_pos is not None:
            if goals:
                raise ValueError("goal_pos was given but the rows already contain a 'G'")
            goals = [goal_pos]
        if len(goals) != 1:
            raise ValueError(f"the rows must contain exactly one 'G' (goal), found {len(goals)}")
        return cls(walls, agents[0], agent_dir, goals[0], max_steps)

    def to_rows(self) -> list[str]:
        """The 13 text rows of this layout (inverse of :meth:`from_rows`)."""
        grid = np.where(self.walls, _WALL, _FREE)
        grid[self.agent_pos] = _AGENT
        grid[self.goal_pos] = _GOAL
        return ["".join(row) for row in grid]

    def full_walls(self) -> np.ndarray:
        """``bool[15, 15]``: the interior walls inside the outer wall."""
        full = np.ones((GRID_SIZE, GRID_SIZE), dtype=bool)
        full[1:-1, 1:-1] = self.walls
        return full

    def to_arrays(self) -> LevelArrays:
        """The JAX arrays of this level, in full-grid coordinates (interior + 1)."""
        return LevelArrays(*(jnp.asarray(x) for x in _numpy_arrays(self)))


class LevelArrays(NamedTuple):
    """One level (or a batch, with a leading axis on every field) as JAX arrays, full-grid coordinates.

    Attributes:
        walls: ``bool[15, 15]``, outer wall included.
        agent_pos: ``int32[2]`` start ``(row, col)``.
        agent_dir: ``int32`` start direction.
        goal_pos: ``int32[2]`` goal ``(row, col)``.
        max_steps: ``int32`` time limit T_max; ``<= 0`` means "use ``MazeParams.max_steps``".
    """

    walls: jnp.ndarray
    agent_pos: jnp.ndarray
    agent_dir: jnp.ndarray
    goal_pos: jnp.ndarray
    max_steps: jnp.ndarray


def _numpy_arrays(level: MazeLevel) -> tuple[np.ndarray, ...]:
    return (
        level.full_walls(),
        np.asarray(level.agent_pos, dtype=np.int32) + 1,
        np.int32(level.agent_dir),
        np.asarray(level.goal_pos, dtype=np.int32) + 1,
        np.int32(level.max_steps),
    )


def stack_levels(levels: Sequence[MazeLevel]) -> LevelArrays:
    """A batch of levels as :class:`LevelArrays` with a leading axis of ``len(levels)``.

    Built in numpy and transferred once, so stacking a few thousand levels stays cheap.
    """
    if len(levels) == 0:
        raise ValueError("stack_levels needs at least one level")
    columns = zip(*(_numpy_arrays(level) for level in levels), strict=True)
    return LevelArrays(*(jnp.asarray(np.stack(col)) for col in columns))
