"""The Leaper evaluation (``docs/leaper.md`` section 9; paper Appendix "Leaper") as pure results, plus PNG and
markdown views.

Success = the episode ends at the finish line (return 10). On a set of levels the suites report:

- ``solved_rate``: mean success of the *sampled* (stochastic) policy, ``episodes`` episodes per level (10), over
  the levels - the paper's number (Table ``tab:leaper_results``: 100 held-out test levels, 5 seeds);
- ``solved_rate_argmax``: the *argmax* policy, one episode per level;
- ``solved_rate_by_tier``: the sampled solved rate by tier (0/1/2) on each of the four bucket axes (max car speed,
  max log speed, road lanes, water lanes; the levels' bucket coordinates ship with the data, tier thresholds of
  the training set), and the same flattened as ``tasks`` (``"car speed 0"`` ... ``"water lanes 2"``, empty tiers
  left out): the report's per-task values;
- ``mean_return``, ``mean_length`` (sampled episodes), and per level its bucket, sampled solved fraction and
  argmax success.

The two parts of the registry protocol (:mod:`pathcl.registry`): ``"generalization"`` is the 100 test levels
(``layouts`` of them, in shipped order: the paper's headline), ``"robustness"`` the 300 training levels (``3 x
layouts`` of them, at most 300: how well the student plays the levels its curriculum drew from). Leaper has no
hand-made robustness suite; the name only says which part of the protocol the training levels fill.

Episodes run batched in a jitted ``while_loop`` over a pool of environment slots (:func:`play`): each slot plays
one episode after another from a queue, so a long episode costs its own steps, not the whole batch's; the sampled
and the argmax episodes of every level asked for share one compiled loop, run in chunks of :data:`CHUNK_STEPS`
pool steps so that a signal ends a long evaluation within a chunk and progress lines can be printed (the
results are those of one uninterrupted loop). A reference policy's evaluation (no parameters: it runs from the
command line, not inside training) prints a line before compiling, and every evaluation prints progress lines
(:data:`PROGRESS_EVERY_S`). A policy whose episode on a level is always the same
(:attr:`LeaperPolicy.same_every_episode`: the scripted planner) plays one episode per level, which stands for
its sampled and argmax episodes alike: the same numbers, at 1/11 of the cost with 10 sampled episodes per level.
The scripted planner's levels are played by :func:`play_planner_levels` rather than the per-step pool: the
planner runs only where the frog is at rest (the only time its action is read), on its candidates' prefix tree
with shared spawn draws (:func:`pathcl.envs.leaper.planner_action`), one level after another, with the same
per-level results as the pool and the plain planner (``benchmarks/leaper_scripted_eval.py`` times both).
Policies are :class:`LeaperPolicy`:
``act(params, key, obs, states, deterministic) -> actions`` over a batch (``deterministic``: bool per environment,
argmax instead of sampling), with ``obs`` rendered only for policies that need it. Reference policies:
:func:`random_policy` (uniform actions, the floor) and :func:`scripted_policy`
(:func:`pathcl.envs.leaper.planner_action`, a planner on the full state).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import lru_cache, partial
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from pathcl.envs.leaper import NUM_ACTIONS, LeaperParams, build_level_arrays, observe, paper_dataset, planner_action
from pathcl.envs.leaper.dataset import AXES, NUM_TEST, NUM_TRAIN
from pathcl.envs.leaper.env import NOOP, _start_state, transition
from pathcl.envs.leaper.policies import planner_action_reference, planner_best_action

__all__ = ["LeaperPolicy", "random_policy", "scripted_policy", "trained_policy", "play", "play_planner_levels",
           "evaluate_levels",
           "policy_of_run", "run_suites", "markdown_table", "EPISODES_PER_LEVEL", "TEST_LEVELS", "AXIS_NAMES"]

EPISODES_PER_LEVEL = 10  # spec section 9: 10 sampled episodes per level
TEST_LEVELS = NUM_TEST  # the paper's 100 held-out test levels
AXIS_NAMES = {"max_car_speed": "car speed", "max_log_speed": "log speed", "n_road": "road lanes",
              "n_water": "water lanes"}
DEFAULT_SLOTS = 512  # environments stepped at once


@dataclass(frozen=True)
class LeaperPolicy:
    """A batched policy: ``act(params, key, obs, states, deterministic) -> int32[B]`` (static, hashable);
    ``params`` is traced; ``env_params`` the environment it plays (observation size, time limit); ``needs_obs``:
    render observations for it; ``same_every_episode``: its actions are a function of the state alone (neither
    the key nor ``deterministic`` matter), so, a Leaper episode being a function of its level and its actions
    (the start state and the traffic come from the level), every episode it plays on a level is the same one:
    :func:`play` plays one per level."""

    name: str
    act: Callable[..., jax.Array]
    params: Any = None
    env_params: LeaperParams = field(default_factory=LeaperParams)
    needs_obs: bool = False
    same_every_episode: bool = False
    #: with ``same_every_episode``: plays one episode on each level of a stacked batch, ``(env_params, levels,
    #: stream) -> (success, returns, lengths)`` per level, in place of :func:`play`'s per-step pool
    play_levels: Callable[..., tuple[Any, Any, Any]] | None = None


def _random_act(params, key, obs, states, deterministic):
    return jax.random.randint(key, states.t.shape, 0, NUM_ACTIONS, jnp.int32)


def random_policy() -> LeaperPolicy:
    """Uniform random actions of the 15: the floor."""
    return LeaperPolicy("random", _random_act)


def _scripted_act(env_params, params, key, obs, states, deterministic):
    return jax.vmap(planner_action, in_axes=(None, 0))(env_params, states)


def _scripted_reference_act(env_params, params, key, obs, states, deterministic):
    return jax.vmap(planner_action_reference, in_axes=(None, 0))(env_params, states)


def scripted_policy(env_params: LeaperParams | None = None, *, reference: bool = False) -> LeaperPolicy:
    """The scripted planner (full state, receding-horizon search on the true simulator): the ceiling. It ignores
    the key: every episode on a level is the same (:attr:`LeaperPolicy.same_every_episode`). Its evaluation
    plays the levels with :func:`play_planner_levels` (the planner only where the frog is at rest, on the
    prefix tree); ``reference=True``: in :func:`play`'s per-step pool with
    :func:`~pathcl.envs.leaper.policies.planner_action_reference`, the same results at several times the cost
    (the definition the fast path is tested against)."""
    env_params = env_params or LeaperParams()
    if reference:
        return LeaperPolicy("scripted", partial(_scripted_reference_act, env_params), env_params=env_params,
                            same_every_episode=True)
    return LeaperPolicy("scripted", partial(_scripted_act, env_params), env_params=env_params,
                        same_every_episode=True, play_levels=play_planner_levels)


@lru_cache(maxsize=16)
def _trained_act(network: Any) -> Callable[..., jax.Array]:
    # one function per network, so jit reuses its compilation from one evaluation point to the next
    def act(params, key, obs, states, deterministic):
        logits, _ = network.apply(params, obs)
        sampled = jax.random.categorical(key, logits, axis=-1)
        return jnp.where(deterministic, jnp.argmax(logits, axis=-1), sampled).astype(jnp.int32)

    return act


def trained_policy(network: Any, params: Any, env_params: LeaperParams) -> LeaperPolicy:
    """``network.apply(params, obs) -> (logits, value)`` on ``uint8[B, S, S, 3]`` observations of ``env_params``."""
    return LeaperPolicy("trained", _trained_act(network), params, env_params, needs_obs=True)


#: pool steps of an evaluation's first compiled chunk; between two chunks Python runs, so Ctrl-C / SIGTERM end a
#: long evaluation within one chunk, and progress can be shown. Later chunks are sized to take about
#: :data:`CHUNK_TARGET_S` (the scripted planner costs ~50x a trained policy's step: a fixed size would be either
#: slow to interrupt or slow to run); the size is an argument of one compilation, not a new program each time
CHUNK_STEPS = 8
CHUNK_TARGET_S = 0.5
#: an evaluation running longer than this prints a progress line about this often (seconds; the environment
#: variable PATHCL_LEAPER_PROGRESS_EVERY_S overrides it, 0: after every chunk)
PROGRESS_EVERY_S = 10.0


@partial(jax.jit, static_argnames=("slots",))
def _play_start(levels, level_idx, key, slots: int):
    """The pool's first state: slot ``i`` starts episode ``i`` (idle slots hold episode ``E``, none)."""
    num_e = level_idx.shape[0]
    ep = jnp.arange(slots)
    ep = jnp.where(ep < num_e, ep, num_e)
    states = jax.vmap(_start_state)(jax.tree.map(lambda a: a[level_idx[jnp.minimum(ep, num_e - 1)]], levels))
    zeros_e = jnp.zeros(num_e, jnp.float32)
    return (states, ep, jnp.asarray(min(slots, num_e), jnp.int32), jnp.zeros(slots, jnp.float32),
            jnp.zeros(slots, jnp.int32), zeros_e.astype(bool), zeros_e, zeros_e.astype(jnp.int32), key)


