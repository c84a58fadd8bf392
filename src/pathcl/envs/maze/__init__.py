"""The 15x15 MiniGrid maze in pure JAX, its level family (DR / PATH DAG / ACCEL) and evaluation suites.

Quick tour::

    from pathcl.envs.maze import MazeFamily, MazeParams, reset, step, robustness_layouts

    family = MazeFamily()                      # protocol of pathcl.dag.LevelFamily
    levels = [family.sample_uniform(rng) for _ in range(32)]
    obs, state = jax.vmap(reset, in_axes=(None, 0))(MazeParams(), family.stack(levels))
"""

from .bfs import (
    UNREACHABLE,
    distance_map,
    distance_map_np,
    oracle_action,
    shortest_path_length,
    shortest_path_length_np,
)
from .env import (
    COLOR_TO_IDX,
    FORWARD,
    NUM_ACTIONS,
    OBJECT_TO_IDX,
    TURN_LEFT,
    TURN_RIGHT,
    EnvState,
    MazeObs,
    MazeParams,
    observe,
    reset,
    step,
    time_limit,
)
from .family import MazeFamily
from .level import (
    DEFAULT_MAX_STEPS,
    DIR_TO_VEC,
    DIRECTION_NAMES,
    GRID_SIZE,
    INTERIOR_SIZE,
    LevelArrays,
    MazeLevel,
    parse_direction,
    stack_levels,
)
from .render import render_episode, render_level, save_layout_grid, save_png
from .suites import generalization_layouts, robustness_layouts, small_corridor_variants

__all__ = [
    "COLOR_TO_IDX",
    "DEFAULT_MAX_STEPS",
    "DIRECTION_NAMES",
    "DIR_TO_VEC",
    "EnvState",
    "FORWARD",
    "GRID_SIZE",
    "INTERIOR_SIZE",
    "LevelArrays",
    "MazeFamily",
    "MazeLevel",
    "MazeObs",
    "MazeParams",
    "NUM_ACTIONS",
    "OBJECT_TO_IDX",
    "TURN_LEFT",
    "TURN_RIGHT",
    "UNREACHABLE",
    "distance_map",
    "distance_map_np",
    "generalization_layouts",
    "observe",
    "oracle_action",
    "parse_direction",
    "render_episode",
    "render_level",
    "reset",
    "robustness_layouts",
    "save_layout_grid",
    "save_png",
    "shortest_path_length",
    "shortest_path_length_np",
    "small_corridor_variants",
    "stack_levels",
    "step",
    "time_limit",
]
