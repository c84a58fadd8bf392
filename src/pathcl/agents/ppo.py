"""PPO for a recurrent policy, GAE and the per-slot regret score, in JAX.

Everything here is time-major: arrays are ``(T, B, ...)`` with T the rollout length and B the number of
workers. The numpy reference for :func:`gae`, :func:`positive_value_loss_per_slot` and :func:`episode_stats`
is :mod:`pathcl.scores` (same definitions, tested to agree).

One call of :func:`update` is one *PPO update* in the paper's sense (Section 4: "student policy-gradient
updates"): ``epochs`` passes over the rollout, each split into ``minibatches`` groups of workers; every
minibatch re-runs the LSTM over the whole rollout of its workers from their stored initial carry.
"""

from __future__ import annotations

import functools
from dataclasses import asdict, fields
from functools import partial
from typing import Any, NamedTuple

import flax.struct
import jax
import jax.numpy as jnp
import optax
from flax.training.train_state import TrainState as _FlaxTrainState

from pathcl.agents.networks import LSTMState, categorical_entropy, categorical_log_prob
from pathcl.scores import AGGREGATES

__all__ = [
    "PPOConfigBase",
    "TrainState",
    "RolloutBatch",
    "SlotStats",
    "create_train_state",
    "make_optimizer",
    "gae",
    "positive_value_loss_per_slot",
    "episode_stats",
    "slot_stats",
    "ppo_loss",
    "clipped_objective",
    "update",
]


class PPOConfigBase:
    """Checks and (de)serialization shared by the students' PPO configs: frozen dataclasses with at least the
    fields :meth:`_check_common` reads, each declared beside its trainer's other sub-configs (one
    ``<Env>PPOConfig`` per trainer module), so that the updates here read settings and name no environment."""

    def _check_common(self, positive: tuple[str, ...] = ()) -> None:
        name = type(self).__name__
        for key in ("num_workers", "rollout_len", "epochs", "minibatches"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name}.{key} must be an integer >= 1, got {value!r}")
        for key in ("gamma", "gae_lambda"):
            if not 0.0 <= getattr(self, key) <= 1.0:
                raise ValueError(f"{name}.{key} must be in [0.0, 1.0], got {getattr(self, key)!r}")
        for key in ("clip_eps", "lr", "adam_eps", "max_grad_norm", *positive):
            if not getattr(self, key) > 0:
                raise ValueError(f"{name}.{key} must be > 0, got {getattr(self, key)!r}")
        for key in ("value_coef", "entropy_coef"):
            if not getattr(self, key) >= 0:
                raise ValueError(f"{name}.{key} must be >= 0, got {getattr(self, key)!r}")
        if self.score_aggregate not in AGGREGATES:
            raise ValueError(f"{name}.score_aggregate must be one of {AGGREGATES}, got {self.score_aggregate!r}")

    def _check_minibatches_split_workers(self) -> None:
        """:func:`update`'s rule: its minibatches are groups of whole workers."""
        if self.num_workers % self.minibatches:
            raise ValueError(
                f"{type(self).__name__}.minibatches ({self.minibatches}) must divide num_workers "
                f"({self.num_workers}): minibatches split the workers"
            )

    def _check_minibatches_split_samples(self) -> None:
        """The feed-forward updates' rule (:func:`pathcl.agents.ppo_mlp.flat_minibatch_epochs`): their minibatches
        split the flattened ``num_workers * rollout_len`` samples."""
        if self.samples % self.minibatches:
            raise ValueError(
                f"{type(self).__name__}.minibatches ({self.minibatches}) must divide num_workers * rollout_len "
                f"({self.samples}): minibatches split the flattened samples"
            )

    @property
    def samples(self) -> int:
        """Samples (env steps) per PPO update, ``num_workers * rollout_len``."""
        return self.num_workers * self.rollout_len

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]):
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown {cls.__name__} field(s) {unknown}; allowed: {sorted(known)}")
        return cls(**data)


class TrainState(_FlaxTrainState):
    """Flax ``TrainState`` (``step``, ``params``, ``opt_state``) plus the static PPO settings."""

    ppo: PPOConfigBase | None = flax.struct.field(pytree_node=False, default=None)  # create_train_state gives it


@functools.lru_cache(maxsize=16)
def make_optimizer(lr: float, adam_eps: float, max_grad_norm: float) -> optax.GradientTransformation:
    """Adam (``lr``, ``adam_eps``) after global-norm clipping (``max_grad_norm``), as in dcd/JaxUED.

    Cached: the optimizer is a static part of :class:`TrainState`, so reusing the same object lets
    :func:`update` reuse its compilation across train states with equal settings.
    """
    return optax.chain(optax.clip_by_global_norm(max_grad_norm), optax.adam(lr, eps=adam_eps))