def _record(ended, ep, num_e, won, ret, length, success, returns, lengths):
    """Write the episodes that ``ended`` in their slots (episode ``ep``) into the per-episode results; the other
    slots write nothing (index ``num_e`` is dropped)."""
    slot_ep = jnp.where(ended, ep, num_e)
    return (success.at[slot_ep].set(won, mode="drop"), returns.at[slot_ep].set(ret, mode="drop"),
            lengths.at[slot_ep].set(length, mode="drop"))


def _next_episodes(fin, ep, nxt, num_e, level_of, states, ret, length):
    """Finished slots (``fin``) take the next episodes of the queue, in slot order, from their start states; a slot
    past the queue's end (episode ``num_e``) keeps its state and idles. Returns (states, episodes, next, returns,
    lengths), the finished slots' running return and length reset."""
    new_ep = jnp.where(fin, jnp.minimum(nxt + jnp.cumsum(fin) - 1, num_e), ep)
    nxt = nxt + jnp.sum(fin).astype(jnp.int32)
    fresh = jax.vmap(_start_state)(level_of(new_ep))
    refill = fin & (new_ep < num_e)
    states = jax.tree.map(lambda a, b: jnp.where(refill.reshape(refill.shape + (1,) * (a.ndim - 1)), a, b),
                          fresh, states)
    return states, new_ep, nxt, jnp.where(fin, 0.0, ret), jnp.where(fin, 0, length)


