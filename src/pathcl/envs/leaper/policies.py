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

:func:`planner_action_reference` is that search written plainly (each candidate simulated on its own);
:func:`planner_action` computes the same scores, hence the same action, with less work: the candidates'
common prefixes are simulated once (a prefix tree, :func:`_prefix_tree`: 3,876 transitions instead of 6,144
at depth 4), and the spawn uniforms of the ``6 * depth`` steps ahead, which every live candidate draws alike
(they depend on ``(level, t)`` only), are drawn once (:func:`~pathcl.envs.leaper.env.transition_with_uniforms`).
"""

from __future__ import annotations

from collections.abc import Callable
from functools import lru_cache
from itertools import product
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .env import (
    LEFT,
    NOOP,
    NUM_ACTIONS,
    RIGHT,
    UP,
    EnvState,
    LeaperParams,
    traffic_uniforms,
    transition,
    transition_with_uniforms,
)
from .level import LevelArrays
from .traffic import WORLD_DIM

__all__ = ["planner_action", "planner_action_reference", "planner_best_action", "random_action", "always_up_action",
           "play_episodes", "EpisodeStats", "Policy"]

Policy = Callable[[jax.Array, EnvState], jnp.ndarray]
_HOP = 6  # steps per hop in float32 (env module docstring)
_WAIT = 2  # steps of one "wait" macro
_HOP_NOOPS = (NOOP,) * (_HOP - 1)
_SEGMENT = 2 * _HOP  # steps per segment of the prefix tree (see _prefix_tree for the trade-off)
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
    return _final_score(s.x, s.y, success, dead, steps)


def _final_score(x, y, success, dead, steps):
    alive_score = 100.0 * y - jnp.abs(x - WORLD_DIM / 2)
    return jnp.where(success, 1e4 - steps, jnp.where(dead, -1e4 + steps, alive_score))


def planner_action_reference(params: LeaperParams, state: EnvState, depth: int = 4) -> jnp.ndarray:
    """The scripted planner's action for ``state`` (int32; ``depth`` static, default 4 macros = 24 steps), each
    candidate simulated on its own: the definition :func:`planner_action` is tested against."""
    cands = jnp.asarray(_candidates(depth))
    scores = jax.vmap(_score, in_axes=(None, None, 0))(params, state, cands)
    best = cands[jnp.argmax(scores), 0]
    at_rest = (state.vx == 0) & (state.vy == 0)
    return jnp.where(at_rest, best, NOOP).astype(jnp.int32)


@lru_cache(maxsize=8)
def _prefix_tree(depth: int, segment: int = _HOP) -> tuple[tuple[tuple[np.ndarray, np.ndarray], ...], np.ndarray]:
    """The candidates of :func:`_candidates` as a prefix tree cut into segments of ``segment`` steps.

    Segment ``k`` holds the distinct prefixes of length ``segment * (k + 1)`` (its nodes, in the order of their
    first candidate): ``parent`` int32[W] (the node of the previous segment each extends; 0, the root, in the
    first) and ``actions`` int32[segment, W] (its steps). Within a segment a node simulates all its steps, so a
    prefix shorter than the segment is simulated once per node that shares it. Depth 4 in segments of 12 steps:
    67 and 256 nodes, 3,876 transitions (6 steps: 10, 67, 175, 256 nodes, 3,048 transitions, but each segment
    is one more copy of the transition to compile, and compilation is a large part of an evaluation's cost;
    the candidates one by one: 6,144). ``leaf`` int32[4**depth]: the last segment's node of each candidate (they
    are all distinct)."""
    cands = _candidates(depth)
    segments = []
    index: dict[tuple[int, ...], int] = {(): 0}
    for t0 in range(0, cands.shape[1], segment):
        t1 = min(t0 + segment, cands.shape[1])
        nodes = list(dict.fromkeys(tuple(int(a) for a in c[:t1]) for c in cands))
        parent = np.array([index[n[:t0]] for n in nodes], np.int32)
        actions = np.array([n[t0:] for n in nodes], np.int32).T
        segments.append((parent, actions))
        index = {n: j for j, n in enumerate(nodes)}
    leaf = np.array([index[tuple(int(a) for a in c)] for c in cands], np.int32)
    return tuple(segments), leaf


def _tree_scores(params: LeaperParams, state: EnvState, depth: int, segment: int | None = None) -> jnp.ndarray:
    """float32[4**depth]: :func:`_score` of every candidate (same order), on the prefix tree; every step's spawn
    uniforms drawn once for all nodes. A node that is still live at step ``k`` has ``t = state.t + k`` (a live
    step adds 1; the step that ends it resets ``t``, and after that its transitions are discarded), so those
    uniforms are the ones each candidate would draw; a finished node's transitions use others and are
    discarded, as in :func:`_score`."""
    segments, leaf = _prefix_tree(depth, segment or _SEGMENT)
    level = state.level
    horizon = _HOP * depth
    us = jax.vmap(lambda k: traffic_uniforms(level, state.t + k))(jnp.arange(horizon, dtype=jnp.int32))

    def node_step(node, a, u):
        (x, y, vx, vy, traffic, t), live, success, steps, dead = node
        s = EnvState(level, x, y, vx, vy, traffic, t)
        s2, _, done, info = transition_with_uniforms(params, s, a, u)
        new = (s2.x, s2.y, s2.vx, s2.vy, s2.traffic, s2.t)
        old = (x, y, vx, vy, traffic, t)
        kept = jax.tree.map(lambda n, o: jnp.where(live, n, o), new, old)
        success = success | (live & info.success)
        dead = dead | (live & done & ~info.success & ~info.truncated)
        steps = steps + live.astype(jnp.int32)
        return kept, live & ~done, success, steps, dead

    root = ((state.x, state.y, state.vx, state.vy, state.traffic, state.t), jnp.ones((), bool),
            jnp.zeros((), bool), jnp.zeros((), jnp.int32), jnp.zeros((), bool))
    nodes = jax.tree.map(lambda a: a[None], root)
    k = 0
    for parent, actions in segments:
        nodes = jax.tree.map(lambda a, p=parent: a[p], nodes)

        def body(nodes, xs):
            a, u = xs
            return jax.vmap(node_step, in_axes=(0, 0, None))(nodes, a, u), None

        nodes, _ = jax.lax.scan(body, nodes, (jnp.asarray(actions), us[k:k + actions.shape[0]]))
        k += actions.shape[0]
    (x, y, *_), _, success, steps, dead = nodes
    return _final_score(x, y, success, dead, steps)[leaf]


def planner_best_action(params: LeaperParams, state: EnvState, depth: int = 4) -> jnp.ndarray:
    """The first action of the best candidate from ``state`` (int32), whether or not the frog is at rest:
    :func:`planner_action` for a caller that only asks at rest."""
    return jnp.asarray(_candidates(depth))[jnp.argmax(_tree_scores(params, state, depth)), 0]


def planner_action(params: LeaperParams, state: EnvState, depth: int = 4) -> jnp.ndarray:
    """The scripted planner's action for ``state`` (int32; ``depth`` static, default 4 macros = 24 steps): that
    of :func:`planner_action_reference`, computed on the prefix tree with shared uniforms."""
    at_rest = (state.vx == 0) & (state.vy == 0)
    return jnp.where(at_rest, planner_best_action(params, state, depth), NOOP).astype(jnp.int32)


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
