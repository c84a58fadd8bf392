"""A Gymnasium vector-env wrapper that runs a pathcl curriculum inside any training loop.

::

    envs = CurriculumVectorEnv(gymnasium.vector.SyncVectorEnv([make_env] * B), curriculum)
    for iteration in range(num_iterations):
        obs, info = envs.start_rollout()             # curriculum.sample(); sub-env b resets onto batch.levels[b]
        for t in range(T):
            action, value = policy(obs)              # the trainer's own policy and critic
            obs, reward, terminated, truncated, info = envs.step(action)
            ...                                       # store value[t] with the trainer's buffer
        envs.end_rollout(values=V, last_value=v_T)   # (T, B) and (B,): regret score -> curriculum.update
        if envs.batch.train:                         # Robust PLR / ACCEL exploratory batches: no gradient step
            ppo_update(...)

The sub-envs follow :mod:`pathcl.integrations.levels`: a ``level`` attribute, kept across autoresets (the walker
does natively; wrap any env whose ``reset`` takes ``options={"level": ...}`` in
:class:`~pathcl.integrations.levels.StickyLevel`). Each rollout starts with a reset of every sub-env, so each slot's
numbers belong to its level only (an episode that the previous rollout cut off is not continued, as in pathcl's
own trainers).

Per-slot returns, episode counts and the score are :class:`~pathcl.integrations.feedback.RolloutFeedback`'s; the
score comes from the values the trainer passes to :meth:`CurriculumVectorEnv.end_rollout` (positive value loss or
MaxMC), or from returns alone when it passes none (the documented fallback there). Wrap the base vector env
directly, inside any reward-normalizing wrapper, so that the recorded returns are the raw ones; pass the
normalized rewards as ``end_rollout(rewards=...)`` when the critic learns those.

Both of Gymnasium's autoreset modes that step every sub-env are supported: ``SAME_STEP`` (the reset observation
comes with the last step) and ``NEXT_STEP`` (the default; the step after an episode's end only resets, and is
left out of returns and scores). ``DISABLED`` is rejected: the wrapper cannot know when the trainer resets.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv, VectorWrapper

from pathcl.curricula.base import Batch, Curriculum
from pathcl.integrations.feedback import RolloutFeedback
from pathcl.integrations.levels import LEVEL_ATTR, check_level_attribute, set_levels
from pathcl.scores import SlotScores

__all__ = ["CurriculumVectorEnv"]

_SUPPORTED = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)


class CurriculumVectorEnv(VectorWrapper):
    """Assign a curriculum's levels to a vector env's sub-envs and feed the rollouts back (module docstring).

    Args:
        env: a Gymnasium vector env of ``curriculum.batch_size`` sub-envs that follow the level convention.
        curriculum: the :class:`pathcl.curricula.Curriculum` to drive.
        to_env: ``to_env(level) -> what the sub-env's level attribute takes``; default: the level itself
            (the walker takes :class:`~pathcl.envs.bipedal.WalkerLevel`; ``family.encode`` gives JSON data).
        score, gamma, gae_lambda, aggregate, max_history: as :class:`RolloutFeedback` (``"pvl"``, 0.99, 0.95,
            ``"steps"``, 10000); pass the trainer's ``gamma`` and ``gae_lambda``.

    Attributes:
        feedback: the :class:`RolloutFeedback` (``feedback.last``: what the curriculum got last).

    Raises:
        ValueError: the sizes differ, the autoreset mode is ``DISABLED``, or the sub-envs have no ``level``.
    """

    def __init__(self, env: VectorEnv, curriculum: Curriculum, *, to_env: Callable[[Any], Any] | None = None,
                 score: str = "pvl", gamma: float = 0.99, gae_lambda: float = 0.95, aggregate: str = "steps",
                 max_history: int = 10_000):
        super().__init__(env)
        self.feedback = RolloutFeedback(curriculum, score=score, gamma=gamma, gae_lambda=gae_lambda,
                                        aggregate=aggregate, max_history=max_history)
        if env.num_envs != curriculum.batch_size:
            raise ValueError(f"the vector env has {env.num_envs} sub-environments but the curriculum's batch_size is "
                             f"{curriculum.batch_size}; make them equal (one level per sub-environment)")
        mode = env.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP)
        mode = mode if isinstance(mode, AutoresetMode) else AutoresetMode(mode)
        if mode not in _SUPPORTED:
            raise ValueError(f"autoreset_mode must be one of {', '.join(m.name for m in _SUPPORTED)}, got {mode.name}")
        self.autoreset_mode = mode
        check_level_attribute(env)
        self.to_env = to_env if to_env is not None else (lambda level: level)
        self._resetting = np.zeros(env.num_envs, dtype=bool)  # NEXT_STEP: the next step of these only resets

    @property
    def curriculum(self) -> Curriculum:
        return self.feedback.curriculum

    @property
    def batch(self) -> Batch | None:
        """The batch of the rollout under way (``batch.train``, ``batch.levels``), or None between rollouts."""
        return self.feedback.batch

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        """Reset every sub-env. ``options={"level": [one level per sub-env]}`` assigns those levels first
        (:func:`~pathcl.integrations.levels.set_levels`); other options go to every sub-env.

        Raises:
            RuntimeError: during a rollout (its episodes would be cut): call :meth:`end_rollout` first.
        """
        if self.feedback.active:
            raise RuntimeError("reset() during a rollout would cut its episodes; call end_rollout() first (each "
                               "start_rollout() resets the sub-environments itself)")
        if options is not None and LEVEL_ATTR in options:
            options = dict(options)
            set_levels(self.env, [self.to_env(lv) for lv in options.pop(LEVEL_ATTR)])
        return self._reset(seed, options or None)

    def start_rollout(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        """``curriculum.sample()``, put ``batch.levels[b]`` on sub-env ``b``, reset all; returns ``(obs, info)``.

        ``seed`` / ``options`` go to the vector env's ``reset`` (options must not hold ``"level"``).
        """
        if options is not None and LEVEL_ATTR in options:
            raise ValueError('start_rollout() takes its levels from the curriculum; options must not hold "level"')
        batch = self.feedback.begin()
        set_levels(self.env, [self.to_env(lv) for lv in batch.levels])
        return self._reset(seed, options)

    def step(self, actions: Any):
        obs, rewards, terminated, truncated, info = self.env.step(actions)
        dones = np.logical_or(terminated, truncated)
        if self.feedback.active:
            skip = self._resetting if self.autoreset_mode == AutoresetMode.NEXT_STEP else None
            self.feedback.record(rewards, dones, skip=skip)
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            self._resetting = dones.astype(bool)
        return obs, rewards, terminated, truncated, info

    def end_rollout(self, values: Any = None, last_value: Any = None, rewards: Any = None) -> SlotScores:
        """Score the rollout and call ``curriculum.update`` (:meth:`RolloutFeedback.finish`, same arguments).

        ``values``: (T, B) critic values of the T steps since :meth:`start_rollout`; ``last_value``: (B,) values of
        the observations the last step returned; None for both: the fallback score from returns alone.
        """
        return self.feedback.finish(values=values, last_value=last_value, rewards=rewards)

    def _reset(self, seed, options):
        out = self.env.reset(seed=seed, options=options)
        self._resetting = np.zeros(self.num_envs, dtype=bool)
        return out