@partial(jax.jit, static_argnames=("act", "env_params", "needs_obs"))
def _play_chunk(act, params, levels, level_idx, argmax, carry, env_params: LeaperParams, needs_obs: bool,
                chunk: jax.Array):
    """Up to ``chunk`` steps of the pool: episodes ``e = 0..E-1`` on ``levels[level_idx[e]]`` (argmax actions
    where ``argmax[e]``); the carry holds (success, return, length) per finished episode. The steps are those of
    one loop run to the end, cut into chunks: the results do not depend on ``chunk``."""
    num_e = level_idx.shape[0]

    def level_of(ep):
        return jax.tree.map(lambda a: a[level_idx[jnp.minimum(ep, num_e - 1)]], levels)

    def cond(c):
        return jnp.any(c[1][1] < num_e) & (c[0] < chunk)

    def body(ic):
        i, c = ic
        states, ep, nxt, ret, length, success, returns, lengths, key = c
        key, k = jax.random.split(key)
        obs = jax.vmap(observe, in_axes=(None, 0))(env_params, states) if needs_obs else None
        action = act(params, k, obs, states, argmax[jnp.minimum(ep, num_e - 1)])
        s2, r, done, info = jax.vmap(transition, in_axes=(None, 0, 0))(env_params, states, action)
        live = ep < num_e
        ret = ret + jnp.where(live, r, 0.0)
        length = length + live.astype(jnp.int32)
        fin = done & live
        success, returns, lengths = _record(fin, ep, num_e, info.success, ret, length, success, returns, lengths)
        states, new_ep, nxt, ret, length = _next_episodes(fin, ep, nxt, num_e, level_of, s2, ret, length)
        return i + 1, (states, new_ep, nxt, ret, length, success, returns, lengths, key)

    return jax.lax.while_loop(cond, body, (jnp.asarray(0, jnp.int32), carry))[1]


