"""The paper's maze test suites (Appendix C.1) as pure results, plus their PNG and markdown views.

- Robustness: the 10 hand-made layouts of Jiang et al. (2021b), start, goal and direction fixed (but for
  SmallCorridor, whose goal dcd draws from 10 choices per environment: episode i uses choice i mod 10); the
  *stochastic* policy plays 100 episodes on each (each layout's own step limit unless overridden);
  reported as the solved rate (return > 0) per layout and their mean (Table "Solved rates after 20k PPO
  updates").
- Generalization: 1000 *valid* layouts drawn uniformly from Theta (the DR distribution) with a fixed
  seed; the *deterministic* (argmax) policy plays one episode on each; reported as the solved rate
  (Table "Generalization test solved rates"). We read "valid" (Appendix C.1.2) as solvable: about 6% of
  DR draws have no path to the goal, which would cap every solved rate near 0.94, below the paper's
  0.994, so unsolvable draws are skipped (``valid_only=False`` keeps them).

Policies are pure JAX functions ``act(policy_params, carry, obs, state, resets, key, deterministic) ->
(carry, actions)`` over a batch of environments; ``trained`` (a recurrent actor-critic), ``random``
(uniform actions, the floor) and ``oracle`` (BFS with full knowledge: it solves every solvable layout,
which checks the environment and the data).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from pathcl.envs.maze import (
    NUM_ACTIONS,
    MazeFamily,
    MazeLevel,
    MazeParams,
    oracle_action,
    reset,
    robustness_layouts,
    save_layout_grid,
    small_corridor_variants,
    stack_levels,
    step,
    time_limit,
)

__all__ = ["MazePolicy", "random_policy", "oracle_policy", "trained_policy", "robustness", "generalization",
           "generalization_suite", "markdown_table", "policy_of_run", "run_suites", "ROBUSTNESS_EPISODES",
           "GENERALIZATION_LAYOUTS", "GENERALIZATION_SEED"]

ROBUSTNESS_EPISODES = 100  # Appendix C.1.1: 100 episodes per layout
GENERALIZATION_LAYOUTS = 1000  # Appendix C.1.2: 1000 uniform layouts
GENERALIZATION_SEED = 12345  # fixed once, so every run is tested on the same 1000 layouts


@dataclass(frozen=True)
class MazePolicy:
    """A batched policy: ``init(n) -> carry`` and ``act`` (module docstring); ``params`` is traced."""

    name: str
    init: Callable[[int], Any]
    act: Callable[..., tuple[Any, jax.Array]]
    params: Any = None


def _random_act(params, carry, obs, state, resets, key, deterministic):
    return carry, jax.random.randint(key, resets.shape, 0, NUM_ACTIONS)


def _oracle_act(params, carry, obs, state, resets, key, deterministic):
    return carry, jax.vmap(oracle_action)(state)


def random_policy() -> MazePolicy:
    """Uniform random actions: the floor of every table."""
    return MazePolicy("random", lambda n: jnp.zeros((n,)), _random_act)


def oracle_policy() -> MazePolicy:
    """Shortest-path policy with full knowledge of the layout."""
    return MazePolicy("oracle", lambda n: jnp.zeros((n,)), _oracle_act)


def trained_policy(model: Any, params: Any, init_carry: Callable[[int], Any]) -> MazePolicy:
    """A recurrent actor-critic ``model.apply(params, obs, resets, carry) -> (carry, logits, value)``
    over time-major inputs (``pathcl.agents.networks.GridLSTMActorCritic``)."""

    def act(p, carry, obs, state, resets, key, deterministic):
        obs_t = jax.tree.map(lambda x: x[None], obs)
        carry, logits, _ = model.apply(p, obs_t, resets[None], carry)
        logits = logits[0]
        actions = jnp.where(deterministic, jnp.argmax(logits, axis=-1), jax.random.categorical(key, logits))
        return carry, actions

    return MazePolicy("trained", init_carry, act, params)


@partial(jax.jit, static_argnames=("act", "env_params", "num_steps", "deterministic"))
def _first_episodes(act, policy_params, carry, levels, key, env_params: MazeParams, num_steps: int,
                    deterministic: bool):
    """Play one episode per level (batched); returns (return, length, solved) per level."""
    obs, state = jax.vmap(reset, in_axes=(None, 0))(env_params, levels)
    n = levels.agent_dir.shape[0]

    def body(c, k):
        carry, obs, state, alive, ret, length, resets = c
        carry, action = act(policy_params, carry, obs, state, resets, k, deterministic)
        obs, state, reward, done = jax.vmap(step, in_axes=(None, 0, 0))(env_params, state, action)
        ret = ret + reward * alive
        length = length + alive.astype(jnp.int32)
        alive = alive & ~done
        return (carry, obs, state, alive, ret, length, done), None

    init = (carry, obs, state, jnp.ones(n, bool), jnp.zeros(n), jnp.zeros(n, jnp.int32), jnp.ones(n, bool))
    (_, _, _, _, ret, length, _), _ = jax.lax.scan(body, init, jax.random.split(key, num_steps))
    return ret, length, ret > 0


def play(policy: MazePolicy, levels: list[MazeLevel], *, seed: int, deterministic: bool,
         env_params: MazeParams | None = None, chunk: int = 1000) -> dict[str, np.ndarray]:
    """One episode on each level, in chunks of ``chunk`` environments; numpy arrays per level."""
    env_params = MazeParams() if env_params is None else env_params
    out: dict[str, list[np.ndarray]] = {"returns": [], "lengths": [], "solved": []}
    key = jax.random.PRNGKey(seed)
    for start in range(0, len(levels), chunk):
        part = stack_levels(levels[start : start + chunk])
        num_steps = int(jnp.max(jax.vmap(time_limit, in_axes=(None, 0))(env_params, part)))
        key, sub = jax.random.split(key)
        ret, length, solved = _first_episodes(policy.act, policy.params, policy.init(len(part.agent_dir)), part,
                                              sub, env_params, num_steps, deterministic)
        out["returns"].append(np.asarray(ret))
        out["lengths"].append(np.asarray(length))
        out["solved"].append(np.asarray(solved))
    return {k: np.concatenate(v) for k, v in out.items()}


def _with_max_steps(level: MazeLevel, max_steps: int | None) -> MazeLevel:
    if max_steps is None:
        return level
    return MazeLevel(walls=level.walls, agent_pos=level.agent_pos, agent_dir=level.agent_dir,
                     goal_pos=level.goal_pos, max_steps=int(max_steps))


def robustness(policy: MazePolicy, *, episodes: int = ROBUSTNESS_EPISODES, max_steps: int | None = None,
               seed: int = 0, png: str | Path | None = None) -> dict[str, Any]:
    """Solved rate of the stochastic policy on each of the 10 robustness layouts, and their mean."""
    layouts = robustness_layouts()
    names = list(layouts)
    # SmallCorridor has 10 goal choices and dcd draws one per env instance: episode i uses choice i % 10
    corridor = small_corridor_variants()
    levels = [_with_max_steps(corridor[i % len(corridor)] if n == "SmallCorridor" else layouts[n], max_steps)
              for n in names for i in range(episodes)]
    res = play(policy, levels, seed=seed, deterministic=False)
    solved = res["solved"].reshape(len(names), episodes)
    returns = res["returns"].reshape(len(names), episodes)
    per_layout = {n: float(s.mean()) for n, s in zip(names, solved, strict=True)}
    result = {
        "suite": "robustness",
        "policy": policy.name,
        "episodes_per_layout": episodes,
        "deterministic": False,
        "solved_rate": per_layout,
        "mean_return": {n: float(r.mean()) for n, r in zip(names, returns, strict=True)},
        "mean_solved_rate": float(np.mean(list(per_layout.values()))),
    }
    if png is not None:
        save_layout_grid([layouts[n] for n in names], [f"{n} {per_layout[n]:.2f}" for n in names],
                         [per_layout[n] >= 0.5 for n in names], png,
                         caption=f"title: layout and solved rate over {episodes} stochastic episodes; frame: green = "
                                 "solved rate >= 0.5 (\"solved\"), red = below 0.5 (\"failed\")")
    return result


def generalization_suite(layouts: int = GENERALIZATION_LAYOUTS, seed: int = GENERALIZATION_SEED,
                         valid_only: bool = True) -> list[MazeLevel]:
    """``layouts`` DR draws from ``numpy.random.default_rng(seed)``, skipping unsolvable ones if ``valid_only``."""
    family, rng, levels = MazeFamily(), np.random.default_rng(seed), []
    while len(levels) < layouts:
        level = family.sample_uniform(rng)
        if not valid_only or family.complexity(level)["solvable"]:
            levels.append(level)
    return levels


def generalization(policy: MazePolicy, *, layouts: int = GENERALIZATION_LAYOUTS, seed: int = GENERALIZATION_SEED,
                   valid_only: bool = True, png: str | Path | None = None, png_count: int = 20) -> dict[str, Any]:
    """Solved rate of the deterministic policy, one episode on each of ``layouts`` uniform layouts."""
    levels = generalization_suite(layouts, seed, valid_only)
    res = play(policy, levels, seed=seed, deterministic=True)
    blocks = np.array([lv.num_blocks for lv in levels])
    result = {
        "suite": "generalization",
        "policy": policy.name,
        "layouts": layouts,
        "layout_seed": seed,
        "valid_only": valid_only,
        "deterministic": True,
        "solved_rate": float(res["solved"].mean()),
        "mean_return": float(res["returns"].mean()),
        # solved rate by block count (0-19, 20-39, 40-60): where generalization breaks down
        "solved_rate_by_blocks": {
            f"{lo}-{hi}": float(res["solved"][(blocks >= lo) & (blocks <= hi)].mean())
            for lo, hi in ((0, 19), (20, 39), (40, 60)) if np.any((blocks >= lo) & (blocks <= hi))
        },
    }
    if png is not None:
        k = min(png_count, layouts)
        save_layout_grid(levels[:k], [f"#{i} ({levels[i].num_blocks} blocks)" for i in range(k)],
                         [bool(s) for s in res["solved"][:k]], png,
                         caption=f"the first {k} of {layouts} layouts; frame: green = solved in its one deterministic "
                                 "episode, red = not solved")
    return result


def markdown_table(results: dict[str, dict[str, Any]]) -> str:
    """A markdown table of robustness (per layout + mean) and generalization results."""
    lines = []
    rob = results.get("robustness")
    if rob is not None:
        lines += [f"Robustness ({rob['policy']} policy, {rob['episodes_per_layout']} stochastic episodes per layout)",
                  "", "| Layout | Solved rate |", "|---|---|"]
        lines += [f"| {name} | {rate:.2f} |" for name, rate in rob["solved_rate"].items()]
        lines += [f"| **Mean** | **{rob['mean_solved_rate']:.3f}** |", ""]
    gen = results.get("generalization")
    if gen is not None:
        lines += [f"Generalization ({gen['policy']} policy, {gen['layouts']} uniform layouts, deterministic): "
                  f"solved rate **{gen['solved_rate']:.3f}**, mean return {gen['mean_return']:.3f}", ""]
        if gen["solved_rate_by_blocks"]:
            lines += ["| Blocks | Solved rate |", "|---|---|"]
            lines += [f"| {k} | {v:.3f} |" for k, v in gen["solved_rate_by_blocks"].items()]
            lines.append("")
    return "\n".join(lines)


# --- what the commands call (pathcl.registry: this module is the maze's ``suites``) --------------------
def policy_of_run(config: Any, network: Any, params: Any) -> MazePolicy:
    """The trained policy of a run: ``network`` (``pathcl.train.maze.make_network(config)`` or from
    ``load_policy``) with ``params``; ``config`` is unused (the network holds everything)."""
    return trained_policy(network, params, network.initial_carry)


def run_suites(policy: MazePolicy, suite: str = "all", *, episodes: int = ROBUSTNESS_EPISODES,
               layouts: int = GENERALIZATION_LAYOUTS, max_steps: int | None = None,
               png: Callable[[str], Path | None] | None = None, workers: int | None = None) -> dict[str, Any]:
    """``{"robustness": ..., "generalization": ...}`` (those of ``suite``: ``"robustness"``,
    ``"generalization"`` or ``"all"``). ``episodes``: stochastic episodes per robustness layout (100);
    ``layouts``: generalization layouts (1000); ``max_steps``: the robustness layouts' step limit (default:
    each layout's own); ``png(name)``: where the layout picture of suite ``name`` goes (None: none);
    ``workers`` is unused (the suites run batched in one JAX process)."""
    png = png or (lambda name: None)
    results: dict[str, Any] = {}
    if suite in ("robustness", "all"):
        results["robustness"] = robustness(policy, episodes=episodes, max_steps=max_steps, png=png("robustness"))
    if suite in ("generalization", "all"):
        results["generalization"] = generalization(policy, layouts=layouts, png=png("generalization"))
    return results
