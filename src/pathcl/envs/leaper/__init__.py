"""Contextual Procgen Leaper in pure JAX (jit and vmap over levels), its level family and reference policies.

Spec: ``docs/leaper.md`` (a reading of C++ Procgen's ``leaper.cpp`` / ``basic-abstract-game.cpp`` and
C-Procgen's context options) and the paper's Appendix "Leaper".

Quick tour::

    import jax
    from pathcl.envs.leaper import LeaperFamily, LeaperParams, reset, step, sample_levels

    levels = sample_levels(jax.random.PRNGKey(0), 32, "paper-train")     # 32 of the 300 training levels
    obs, state = jax.vmap(reset, in_axes=(None, 0))(LeaperParams(), levels)  # obs: uint8[32, 64, 64, 3]
    family = LeaperFamily()                                               # pathcl.dag.LevelFamily protocol
    arrays = family.stack([family.sample_source(rng) for _ in range(32)])  # rng: numpy Generator

Modules: ``traffic`` (cars and logs), ``level`` (levels and their arrays), ``env`` (reset/step),
``raster`` (the picture), ``dataset`` (distributions, shipped paper sets), ``family`` (DAG, DR, ACCEL),
``policies`` (planner, random, ``play_episodes``), ``render`` (PNGs).
"""

from .dataset import DISTRIBUTIONS, PaperDataset, make_paper_dataset, paper_dataset, sample_level_list, sample_levels
from .env import (
    DEFAULT_MAX_EPISODE_STEPS,
    DOWN,
    GOAL_REWARD,
    LEFT,
    NOOP,
    NUM_ACTIONS,
    PROCGEN_MAX_EPISODE_STEPS,
    RIGHT,
    UP,
    VIEWS,
    EnvState,
    LeaperParams,
    StepInfo,
    observe,
    reset,
    step,
    step_with_info,
    traffic_uniforms,
    transition,
)
from .family import LeaperFamily
from .level import LeaperContext, LeaperLevel, LevelArrays, build_level_arrays, stack_levels
from .policies import EpisodeStats, always_up_action, planner_action, play_episodes, random_action
from .render import render_episode, render_level, render_state, save_level_grid, save_png
from .traffic import WORLD_DIM, Traffic

__all__ = [
    "DEFAULT_MAX_EPISODE_STEPS",
    "DISTRIBUTIONS",
    "EpisodeStats",
    "LeaperFamily",
    "PaperDataset",
    "always_up_action",
    "make_paper_dataset",
    "paper_dataset",
    "planner_action",
    "play_episodes",
    "random_action",
    "render_episode",
    "render_level",
    "render_state",
    "sample_level_list",
    "sample_levels",
    "save_level_grid",
    "save_png",
    "DOWN",
    "EnvState",
    "GOAL_REWARD",
    "LEFT",
    "LeaperContext",
    "LeaperLevel",
    "LeaperParams",
    "VIEWS",
    "LevelArrays",
    "NOOP",
    "NUM_ACTIONS",
    "PROCGEN_MAX_EPISODE_STEPS",
    "RIGHT",
    "StepInfo",
    "Traffic",
    "UP",
    "WORLD_DIM",
    "build_level_arrays",
    "observe",
    "reset",
    "stack_levels",
    "step",
    "step_with_info",
    "traffic_uniforms",
    "transition",
]