def create_train_state(apply_fn, params, ppo: PPOConfigBase) -> TrainState:
    """A :class:`TrainState` with :func:`make_optimizer` of ``ppo``'s settings.

    ``apply_fn`` is static too: pass the same function object (e.g. one network's ``apply``) to share the
    compilation of :func:`update`.
    """
    tx = make_optimizer(ppo.lr, ppo.adam_eps, ppo.max_grad_norm)
    return TrainState.create(apply_fn=apply_fn, params=params, tx=tx, ppo=ppo)


class RolloutBatch(NamedTuple):
    """What :func:`update` needs of a rollout (time-major ``(T, B, ...)``, carry ``(B, H)``).

    ``resets[t]`` is True where step t is the first of an episode (the LSTM carry is zeroed before it).
    """

    obs: Any
    actions: jax.Array
    log_probs: jax.Array
    values: jax.Array
    resets: jax.Array
    advantages: jax.Array
    targets: jax.Array
    init_carry: LSTMState


class SlotStats(NamedTuple):
    """Per-worker results of a rollout, each ``(B,)``: what ``curriculum.update`` receives."""

    scores: jax.Array
    mean_return: jax.Array
    episodes: jax.Array


# --- GAE and scores ------------------------------------------------------------------------------
def gae(rewards, values, dones, last_value, gamma: float, gae_lambda: float, truncated=None):
    """``(advantages, targets)`` of shape ``(T, B)``; ``targets = advantages + values``.

    ``delta_t = r_t + gamma V_{t+1} (1 - d_t) - V_t``; ``A_t = delta_t + gamma lambda (1 - d_t) A_{t+1}``,
    ``V_T = last_value`` (the definition of :func:`pathcl.scores.gae`).

    ``truncated`` (bool ``(T, B)``, optional): steps whose episode ended at the time limit rather than in a terminal
    state. Their advantage is 0 (so their value target is the value itself), and the steps before them bootstrap
    from the value of the last observation: dcd's ``handle_timelimits`` (its ``bad_masks``), which keeps the time
    limit from teaching the critic that an unfinished episode is worth 0.
    """
    not_done = 1.0 - dones.astype(jnp.float32)
    keep = jnp.ones_like(not_done) if truncated is None else 1.0 - truncated.astype(jnp.float32)

    def body(carry, inp):
        running, next_value = carry
        r, v, nd, k = inp
        delta = r + gamma * next_value * nd - v
        running = (delta + gamma * gae_lambda * nd * running) * k
        return (running, v), running

    _, adv = jax.lax.scan(
        body, (jnp.zeros_like(last_value), last_value), (rewards, values, not_done, keep), reverse=True, unroll=8
    )
    return adv, adv + values


def _episode_average(per_step, dones):
    """Mean over completed episodes of each episode's time-average; ``(mean, count)`` per worker."""

    def body(carry, inp):
        total, count, running, length = carry
        x, d = inp
        running = running + x
        length = length + 1.0
        total = jnp.where(d, total + running / length, total)
        count = count + d.astype(jnp.int32)
        running = jnp.where(d, 0.0, running)
        length = jnp.where(d, 0.0, length)
        return (total, count, running, length), None

    zeros = jnp.zeros(per_step.shape[1], per_step.dtype)
    (total, count, _, _), _ = jax.lax.scan(
        body, (zeros, jnp.zeros(per_step.shape[1], jnp.int32), zeros, zeros), (per_step, dones)
    )
    return total / jnp.maximum(count, 1), count


def positive_value_loss_per_slot(advantages, dones, aggregate: str = "steps"):
    """Per-worker positive value loss ``(B,)`` from GAE advantages (modes: :mod:`pathcl.scores`)."""
    clipped = jnp.maximum(advantages, 0.0)
    over_steps = clipped.mean(axis=0)
    if aggregate == "steps":
        return over_steps
    if aggregate != "episodes":
        raise ValueError(f"aggregate must be one of {AGGREGATES}, got {aggregate!r}")
    mean, count = _episode_average(clipped, dones)
    return jnp.where(count > 0, mean, over_steps)


def episode_stats(rewards, dones):
    """``(mean_return, episodes)`` per worker over episodes completed in the rollout (0.0 where none)."""

    def body(carry, inp):
        total, count, running = carry
        r, d = inp
        running = running + r
        total = jnp.where(d, total + running, total)
        count = count + d.astype(jnp.int32)
        running = jnp.where(d, 0.0, running)
        return (total, count, running), None

    zeros = jnp.zeros(rewards.shape[1], jnp.float32)
    (total, count, _), _ = jax.lax.scan(
        body, (zeros, jnp.zeros(rewards.shape[1], jnp.int32), zeros), (rewards, dones)
    )
    return total / jnp.maximum(count, 1), count


def slot_stats(rewards, dones, advantages, aggregate: str = "steps") -> SlotStats:
    """:class:`SlotStats` of a rollout (scores = positive value loss)."""
    mean_return, episodes = episode_stats(rewards, dones)
    return SlotStats(positive_value_loss_per_slot(advantages, dones, aggregate), mean_return, episodes)