def _run_pool(policy: LeaperPolicy, arrays, level_idx, argmax, key, env_params: LeaperParams, slots: int,
              chunk: int = CHUNK_STEPS, stream: Any = None):
    """The pool run chunk by chunk (see :data:`CHUNK_STEPS`); one progress line about every
    :data:`PROGRESS_EVERY_S` once it has run that long. Returns (success, returns, lengths) per episode."""
    def run_chunk(carry, n):
        return _play_chunk(policy.act, policy.params, arrays, level_idx, argmax, carry, env_params,
                           policy.needs_obs, n)

    return _run_chunks(policy.name, run_chunk, _play_start(arrays, level_idx, key, slots), int(level_idx.shape[0]),
                       chunk, stream)


def _run_chunks(name: str, run_chunk: Callable, carry, num_e: int, chunk: int, stream: Any):
    """``carry = run_chunk(carry, chunk)`` until no slot holds an episode (the carry of :func:`_play_start`), the
    chunk resized towards :data:`CHUNK_TARGET_S`, with progress lines (see :func:`_run_pool`)."""
    import os
    import sys
    import time

    stream = sys.stderr if stream is None else stream
    every = float(os.environ.get("PATHCL_LEAPER_PROGRESS_EVERY_S", PROGRESS_EVERY_S))
    start = last = time.perf_counter()
    while True:
        t0 = time.perf_counter()
        carry = run_chunk(carry, jnp.asarray(chunk, jnp.int32))
        ep, nxt = np.asarray(carry[1]), int(carry[2])  # waits for the chunk: a signal is handled here
        if not (ep < num_e).any():
            break
        now = time.perf_counter()
        if now - t0 > 0:  # the next chunk sized to take about CHUNK_TARGET_S (the first includes compilation)
            chunk = int(np.clip(chunk * CHUNK_TARGET_S / (now - t0), 1, 4 * chunk if chunk > 1 else 4))
        if now - last >= every:
            done = max(0, min(nxt, num_e) - int((ep < num_e).sum()))
            print(f"leaper evaluation ({name}): {done}/{num_e} episodes ({100 * done / num_e:.0f}%), "
                  f"{now - start:.0f} s", file=stream, flush=True)
            last = now
    return carry[5], carry[6], carry[7]


#: environment slots of :func:`play_planner_levels`. A planner call is already a batch (its 256 candidates), so
#: on a CPU more slots save nothing per call and cost the calls of slots left idle, their queue empty, while the
#: last long episodes end; an accelerator would want more
PLANNER_SLOTS = 1


@partial(jax.jit, static_argnames=("env_params", "depth"))
def _planner_chunk(levels, carry, env_params: LeaperParams, depth: int, chunk: jax.Array):
    """Up to ``chunk`` planner decisions of every slot of the pool of :func:`_play_start` (episode ``e`` on
    ``levels[e]``; its key is unused). A decision: the planner's action for the slot's frog, at rest, then no-ops
    until the frog is at rest again or the episode ends; a slot waits for the others' hops to end, so the
    planner runs for all slots at once and only at rest, where :func:`planner_action` reads it. Each slot's
    episode has the steps it would have in :func:`play`'s pool with :func:`planner_action`."""
    num_e = levels.n_road.shape[0]
    vstep = jax.vmap(transition, in_axes=(None, 0, 0))

    def level_of(ep):
        return jax.tree.map(lambda a: a[jnp.minimum(ep, num_e - 1)], levels)

    def cond(c):
        return jnp.any(c[1][1] < num_e) & (c[0] < chunk)

    def body(ic):
        i, (states, ep, nxt, ret, length, success, returns, lengths, key) = ic
        action = jax.vmap(planner_best_action, in_axes=(None, 0, None))(env_params, states, depth)
        live = ep < num_e

        def hop_cond(h):
            return jnp.any(h[1])

        def hop_body(h):
            states, going, first, fin, ret, length, success, returns, lengths = h
            s2, r, done, info = vstep(env_params, states, jnp.where(first, action, NOOP))
            states = jax.tree.map(lambda a, b: jnp.where(going.reshape(going.shape + (1,) * (a.ndim - 1)), a, b),
                                  s2, states)
            ret = ret + jnp.where(going, r, 0.0)
            length = length + going.astype(jnp.int32)
            ended = going & done
            success, returns, lengths = _record(ended, ep, num_e, info.success, ret, length, success, returns,
                                                lengths)
            at_rest = (s2.vx == 0) & (s2.vy == 0)
            return (states, going & ~done & ~at_rest, jnp.zeros_like(first), fin | ended, ret, length, success,
                    returns, lengths)

        h = (states, live, live, jnp.zeros_like(live), ret, length, success, returns, lengths)
        states, _, _, fin, ret, length, success, returns, lengths = jax.lax.while_loop(hop_cond, hop_body, h)
        states, new_ep, nxt, ret, length = _next_episodes(fin, ep, nxt, num_e, level_of, states, ret, length)
        return i + 1, (states, new_ep, nxt, ret, length, success, returns, lengths, key)

    return jax.lax.while_loop(cond, body, (jnp.asarray(0, jnp.int32), carry))[1]


