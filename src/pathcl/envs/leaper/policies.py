"""Reference policies for evaluation: a scripted planner that sees the full state, and uniform random.

Both are plain JAX functions ``policy(key, state) -> action`` (jit- and vmap-able), for
:func:`play_episodes` or any evaluation loop.

The planner (:func:`planner_action`) is a receding-horizon search on the true simulator: the traffic
is a function of ``(level, t)`` (``env.traffic_uniforms``), so the full state determines the future
exactly. Whenever the frog is at rest (the only time input is read, L:234) it simulates every sequence
of ``depth`` macro-actions from {hop up, wait 2 steps, hop left, hop right} (``4**depth`` candidates,
``6 * depth`` steps each, all in one vmapped scan of :func:`~pathcl.envs.leaper.env.transition`) and
takes the first action of the best one: reaching the finish soonest, else surviving with the highest
row (ties: nearest the middle column, away from the edges logs carry the frog off); a candidate that
dies scores by how long it lives. Mid-hop it sends no-ops.
"""

from __future__ import annotations

from collections.abc import Callable
from itertools import product
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .env import LEFT, NOOP, NUM_ACTIONS, RIGHT, UP, EnvState, LeaperParams, transition
from .level import LevelArrays
from .traffic import WORLD_DIM

__all__ = ["planner_action", "random_action", "always_up_action", "play_episodes", "EpisodeStats", "Policy"]

Policy = Callable[[jax.Array, EnvState], jnp.ndarray]
_HOP = 6  # steps per hop in float32 (env module docstring)
_WAIT = 2  # steps of one "wait" macro
_HOP_NOOPS = (NOOP,) * (_HOP - 1)
_MACROS = ((UP, *_HOP_NOOPS), (NOOP,) * _WAIT, (LEFT, *_HOP_NOOPS), (RIGHT, *_HOP_NOOPS))


def _candidates(depth: int) -> np.ndarray:
    """int32[4**depth, 6*depth]: every macro sequence, padded with no-ops."""
    horizon = _HOP * depth
    rows = []
    for seq in product(range(len(_MACROS)), repeat=depth):
        acts = [a for m in seq for a in _MACROS[m]]
        rows.append((acts + [NOOP] * horizon)[:horizon])
    return np.array(rows, np.int32)


def _score(params: LeaperParams, state: EnvState, actions: jnp.ndarray) -> jnp.ndarray:
    """Score of one open-loop action sequence from ``state`` (see module docstring)."""

    def body(carry, a):
        s, live, success, steps = carry
        s2, _, done, info = transition(params, s, a)
        s = jax.tree.map(lambda new, old: jnp.where(live, new, old), s2, s)
        success = success | (live & info.success)
        died = live & done & ~info.success & ~info.truncated
        steps = steps + live.astype(jnp.int32)
        return (s, live & ~done, success, steps), died

    init = (state, jnp.ones((), bool), jnp.zeros((), bool), jnp.zeros((), jnp.int32))
    (s, _, success, steps), died = jax.lax.scan(body, init, actions)
    dead = jnp.any(died)
    alive_score = 100.0 * s.y - jnp.abs(s.x - WORLD_DIM / 2)
    return jnp.where(success, 1e4 - steps, jnp.where(dead, -1e4 + steps, alive_score))


def planner_action(params: LeaperParams, state: EnvState, depth: int = 4) -> jnp.ndarray:
    """The scripted planner's action for ``state`` (int32; ``depth`` static, default 4 macros = 24 steps)."""
    cands = jnp.asarray(_candidates(depth))
    scores = jax.vmap(_score, in_axes=(None, None, 0))(params, state, cands)
    best = cands[jnp.argmax(scores), 0]
    at_rest = (state.vx == 0) & (state.vy == 0)
    return jnp.where(at_rest, best, NOOP).astype(jnp.int32)


def random_action(key: jax.Array, state: EnvState | None = None) -> jnp.ndarray:
    """A uniform action of the 15 (the floor policy); ``state`` is ignored."""
    return jax.random.randint(key, (), 0, NUM_ACTIONS, jnp.int32)


def always_up_action(key: jax.Array, state: EnvState | None = None) -> jnp.ndarray:
    """Always UP (action 5), a fixed policy for statistics against C++ Procgen."""
    return jnp.asarray(UP, jnp.int32)


class EpisodeStats(NamedTuple):
    """Per-episode results: ``success`` (bool, goal reached), ``length`` (steps, int32), ``ret`` (float32)."""

    success: jnp.ndarray
    length: jnp.ndarray
    ret: jnp.ndarray


def play_episodes(params: LeaperParams, levels: LevelArrays, policy: Policy, key: jax.Array) -> EpisodeStats:
    """One episode per level (leading axis of ``levels``), all in parallel, with ``policy(key, state)``.

    Runs until every episode has ended (at most ``params.max_episode_steps`` steps) without drawing
    observations. Wrap in ``jax.jit`` with ``policy`` static (e.g. ``functools.partial``) to reuse it.
    """
    from .env import reset

    n = levels.n_road.shape[0]
    _, states = jax.vmap(reset, in_axes=(None, 0))(params, levels)

    def one(state, k):
        a = policy(k, state)
        s2, r, done, info = transition(params, state, a)
        return s2, r, done, info

    def cond(carry):
        return ~jnp.all(carry[1])

    def body(carry):
        states, finished, success, length, ret, t, key = carry
        key, sub = jax.random.split(key)
        s2, r, done, info = jax.vmap(one)(states, jax.random.split(sub, n))
        live = ~finished
        success = success | (live & info.success)
        length = length + live.astype(jnp.int32)
        ret = ret + jnp.where(live, r, 0.0)
        return s2, finished | done, success, length, ret, t + 1, key

    zeros_b = jnp.zeros((n,), bool)
    init = (states, zeros_b, zeros_b, jnp.zeros((n,), jnp.int32), jnp.zeros((n,), jnp.float32), 0, key)
    _, _, success, length, ret, _, _ = jax.lax.while_loop(cond, body, init)
    return EpisodeStats(success=success, length=length, ret=ret)
