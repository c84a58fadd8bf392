"""Shortest paths on maze grids (JAX and a plain numpy reference) and a full-knowledge oracle policy.

Paths use 4-neighbour moves between free cells; turns are not counted. Any ``bool[H, W]`` wall grid
works (the 15x15 full grid or the 13x13 interior); positions are ``(row, col)`` in that grid, and
cells beyond the grid's edge are walls.

Unreachable cells: :func:`distance_map` / :func:`distance_map_np` hold :data:`UNREACHABLE` there (and on
walls); :func:`shortest_path_length` / :func:`shortest_path_length_np` return ``-1``.
"""

from __future__ import annotations

from collections import deque

import jax
import jax.numpy as jnp
import numpy as np

from .env import FORWARD, TURN_LEFT, TURN_RIGHT, EnvState
from .level import DIR_TO_VEC

__all__ = [
    "UNREACHABLE",
    "distance_map",
    "shortest_path_length",
    "distance_map_np",
    "shortest_path_length_np",
    "oracle_action",
]

UNREACHABLE = 1_000_000  # larger than any path on any grid this package builds


def distance_map(walls: jnp.ndarray, goal_pos: jnp.ndarray) -> jnp.ndarray:
    """``int32[H, W]`` BFS distance from every cell to ``goal_pos`` (JAX, jit/vmap-able).

    Runs ``H * W`` relaxation sweeps (a fixed count, enough for any simple path on the grid), each
    lowering every free cell to 1 + its smallest 4-neighbour. Walls and cells that cannot reach the goal
    hold :data:`UNREACHABLE`.
    """
    walls = jnp.asarray(walls, bool)
    h, w = walls.shape
    dist = jnp.full((h, w), UNREACHABLE, jnp.int32).at[goal_pos[0], goal_pos[1]].set(0)

    def sweep(_, d):
        padded = jnp.pad(d, 1, constant_values=UNREACHABLE)
        best = jnp.minimum(
            jnp.minimum(padded[:-2, 1:-1], padded[2:, 1:-1]), jnp.minimum(padded[1:-1, :-2], padded[1:-1, 2:])
        )
        relaxed = jnp.minimum(d, jnp.minimum(best, UNREACHABLE - 1) + 1)
        return jnp.where(walls, UNREACHABLE, relaxed)

    return jax.lax.fori_loop(0, h * w, sweep, dist)


def shortest_path_length(walls: jnp.ndarray, start: jnp.ndarray, goal: jnp.ndarray) -> jnp.ndarray:
    """``int32`` number of moves from ``start`` to ``goal`` (JAX), ``-1`` if unreachable."""
    d = distance_map(walls, goal)[start[0], start[1]]
    return jnp.where(d >= UNREACHABLE, -1, d).astype(jnp.int32)


def distance_map_np(walls: np.ndarray, goal_pos: tuple[int, int]) -> np.ndarray:
    """Numpy reference for :func:`distance_map` (breadth-first search with a queue)."""
    walls = np.asarray(walls, dtype=bool)
    h, w = walls.shape
    dist = np.full((h, w), UNREACHABLE, dtype=np.int64)
    goal = (int(goal_pos[0]), int(goal_pos[1]))
    if walls[goal]:
        return dist
    dist[goal] = 0
    queue = deque([goal])
    while queue:
        r, c = queue.popleft()
        for dr, dc in DIR_TO_VEC:
            nr, nc = r + int(dr), c + int(dc)
            if 0 <= nr < h and 0 <= nc < w and not walls[nr, nc] and dist[nr, nc] == UNREACHABLE:
                dist[nr, nc] = dist[r, c] + 1
                queue.append((nr, nc))
    return dist


def shortest_path_length_np(walls: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> int:
    """Numpy reference for :func:`shortest_path_length`: moves from start to goal, ``-1`` if unreachable."""
    d = int(distance_map_np(walls, goal)[int(start[0]), int(start[1])])
    return -1 if d >= UNREACHABLE else d


def oracle_action(state: EnvState) -> jnp.ndarray:
    """A full-knowledge policy (JAX): move along a shortest path to the goal.

    Moves forward when the cell ahead is one step closer to the goal, otherwise turns toward a
    neighbour that is (right if that is the next direction clockwise, else left). At most two turns
    precede the first move and one each later move, so it needs at most ``2 * length + 1`` steps; on an
    unsolvable level it spins (turn left). Computes the BFS distance map on every call, so a jitted
    ``lax.scan`` over it needs no extra state.
    """
    dist = distance_map(state.level.walls, state.level.goal_pos)
    vecs = jnp.asarray(DIR_TO_VEC)
    here = dist[state.agent_pos[0], state.agent_pos[1]]
    neighbours = state.agent_pos[None, :] + vecs  # interior agents never look past the outer wall
    closer = dist[neighbours[:, 0], neighbours[:, 1]] < here  # bool[4], indexed by direction
    best_dir = jnp.argmax(closer)  # first direction index that gets closer
    turn = jnp.where(best_dir == (state.agent_dir + 1) % 4, TURN_RIGHT, TURN_LEFT)
    return jnp.where(closer[state.agent_dir], FORWARD, turn).astype(jnp.int32)
