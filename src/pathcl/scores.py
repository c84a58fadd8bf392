"""Regret scores on rollout arrays (numpy only; the JAX twin lives in :mod:`pathcl.agents.ppo`).

Array conventions (the same as the trainer's, time-major):

- ``rewards[t, b]``: reward received after the action at step ``t`` of worker ``b``;
- ``values[t, b]``: the critic's ``V(s_t)`` *before* that action;
- ``dones[t, b]``: the step ``t`` ended an episode (goal reached or time limit); the environment then
  auto-resets, so ``s_{t+1}`` is the first state of the next episode of the *same* level;
- ``last_value[b]``: ``V(s_T)``, the critic on the state after the last step (the bootstrap for an
  episode that the rollout cuts off).

A 1-D trajectory (shape ``(T,)``, scalar ``last_value``) is accepted everywhere and treated as one worker.

Definitions
-----------
TD error and GAE (Schulman et al. 2016), with a done cutting both the bootstrap and the recursion::

    delta_t = r_t + gamma * V_{t+1} * (1 - d_t) - V_t          (V_T := last_value)
    A_t     = delta_t + gamma * lambda * (1 - d_t) * A_{t+1}    (A_T := 0)

The time-limit end of an episode is treated as terminal, as in dcd and JaxUED.

Positive value loss (PLR's score; the paper's Section 3.2 ``S(theta)``)::

    S(theta) = 1/T * sum_t max(A_t, 0)

The *per-slot aggregate* (each worker runs one slot's level for the whole rollout, possibly for several
episodes) has two modes, ``aggregate=``:

- ``"steps"`` (default): the mean of ``max(A_t, 0)`` over **all** T steps of the worker's rollout. Episode
  boundaries only enter through GAE (``(1 - d_t)`` resets the recursion); the unfinished last episode is
  included, its advantages bootstrapped from ``last_value``. This is the paper's formula taken literally
  with T the rollout length, and it equals the step-weighted mean of the per-episode scores (the unfinished
  tail included). It is always defined, also when a rollout is shorter than an episode.
- ``"episodes"``: JaxUED/minimax ``positive_value_loss``: each **completed** episode's time-average of
  ``max(A_t, 0)``, then the unweighted mean over completed episodes; the unfinished tail is dropped. A slot
  with no completed episode falls back to the ``"steps"`` value (JaxUED returns ``-inf`` there; a finite
  number keeps the curricula's rank/softmax arithmetic simple).

Neither is dcd's rule. dcd (``level_replay/level_sampler.py``: ``_update_with_rollouts``,
``_partial_update_seed_score``, ``after_update``; ``level_replay_alpha = 1``) scores each completed episode
by its own mean of ``max(A_t, 0)`` and *overwrites* the level's score with it, so after a rollout the level
holds the score of its last completed episode; the running mean in ``_partial_update_seed_score`` only merges
the pieces of *one* episode that spans two rollouts, and at the end of an update the unfinished tail's
partial score (when non-zero) is written the same way. The three rules agree for a slot that plays exactly
one whole episode; they differ in how they weigh several episodes of one rollout (``episodes_per_slot`` in
the trainers' metrics says how many there are) and the cut-off tail. pathcl keeps ``"steps"`` as the default
because it is the paper's formula (Section 3.2: ``1/T sum_t``), not dcd's.

MaxMC (Jiang et al. 2021, "Replay-guided adversarial environment design")::

    per-step  m_t = R_max - V_t

where ``R_max`` is the highest (undiscounted) episodic return seen on the level: the maximum over the
rollout's completed episodes, and over ``max_return`` (a history kept by the caller, e.g. the curriculum)
when given. dcd keeps that maximum per level across the whole run. A slot that has seen no completed
episode at all has ``R_max = 0`` (the return of failing the maze). The per-slot aggregate is as above.

Episode statistics: ``mean_return[b]`` is the mean undiscounted return of the episodes that **completed**
inside the rollout (0.0 where none did) and ``episodes[b]`` their count; this is ``R-bar_theta`` and
``K_theta`` of the paper's early-stop rule (Section 3.1).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

__all__ = [
    "SlotScores",
    "gae",
    "positive_value_loss",
    "max_mc",
    "episode_returns",
    "aggregate_per_slot",
    "slot_scores",
    "masked_slot_scores",
    "episode_segments",
    "gae_vectorised",
    "PositiveValueLoss",
    "MaxMC",
    "AGGREGATES",
]

AGGREGATES = ("steps", "episodes")


class SlotScores(NamedTuple):
    """Per-slot numbers handed to ``curriculum.update``; every field has shape ``(B,)``.

    Fields:
        scores: the regret score of each slot's level (float64).
        mean_return: mean undiscounted return over the episodes completed in the rollout; 0 where none.
        episodes: number of completed episodes (int64).
        max_return: the highest completed-episode return in the rollout; ``-inf`` where none completed.
    """

    scores: np.ndarray
    mean_return: np.ndarray
    episodes: np.ndarray
    max_return: np.ndarray

    @property
    def returns(self) -> np.ndarray:
        """``mean_return`` under the name ``curriculum.update`` takes it (``returns=``)."""
        return self.mean_return

    def update_kwargs(self) -> dict[str, np.ndarray]:
        """``{"returns", "scores", "episodes"}``: ``curriculum.update(batch, **slot_scores.update_kwargs())``."""
        return {"returns": self.mean_return, "scores": self.scores, "episodes": self.episodes}


def _as_2d(rewards, values, dones, last_value):
    """Cast to float64/bool (T, B) arrays; remember whether the input was one 1-D trajectory."""
    rewards = np.asarray(rewards, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    dones = np.asarray(dones).astype(bool)
    squeeze = rewards.ndim == 1
    if squeeze:
        rewards, values, dones = rewards[:, None], values[:, None], dones[:, None]
    if rewards.ndim != 2 or values.shape != rewards.shape or dones.shape != rewards.shape:
        raise ValueError(
            "rewards, values and dones must share one shape (T,) or (T, B); got "
            f"{rewards.shape}, {values.shape}, {dones.shape}"
        )
    if last_value is None:
        last = None
    else:
        last = np.asarray(last_value, dtype=np.float64).reshape(-1)
        if last.shape != (rewards.shape[1],):
            raise ValueError(f"last_value must have shape ({rewards.shape[1]},), got {np.shape(last_value)}")
    return rewards, values, dones, last, squeeze


def _restore(x: np.ndarray, squeeze: bool) -> np.ndarray:
    return x[:, 0] if squeeze else x


def gae(rewards, values, dones, last_value, gamma: float, gae_lambda: float) -> np.ndarray:
    """Generalized advantage estimates ``A_t``, same shape as ``rewards`` (see module docstring)."""
    r, v, d, last, squeeze = _as_2d(rewards, values, dones, last_value)
    not_done = 1.0 - d.astype(np.float64)
    adv = np.zeros_like(r)
    running = np.zeros(r.shape[1])
    next_value = last
    for t in range(r.shape[0] - 1, -1, -1):
        delta = r[t] + gamma * next_value * not_done[t] - v[t]
        running = delta + gamma * gae_lambda * not_done[t] * running
        adv[t] = running
        next_value = v[t]
    return _restore(adv, squeeze)


def gae_vectorised(rewards, values, dones, last_value, gamma: float, gae_lambda: float) -> np.ndarray:
    """:func:`gae` on ``(T, B)`` arrays in blocks of time instead of one Python step per ``t``.

    Within a block of ``L`` steps, ``A_t = sum_k (gamma lambda)^(k - t) delta_k`` over the rest of ``t``'s
    episode in the block is a reversed cumulative sum of ``(gamma lambda)^k delta_k`` divided by
    ``(gamma lambda)^t``, cut at the next done, plus the carried ``A`` of the next block where no done
    intervenes. ``L`` keeps ``(gamma lambda)^L >= 1e-4`` (one block for T <= 150 at gamma 0.99, lambda 0.95),
    so the rescaling costs at most 4 of float64's 16 digits; it agrees with :func:`gae` to about 1e-12 of the
    TD errors' scale (tested). Cost: a dozen array operations per block instead of four per step.
    """
    r, v, d, last, squeeze = _as_2d(rewards, values, dones, last_value)
    num_t, num_b = r.shape
    not_done = 1.0 - d
    next_value = np.empty_like(v)
    next_value[:-1] = v[1:]
    next_value[-1] = last
    delta = r + gamma * next_value * not_done - v
    g = gamma * gae_lambda
    if g == 0.0:
        return _restore(delta, squeeze)
    block = num_t if g >= 1.0 else max(1, min(num_t, int(np.log(1e-4) / np.log(g))))
    adv = np.empty_like(delta)
    carry = np.zeros(num_b)
    cols = np.arange(num_b)
    for end in range(num_t, 0, -block):
        start = max(0, end - block)
        n = end - start
        power, rest = _powers(g, n)
        weighted = delta[start:end] * power
        prefix = np.cumsum(weighted, axis=0)
        tail_sum = np.empty((n + 1, num_b))  # tail_sum[j] = sum over j' >= j of power * delta; row n: 0
        tail_sum[0] = prefix[-1]
        tail_sum[1:] = prefix[-1] - prefix
        tail_sum[n] = 0.0
        idx = np.where(d[start:end], _arange_col(n), n)
        next_done = np.minimum.accumulate(idx[::-1], axis=0)[::-1]  # first done at or after j; n if none
        np.minimum(next_done + 1, n, out=idx)
        a = (tail_sum[:n] - tail_sum.ravel()[idx * num_b + cols]) / power
        a += (next_done == n) * rest * carry
        adv[start:end] = a
        carry = a[0]
    return _restore(adv, squeeze)


@functools.lru_cache(maxsize=64)
def _powers(g: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``(g^k, g^(n - k))`` for k = 0..n-1 as read-only (n, 1) columns (cached: the same per rollout length)."""
    k = np.arange(n, dtype=np.float64)[:, None]
    out = (g ** k, g ** (n - k))
    for a in out:
        a.setflags(write=False)
    return out


