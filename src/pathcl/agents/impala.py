"""The Leaper student: an IMPALA CNN actor-critic and its feed-forward PPO, in JAX.

Settings are the PLR paper's Procgen ones (``docs/leaper.md`` section 8, from the ``level-replay`` code "LR":
``arguments.py`` L19-126, ``model.py`` L303-376, ``algo/ppo.py`` L45-93, ``envs.py`` L133 and L297).

Network (:class:`ImpalaActorCritic`, LR's "large" ``ResNetBase``)::

    obs uint8 (..., 64, 64, 3) / 255 -> [avg-pool by ``downsample``]
    for c in channels (16, 32, 32):  conv3x3 SAME c -> maxpool 3x3 stride 2 SAME -> 2 x residual block
                                      (residual block: x + conv(relu(conv(relu(x)))), convs c -> c)
    relu -> flatten (8 x 8 x 32 = 2048) -> Dense hidden (256) -> relu -> Dense 15 (logits), Dense 1 (value)

Initialization (LR ``model.py``, ``distributions.py`` L39-50): convs xavier-uniform, the hidden Dense
orthogonal(sqrt 2), the value head orthogonal(1), the logits orthogonal(0.01), all biases zero.

PPO (:func:`update_impala`): like the walker's :func:`pathcl.agents.ppo_mlp.update_mlp` the ``T x B`` samples
are flattened and each epoch deals a fresh permutation of them into ``minibatches`` minibatches (LR's
``feed_forward_generator``); advantages are standardized once over the whole batch (LR ``algo/ppo.py`` L45-47),
not per minibatch; the loss is :func:`pathcl.agents.ppo.clipped_objective` (clipped value loss
``0.5 max(clipped, unclipped)``). One call is one *PPO update*: ``epochs x minibatches`` gradient steps
(paper: 3 x 8 on 32 x 256 = 8,192 samples, minibatches of 1,024).

Reward normalization (baselines' ``VecNormalize(ob=False, ret=True)`` as LR uses it, ``envs.py`` L297) is
:mod:`pathcl.agents.reward_norm`'s, run in JAX inside the jitted rollout.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import partial
from typing import NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
from flax.linen.initializers import constant, orthogonal, xavier_uniform

from pathcl.agents.networks import categorical_entropy, categorical_log_prob
from pathcl.agents.ppo import PPOConfigBase, TrainState, clipped_objective, create_train_state
from pathcl.agents.ppo_mlp import flat_minibatch_epochs

__all__ = [
    "ImpalaActorCritic",
    "ImpalaBatch",
    "create_impala_train_state",
    "categorical_ppo_loss",
    "update_impala",
]


# --- the network -------------------------------------------------------------------------------------------
class _ResidualBlock(nn.Module):
    """``x + conv(relu(conv(relu(x))))`` with 3x3 SAME convolutions of ``x``'s width (LR ``BasicBlock``)."""

    channels: int

    @nn.compact
    def __call__(self, x):
        conv = partial(nn.Conv, self.channels, (3, 3), padding="SAME", kernel_init=xavier_uniform(),
                       bias_init=constant(0.0))
        y = conv(name="conv0")(nn.relu(x))
        y = conv(name="conv1")(nn.relu(y))
        return x + y


class ImpalaActorCritic(nn.Module):
    """Feed-forward IMPALA CNN actor-critic for RGB observations (LR ``model.py`` L303-376, "large").

    Attributes:
        num_actions: 15 (Procgen's action space, ``pathcl.envs.leaper.NUM_ACTIONS``).
        channels: convolution widths, one stage each, ``(16, 32, 32)`` (spec section 8). Every stage halves
            the resolution (max-pool stride 2), so a 64-pixel input flattens to ``(64 / 2^stages)^2 x
            channels[-1]`` = 2048 features. ``()``: no convolution at all, the (pooled) picture flattened straight
            into the Dense layer (a one-hidden-layer MLP on pixels, the cpu preset's student).
        hidden: width of the fully connected layer before the heads, 256.
        blocks: residual blocks per stage, 2.
        downsample: average-pool the input by this factor before the first convolution, 1 (none). A
            cheaper student's knob: 2 turns a 64x64 observation into 32x32, a quarter of the convolution
            work, each output pixel the mean of a 2x2 patch (so sub-pixel positions survive as shades).

    Call: ``model.apply(params, obs) -> (logits, value)``; ``obs`` ``(..., H, W, 3)`` uint8 (scaled by 1/255 here,
    LR ``envs.py`` L133) or float in [0, 1]; ``logits (..., num_actions)``, ``value (...)``.
    """

    num_actions: int = 15
    channels: Sequence[int] = (16, 32, 32)
    hidden: int = 256
    blocks: int = 2
    downsample: int = 1

    @nn.compact
    def __call__(self, obs: jax.Array):
        x = jnp.asarray(obs)
        lead = x.shape[:-3]
        x = x.reshape(-1, *x.shape[-3:])
        x = x.astype(jnp.float32) * (1.0 / 255.0) if jnp.issubdtype(x.dtype, jnp.integer) else x.astype(jnp.float32)
        if self.downsample > 1:
            x = nn.avg_pool(x, (self.downsample, self.downsample), strides=(self.downsample, self.downsample))
        for s, width in enumerate(self.channels):
            x = nn.Conv(width, (3, 3), padding="SAME", kernel_init=xavier_uniform(), bias_init=constant(0.0),
                        name=f"stage{s}_conv")(x)
            x = nn.max_pool(x, (3, 3), strides=(2, 2), padding="SAME")
            for b in range(self.blocks):
                x = _ResidualBlock(width, name=f"stage{s}_block{b}")(x)
        x = nn.relu(x).reshape(x.shape[0], -1)
        x = nn.relu(nn.Dense(self.hidden, kernel_init=orthogonal(np.sqrt(2)), bias_init=constant(0.0),
                             name="fc")(x))
        logits = nn.Dense(self.num_actions, kernel_init=orthogonal(0.01), bias_init=constant(0.0), name="actor")(x)
        value = nn.Dense(1, kernel_init=orthogonal(1.0), bias_init=constant(0.0), name="critic")(x)[:, 0]
        return logits.reshape(*lead, self.num_actions), value.reshape(lead)