def play_planner_levels(env_params: LeaperParams, arrays: Any, stream: Any = None, *, depth: int = 4,
                        slots: int = PLANNER_SLOTS) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One episode of the scripted planner (:func:`~pathcl.envs.leaper.planner_action`, ``depth`` macros) on
    each level of the stacked ``arrays``, batched over ``slots`` environments that take the levels in turn
    (:func:`_planner_chunk`), interruptible between chunks, with progress lines on ``stream`` (stderr).
    Returns numpy ``success`` (bool), ``returns`` (float32), ``lengths`` (int32, steps) per level, equal to
    :func:`play`'s with the per-step planner."""
    num_e = int(arrays.n_road.shape[0])
    level_idx = jnp.arange(num_e, dtype=jnp.int32)
    carry = _play_start(arrays, level_idx, jax.random.PRNGKey(0), min(slots, num_e))

    def run_chunk(carry, n):
        return _planner_chunk(arrays, carry, env_params, depth, n)

    success, returns, lengths = _run_chunks("scripted", run_chunk, carry, num_e, 1, stream)
    return np.asarray(success), np.asarray(returns), np.asarray(lengths)


def play(policy: LeaperPolicy, levels: list, episodes: int, *, seed: int = 0, max_steps: int | None = None,
         slots: int = DEFAULT_SLOTS) -> dict[str, np.ndarray]:
    """``episodes`` sampled episodes and one argmax episode on each of ``levels``
    (:class:`~pathcl.envs.leaper.LeaperLevel`), in one pool of environments compiled in chunks
    (:data:`CHUNK_STEPS`: interruptible, with progress). Numpy arrays ``success``, ``returns``,
    ``lengths`` of shape ``(len(levels), episodes)`` (sampled) and ``argmax_success`` ``(len(levels),)``.
    ``max_steps``: the episode time limit (default: the policy's environment's, 1000). A policy with
    ``same_every_episode`` plays one episode per level, repeated in every column and in ``argmax_success``.
    A reference policy (``params is None``) prints a line to stderr before compilation."""
    import os
    import sys

    env_params = policy.env_params
    if max_steps is not None:
        env_params = replace(env_params, max_episode_steps=int(max_steps))
    n = len(levels)
    once = policy.same_every_episode
    per = 1 if once else episodes + 1  # the last episode of each level is the argmax one
    if policy.params is None:  # from the command line, a silent minute of compilation looks like a hang
        every = float(os.environ.get("PATHCL_LEAPER_PROGRESS_EVERY_S", PROGRESS_EVERY_S))
        why = f" (one per level: every {policy.name} episode on a level is the same)" if once else ""
        print(f"leaper evaluation ({policy.name}) started: {n * per} episodes on {n} levels{why}; compiling first "
              f"(a minute or more on a CPU), then a progress line about every {every:g} s", file=sys.stderr,
              flush=True)
    arrays = _stacked(tuple(levels))
    if once and policy.play_levels is not None:
        success, returns, lengths = policy.play_levels(env_params, arrays)
    else:
        level_idx = jnp.repeat(jnp.arange(n, dtype=jnp.int32), per)
        argmax = jnp.tile(jnp.arange(per) == per - 1, n)
        success, returns, lengths = _run_pool(policy, arrays, level_idx, argmax, jax.random.PRNGKey(seed),
                                              env_params, min(slots, n * per))
    success, returns, lengths = (np.asarray(x).reshape(n, per) for x in (success, returns, lengths))
    if once:
        success, returns, lengths = (np.repeat(x, episodes + 1, axis=1) for x in (success, returns, lengths))
    return {"success": success[:, :episodes], "returns": returns[:, :episodes], "lengths": lengths[:, :episodes],
            "argmax_success": success[:, episodes]}