@functools.lru_cache(maxsize=64)
def _arange_col(n: int) -> np.ndarray:
    out = np.arange(n)[:, None]
    out.setflags(write=False)
    return out


def _completed_returns(r: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`episode_returns` of ``(T, B)`` arrays without a loop over T: ``(mean_return, episodes, max_return)``."""
    num_b = r.shape[1]
    count = d.sum(axis=0)
    if not count.any():
        return np.zeros(num_b), count.astype(np.int64), np.full(num_b, -np.inf)
    c = np.cumsum(r, axis=0)
    cols, steps = np.nonzero(d.T)  # the dones, column by column, in time order
    at = c[steps, cols]  # cumulative return at each done
    episode = at.copy()
    same = cols[1:] == cols[:-1]
    episode[1:] -= np.where(same, at[:-1], 0.0)  # minus the cumulative return at the column's previous done
    starts = np.flatnonzero(np.concatenate(([True], ~same)))
    best = np.full(num_b, -np.inf)
    best[cols[starts]] = np.maximum.reduceat(episode, starts)
    total = np.zeros(num_b)
    total[cols[starts]] = np.add.reduceat(episode, starts)
    return total / np.maximum(count, 1), count.astype(np.int64), best


def positive_value_loss(rewards, values, dones, last_value, gamma: float, gae_lambda: float) -> np.ndarray:
    """Per-step positive value loss ``max(A_t, 0)``; average it with :func:`aggregate_per_slot`."""
    return np.maximum(gae(rewards, values, dones, last_value, gamma, gae_lambda), 0.0)


def episode_returns(rewards, dones) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(mean_return, episodes, max_return)`` per worker over the episodes completed in the rollout.

    ``mean_return`` is 0.0 and ``max_return`` is ``-inf`` for a worker with no completed episode; the
    unfinished tail after the last done is ignored. A 1-D input gives 0-d results.
    """
    r, _, d, _, squeeze = _as_2d(rewards, rewards, dones, None)
    num_t, num_b = r.shape
    total = np.zeros(num_b)
    best = np.full(num_b, -np.inf)
    count = np.zeros(num_b, dtype=np.int64)
    running = np.zeros(num_b)
    for t in range(num_t):
        running = running + r[t]
        total = np.where(d[t], total + running, total)
        best = np.where(d[t], np.maximum(best, running), best)
        count = count + d[t]
        running = np.where(d[t], 0.0, running)
    mean = total / np.maximum(count, 1)
    if squeeze:
        return mean[0], count[0], best[0]
    return mean, count, best


def max_mc(rewards, values, dones, max_return=None) -> np.ndarray:
    """Per-step MaxMC regret ``R_max - V_t`` (see module docstring for ``R_max``).

    Args:
        max_return: optional ``(B,)`` (or scalar for 1-D input) highest return seen on each level before this
            rollout; ``-inf`` or NaN entries mean "none yet".
    """
    r, v, d, _, squeeze = _as_2d(rewards, values, dones, None)
    _, _, best = episode_returns(r, d)
    if max_return is not None:
        prior = np.asarray(max_return, dtype=np.float64).reshape(-1)
        if prior.shape != best.shape:
            raise ValueError(f"max_return must have shape {best.shape}, got {np.shape(max_return)}")
        best = np.fmax(best, np.where(np.isnan(prior), -np.inf, prior))
    best = np.where(np.isfinite(best), best, 0.0)
    return _restore(best[None, :] - v, squeeze)


def aggregate_per_slot(per_step, dones, aggregate: str = "steps") -> np.ndarray:
    """Average a per-step score over each worker's rollout (modes in the module docstring).

    Args:
        per_step: ``(T, B)`` (or ``(T,)``) per-step scores, e.g. from :func:`positive_value_loss`.
        dones: episode ends, same shape.
        aggregate: ``"steps"`` (default) or ``"episodes"``.

    Returns:
        ``(B,)`` float64 scores (0-d for 1-D input).
    """
    if aggregate not in AGGREGATES:
        raise ValueError(f"aggregate must be one of {AGGREGATES}, got {aggregate!r}")
    x, _, d, _, squeeze = _as_2d(per_step, per_step, dones, None)
    over_steps = x.mean(axis=0)
    if aggregate == "steps":
        return over_steps[0] if squeeze else over_steps
    num_t, num_b = x.shape
    episode_sum = np.zeros(num_b)
    count = np.zeros(num_b, dtype=np.int64)
    running = np.zeros(num_b)
    length = np.zeros(num_b)
    for t in range(num_t):
        running = running + x[t]
        length = length + 1
        episode_sum = np.where(d[t], episode_sum + running / length, episode_sum)
        count = count + d[t]
        running = np.where(d[t], 0.0, running)
        length = np.where(d[t], 0.0, length)
    out = np.where(count > 0, episode_sum / np.maximum(count, 1), over_steps)
    return out[0] if squeeze else out


def slot_scores(
    rewards,
    values,
    dones,
    last_value,
    *,
    gamma: float,
    gae_lambda: float,
    score: str = "pvl",
    aggregate: str = "steps",
    max_return=None,
) -> SlotScores:
    """All per-slot numbers a curriculum needs from one rollout of ``(T, B)`` arrays.

    Args:
        gamma, gae_lambda: GAE parameters (Table ``tab:hyperparams``, MiniGrid: 0.995 and 0.95).
        score: ``"pvl"`` (positive value loss, the paper's scoring function) or ``"maxmc"``.
        aggregate: ``"steps"`` (default) or ``"episodes"``; see the module docstring.
        max_return: MaxMC's per-level return history (ignored for ``"pvl"``).
    """
    if score == "pvl":
        per_step = positive_value_loss(rewards, values, dones, last_value, gamma, gae_lambda)
    elif score == "maxmc":
        per_step = max_mc(rewards, values, dones, max_return)
    else:
        raise ValueError(f"score must be 'pvl' or 'maxmc', got {score!r}")
    scores = aggregate_per_slot(per_step, dones, aggregate)
    mean_return, episodes, best = episode_returns(rewards, dones)
    return SlotScores(
        np.atleast_1d(scores), np.atleast_1d(mean_return), np.atleast_1d(episodes), np.atleast_1d(best)
    )


@dataclass(frozen=True)
class PositiveValueLoss:
    """The paper's regret proxy ``S(theta)`` as a callable on rollout arrays.

    Attributes:
        gamma: discount, default 0.995 (Table ``tab:hyperparams``, MiniGrid column).
        gae_lambda: GAE lambda, default 0.95 (same table).
        aggregate: per-slot aggregation, ``"steps"`` (default) or ``"episodes"`` (module docstring).
    """

    gamma: float = 0.995
    gae_lambda: float = 0.95
    aggregate: str = "steps"

    def __call__(self, rewards, values, dones, last_value) -> SlotScores:
        return slot_scores(
            rewards, values, dones, last_value, gamma=self.gamma, gae_lambda=self.gae_lambda,
            score="pvl", aggregate=self.aggregate,
        )


@dataclass(frozen=True)
class MaxMC:
    """MaxMC regret (mean over steps of ``R_max - V_t``) as a callable on rollout arrays.

    Attributes:
        aggregate: per-slot aggregation, ``"steps"`` (default) or ``"episodes"``.
    """

    aggregate: str = "steps"

    def __call__(self, rewards, values, dones, last_value=None, max_return=None) -> SlotScores:
        return slot_scores(
            rewards, values, dones, last_value, gamma=1.0, gae_lambda=1.0, score="maxmc",
            aggregate=self.aggregate, max_return=max_return,
        )


def episode_segments(x, dones) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-episode sums of ``x`` along time, without a Python loop (cumulative sums over ``(T, B)``).

    Args:
        x: ``(T, B)`` per-step numbers (e.g. rewards, with skipped steps already zeroed).
        dones: ``(T, B)`` bool, the step ended an episode.

    Returns:
        ``(at_done, first, tail)``: ``at_done[t, b]`` is the sum of ``x[:, b]`` over the episode that ends at
        step ``t`` (from the step after the previous done, or from step 0) and 0 where ``dones[t, b]`` is False;
        ``first[t, b]`` marks each column's first done (the episode that began before the rollout, if any);
        ``tail[b]`` is the sum after the column's last done (the whole column where it has none).
    """
    x = np.asarray(x, dtype=np.float64)
    d = np.asarray(dones, dtype=bool)
    num_t, num_b = x.shape
    c = np.cumsum(x, axis=0)
    t_idx = np.arange(num_t)[:, None]
    last_done = np.maximum.accumulate(np.where(d, t_idx, -1), axis=0)  # latest done at or before t
    prev = np.empty_like(last_done)
    prev[0] = -1
    prev[1:] = last_done[:-1]  # latest done strictly before t
    base = np.where(prev >= 0, np.take_along_axis(c, np.maximum(prev, 0), axis=0), 0.0)
    at_done = np.where(d, c - base, 0.0)
    first = d & (prev < 0)
    end = last_done[-1]
    tail = c[-1] - np.where(end >= 0, c[np.maximum(end, 0), np.arange(num_b)], 0.0)
    return at_done, first, tail


def masked_slot_scores(
    rewards,
    values,
    dones,
    last_value,
    *,
    gamma: float,
    gae_lambda: float,
    score: str = "pvl",
    aggregate: str = "steps",
    max_return=None,
    skip=None,
) -> SlotScores:
    """:func:`slot_scores` of every worker's trajectory with its ``skip`` steps removed, vectorised over ``(T, B)``.

    Equal to calling :func:`slot_scores` once per worker ``b`` on ``rewards[~skip[:, b], b]`` (and the same rows
    of ``values`` and ``dones``), which is what it is tested against. A skipped step is Gymnasium's ``NEXT_STEP``
    reset step: it follows a done, so neither the TD error nor the GAE recursion of any kept step reaches it
    (the done before it cuts both) and dropping it is a mask on the per-step score; a skip not right after a done
    would be a trajectory with a hole, which this function does not check. ``skip=None``: :func:`slot_scores`.

    Cost: a few array operations on ``(T, B)`` (:func:`gae_vectorised`, cumulative sums for the per-episode
    numbers); calling :func:`slot_scores` once per worker costs ``B`` Python passes over T.
    """
    if aggregate not in AGGREGATES:
        raise ValueError(f"aggregate must be one of {AGGREGATES}, got {aggregate!r}")
    r, v, d, last, squeeze = _as_2d(rewards, values, dones, last_value)
    if squeeze:
        raise ValueError("masked_slot_scores takes (T, B) arrays; use slot_scores for one trajectory")
    skip = None if skip is None else np.asarray(skip, dtype=bool)
    if skip is not None and skip.shape != r.shape:
        raise ValueError(f"skip must have shape {r.shape}, got {skip.shape}")
    if skip is not None and not skip.any():
        skip = None
    k = None if skip is None else (~skip).astype(np.float64)
    mean_return, count, best = _completed_returns(r if k is None else r * k, d)
    if score == "pvl":
        if last is None:
            raise ValueError('last_value is required for score="pvl"')
        per_step = np.maximum(gae_vectorised(r, v, d, last, gamma, gae_lambda), 0.0)
    elif score == "maxmc":
        r_max = best
        if max_return is not None:
            prior = np.asarray(max_return, dtype=np.float64).reshape(-1)
            if prior.shape != best.shape:
                raise ValueError(f"max_return must have shape {best.shape}, got {np.shape(max_return)}")
            r_max = np.fmax(best, np.where(np.isnan(prior), -np.inf, prior))
        per_step = np.where(np.isfinite(r_max), r_max, 0.0)[None, :] - v
    else:
        raise ValueError(f"score must be 'pvl' or 'maxmc', got {score!r}")
    if k is None:
        over_steps = per_step.mean(axis=0)
    else:
        per_step = per_step * k
        over_steps = per_step.sum(axis=0) / np.maximum(k.sum(axis=0), 1.0)
    if aggregate == "steps":
        scores = over_steps
    else:
        sum_at, _, _ = episode_segments(per_step, d)
        len_at, _, _ = episode_segments(np.ones_like(per_step) if k is None else k, d)
        per_episode = np.where(d, sum_at / np.maximum(len_at, 1.0), 0.0).sum(axis=0)
        scores = np.where(count > 0, per_episode / np.maximum(count, 1), over_steps)
    return SlotScores(scores, mean_return, count, best)
