"""Reward scaling by the running std of a discounted return: baselines' ``VecNormalize(ob=False, ret=True)``.

One step for B workers (:func:`normalize_rewards`): ``G <- gamma G + r`` per worker; the running mean / variance
absorb the B values of ``G`` (Chan et al.'s parallel update, baselines' ``RunningMeanStd``, count starting at 1e-4);
the reward is divided by ``sqrt(var + epsilon)`` and clipped to ``[-clip, clip]``; then ``G`` is zeroed where an
episode ended (baselines ``VecNormalize.step_wait``).

One formula over the array module ``xp`` its caller passes: ``numpy`` on the host (float64 returns, Python-float
statistics: exact and deterministic) or ``jax.numpy`` inside a jitted rollout (float32 statistics), so a trainer
stepping its environments on the host and one stepping them on the device scale rewards alike.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax.numpy as jnp

__all__ = ["RewardNormState", "init_reward_norm", "absorb", "normalize_rewards"]


class RewardNormState(NamedTuple):
    """Running mean / variance / count of the discounted return (baselines ``RunningMeanStd``).

    Jitted: float32 scalars, which hold the count exactly up to 2^24 returns, ~16.8M (one per worker and step:
    32 workers x 256 steps x 1000 updates feed it 8.2M). On the host: Python floats.
    """

    mean: Any
    var: Any
    count: Any


def init_reward_norm() -> RewardNormState:
    """The fresh statistics as float32 arrays: mean 0, variance 1, count 1e-4 (baselines' epsilon)."""
    return RewardNormState(jnp.zeros((), jnp.float32), jnp.ones((), jnp.float32), jnp.full((), 1e-4, jnp.float32))


def absorb(norm: RewardNormState, x: Any) -> RewardNormState:
    """Chan et al.'s parallel mean/variance update with the batch ``x`` (baselines ``update_from_moments``)."""
    batch_mean, batch_var, batch_count = x.mean(), x.var(), x.size
    delta = batch_mean - norm.mean
    total = norm.count + batch_count
    m2 = norm.var * norm.count + batch_var * batch_count + delta * delta * norm.count * batch_count / total
    return RewardNormState(norm.mean + delta * batch_count / total, m2 / total, total)


def normalize_rewards(norm: RewardNormState, ret: Any, rewards: Any, dones: Any, gamma: float, clip: float,
                      epsilon: float = 1e-8, *, xp: Any = jnp) -> tuple[RewardNormState, Any, Any]:
    """One step of return-based reward scaling for B workers: ``(norm, ret, scaled)``.

    ``ret <- gamma ret + rewards``; the statistics absorb ``ret``; ``scaled = clip(rewards / sqrt(var + epsilon),
    -clip, clip)``; then ``ret`` is zeroed where ``dones``. ``xp``: ``jax.numpy`` (default, jittable) or ``numpy``.
    """
    ret = ret * gamma + rewards
    norm = absorb(norm, ret)
    scaled = xp.clip(rewards / xp.sqrt(norm.var + epsilon), -clip, clip)
    return norm, xp.where(dones, 0.0, ret), scaled
