"""One reward normalization (:mod:`pathcl.agents.reward_norm`) for the walker's host-side numpy and Leaper's jitted
JAX: each caller gives, bit for bit, what its own copy of the formula gave (frozen below)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pathcl.agents.reward_norm import RewardNormState, init_reward_norm, normalize_rewards
from pathcl.train.bipedal import ReturnNormalizer


# --- the two copies the module replaced, frozen -----------------------------------------------------------------
class _FrozenHost:
    def __init__(self, num_workers, gamma, clip=10.0, epsilon=1e-8):
        self.gamma, self.clip, self.epsilon = float(gamma), float(clip), float(epsilon)
        self.mean, self.var, self.count = 0.0, 1.0, 1e-4
        self.ret = np.zeros(num_workers, np.float64)

    def scale(self, rewards, dones):
        rewards = np.asarray(rewards, np.float64)
        self.ret = self.ret * self.gamma + rewards
        x = self.ret
        batch_mean, batch_var, batch_count = float(x.mean()), float(x.var()), x.size
        delta = batch_mean - self.mean
        total = self.count + batch_count
        m2 = self.var * self.count + batch_var * batch_count + delta * delta * self.count * batch_count / total
        self.mean, self.var, self.count = self.mean + delta * batch_count / total, m2 / total, total
        out = np.clip(rewards / float(np.sqrt(self.var + self.epsilon)), -self.clip, self.clip)
        self.ret[np.asarray(dones, bool)] = 0.0
        return out


def _frozen_jax(norm, ret, rewards, dones, gamma, clip, epsilon=1e-8):
    ret = ret * gamma + rewards
    batch_mean, batch_var, batch_count = ret.mean(), ret.var(), jnp.float32(ret.size)
    delta = batch_mean - norm.mean
    total = norm.count + batch_count
    m2 = norm.var * norm.count + batch_var * batch_count + delta * delta * norm.count * batch_count / total
    norm = RewardNormState(norm.mean + delta * batch_count / total, m2 / total, total)
    scaled = jnp.clip(rewards / jnp.sqrt(norm.var + epsilon), -clip, clip)
    return norm, jnp.where(dones, 0.0, ret), scaled


def _steps(seed, t=60, b=5):
    rng = np.random.default_rng(seed)
    rewards = rng.normal(size=(t, b)) * rng.choice([0.1, 1.0, 30.0], size=(t, b))
    return rewards, rng.random((t, b)) < 0.1


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_walkers_host_normalizer_is_the_frozen_formula(seed):
    rewards, dones = _steps(seed)
    host, frozen = ReturnNormalizer(5, 0.99, clip=3.0), _FrozenHost(5, 0.99, clip=3.0)
    for r, d in zip(rewards, dones, strict=True):
        np.testing.assert_array_equal(host.scale(r, d), frozen.scale(r, d))
        np.testing.assert_array_equal(host.ret, frozen.ret)
    assert (host.mean, host.var, host.count) == (frozen.mean, frozen.var, frozen.count)
    assert all(type(v) is float for v in (host.mean, host.var, host.count))  # the state_dict stays float64


@pytest.mark.parametrize("seed", [0, 1])
def test_leapers_jitted_normalization_is_the_frozen_formula(seed):
    rewards, dones = _steps(seed)
    rewards = jnp.asarray(rewards, jnp.float32)

    def scan(step):
        def body(c, x):
            norm, ret, scaled = step(*c, x[0], x[1], 0.99, 10.0)
            return (norm, ret), scaled

        return jax.jit(lambda r, d: jax.lax.scan(body, (init_reward_norm(), jnp.zeros(5, jnp.float32)), (r, d)))

    (norm, ret), scaled = scan(normalize_rewards)(rewards, dones)
    (f_norm, f_ret), f_scaled = scan(_frozen_jax)(rewards, dones)
    np.testing.assert_array_equal(np.asarray(scaled), np.asarray(f_scaled))
    np.testing.assert_array_equal(np.asarray(ret), np.asarray(f_ret))
    for a, b in zip(norm, f_norm, strict=True):
        assert a.dtype == b.dtype == jnp.float32 and np.asarray(a) == np.asarray(b)