def create_impala_train_state(apply_fn, params, ppo: PPOConfigBase) -> TrainState:
    """A :class:`~pathcl.agents.ppo.TrainState` (Adam after global-norm clipping) carrying ``ppo``."""
    return create_train_state(apply_fn, params, ppo)


# --- the PPO loss and update ---------------------------------------------------------------------------------
class ImpalaBatch(NamedTuple):
    """What :func:`update_impala` needs of a rollout, time-major ``(T, B, ...)`` (flattened inside).

    ``values``, ``advantages`` and ``targets`` are on the normalized-reward scale the critic is trained on.
    """

    obs: jax.Array  # (T, B, H, W, 3) uint8
    actions: jax.Array  # (T, B) int32
    log_probs: jax.Array  # (T, B) log probability of the actions under the rollout policy
    values: jax.Array  # (T, B) critic values at rollout time
    advantages: jax.Array  # (T, B) GAE advantages
    targets: jax.Array  # (T, B) value targets, advantages + values


class _Objective(NamedTuple):
    """The settings :func:`~pathcl.agents.ppo.clipped_objective` reads (advantages already standardized)."""

    normalize_advantages: bool
    clip_eps: float
    clip_value: bool
    value_coef: float
    entropy_coef: float


def _objective(ppo: PPOConfigBase) -> _Objective:
    # The batch-level standardization happens in update_impala, so the per-minibatch one is off.
    return _Objective(False, ppo.clip_eps, ppo.clip_value, ppo.value_coef, ppo.entropy_coef)


def categorical_ppo_loss(params, apply_fn, mb: ImpalaBatch, ppo: PPOConfigBase):
    """PPO loss of a categorical policy ``apply_fn(params, obs) -> (logits, value)`` on a flat minibatch.

    ``loss = policy_loss + value_coef * value_loss - entropy_coef * entropy`` with the clipped surrogate and
    ``value_loss = 0.5 mean(max((V - R)^2, (V_old + clip(V - V_old, +-clip_eps) - R)^2))``
    (:func:`~pathcl.agents.ppo.clipped_objective`); ``mb.advantages`` are used as given. Returns ``(loss, aux)``.
    """
    logits, values = apply_fn(params, mb.obs)
    log_probs = categorical_log_prob(logits, mb.actions)
    return clipped_objective(log_probs, categorical_entropy(logits).mean(), values, mb, _objective(ppo))


@partial(jax.jit, donate_argnums=(0,))
def update_impala(train_state: TrainState, batch: ImpalaBatch, rng: jax.Array):
    """One PPO update: ``epochs`` x ``minibatches`` gradient steps on the flattened ``batch``.

    Args:
        train_state: a :class:`TrainState` whose ``ppo`` (a :class:`~pathcl.agents.ppo.PPOConfigBase`) gives the
            settings (donated).
        batch: :class:`ImpalaBatch`, time-major ``(T, B, ...)``; ``T * B`` must be divisible by ``minibatches``.
        rng: key for the per-epoch permutations of the samples.

    Returns:
        ``(train_state, losses)``: ``losses`` is a dict of scalars averaged over all gradient steps
        (``loss``, ``policy_loss``, ``value_loss``, ``entropy``, ``approx_kl``, ``clip_frac``, ``grad_norm``).
    """
    ppo = train_state.ppo
    flat = jax.tree.map(lambda x: x.reshape(-1, *x.shape[2:]), batch)
    if ppo.normalize_advantages:  # once over the batch (LR algo/ppo.py L45-47)
        adv = flat.advantages
        flat = flat._replace(advantages=(adv - adv.mean()) / (adv.std() + 1e-5))
    return flat_minibatch_epochs(train_state, flat, categorical_ppo_loss, rng)
