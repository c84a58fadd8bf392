"""What a curriculum needs from one rollout of someone else's trainer: per-slot returns, episodes, scores.

:class:`RolloutFeedback` knows nothing of Gymnasium or SB3 (numpy and :mod:`pathcl.scores` only); the vector-env
wrapper (:mod:`pathcl.integrations.vector`) and the SB3 callback (:mod:`pathcl.integrations.sb3`) drive it::

    feedback = RolloutFeedback(curriculum, gamma=0.99, gae_lambda=0.95)
    batch = feedback.begin()                     # batch.levels: one per sub-env; batch.train
    for t in range(T):                           # the trainer steps its B sub-envs on batch.levels
        feedback.record(rewards_t, dones_t)      # (B,) each; dones = terminated | truncated
    feedback.finish(values=V, last_value=v_T)    # V: (T, B) critic values; calls curriculum.update

Slot ``b`` is sub-env ``b``: it plays ``batch.levels[b]`` for the whole rollout (the trainer resets every
sub-env onto its level at the start, and autoresets replay it), so everything it records belongs to that level.

Scores (``score=``), from the values the trainer passes to :meth:`finish`:

- ``"pvl"`` (default): positive value loss, ``mean_t max(A_t, 0)`` with GAE(``gamma``, ``gae_lambda``)
  (:func:`pathcl.scores.positive_value_loss`; PLR's and the paper's score). Needs ``last_value``.
- ``"maxmc"``: MaxMC, ``mean_t (R_max - V_t)``, with ``R_max`` the best return seen on the level, this rollout
  and earlier ones (:func:`pathcl.scores.max_mc`).

**Fallback without values** (``finish()`` with ``values=None``, e.g. a trainer without a critic): the score is
``R_max - R_mean``, the best return the level has given (this rollout's completed episodes and earlier
rollouts on the same level) minus the mean return of this rollout's completed episodes; 0 for a slot without a
completed episode. It is MaxMC with the critic's estimate of the policy's return replaced by a Monte Carlo one,
so it ranks levels the same way when the critic is accurate, but it is noisier (a single episode per rollout
gives 0 until the level has a history) - pass values when you have them.

Returns and episode counts are always the **raw** rewards' (what PATH's early-stop threshold ``eps_es`` is
in); a trainer whose critic learns scaled rewards passes those as ``finish(rewards=...)`` for the score.
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Any

import numpy as np

from pathcl.curricula.base import Batch, Curriculum, check_choice, check_number, level_key
from pathcl.scores import AGGREGATES, SlotScores, episode_returns, slot_scores

__all__ = ["RolloutFeedback", "SCORES"]

SCORES = ("pvl", "maxmc")


class RolloutFeedback:
    """Collect one rollout's per-slot numbers and hand them to ``curriculum.update`` (see the module docstring).

    Args:
        curriculum: any :class:`pathcl.curricula.Curriculum`; its ``batch_size`` is the number of sub-envs B.
        score: ``"pvl"`` (default) or ``"maxmc"``; used when :meth:`finish` gets values.
        gamma: discount of the score's GAE, default 0.99 (CleanRL's and SB3's PPO default); pass your
            trainer's.
        gae_lambda: GAE lambda, default 0.95 (same defaults).
        aggregate: per-slot average of the per-step score, ``"steps"`` (default) or ``"episodes"``
            (:func:`pathcl.scores.aggregate_per_slot`).
        max_history: how many levels' best returns are remembered for MaxMC and the fallback, default
            10000 (least recently seen are forgotten first, so an endless stream of DR levels stays bounded).
    """

    def __init__(self, curriculum: Curriculum, *, score: str = "pvl", gamma: float = 0.99, gae_lambda: float = 0.95,
                 aggregate: str = "steps", max_history: int = 10_000):
        if not isinstance(curriculum, Curriculum):
            raise ValueError(f"curriculum must be a pathcl.curricula.Curriculum, got {type(curriculum).__name__}")
        self.curriculum = curriculum
        self.num_envs = curriculum.batch_size
        self.score = check_choice("score", score, SCORES)
        self.gamma = check_number("gamma", gamma, low=0.0, high=1.0)
        self.gae_lambda = check_number("gae_lambda", gae_lambda, low=0.0, high=1.0)
        self.aggregate = check_choice("aggregate", aggregate, AGGREGATES)
        self.max_history = check_number("max_history", max_history, low=0, integer=True)
        self._best: OrderedDict[Any, float] = OrderedDict()
        self._batch: Batch | None = None
        self._rewards: list[np.ndarray] = []
        self._dones: list[np.ndarray] = []
        self._skips: list[np.ndarray] = []
        #: the numbers of the last finished rollout (what ``curriculum.update`` got), or None
        self.last: SlotScores | None = None

    # --- state ---------------------------------------------------------------------------------------
    @property
    def active(self) -> bool:
        """Whether a rollout is under way (between :meth:`begin` and :meth:`finish`)."""
        return self._batch is not None

    @property
    def batch(self) -> Batch | None:
        """The batch of the rollout under way (``batch.train``: take a gradient step on it), or None."""
        return self._batch

    @property
    def num_steps(self) -> int:
        """Vector steps recorded in the rollout under way."""
        return len(self._rewards)

    # --- the rollout -----------------------------------------------------------------------------------
    def begin(self) -> Batch:
        """Start a rollout: ``curriculum.sample()``; the caller puts ``batch.levels[b]`` on sub-env ``b``."""
        if self._batch is not None:
            raise RuntimeError("begin() called during a rollout; call finish() first (the curriculum needs the "
                               "feedback of every batch it samples)")
        self._batch = self.curriculum.sample()
        self._rewards, self._dones, self._skips = [], [], []
        return self._batch

    def record(self, rewards: Any, dones: Any, skip: Any = None) -> None:
        """Record one vector step.

        Args:
            rewards: (B,) rewards of the step (raw: returns are reported in these units).
            dones: (B,) the step ended an episode (``terminated | truncated``).
            skip: optional (B,) bool: the step belongs to no episode (the reset step of Gymnasium's
                ``NEXT_STEP`` autoreset, whose action is ignored); such steps are left out of returns and scores.
        """
        if self._batch is None:
            raise RuntimeError("record() outside a rollout; call begin() first")
        b = self.num_envs
        r = np.array(rewards, dtype=np.float64).reshape(-1)  # a copy: SB3 edits its rewards array afterwards
        d = np.array(dones, dtype=bool).reshape(-1)
        s = np.zeros(b, dtype=bool) if skip is None else np.array(skip, dtype=bool).reshape(-1)
        for name, arr in (("rewards", r), ("dones", d), ("skip", s)):
            if arr.shape != (b,):
                raise ValueError(f"{name} must have shape ({b},) (one value per sub-environment), got {arr.shape}")
        self._rewards.append(r)
        self._dones.append(d)
        self._skips.append(s)

    def finish(self, values: Any = None, last_value: Any = None, rewards: Any = None) -> SlotScores:
        """End the rollout: compute per-slot returns, episodes and scores and call ``curriculum.update``.

        Args:
            values: (T, B) critic values ``V(s_t)`` of the recorded steps (T = :attr:`num_steps`), or None for
                the fallback score (module docstring).
            last_value: (B,) ``V(s_T)`` after the last step; required for ``score="pvl"`` with values.
            rewards: optional (T, B) rewards for the score in the critic's units (e.g. normalized); default:
                the recorded raw rewards.

        Returns:
            The :class:`~pathcl.scores.SlotScores` given to the curriculum (also kept as :attr:`last`).
        """
        if self._batch is None:
            raise RuntimeError("finish() outside a rollout; call begin() first")
        num_t, b = self.num_steps, self.num_envs
        if num_t == 0:
            raise RuntimeError("finish() before any step was recorded; step the environments first")
        raw = np.stack(self._rewards)
        dones = np.stack(self._dones)
        skips = np.stack(self._skips)
        keep = [~skips[:, i] for i in range(b)]
        mean_return, episodes, best_now = np.zeros(b), np.zeros(b, dtype=np.int64), np.full(b, -np.inf)
        for i in range(b):
            mean_return[i], episodes[i], best_now[i] = episode_returns(raw[keep[i], i], dones[keep[i], i])
        keys = [level_key(self.curriculum.family, lv) for lv in self._batch.levels]
        best_before = np.array([self._best.get(k, -np.inf) for k in keys])

        if values is None:
            if last_value is not None or rewards is not None:
                raise ValueError("last_value and rewards are only used with values; pass values=(T, B) as well")
            best = np.fmax(best_before, best_now)
            scores = np.where(episodes > 0, best - mean_return, 0.0)
        else:
            values = self._check("values", values, (num_t, b))
            score_rewards = raw if rewards is None else self._check("rewards", rewards, (num_t, b))
            if last_value is None and self.score == "pvl":
                raise ValueError('last_value (B,) is required for score="pvl" (the bootstrap V(s_T) of GAE)')
            last = np.zeros(b) if last_value is None else self._check("last_value", last_value, (b,))
            scores = np.zeros(b)
            for i in range(b):  # per slot, so that skipped (NEXT_STEP reset) steps drop out of the trajectory
                k = keep[i]
                scores[i] = slot_scores(
                    score_rewards[k, i], values[k, i], dones[k, i], last[i], gamma=self.gamma,
                    gae_lambda=self.gae_lambda, score=self.score, aggregate=self.aggregate,
                    max_return=best_before[i:i + 1] if self.score == "maxmc" else None,
                ).scores[0]

        batch = self._batch
        self.curriculum.update(batch, returns=mean_return, scores=scores, episodes=episodes)
        self._batch = None
        for k, now in zip(keys, best_now, strict=True):
            self._remember(k, now)
        self.last = SlotScores(scores, mean_return, episodes, best_now)
        return self.last

    # --- helpers ---------------------------------------------------------------------------------------
    @staticmethod
    def _check(name: str, value: Any, shape: tuple[int, ...]) -> np.ndarray:
        arr = np.asarray(value, dtype=np.float64)
        if arr.shape == (*shape, 1):
            arr = arr[..., 0]  # a trailing unit axis, e.g. SB3's (B, 1) values
        if arr.shape != shape:
            raise ValueError(f"{name} must have shape {shape} (steps x sub-environments), got {np.shape(value)}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} must be finite")
        return arr

    def _remember(self, key: Any, best: float) -> None:
        if not np.isfinite(best) or self.max_history == 0:
            return
        old = self._best.pop(key, -np.inf)
        self._best[key] = max(old, float(best))
        while len(self._best) > self.max_history:
            self._best.popitem(last=False)
