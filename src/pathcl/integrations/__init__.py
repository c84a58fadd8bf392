"""pathcl curricula inside other people's training loops (Gymnasium vector envs, SB3, CleanRL-style scripts).

- :class:`CurriculumVectorEnv`: wraps a Gymnasium vector env; ``start_rollout()`` samples the curriculum and puts
  one level on each sub-env (kept across autoresets), ``step`` records per-slot returns and episodes,
  ``end_rollout(values=, last_value=)`` scores the rollout and calls ``curriculum.update``.
- :class:`RolloutFeedback`: the same bookkeeping without Gymnasium, for any loop (the SB3 callback uses it).
- :class:`StickyLevel`, :func:`set_levels`: the per-sub-env level convention (:mod:`.levels`); StickyLevel
  raises :class:`LevelIgnoredError` for an env whose ``reset`` ignores ``options["level"]``.
- :class:`KwargsLevels`: the switching env for levels that are a Gymnasium id or constructor kwargs plus a reset
  seed (MiniGrid: ``KwargsLevels("MiniGrid-DoorKey-8x8-v0")``, levels ``("MiniGrid-DoorKey-8x8-v0", seed)``).
- :mod:`pathcl.integrations.sb3`: ``CurriculumCallback`` for Stable-Baselines3 on-policy algorithms (extra
  ``sb3``; imported on its own so that this package needs no torch).

This package needs numpy and Gymnasium only (no JAX). Gymnasium ids: ``import pathcl`` registers
``pathcl/BipedalWalkerTerrain-v0`` (the ``walker`` extra builds it); without importing anything,
``gymnasium.make("pathcl:pathcl/BipedalWalkerTerrain-v0")`` (Gymnasium imports the module before the id).
See ``examples/cleanrl_path.py`` for a whole single-file PPO loop.
"""

from pathcl.integrations.feedback import SCORES, EpisodeScores, RolloutFeedback
from pathcl.integrations.levels import (
    LEVEL_ATTR,
    LEVEL_OPTION_FLAG,
    DictObservationWarning,
    KwargsLevels,
    LevelIgnoredError,
    StickyLevel,
    check_level_attribute,
    set_levels,
    split_kwargs_level,
)
from pathcl.integrations.vector import CurriculumVectorEnv

__all__ = [
    "CurriculumVectorEnv",
    "DictObservationWarning",
    "EpisodeScores",
    "KwargsLevels",
    "LEVEL_ATTR",
    "LEVEL_OPTION_FLAG",
    "LevelIgnoredError",
    "RolloutFeedback",
    "SCORES",
    "StickyLevel",
    "check_level_attribute",
    "set_levels",
    "split_kwargs_level",
]
