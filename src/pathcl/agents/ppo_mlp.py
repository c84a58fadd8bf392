"""PPO for a feed-forward Gaussian policy (the BipedalWalker student), in JAX.

The recurrent maze PPO (:mod:`pathcl.agents.ppo`) splits *workers* into minibatches, because every minibatch
re-runs the LSTM over whole worker sequences. A feed-forward policy needs no sequences: here the rollout's
``T x B`` samples are flattened and each epoch deals a fresh random permutation of them into
``minibatches`` equal minibatches (CleanRL / dcd ``feed_forward_generator``). GAE, the per-slot regret score
(:func:`pathcl.agents.ppo.slot_stats`), the optimizer and the train state are the maze's.

One call of :func:`update_mlp` is one *PPO update* in the paper's sense: ``epochs x minibatches`` gradient
steps (walker defaults: 5 x 32 on 16 x 2000 = 32,000 samples, minibatches of 1000).
"""

from __future__ import annotations

from functools import partial
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax

from pathcl.agents.networks import gaussian_entropy, gaussian_log_prob
from pathcl.agents.ppo import PPOConfigBase, TrainState, clipped_objective, create_train_state

__all__ = ["MLPBatch", "create_mlp_train_state", "gaussian_ppo_loss", "update_mlp"]


class MLPBatch(NamedTuple):
    """What :func:`update_mlp` needs of a rollout, time-major ``(T, B, ...)`` (flattened inside).

    ``values`` and ``targets`` are on the normalized-reward scale the critic is trained on.
    """

    obs: jax.Array  # (T, B, obs_dim) float32
    actions: jax.Array  # (T, B, action_dim) float32, the sampled (unclipped) Gaussian actions
    log_probs: jax.Array  # (T, B) log density of the actions under the rollout policy
    values: jax.Array  # (T, B) critic values at rollout time
    advantages: jax.Array  # (T, B) GAE advantages
    targets: jax.Array  # (T, B) value targets, advantages + values


def create_mlp_train_state(apply_fn, params, ppo: PPOConfigBase) -> TrainState:
    """A :class:`~pathcl.agents.ppo.TrainState` (Adam after global-norm clipping) carrying ``ppo``."""
    return create_train_state(apply_fn, params, ppo)


def gaussian_ppo_loss(params, apply_fn, mb: MLPBatch, ppo: PPOConfigBase):
    """Clipped-surrogate PPO loss for a diagonal Gaussian policy ``apply_fn(params, obs) -> (mean, log_std, V)``.

    On a flat minibatch (``obs (N, obs_dim)``, the rest ``(N, ...)``)::

        ratio       = exp(log pi(a|s) - log pi_old(a|s))
        policy_loss = -mean(min(ratio A, clip(ratio, 1 +- clip_eps) A))     (A standardized if enabled)
        value_loss  = 0.5 mean((V - R)^2)          (or dcd's clipped form with ``clip_value``)
        loss        = policy_loss + value_coef value_loss - entropy_coef entropy

    ``entropy`` is the Gaussian's (state-independent ``log_std``, so the same for every sample). Returns
    ``(loss, aux)`` with the components, the approximate KL ``mean((r - 1) - log r)`` and the clipped fraction.
    """
    mean, log_std, values = apply_fn(params, mb.obs)
    log_probs = gaussian_log_prob(mean, log_std, mb.actions)
    return clipped_objective(log_probs, gaussian_entropy(log_std), values, mb, ppo)


@partial(jax.jit, donate_argnums=(0,))
def update_mlp(train_state: TrainState, batch: MLPBatch, rng: jax.Array):
    """One PPO update: ``epochs`` x ``minibatches`` gradient steps on the flattened ``batch``.

    Args:
        train_state: a :class:`TrainState` whose ``ppo`` (a :class:`~pathcl.agents.ppo.PPOConfigBase`) gives the
            settings (donated).
        batch: :class:`MLPBatch`, time-major ``(T, B, ...)``; ``T * B`` must be divisible by ``minibatches``.
        rng: key for the per-epoch permutations of the samples.

    Returns:
        ``(train_state, losses)``: ``losses`` is a dict of scalars averaged over all gradient steps
        (``loss``, ``policy_loss``, ``value_loss``, ``entropy``, ``approx_kl``, ``clip_frac``, ``grad_norm``).
    """
    flat = jax.tree.map(lambda x: x.reshape(-1, *x.shape[2:]), batch)
    return flat_minibatch_epochs(train_state, flat, gaussian_ppo_loss, rng)


def flat_minibatch_epochs(train_state: TrainState, flat: Any, loss_fn: Any, rng: jax.Array):
    """``ppo.epochs`` passes of ``ppo.minibatches`` shuffled minibatches over the flattened samples ``flat``
    (a pytree with a leading sample axis); ``loss_fn(params, apply_fn, minibatch, ppo) -> (loss, aux)``.

    Shared by the walker's Gaussian and Leaper's categorical feed-forward PPO. Returns ``(train_state, losses)``,
    the aux scalars plus ``loss`` and ``grad_norm`` averaged over all gradient steps.
    """
    ppo = train_state.ppo
    num = jax.tree.leaves(flat)[0].shape[0]
    per_mb = num // ppo.minibatches
    grad_fn = jax.value_and_grad(loss_fn, has_aux=True)

    def minibatch_step(state: TrainState, idx):
        mb = jax.tree.map(lambda x: jnp.take(x, idx, axis=0), flat)
        (loss, aux), grads = grad_fn(state.params, state.apply_fn, mb, ppo)
        aux = dict(aux, loss=loss, grad_norm=optax.tree.norm(grads))
        return state.apply_gradients(grads=grads), aux

    def epoch(state: TrainState, key):
        order = jax.random.permutation(key, num).reshape(ppo.minibatches, per_mb)
        state, aux = jax.lax.scan(minibatch_step, state, order)
        return state, jax.tree.map(jnp.mean, aux)

    # A scan over epochs too (unlike the maze update): the feed-forward nets are small, so loop-carried copies are
    # cheap, and one compiled epoch keeps compile time flat in ``epochs``.
    train_state, aux = jax.lax.scan(epoch, train_state, jax.random.split(rng, ppo.epochs))
    return train_state, jax.tree.map(jnp.mean, aux)