@lru_cache(maxsize=8)
def _stacked(levels: tuple) -> Any:
    return build_level_arrays(list(levels))


def evaluate_levels(policy: LeaperPolicy, levels: list, buckets: list, *, episodes: int = EPISODES_PER_LEVEL,
                    seed: int = 0, max_steps: int | None = None) -> dict[str, Any]:
    """The measurements of the module docstring on ``levels`` with their ``buckets`` (one JSON-safe dict)."""
    return _summary(policy, play(policy, levels, episodes, seed=seed, max_steps=max_steps), buckets, episodes)


def _summary(policy: LeaperPolicy, res: dict[str, np.ndarray], buckets: list, episodes: int) -> dict[str, Any]:
    per_level = res["success"].mean(axis=1)
    n = len(per_level)
    b = np.asarray(buckets, np.int64).reshape(n, len(AXES))
    by_tier: dict[str, dict[str, float]] = {}
    tasks: dict[str, float] = {}
    for a, axis in enumerate(AXES):
        by_tier[axis] = {}
        for tier in range(3):
            mask = b[:, a] == tier
            if np.any(mask):
                by_tier[axis][str(tier)] = float(per_level[mask].mean())
                tasks[f"{AXIS_NAMES[axis]} {tier}"] = by_tier[axis][str(tier)]
    return {
        "policy": policy.name,
        "levels": n,
        "episodes_per_level": episodes,
        "solved_rate": float(res["success"].mean()),
        "solved_rate_argmax": float(res["argmax_success"].mean()),
        "mean_return": float(res["returns"].mean()),
        "mean_length": float(res["lengths"].mean()),
        "solved_rate_by_tier": by_tier,
        "tasks": tasks,
        "per_level": {"bucket": b.tolist(), "solved": [float(x) for x in per_level],
                      "solved_argmax": [bool(x) for x in res["argmax_success"]]},
    }


def _save_png(levels: list, solved: list[float], path: Path, size: int = 96) -> None:
    """The test levels at the start of an episode in a grid, each framed green (solved in at least half the
    sampled episodes) or red (:mod:`pathcl.envs.leaper.render`'s frame and grid)."""
    from pathcl.envs.leaper import render, save_png
    from pathcl.train.interrupts import writing

    images = np.asarray(_draw_starts(_stacked(tuple(levels)), size))
    frames = [render._frame(img, render.SOLVED if s >= 0.5 else render.FAILED) for img, s in zip(images, solved,
                                                                                                   strict=True)]
    with writing():  # not cut half-written by a hard exit after a signal
        save_png(render._grid(frames, 10), path)


@partial(jax.jit, static_argnums=1)
def _draw_starts(levels: Any, size: int) -> jax.Array:
    from pathcl.envs.leaper.raster import draw_world

    states = jax.vmap(_start_state)(levels)
    return jax.vmap(lambda s: draw_world(s.level, s.traffic, s.x, s.y, size))(states)


# --- what the commands call (pathcl.registry: this module is Leaper's ``suites``) -----------------------
def policy_of_run(config: Any, network: Any, params: Any) -> LeaperPolicy:
    """The trained policy of a run (``pathcl.train.leaper`` config, network and parameters): observations of
    the run's size, the run's time limit."""
    env_params = config.leaper.env_params()
    return trained_policy(network, params, env_params)