# --- the PPO loss and update ---------------------------------------------------------------------
def ppo_loss(params, apply_fn, mb: RolloutBatch, ppo: PPOConfigBase):
    """Clipped-surrogate PPO loss with optional value clipping (dcd / JaxUED form).

    ``loss = policy_loss + value_coef * value_loss - entropy_coef * entropy`` where
    ``value_loss = 0.5 * mean(max((V - R)^2, (V_old + clip(V - V_old, +-clip_eps) - R)^2))``.
    Returns ``(loss, aux)`` with the components, the approximate KL and the clipped fraction.
    """
    _, logits, values = apply_fn(params, mb.obs, mb.resets, mb.init_carry)
    log_probs = categorical_log_prob(logits, mb.actions)
    entropy = categorical_entropy(logits).mean()
    return clipped_objective(log_probs, entropy, values, mb, ppo)


def clipped_objective(log_probs, entropy, values, mb: Any, ppo: Any):
    """The PPO objective shared by the maze's and the walker's losses, from the new policy's ``log_probs``
    and ``values`` (any shape, matching ``mb``'s), its mean ``entropy``, and the rollout's ``mb.log_probs``,
    ``mb.values``, ``mb.advantages``, ``mb.targets``. ``ppo`` gives ``normalize_advantages``, ``clip_eps``,
    ``clip_value``, ``value_coef``, ``entropy_coef``. Returns ``(loss, aux)``."""
    adv = mb.advantages
    if ppo.normalize_advantages:
        adv = (adv - adv.mean()) / (adv.std() + 1e-5)
    log_ratio = log_probs - mb.log_probs
    ratio = jnp.exp(log_ratio)
    surrogate = jnp.minimum(ratio * adv, jnp.clip(ratio, 1.0 - ppo.clip_eps, 1.0 + ppo.clip_eps) * adv)
    policy_loss = -surrogate.mean()

    sq = (values - mb.targets) ** 2
    if ppo.clip_value:
        clipped = mb.values + jnp.clip(values - mb.values, -ppo.clip_eps, ppo.clip_eps)
        sq = jnp.maximum(sq, (clipped - mb.targets) ** 2)
    value_loss = 0.5 * sq.mean()

    loss = policy_loss + ppo.value_coef * value_loss - ppo.entropy_coef * entropy
    aux = {
        "policy_loss": policy_loss,
        "value_loss": value_loss,
        "entropy": entropy,
        "approx_kl": ((ratio - 1.0) - log_ratio).mean(),
        "clip_frac": (jnp.abs(ratio - 1.0) > ppo.clip_eps).mean(),
    }
    return loss, aux


def _take_workers(batch: RolloutBatch, idx: jax.Array) -> RolloutBatch:
    """The sub-batch of workers ``idx`` (time-major fields along axis 1, the carry along axis 0)."""
    carry = jax.tree.map(lambda x: jnp.take(x, idx, axis=0), batch.init_carry)
    rest = jax.tree.map(lambda x: jnp.take(x, idx, axis=1), batch._replace(init_carry=None))
    return rest._replace(init_carry=carry)


@partial(jax.jit, donate_argnums=(0,))
def update(train_state: TrainState, batch: RolloutBatch, rng: jax.Array):
    """One PPO update: ``epochs`` x ``minibatches`` gradient steps on ``batch``.

    Args:
        train_state: :class:`TrainState` (donated: its buffers are reused for the result).
        batch: :class:`RolloutBatch` of ``num_workers`` workers.
        rng: key for the per-epoch permutation of workers into minibatches.

    Returns:
        ``(train_state, losses)``: ``losses`` is a dict of scalars averaged over all gradient steps
        (``loss``, ``policy_loss``, ``value_loss``, ``entropy``, ``approx_kl``, ``clip_frac``, ``grad_norm``).
    """
    ppo = train_state.ppo
    num_b = batch.actions.shape[1]
    per_mb = num_b // ppo.minibatches
    grad_fn = jax.value_and_grad(ppo_loss, has_aux=True)

    def minibatch_step(state: TrainState, idx):
        mb = batch if ppo.minibatches == 1 else _take_workers(batch, idx)
        (loss, aux), grads = grad_fn(state.params, state.apply_fn, mb, ppo)
        aux = dict(aux, loss=loss, grad_norm=optax.tree.norm(grads))
        return state.apply_gradients(grads=grads), aux

    # Epochs are unrolled in Python: on CPU a scan over epochs costs ~20% more (loop-carried copies of the
    # parameters and optimizer state); there are few epochs (5) so compile time stays moderate.
    auxes = []
    for key in jax.random.split(rng, ppo.epochs):
        if ppo.minibatches == 1:
            train_state, aux = minibatch_step(train_state, None)  # nothing to shuffle
        else:
            order = jax.random.permutation(key, num_b).reshape(ppo.minibatches, per_mb)
            train_state, aux = jax.lax.scan(minibatch_step, train_state, order)
            aux = jax.tree.map(jnp.mean, aux)
        auxes.append(aux)
    return train_state, jax.tree.map(lambda *xs: jnp.mean(jnp.stack(xs)), *auxes)
