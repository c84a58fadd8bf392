"""The maze level family: DR generator, PATH's curriculum DAG, ACCEL's mutator (protocol in ``pathcl.dag``).

Theta: 13x13 interiors with at most ``max_blocks = 60`` blocks, an agent start, a start direction and a
goal on distinct free cells (paper Section 4.1, Appendix "Implementation Details / MiniGrid").

- DR (:meth:`MazeFamily.sample_uniform`): block count ``w ~ U{0..60}``; start, goal and direction
  uniform; then ``w`` blocks uniformly on the remaining 167 cells, so nothing overlaps. (The paper
  rejects placements that hit start/goal; placing start and goal first gives the same distribution.)
- PATH DAG: a source is an empty room with uniform start, goal and direction
  (:meth:`~MazeFamily.sample_source`); one edge adds one block on a uniform free cell other than start
  and goal; a transition (:meth:`~MazeFamily.sample_successor`) follows ``K ~ U{1..k_max}`` edges,
  ``k_max = 5``, stopping early at a sink (60 blocks, or no free cell left).
- ACCEL (:meth:`~MazeFamily.mutate`): ONE edit of dcd's maze mutator (``AdversarialEnv.mutate_level``
  with the ``walls_none_goal`` editor actions of ``MultiGrid-GoalLastEmptyAdversarialEnv-Edit-v0``);
  the curriculum calls it ``num_edits`` times (5 in ACCEL). See :meth:`~MazeFamily.mutate`.

Start and goal, a reading of the paper. Appendix B.1 defines Theta with "a *fixed* agent start cell and a *fixed*
goal cell chosen once at initialization and held constant thereafter", and the DAG's source as "the empty room
with the random start/goal". We read "initialization" as the *level's*: each DR draw and each PATH source draws
its own start, goal and direction, and every edit along its paths keeps them (edits only add blocks), so a
path's levels differ only by blocks. The other reading - one start and goal for the whole run - would give
every training level and the generalization test set (drawn from Theta) the same two cells while the
robustness layouts keep their own, and would not be the baselines the paper compares with: dcd's DR
(``AdversarialEnv.reset_random``), PLR and ACCEL draw start and goal per level, and the paper's "rejecting and
resampling any placement that occupies the fixed start or goal" is that per-level rule
(``tests/test_maze_family.py``: sources random, successors keep start and goal).

The DR block count is the paper's ``U{0..60}``; dcd's ``GoalLastVariableBlocksAdversarialEnv`` draws
``np.random.randint(0, 60)``, i.e. ``U{0..59}`` - a difference of one block count in 61, kept on the paper's side.

All randomness comes from the ``numpy.random.Generator`` passed in; the family holds none.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from .bfs import shortest_path_length_np
from .level import DEFAULT_MAX_STEPS, INTERIOR_SIZE, LevelArrays, MazeLevel, stack_levels

__all__ = ["MazeFamily"]

_NUM_CELLS = INTERIOR_SIZE * INTERIOR_SIZE
_ACCEL_EDITS = ("wall", "clear", "goal")  # dcd's EDITOR_ACTIONS['walls_none_goal']: '-', '.', 'g'


def _cell(index: int) -> tuple[int, int]:
    return (int(index) // INTERIOR_SIZE, int(index) % INTERIOR_SIZE)


class MazeFamily:
    """Level family of the 15x15 MiniGrid maze (implements :class:`pathcl.dag.LevelFamily`).

    Args:
        max_blocks: most interior blocks a level may have; default 60 (Appendix B.1). Sinks of the DAG
            have this many; DR draws ``w ~ U{0..max_blocks}``; ACCEL never exceeds it.
        k_max: a DAG transition follows ``K ~ U{1..k_max}`` edges; default 5 (Appendix B.1).
        max_steps: the time limit T_max given to generated levels; default 250.
    """

    def __init__(self, max_blocks: int = 60, k_max: int = 5, max_steps: int = DEFAULT_MAX_STEPS):
        if int(max_blocks) != max_blocks or not 0 <= max_blocks <= _NUM_CELLS - 2:
            raise ValueError(f"max_blocks must be an integer in 0..{_NUM_CELLS - 2}, got {max_blocks!r}")
        if int(k_max) != k_max or k_max < 1:
            raise ValueError(f"k_max must be an integer >= 1, got {k_max!r}")
        if int(max_steps) != max_steps or max_steps < 1:
            raise ValueError(f"max_steps must be an integer >= 1, got {max_steps!r}")
        self.max_blocks = int(max_blocks)
        self.k_max = int(k_max)
        self.max_steps = int(max_steps)

    # --- sources and DR ------------------------------------------------------------------------
    def _room(self, rng: np.random.Generator, num_blocks: int) -> MazeLevel:
        """Uniform start, goal and direction, then ``num_blocks`` blocks on the other cells."""
        cells = rng.choice(_NUM_CELLS, size=num_blocks + 2, replace=False)
        walls = np.zeros(_NUM_CELLS, dtype=bool)
        walls[cells[2:]] = True
        return MazeLevel(
            walls=walls.reshape(INTERIOR_SIZE, INTERIOR_SIZE),
            agent_pos=_cell(cells[0]),
            agent_dir=int(rng.integers(4)),
            goal_pos=_cell(cells[1]),
            max_steps=self.max_steps,
        )

    def sample_source(self, rng: np.random.Generator) -> MazeLevel:
        """An empty room with a uniform start, goal (distinct) and direction: a DAG source."""
        return self._room(rng, 0)

    def sample_easy(self, rng: np.random.Generator) -> MazeLevel:
        """ACCEL's starting levels: empty rooms (same distribution as :meth:`sample_source`)."""
        return self._room(rng, 0)

    def sample_uniform(self, rng: np.random.Generator) -> MazeLevel:
        """DR: ``w ~ U{0..max_blocks}`` non-overlapping blocks, uniform start, goal and direction."""
        return self._room(rng, int(rng.integers(self.max_blocks + 1)))

    # --- the PATH DAG --------------------------------------------------------------------------
    def _free_cells(self, level: MazeLevel) -> np.ndarray:
        """Flat indices of interior cells that are neither blocks, the start nor the goal."""
        free = ~level.walls  # a new array
        free[level.agent_pos] = False
        free[level.goal_pos] = False
        return np.flatnonzero(free)

    def is_sink(self, level: MazeLevel) -> bool:
        """No outgoing edge: ``max_blocks`` blocks reached or no free cell left."""
        return level.num_blocks >= self.max_blocks or self._free_cells(level).size == 0

    def add_block(self, level: MazeLevel, rng: np.random.Generator) -> MazeLevel:
        """One DAG edge: a block on a uniform free cell other than start and goal.

        Raises:
            ValueError: ``level`` is a sink.
        """
        if self.is_sink(level):
            raise ValueError(f"{level!r} is a sink (max_blocks={self.max_blocks}): it has no successor")
        walls = level.walls.copy()
        walls[_cell(rng.choice(self._free_cells(level)))] = True
        return level.replace(walls=walls)

    def sample_successor(self, level: MazeLevel, rng: np.random.Generator) -> MazeLevel:
        """``K ~ U{1..k_max}`` successive :meth:`add_block` edges, stopping early at a sink.

        Raises:
            ValueError: ``level`` is a sink (the curriculum restarts at a source instead).
        """
        if self.is_sink(level):
            raise ValueError(f"{level!r} is a sink (max_blocks={self.max_blocks}): it has no successor")
        for _ in range(int(rng.integers(1, self.k_max + 1))):
            if self.is_sink(level):
                break
            level = self.add_block(level, rng)
        return level

    # --- ACCEL ---------------------------------------------------------------------------------
    def mutate(self, level: MazeLevel, rng: np.random.Generator) -> MazeLevel:
        """One ACCEL edit, following dcd's maze mutator.

        As in dcd, the edit draws a uniform interior cell and a uniform action among
        ``wall`` (put a block there), ``clear`` (remove a block there) and ``goal`` (move the goal there,
        clearing a block if needed). An action that changes nothing is a no-op, as in dcd (``wall`` on a
        block, ``clear`` on a free cell, ``goal`` on the goal). Departures from dcd, to stay in Theta with
        a fixed start: ``wall`` on the start or goal cell, ``wall`` at ``max_blocks`` blocks and ``goal``
        on the start cell are no-ops too (dcd would displace the agent or goal to a random free cell and
        has no block cap). The start position and direction never change.
        """
        cell = _cell(rng.integers(_NUM_CELLS))
        edit = _ACCEL_EDITS[int(rng.integers(len(_ACCEL_EDITS)))]
        walls = level.walls.copy()
        if edit == "wall":
            if cell in (level.agent_pos, level.goal_pos) or level.num_blocks >= self.max_blocks:
                return level
            walls[cell] = True
            return level.replace(walls=walls)
        if edit == "clear":
            walls[cell] = False
            return level.replace(walls=walls)
        if cell == level.agent_pos:
            return level
        walls[cell] = False
        return level.replace(walls=walls, goal_pos=cell)

    # --- serialisation, measures, batching -----------------------------------------------------
    def encode(self, level: MazeLevel) -> dict[str, Any]:
        """JSON-safe ``{"rows": [13 strings], "agent_dir": d, "max_steps": m}``."""
        return {"rows": level.to_rows(), "agent_dir": level.agent_dir, "max_steps": level.max_steps}

    def decode(self, data: Any) -> MazeLevel:
        """Inverse of :meth:`encode`.

        Raises:
            ValueError: not a dict with ``rows`` (13 strings of 13 of ``#.AG``, one ``A``, one ``G``),
                ``agent_dir`` in 0..3 and ``max_steps`` >= 1 (optional, default 250).
        """
        if not isinstance(data, dict) or "rows" not in data:
            raise ValueError(f"an encoded maze level must be a dict with a 'rows' list, got {data!r:.80}")
        unknown = set(data) - {"rows", "agent_dir", "max_steps"}
        if unknown:
            raise ValueError(f"unknown keys in an encoded maze level: {sorted(unknown)}")
        return MazeLevel.from_rows(
            data["rows"],
            agent_dir=data.get("agent_dir", 0),
            max_steps=data.get("max_steps", DEFAULT_MAX_STEPS),
        )

    def complexity(self, level: MazeLevel) -> dict[str, float]:
        """``blocks``, ``shortest_path`` (moves, ``-1`` if unsolvable) and ``solvable`` (0/1)."""
        length = shortest_path_length_np(level.walls, level.agent_pos, level.goal_pos)
        return {
            "blocks": float(level.num_blocks),
            "shortest_path": float(length),
            "solvable": float(length >= 0),
        }

    def stack(self, levels: Sequence[MazeLevel]) -> LevelArrays:
        """The levels as one batched :class:`LevelArrays` for the trainer's workers."""
        return stack_levels(levels)