def run_suites(policy: LeaperPolicy, suite: str = "all", *, episodes: int = EPISODES_PER_LEVEL,
               layouts: int = TEST_LEVELS, max_steps: int | None = None,
               png: Callable[[str], Path | None] | None = None, workers: int | None = None) -> dict[str, Any]:
    """``{"robustness": training levels, "generalization": test levels}`` (those of ``suite``). ``episodes``:
    sampled episodes per level (10); ``layouts``: test levels (100; the first of the shipped order), and 3x as
    many training levels (at most 300); ``max_steps``: the episode time limit (default the policy's, 1000);
    ``png(name)``: where the picture of the test levels goes (green frame: the sampled policy solved the level in
    at least half its episodes; red: it did not); ``workers`` is unused (one batched JAX loop)."""
    if suite not in ("robustness", "generalization", "all"):
        raise ValueError(f"suite must be robustness, generalization or all, got {suite!r}")
    if int(episodes) != episodes or episodes < 1 or int(layouts) != layouts or layouts < 1:
        raise ValueError(f"episodes and layouts must be integers >= 1, got {episodes!r}, {layouts!r}")
    if layouts > NUM_TEST:
        raise ValueError(f"Leaper has {NUM_TEST} test levels; --layouts {layouts} is too many")
    png = png or (lambda name: None)
    data = paper_dataset()
    parts = []  # (key, set name, levels, buckets); one jitted loop plays them all
    if suite in ("robustness", "all"):
        n = min(NUM_TRAIN, 3 * int(layouts))
        parts.append(("robustness", "paper-train", list(data.train[:n]), list(data.train_buckets[:n])))
    if suite in ("generalization", "all"):
        n = int(layouts)
        parts.append(("generalization", "paper-test", list(data.test[:n]), list(data.test_buckets[:n])))
    levels = [lv for part in parts for lv in part[2]]
    res = play(policy, levels, int(episodes), seed=0, max_steps=max_steps)
    results: dict[str, Any] = {}
    start = 0
    for key, name, lvs, buckets in parts:
        part = {k: v[start:start + len(lvs)] for k, v in res.items()}
        start += len(lvs)
        results[key] = {"suite": key, "set": name, **_summary(policy, part, buckets, int(episodes))}
        path = png(key) if key == "generalization" else None
        if path is not None:
            _save_png(lvs, results[key]["per_level"]["solved"], Path(path))
            results[key]["png"] = str(path)
    return {k: results[k] for k in ("robustness", "generalization") if k in results}


def markdown_table(results: dict[str, Any]) -> str:
    """Markdown: solved rates (sampled and argmax) of each part, and the by-tier table."""
    lines: list[str] = []
    parts = [(k, t) for k, t in (("generalization", "Test levels (held out; the paper's Table tab:leaper_results)"),
                                 ("robustness", "Training levels")) if results.get(k)]
    for key, title in parts:
        r = results[key]
        lines += [f"{title}, {r['policy']} policy, {r['levels']} levels: solved rate **{r['solved_rate']:.3f}** "
                  f"({r['episodes_per_level']} sampled episodes per level), argmax (1 episode per level) "
                  f"{r['solved_rate_argmax']:.3f}, mean return {r['mean_return']:.2f}, mean episode length "
                  f"{r['mean_length']:.1f}", ""]
        lines += ["| Axis | Tier 0 | Tier 1 | Tier 2 |", "|---|---|---|---|"]
        for axis in AXES:
            tiers = r["solved_rate_by_tier"].get(axis, {})
            cells = [f"{tiers[str(t)]:.3f}" if str(t) in tiers else "-" for t in range(3)]
            lines.append(f"| {AXIS_NAMES[axis]} | " + " | ".join(cells) + " |")
        lines.append("")
        if r.get("png"):
            lines += [f"![{key} levels]({Path(r['png']).name})", "",
                      "Green frame: the sampled policy solved the level in at least half of its episodes; red: it "
                      "did not.", ""]
    return "\n".join(lines)
