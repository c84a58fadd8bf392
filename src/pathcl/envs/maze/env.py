"""The MiniGrid maze as pure JAX functions over explicit state (jit- and vmap-able, as in JaxUED).

Dynamics (paper Section 4.1 and Appendix "Implementation Details / MiniGrid"; dcd's multigrid maze):

- actions (MiniGrid): 0 = turn left, 1 = turn right, 2 = move forward; any other action is a no-op
  that still takes a time step (like MiniGrid's unused pickup/drop/toggle/done);
- forward into a wall (interior block or outer wall) leaves the agent in place;
- time: ``t`` counts the steps taken in the episode, the current one included (dcd increments
  ``step_count`` before computing the reward). The episode ends when the agent steps onto the goal,
  with reward ``1 - c * t / T_max``, or when ``t == T_max``, with reward 0;
- ``T_max`` is the *level's* ``max_steps`` (250 for generated levels, 450 for the dcd robustness
  layouts, matching dcd); ``MazeParams.max_steps`` is used only for a level whose ``max_steps <= 0``;
- ``c = MazeParams.reward_penalty``: default 1.0, the paper's ``1 - T/T_max``; dcd and JaxUED use 0.9.
  With ``c = 1`` reaching the goal on the very last step gives reward 0, so it does not count as
  solved ("solved" means return > 0);
- :func:`step` auto-resets: on ``done`` it returns the start state of the *same* level and its
  observation (the trainer keeps each worker on its level for a whole rollout).

Observation (:class:`MazeObs`): the 5x5 egocentric view in front of the agent, see-through walls
(no visibility masking, dcd's ``see_through_walls=True``), plus the direction. ``image[r, c]`` is a
picture as seen from above, rotated so the agent looks "up": the agent stands at
``image[view - 1, view // 2]`` (bottom centre), ``image[0]`` is the row farthest ahead, column 0 is
the agent's left. MiniGrid and JaxUED return the transpose of this (``img[x, y]``, agent at
``img[view // 2, view - 1]``); a CNN learns the same functions from either. Each cell holds
MiniGrid's ``(object, color, state)`` encoding: empty ``(1, 0, 0)``, wall ``(2, 5, 0)`` (grey),
goal ``(8, 1, 0)`` (green). Cells outside the 15x15 grid read as wall (MiniGrid's ``Grid.slice``);
the agent itself is not drawn (JaxUED's ``see_agent=False``; MiniGrid draws its cell as empty).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .level import DEFAULT_MAX_STEPS, DIR_TO_VEC, GRID_SIZE, LevelArrays

__all__ = [
    "NUM_ACTIONS",
    "TURN_LEFT",
    "TURN_RIGHT",
    "FORWARD",
    "OBJECT_TO_IDX",
    "COLOR_TO_IDX",
    "MazeParams",
    "MazeObs",
    "EnvState",
    "reset",
    "step",
    "observe",
    "time_limit",
]

NUM_ACTIONS = 3
TURN_LEFT, TURN_RIGHT, FORWARD = 0, 1, 2

# MiniGrid's tables (only the entries this maze uses).
OBJECT_TO_IDX = {"unseen": 0, "empty": 1, "wall": 2, "goal": 8, "agent": 10}
COLOR_TO_IDX = {"red": 0, "green": 1, "grey": 5}
_EMPTY = np.array([OBJECT_TO_IDX["empty"], 0, 0], dtype=np.uint8)
_WALL = np.array([OBJECT_TO_IDX["wall"], COLOR_TO_IDX["grey"], 0], dtype=np.uint8)
_GOAL = np.array([OBJECT_TO_IDX["goal"], COLOR_TO_IDX["green"], 0], dtype=np.uint8)


@jax.tree_util.register_static
@dataclass(frozen=True)
class MazeParams:
    """Static environment settings: a pytree without leaves, so ``jax.jit(step)(params, ...)`` treats it
    as a compile-time constant (a new value compiles a new version; it is hashable and compared by value).

    Attributes:
        max_steps: time limit for levels that do not carry their own (``LevelArrays.max_steps <= 0``);
            default 250 (paper T_max).
        reward_penalty: ``c`` in the goal reward ``1 - c * t / T_max``; default 1.0 (paper); dcd/JaxUED
            use 0.9.
        view_size: side of the egocentric view in cells, odd; default 5 (MiniGrid ``agent_view_size``).
    """

    max_steps: int = DEFAULT_MAX_STEPS
    reward_penalty: float = 1.0
    view_size: int = 5

    def __post_init__(self):
        if int(self.max_steps) != self.max_steps or self.max_steps < 1:
            raise ValueError(f"max_steps must be an integer >= 1, got {self.max_steps!r}")
        if int(self.view_size) != self.view_size or self.view_size < 1 or self.view_size % 2 == 0:
            raise ValueError(f"view_size must be a positive odd integer, got {self.view_size!r}")


class MazeObs(NamedTuple):
    """What the agent sees: ``image: uint8[view, view, 3]`` and ``direction: int32`` (0..3)."""

    image: jnp.ndarray
    direction: jnp.ndarray


class EnvState(NamedTuple):
    """Full environment state: the level it plays, agent position/direction and the step count ``t``.

    ``agent_pos`` is ``int32[2]`` ``(row, col)`` on the full 15x15 grid; ``t`` is the number of steps
    taken in the current episode (0 after a reset).
    """

    level: LevelArrays
    agent_pos: jnp.ndarray
    agent_dir: jnp.ndarray
    t: jnp.ndarray


def time_limit(params: MazeParams, level: LevelArrays) -> jnp.ndarray:
    """T_max of ``level``: its own ``max_steps``, or ``params.max_steps`` where that is ``<= 0``."""
    return jnp.where(level.max_steps > 0, level.max_steps, params.max_steps).astype(jnp.int32)


def _start_state(level: LevelArrays) -> EnvState:
    return EnvState(
        level=level,
        agent_pos=jnp.asarray(level.agent_pos, jnp.int32),
        agent_dir=jnp.asarray(level.agent_dir, jnp.int32),
        t=jnp.zeros((), jnp.int32),
    )


def _view_offsets(view_size: int) -> tuple[np.ndarray, np.ndarray]:
    """Per view cell ``(r, c)``: how many cells ahead and how many to the right of the agent."""
    r, c = np.meshgrid(np.arange(view_size), np.arange(view_size), indexing="ij")
    return view_size - 1 - r, c - view_size // 2


def observe(params: MazeParams, state: EnvState) -> MazeObs:
    """The egocentric observation of ``state`` (encoding in the module docstring)."""
    ahead, right = _view_offsets(params.view_size)
    fwd = jnp.asarray(DIR_TO_VEC)[state.agent_dir]
    rgt = jnp.asarray(DIR_TO_VEC)[(state.agent_dir + 1) % 4]  # turning right = next direction index
    rows = state.agent_pos[0] + ahead * fwd[0] + right * rgt[0]
    cols = state.agent_pos[1] + ahead * fwd[1] + right * rgt[1]
    inside = (rows >= 0) & (rows < GRID_SIZE) & (cols >= 0) & (cols < GRID_SIZE)
    wall = ~inside | state.level.walls[jnp.clip(rows, 0, GRID_SIZE - 1), jnp.clip(cols, 0, GRID_SIZE - 1)]
    goal = inside & (rows == state.level.goal_pos[0]) & (cols == state.level.goal_pos[1])
    image = jnp.where(wall[..., None], _WALL, jnp.where(goal[..., None], _GOAL, _EMPTY))
    return MazeObs(image=image.astype(jnp.uint8), direction=state.agent_dir.astype(jnp.int32))


def reset(params: MazeParams, level: LevelArrays) -> tuple[MazeObs, EnvState]:
    """Start an episode on ``level``: ``(obs, state)`` with the agent at the level's start."""
    state = _start_state(level)
    return observe(params, state), state


