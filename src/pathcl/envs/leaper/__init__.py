"""Contextual Procgen Leaper in pure JAX (jit and vmap over levels), its level family and reference policies.

Spec: ``leaper.md`` (a reading of C++ Procgen's ``leaper.cpp`` / ``basic-abstract-game.cpp`` and
C-Procgen's context options) and the paper's Appendix "Leaper".
"""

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
from .level import LeaperContext, LeaperLevel, LevelArrays, build_level_arrays, stack_levels
from .traffic import WORLD_DIM, Traffic

__all__ = [
    "DEFAULT_MAX_EPISODE_STEPS",
    "DOWN",
    "EnvState",
    "GOAL_REWARD",
    "LEFT",
    "LeaperContext",
    "LeaperLevel",
    "LeaperParams",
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
