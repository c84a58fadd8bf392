"""Actor-critic networks (Flax linen).

``GridLSTMActorCritic`` is dcd's ``MultigridNetwork`` / JaxUED's ``ActorCritic`` for an egocentric grid view and a
heading (the maze trainer's student, at its 5x5 view):

    image 5x5x3 -> Conv 16 filters 3x3 VALID -> flatten (144) -> ReLU  \
                                                                        concat -> LSTM(256) -> actor, critic
    direction   -> one-hot(4) -> Dense 5                              /
    actor:  Dense 32 -> ReLU -> Dense num_actions (logits)
    critic: Dense 32 -> ReLU -> Dense 1

Inputs are time-major ``(T, B, ...)``; the LSTM carry is reset to zeros before a step whose ``resets`` flag
is set (the first step of an episode). The LSTM is written out by hand, not ``nn.OptimizedLSTMCell``, for
speed on CPU: the input projection ``x_t @ W_x`` of all T*B steps is one large matrix product outside the
time loop, and a custom VJP keeps the backward time loop down to one ``(B, 4H) x (4H, H)`` product per step,
computing the weight gradients afterwards as single ``(T*B)``-row products. The maths is that of a standard
LSTM (gate order i, f, g, o; ``c' = f c + i g``, ``h' = o tanh(c')``).

``MLPGaussianActorCritic`` is dcd's BipedalWalker student (``MLPBase`` with hidden size 64): separate
actor and critic towers Dense 64 -> tanh -> Dense 64 -> tanh, a linear mean head and a state-independent
log standard deviation (initialized to 0).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
from flax.linen.initializers import constant, lecun_normal, orthogonal

__all__ = [
    "LSTMState",
    "GridLSTMActorCritic",
    "MLPGaussianActorCritic",
    "lstm_scan",
    "categorical_sample",
    "categorical_log_prob",
    "categorical_entropy",
    "gaussian_log_prob",
    "gaussian_entropy",
]


class LSTMState(NamedTuple):
    """LSTM carry; both fields ``(B, H)`` float32."""

    c: jax.Array
    h: jax.Array


def _cell(gx_t, c, h, w_h):
    """One LSTM step given the precomputed input part of the gates ``gx_t = x_t W_x + b``."""
    hidden = h.shape[-1]
    gates = gx_t + h @ w_h
    i = jax.nn.sigmoid(gates[:, :hidden])
    f = jax.nn.sigmoid(gates[:, hidden : 2 * hidden])
    g = jnp.tanh(gates[:, 2 * hidden : 3 * hidden])
    o = jax.nn.sigmoid(gates[:, 3 * hidden :])
    c_new = f * c + i * g
    tc = jnp.tanh(c_new)
    return c_new, o * tc, (i, f, g, o, tc)


def _scan_forward(gx, keep, c0, h0, w_h):
    """Forward time loop. ``keep[t]`` is 0.0 where the carry is reset before step t, else 1.0."""

    def body(carry, inp):
        c, h = carry
        gx_t, k = inp
        c_in, h_in = c * k[:, None], h * k[:, None]
        c_new, h_new, acts = _cell(gx_t, c_in, h_in, w_h)
        return (c_new, h_new), (h_new, c_in, h_in, acts)

    (c_t, h_t), (hs, c_ins, h_ins, acts) = jax.lax.scan(body, (c0, h0), (gx, keep))
    return (c_t, h_t), hs, (c_ins, h_ins, acts)


@jax.custom_vjp
def lstm_scan(gx, keep, c0, h0, w_h):
    """Run the LSTM recurrence over time.

    Args:
        gx: ``(T, B, 4H)`` input part of the gates (``x_t W_x + b``, computed by the caller in one product).
        keep: ``(T, B)`` float, 0.0 to reset the carry to zeros before step t (episode start), else 1.0.
        c0, h0: ``(B, H)`` initial carry.
        w_h: ``(H, 4H)`` recurrent kernel.

    Returns:
        ``((c_T, h_T), hs)`` with ``hs`` the ``(T, B, H)`` outputs.
    """
    carry, hs, _ = _scan_forward(gx, keep, c0, h0, w_h)
    return carry, hs


def _lstm_fwd(gx, keep, c0, h0, w_h):
    carry, hs, saved = _scan_forward(gx, keep, c0, h0, w_h)
    return (carry, hs), (saved, keep, w_h)


def _lstm_bwd(res, cotangents):
    (c_ins, h_ins, (i, f, g, o, tc)), keep, w_h = res
    (dc_last, dh_last), dhs = cotangents
    w_h_t = w_h.T

    def body(carry, inp):
        dc, dh = carry  # cotangents of the carry *leaving* step t
        dh_out, c_in, i_t, f_t, g_t, o_t, tc_t, k = inp
        dh = dh + dh_out
        do = dh * tc_t
        dc = dc + dh * o_t * (1.0 - tc_t * tc_t)
        di = dc * g_t
        dg = dc * i_t
        df = dc * c_in
        dc_in = dc * f_t
        dgates = jnp.concatenate(
            [di * i_t * (1 - i_t), df * f_t * (1 - f_t), dg * (1 - g_t * g_t), do * o_t * (1 - o_t)], axis=-1
        )
        dh_in = dgates @ w_h_t
        # the reset multiplies the incoming carry by keep
        return (dc_in * k[:, None], dh_in * k[:, None]), dgates

    (dc0, dh0), dgates = jax.lax.scan(
        body, (dc_last, dh_last), (dhs, c_ins, i, f, g, o, tc, keep), reverse=True
    )
    hidden = w_h.shape[0]
    # one large product instead of T small accumulations
    dw_h = h_ins.reshape(-1, hidden).T @ dgates.reshape(-1, 4 * hidden)
    return dgates, jnp.zeros_like(keep), dc0, dh0, dw_h


lstm_scan.defvjp(_lstm_fwd, _lstm_bwd)


class _LSTM(nn.Module):
    """LSTM over a time-major sequence with per-step resets (see module docstring)."""

    features: int

    @nn.compact
    def __call__(self, x, resets, carry: LSTMState):
        hidden = self.features
        in_features = x.shape[-1]
        w_x = self.param("w_x", lecun_normal(), (in_features, 4 * hidden))
        # orthogonal recurrent kernel per gate block, as Flax's LSTM cells
        w_h = self.param(
            "w_h",
            lambda key, shape: jnp.concatenate(
                [orthogonal()(k, (hidden, hidden)) for k in jax.random.split(key, 4)], axis=-1
            ),
            (hidden, 4 * hidden),
        )
        b = self.param("b", constant(0.0), (4 * hidden,))
        num_t, num_b = x.shape[:2]
        gx = (x.reshape(num_t * num_b, in_features) @ w_x + b).reshape(num_t, num_b, 4 * hidden)
        keep = 1.0 - resets.astype(jnp.float32)
        if num_t == 1:  # one step (acting in a rollout): no time loop
            k = keep[0][:, None]
            c, h, _ = _cell(gx[0], carry.c * k, carry.h * k, w_h)
            return LSTMState(c, h), h[None]
        (c, h), hs = lstm_scan(gx, keep, carry.c, carry.h, w_h)
        return LSTMState(c, h), hs


class GridLSTMActorCritic(nn.Module):
    """Recurrent actor-critic for an egocentric grid view and a heading (dcd / JaxUED architecture).

    Attributes:
        num_actions: size of the discrete action space, 3 (turn left, turn right, forward).
        conv_features: conv filters, 16 (dcd ``conv_filters``).
        direction_features: width of the direction embedding, 5 (dcd ``scalar_fc``).
        lstm_features: LSTM hidden size, 256 (dcd ``recurrent_hidden_size``).
        head_features: width of the actor and critic hidden layers, 32.

    Call: ``model.apply(params, obs, resets, carry) -> (carry, logits, value)`` with ``obs.image``
    ``(T, B, H, W, 3)`` (the maze's view: 5x5; any integer or float dtype; the raw object/colour/state codes,
    unscaled, as dcd's ``MultigridNetwork`` takes them; JaxUED's ``maze_plr.py`` divides them by 10),
    ``obs.direction`` ``(T, B)``
    int in 0..3, ``resets`` ``(T, B)`` bool (carry reset before that step), ``carry`` an :class:`LSTMState` of
    ``(B, lstm_features)``. Outputs: ``logits (T, B, num_actions)``, ``value (T, B)``.
    """

    num_actions: int = 3
    conv_features: int = 16
    direction_features: int = 5
    lstm_features: int = 256
    head_features: int = 32

    @nn.compact
    def __call__(self, obs: Any, resets: jax.Array, carry: LSTMState):
        image = jnp.asarray(obs.image, jnp.float32)
        num_t, num_b = image.shape[:2]
        image = image.reshape(num_t * num_b, *image.shape[2:])
        x = nn.Conv(self.conv_features, kernel_size=(3, 3), strides=(1, 1), padding="VALID", name="conv")(image)
        x = nn.relu(x.reshape(num_t * num_b, -1))
        direction = jax.nn.one_hot(jnp.reshape(obs.direction, (num_t * num_b,)), 4)
        d = nn.Dense(
            self.direction_features, kernel_init=orthogonal(np.sqrt(2)), bias_init=constant(0.0),
            name="direction_embed",
        )(direction)
        x = jnp.concatenate([x, d], axis=-1).reshape(num_t, num_b, -1)
        carry, core = _LSTM(self.lstm_features, name="lstm")(x, resets, carry)

        a = nn.relu(nn.Dense(self.head_features, kernel_init=orthogonal(2.0), name="actor0")(core))
        logits = nn.Dense(self.num_actions, kernel_init=orthogonal(0.01), name="actor1")(a)
        v = nn.relu(nn.Dense(self.head_features, kernel_init=orthogonal(2.0), name="critic0")(core))
        value = nn.Dense(1, kernel_init=orthogonal(1.0), name="critic1")(v)[..., 0]
        return carry, logits, value

    def initial_carry(self, batch_size: int) -> LSTMState:
        """Zero carry for ``batch_size`` workers."""
        zeros = jnp.zeros((batch_size, self.lstm_features), jnp.float32)
        return LSTMState(zeros, zeros)


class MLPGaussianActorCritic(nn.Module):
    """Feed-forward Gaussian actor-critic (dcd's BipedalWalker student, ``MLPBase(hidden_size=64)``).

    Attributes:
        action_dim: number of continuous action dimensions (4 for BipedalWalker).
        hidden: tower widths, ``(64, 64)``.

    Call: ``model.apply(params, obs) -> (mean, log_std, value)``; ``obs (..., obs_dim)`` float,
    ``mean (..., action_dim)``, ``log_std (action_dim,)``, ``value (...)``.
    """

    action_dim: int = 4
    hidden: Sequence[int] = (64, 64)

    @nn.compact
    def __call__(self, obs: jax.Array):
        x = jnp.asarray(obs, jnp.float32)
        a = x
        v = x
        for n, width in enumerate(self.hidden):
            a = jnp.tanh(nn.Dense(width, kernel_init=orthogonal(np.sqrt(2)), name=f"actor{n}")(a))
            v = jnp.tanh(nn.Dense(width, kernel_init=orthogonal(np.sqrt(2)), name=f"critic{n}")(v))
        mean = nn.Dense(self.action_dim, kernel_init=orthogonal(1.0), name="mean")(a)
        log_std = self.param("log_std", constant(0.0), (self.action_dim,))
        value = nn.Dense(1, kernel_init=orthogonal(np.sqrt(2)), name="value")(v)[..., 0]
        return mean, log_std, value


# --- distributions (distrax is not a dependency) ---------------------------------------------------
def categorical_sample(key: jax.Array, logits: jax.Array) -> jax.Array:
    """Sample action indices (int32) from unnormalized ``logits (..., A)``."""
    return jax.random.categorical(key, logits, axis=-1).astype(jnp.int32)


def categorical_log_prob(logits: jax.Array, actions: jax.Array) -> jax.Array:
    logp = jax.nn.log_softmax(logits, axis=-1)
    return jnp.take_along_axis(logp, actions[..., None].astype(jnp.int32), axis=-1)[..., 0]


def categorical_entropy(logits: jax.Array) -> jax.Array:
    logp = jax.nn.log_softmax(logits, axis=-1)
    return -jnp.sum(jnp.exp(logp) * logp, axis=-1)


def gaussian_log_prob(mean: jax.Array, log_std: jax.Array, actions: jax.Array) -> jax.Array:
    """Diagonal Gaussian log density, summed over the last axis."""
    z = (actions - mean) * jnp.exp(-log_std)
    return jnp.sum(-0.5 * z * z - log_std - 0.5 * jnp.log(2 * jnp.pi), axis=-1)


def gaussian_entropy(log_std: jax.Array) -> jax.Array:
    return jnp.sum(log_std + 0.5 * jnp.log(2 * jnp.pi * jnp.e), axis=-1)
