"""Giving each sub-environment of a Gymnasium vector env its own level, kept across autoresets.

The convention (the walker follows it natively; :class:`StickyLevel` adds it to any environment):

- a single env takes a level at reset, ``env.reset(options={"level": level})``, and **keeps** it: a reset
  without a ``"level"`` option (what a vector env's autoreset does) replays the current level;
- the current level is the attribute ``level``, so a vector env sets one level per sub-env with Gymnasium's
  own per-sub-env setter, a list with one value per sub-env::

      envs.set_attr("level", [level_0, ..., level_{B-1}])   # = set_levels(envs, levels)
      obs, info = envs.reset(seed=seed)                     # every sub-env starts on its level

  Assigned levels take effect at each sub-env's next reset (explicit or automatic) and stay until the next
  assignment. ``options={"level": ...}`` on a *vector* env's ``reset`` cannot work - Gymnasium passes the
  same options to every sub-env - except through :class:`pathcl.integrations.CurriculumVectorEnv`, whose
  ``reset(options={"level": [one per sub-env]})`` does the ``set_attr`` above.

Any environment whose ``reset`` reads ``options["level"]`` gets the convention by one wrapper in its factory::

    envs = gymnasium.vector.SyncVectorEnv([lambda: StickyLevel(MyLevelEnv()) for _ in range(8)])
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium

__all__ = ["LEVEL_ATTR", "StickyLevel", "set_levels", "check_level_attribute"]

#: The sub-env attribute (and reset-option key) that holds a level.
LEVEL_ATTR = "level"


class StickyLevel(gymnasium.Wrapper):
    """Keep the level of an env whose ``reset`` takes ``options={"level": ...}`` across later resets.

    Every reset passes ``options["level"] = self.level`` to the wrapped env unless the call gives a level
    itself (which then becomes the current one), so a vector env's autoreset replays the level, and
    ``envs.set_attr("level", levels)`` assigns per-sub-env levels (Gymnasium's ``set_wrapper_attr`` finds
    this attribute first).

    Args:
        env: the environment; its ``reset`` must accept ``options={"level": x}`` for the levels you give.
        level: the starting level; default None: no level option until one is given (the env's own default).

    Attributes:
        level: the current level (assign to use it from the next reset).
    """

    def __init__(self, env: gymnasium.Env, level: Any = None):
        super().__init__(env)
        self.level = level

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        options = dict(options or {})
        if LEVEL_ATTR in options:
            self.level = options[LEVEL_ATTR]
        elif self.level is not None:
            options[LEVEL_ATTR] = self.level
        return self.env.reset(seed=seed, options=options or None)


def check_level_attribute(envs: Any) -> None:
    """Raise ``ValueError`` unless every sub-env of ``envs`` has a ``level`` attribute.

    Gymnasium's ``set_attr`` *creates* a missing attribute on the outermost wrapper, where nothing reads it,
    so levels given to an env without the convention would be silently ignored; this check turns that into
    an error that says what to change.
    """
    base = envs.unwrapped
    try:
        base.get_attr(LEVEL_ATTR)
    except Exception as err:  # AttributeError, or whatever an async worker sends back for it
        raise ValueError(
            f"the sub-environments have no {LEVEL_ATTR!r} attribute ({type(err).__name__}: {err}); wrap each one "
            "in pathcl.integrations.StickyLevel in the vector env's factories (its reset must take "
            'options={"level": ...}), or give the env a settable, sticky `level` like pathcl/BipedalWalkerTerrain-v0'
        ) from None


def set_levels(envs: Any, levels: Sequence[Any]) -> None:
    """Assign ``levels[i]`` to sub-env ``i`` of a Gymnasium vector env (from each sub-env's next reset on).

    ``envs`` may be wrapped (``gymnasium.vector.VectorWrapper``); the levels go to the base Sync/Async
    vector env's ``set_attr("level", ...)``.

    Raises:
        ValueError: ``levels`` does not have one entry per sub-env.
    """
    levels = list(levels)
    if len(levels) != envs.num_envs:
        raise ValueError(f"levels must have one entry per sub-environment ({envs.num_envs}), got {len(levels)}")
    envs.unwrapped.set_attr(LEVEL_ATTR, levels)
