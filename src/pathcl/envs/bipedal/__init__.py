"""BipedalWalker with parameterized terrain (Section 4.2, Appendix B.2): env, level family, test suites.

- :class:`BipedalWalkerTerrain`, registered by ``import pathcl`` as Gymnasium id ``pathcl/BipedalWalkerTerrain-v0``
  (2000-step limit); a level is given as ``env.reset(options={"level": {"params": [...], "seed": s}})``.
- :class:`WalkerLevel`, :class:`BipedalFamily`: the level space for DR, PLR, ACCEL and PATH.
- :func:`generate_terrain`: the POET/dcd terrain generator as numpy data (no Box2D needed).
- :func:`robustness_suite`, :func:`generalization_suite`, :func:`solvable_subspace_suite`, return
  normalization and the solved threshold (Appendix C.2).

Importing this package needs only numpy; Box2D and pygame (the ``walker`` extra) load when the environment class
is first used.
"""

from __future__ import annotations

from typing import Any

from .family import (
    ACTION_DIM,
    DEFAULT_LEVEL,
    EASY_PARAMS,
    EDIT_SIZES,
    ENV_ID,
    MAX_EPISODE_STEPS,
    OBS_DIM,
    BipedalFamily,
    WalkerLevel,
    level_from_dict,
)
from .suites import (
    GENERALIZATION_UPPER,
    SOLVABLE_UPPER,
    SOLVED_THRESHOLD,
    EvalClass,
    EvalTerrain,
    generalization_suite,
    normalize_return,
    robustness_suite,
    solvable_subspace_suite,
    solved,
    solved_rate,
)
from .terrain import (
    DEFAULT_PARAMS,
    PARAM_MAX,
    PARAM_MIN,
    PARAM_NAMES,
    Terrain,
    TerrainConfig,
    generate_terrain,
    params_from_exact,
    validate_params,
)

__all__ = [
    "ENV_ID",
    "MAX_EPISODE_STEPS",
    "OBS_DIM",
    "ACTION_DIM",
    "BipedalWalkerTerrain",
    "register",
    "WalkerLevel",
    "BipedalFamily",
    "DEFAULT_LEVEL",
    "EASY_PARAMS",
    "EDIT_SIZES",
    "level_from_dict",
    "Terrain",
    "TerrainConfig",
    "generate_terrain",
    "params_from_exact",
    "validate_params",
    "PARAM_NAMES",
    "PARAM_MIN",
    "PARAM_MAX",
    "DEFAULT_PARAMS",
    "EvalClass",
    "EvalTerrain",
    "robustness_suite",
    "generalization_suite",
    "solvable_subspace_suite",
    "GENERALIZATION_UPPER",
    "SOLVABLE_UPPER",
    "SOLVED_THRESHOLD",
    "normalize_return",
    "solved",
    "solved_rate",
]


def register() -> bool:
    """Register ``pathcl/BipedalWalkerTerrain-v0`` with Gymnasium (idempotent; ``import pathcl`` already did).

    Returns False when Gymnasium is not installed (the level family and suites still work).
    """
    from pathcl import _register_gymnasium_ids

    return _register_gymnasium_ids()


def __getattr__(name: str) -> Any:
    # The env class imports Box2D; load it only when asked for.
    if name == "BipedalWalkerTerrain":
        from .env import BipedalWalkerTerrain

        return BipedalWalkerTerrain
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
