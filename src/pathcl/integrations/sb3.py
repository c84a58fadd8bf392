"""A Stable-Baselines3 callback that runs a pathcl curriculum in an on-policy algorithm (PPO, A2C).

Install the extra: ``pip install "pathcl[sb3]"``. Then::

    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from pathcl.integrations import StickyLevel
    from pathcl.integrations.sb3 import CurriculumCallback

    vec_env = make_vec_env(lambda: StickyLevel(MyLevelEnv()), n_envs=8)    # or the walker, sticky by itself
    curriculum = make_curriculum("path", family, batch_size=8, seed=0, **preset("minigrid", "path"))
    PPO("MlpPolicy", vec_env).learn(100_000, callback=CurriculumCallback(curriculum))

At each rollout start the callback takes ``curriculum.sample()``, gives sub-env ``b`` the level ``batch.levels[b]``
through SB3's per-env reset options (``VecEnv.set_options``; the sub-envs keep it across SB3's autoresets, see
:mod:`pathcl.integrations.levels`), resets the vector env and hands the new observations to the algorithm. Each
step it records the rewards, dones and the critic's values that SB3 computed; at rollout end it calls
``curriculum.update`` with per-slot mean returns, episode counts and the positive value loss (or MaxMC) of those
values, with the algorithm's own ``gamma`` and ``gae_lambda`` (:class:`~pathcl.integrations.RolloutFeedback`).
Under ``VecNormalize`` the returns are the original rewards' and the score uses the normalized ones the critic
learns.

Exploratory batches (``batch.train`` False: Robust PLR's new levels, ACCEL's edits) are scored but not trained on:
the callback skips the algorithm's next ``train()`` call (SB3 has no hook for it, so it shadows ``model.train``
for the duration of ``learn``). Their steps still count towards ``total_timesteps``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

try:
    from stable_baselines3.common.callbacks import BaseCallback
except ImportError as err:  # pragma: no cover - the test skips without SB3
    raise ImportError('pathcl.integrations.sb3 needs Stable-Baselines3: pip install "pathcl[sb3]"') from err

from pathcl.curricula.base import Curriculum
from pathcl.integrations.feedback import RolloutFeedback
from pathcl.integrations.levels import LEVEL_ATTR

__all__ = ["CurriculumCallback"]


class CurriculumCallback(BaseCallback):
    """Drive ``curriculum`` from an SB3 on-policy algorithm's rollouts (module docstring).

    Args:
        curriculum: a :class:`pathcl.curricula.Curriculum` with ``batch_size`` equal to the VecEnv's ``num_envs``.
        to_env: ``to_env(level) -> the reset option value``; default: the level itself.
        score: ``"pvl"`` (default) or ``"maxmc"``.
        gamma, gae_lambda: the score's GAE; default None: the algorithm's (``model.gamma``, ``model.gae_lambda``).
        aggregate: ``"steps"`` (default) or ``"episodes"`` (:func:`pathcl.scores.aggregate_per_slot`).
        train_exploratory: also take gradient steps on exploratory batches; default False (the paper's rule).
        verbose: SB3's verbosity; 1 logs the curriculum's numeric stats under ``curriculum/``.

    Attributes:
        feedback: the :class:`RolloutFeedback`, created when training starts (``feedback.last``: what the
            curriculum got last).
        skipped_updates: rollouts not trained on (exploratory batches).
    """

    def __init__(self, curriculum: Curriculum, *, to_env: Callable[[Any], Any] | None = None, score: str = "pvl",
                 gamma: float | None = None, gae_lambda: float | None = None, aggregate: str = "steps",
                 train_exploratory: bool = False, verbose: int = 0):
        super().__init__(verbose)
        if not isinstance(curriculum, Curriculum):
            raise ValueError(f"curriculum must be a pathcl.curricula.Curriculum, got {type(curriculum).__name__}")
        self.curriculum = curriculum
        self.to_env = to_env if to_env is not None else (lambda level: level)
        self._score, self._gamma, self._gae_lambda, self._aggregate = score, gamma, gae_lambda, aggregate
        self.train_exploratory = bool(train_exploratory)
        self.feedback: RolloutFeedback | None = None
        self.skipped_updates = 0
        self._values: list[np.ndarray] = []
        self._scaled: list[np.ndarray] = []
        self._skip_train = False

    # --- SB3 hooks ---------------------------------------------------------------------------------------
    def _init_callback(self) -> None:
        env = self.training_env
        if env.num_envs != self.curriculum.batch_size:
            raise ValueError(f"the VecEnv has {env.num_envs} environments but the curriculum's batch_size is "
                             f"{self.curriculum.batch_size}; make them equal (one level per environment)")
        if not hasattr(self.model, "rollout_buffer"):
            raise ValueError("CurriculumCallback needs an on-policy algorithm (PPO, A2C), got "
                             f"{type(self.model).__name__}")
        gamma = self.model.gamma if self._gamma is None else self._gamma
        gae_lambda = getattr(self.model, "gae_lambda", 1.0) if self._gae_lambda is None else self._gae_lambda
        self.feedback = RolloutFeedback(self.curriculum, score=self._score, gamma=float(gamma),
                                        gae_lambda=float(gae_lambda), aggregate=self._aggregate)

    def _on_training_start(self) -> None:
        # SB3 calls train() after each rollout; an exploratory batch must not move the policy
        original = type(self.model).train.__get__(self.model)

        def train() -> None:
            if self._skip_train:
                self._skip_train = False
                self.skipped_updates += 1
                return
            original()

        self.model.train = train

    def _on_training_end(self) -> None:
        self.model.__dict__.pop("train", None)  # back to the class's method (and picklable again)

    def _on_rollout_start(self) -> None:
        if self.feedback.active and self.feedback.num_steps:
            # the last rollout was cut short (a callback stopped learn()): its steps are still this batch's
            # feedback; without the last value, score it from returns (RolloutFeedback's fallback)
            self.feedback.finish()
        batch = self.feedback.begin()
        env = self.training_env
        env.set_options([{LEVEL_ATTR: self.to_env(level)} for level in batch.levels])
        self.model._last_obs = env.reset()  # every env starts the rollout on its level
        self.model._last_episode_starts = np.ones(env.num_envs, dtype=bool)
        self._values, self._scaled = [], []

    def _on_step(self) -> bool:
        rewards = np.array(self.locals["rewards"], dtype=np.float64)  # a copy: SB3 adds bootstraps afterwards
        original = self._original_reward()
        self.feedback.record(rewards if original is None else original, self.locals["dones"])
        self._scaled.append(rewards)
        self._values.append(_numpy(self.locals["values"]).reshape(-1))
        return True

    def _on_rollout_end(self) -> None:
        batch = self.feedback.batch
        values = np.stack(self._values)
        last_value = _numpy(self.locals["values"]).reshape(-1)  # SB3's V(s_T), computed before this hook
        scaled = np.stack(self._scaled) if self._original_reward() is not None else None
        self.feedback.finish(values=values, last_value=last_value, rewards=scaled)
        self._skip_train = not batch.train and not self.train_exploratory
        if self.verbose >= 1:
            for k, v in self.curriculum.stats().items():
                if isinstance(v, int | float | np.integer | np.floating) and not isinstance(v, bool):
                    self.logger.record(f"curriculum/{k}", float(v))

    # --- helpers -----------------------------------------------------------------------------------------
    def _original_reward(self) -> np.ndarray | None:
        """The VecNormalize's unnormalized rewards of the last step, or None without VecNormalize."""
        env = self.training_env
        while env is not None:
            if hasattr(env, "get_original_reward") and getattr(env, "norm_reward", False):
                return np.asarray(env.get_original_reward(), dtype=np.float64)
            env = getattr(env, "venv", None)
        return None


def _numpy(x: Any) -> np.ndarray:
    """A torch tensor (SB3's values) or array as a float64 numpy array."""
    if hasattr(x, "detach"):
        x = x.detach().cpu().numpy()
    return np.asarray(x, dtype=np.float64)