def step(
    params: MazeParams, state: EnvState, action: jnp.ndarray
) -> tuple[MazeObs, EnvState, jnp.ndarray, jnp.ndarray]:
    """One time step: ``(obs, next_state, reward: float32, done: bool)``, auto-resetting on ``done``.

    On ``done`` the returned state and observation are those of :func:`reset` on the same level,
    while ``reward`` and ``done`` describe the step that ended the episode.
    """
    action = jnp.asarray(action, jnp.int32)
    level = state.level
    target = jnp.clip(state.agent_pos + jnp.asarray(DIR_TO_VEC)[state.agent_dir], 0, GRID_SIZE - 1)
    moves = (action == FORWARD) & ~level.walls[target[0], target[1]]
    agent_pos = jnp.where(moves, target, state.agent_pos)
    turn = (action == TURN_RIGHT).astype(jnp.int32) - (action == TURN_LEFT).astype(jnp.int32)
    agent_dir = (state.agent_dir + turn) % 4
    t = state.t + 1

    t_max = time_limit(params, level)
    at_goal = jnp.all(agent_pos == level.goal_pos)
    reward = jnp.where(at_goal, 1.0 - params.reward_penalty * t / t_max, 0.0).astype(jnp.float32)
    done = at_goal | (t >= t_max)

    stepped = EnvState(level, agent_pos, agent_dir, t)
    next_state = jax.tree.map(lambda a, b: jnp.where(done, a, b), _start_state(level), stepped)
    return observe(params, next_state), next_state, reward, done
