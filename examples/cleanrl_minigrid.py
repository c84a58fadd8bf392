"""PATH on Farama MiniGrid from a CleanRL-style loop: numpy only (no torch, no JAX), one file.

Run (``pip install minigrid``)::

    python examples/cleanrl_minigrid.py                              # 8 envs x 128 steps x 50 iterations
    python examples/cleanrl_minigrid.py --switch episode             # per-episode level switching
    python examples/cleanrl_minigrid.py --total-timesteps 4096 --curriculum dr

A level is a MiniGrid environment's constructor arguments and a layout seed: ``(kind, size, seed)`` with kind
``"empty"`` (``minigrid.envs.EmptyEnv``) or ``"doorkey"`` (``DoorKeyEnv``), size 5, 6 or 8 and seed 0-3. The
curriculum DAG (``minigrid_dag``) runs from the empty 5x5 rooms to larger empty rooms and to door-and-key rooms
of the same size, then to larger door-and-key rooms. ``MiniGridLevels`` is the env with a settable, sticky
``level`` (it rebuilds the MiniGrid env when the kind or size changes and resets it with the level's seed);
``pathcl.integrations.KwargsLevels`` is the library's general form of it.

The student is a linear softmax policy and a linear critic on the 7x7x3 egocentric view, trained with GAE
advantages (``pathcl.scores.gae``) by plain policy-gradient steps: a stand-in for your network, small enough for
a laptop. What pathcl adds to the loop is the same four lines as ``examples/cleanrl_path.py``: wrap the vector
env, ``start_rollout()``, ``end_rollout(values, last_value)``, and ``if envs.batch.train``.

``--switch episode`` is the mode for episodes longer than a rollout (DoorKey-8x8 allows 640 steps; with 128-step
rollouts per-rollout switching would cut most episodes before they end, and the curriculum would get levels
without a completed episode).

Measured (one run each at the defaults, 51,200 steps, seed 0; a 2-core machine whose cores were both busy with
a training sweep, load average ~6.5, so wall times are ~2x the CPU times):

- ``--switch rollout``: 8.3 CPU-s (17 s wall); 50 curriculum updates, 210 episodes completed (the resets at each
  rollout start cut the rest), PATH advances 49, mean return of the last update 0.65;
- ``--switch episode``: 8.2 CPU-s (16 s wall); 20 curriculum updates (one per batch whose every slot completed an
  episode), 578 episodes completed, of which 152 dropped (in flight on an old level when its batch was updated),
  advances 16, mean return of the last update 0.29.

Per-episode switching plays every episode to its end (2.8x as many completed episodes here) but updates the
curriculum less often, since a batch waits for its slowest slot.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from minigrid.envs import DoorKeyEnv, EmptyEnv

from pathcl.curricula import Curriculum, make_curriculum, preset
from pathcl.dag import ExplicitDAG
from pathcl.integrations import CurriculumVectorEnv
from pathcl.scores import gae

KINDS = {"empty": EmptyEnv, "doorkey": DoorKeyEnv}
SIZES = (5, 6, 8)
SEEDS = (0, 1, 2, 3)


@dataclass
class Args:
    """Every setting of the run."""

    seed: int = 0
    curriculum: str = "path"  # any of pathcl.curricula.CURRICULA
    switch: str = "rollout"  # "rollout" or "episode" (CurriculumVectorEnv)
    total_timesteps: int = 51_200
    num_envs: int = 8  # = the curriculum's batch size
    num_steps: int = 128  # rollout length per sub-env
    learning_rate: float = 0.05
    gamma: float = 0.99
    gae_lambda: float = 0.95
    eps_es: float = 0.5  # PATH's mastery threshold on the mean return (MiniGrid returns are in [0, 1])


class MiniGridLevels(gymnasium.Env):
    """A MiniGrid env whose level ``(kind, size, seed)`` is set by ``reset(options={"level": ...})`` or the
    ``level`` attribute and kept across resets (pathcl's level convention).

    Observations: the flattened 7x7x3 egocentric image (uint8), the same shape for every level. Actions: MiniGrid's
    7. ``finished``: ``(level, return, reset_index)`` of every episode completed (for the tests).
    """

    observation_space = spaces.Box(0, 255, (7 * 7 * 3,), np.uint8)
    action_space = spaces.Discrete(7)

    def __init__(self, level: tuple[str, int, int] = ("empty", 5, 0)):
        self.level = tuple(level)
        self._env: gymnasium.Env | None = None
        self._built: tuple[str, int] | None = None
        self._ret = 0.0
        self.resets: list[tuple[str, int, int]] = []
        self.finished: list[tuple[tuple[str, int, int], float, int]] = []

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if options and "level" in options:
            self.level = tuple(options["level"])
        kind, size, layout_seed = self.level
        if self._built != (kind, size):  # rebuild only when the constructor arguments change
            self._env = KINDS[kind](size=size)
            self._built = (kind, size)
        obs, info = self._env.reset(seed=int(layout_seed))
        self._ret = 0.0
        self.resets.append(self.level)
        return obs["image"].reshape(-1), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self._env.step(int(action))
        self._ret += float(reward)
        if terminated or truncated:
            self.finished.append((self.level, self._ret, len(self.resets) - 1))
        return obs["image"].reshape(-1), float(reward), terminated, truncated, info


def minigrid_dag() -> ExplicitDAG:
    """empty n -> empty n' (next size), empty n -> doorkey n, doorkey n -> doorkey n'; any seed to any seed."""
    edges = []
    for i, n in enumerate(SIZES):
        for s in SEEDS:
            for s2 in SEEDS:
                edges.append((("empty", n, s), ("doorkey", n, s2)))
                if i + 1 < len(SIZES):
                    edges.append((("empty", n, s), ("empty", SIZES[i + 1], s2)))
                    edges.append((("doorkey", n, s), ("doorkey", SIZES[i + 1], s2)))
    return ExplicitDAG(edges)


def make_envs(args: Args) -> tuple[CurriculumVectorEnv, Curriculum]:
    updates = max(1, args.total_timesteps // (args.num_envs * args.num_steps))
    hparams = preset("minigrid", args.curriculum, batch_size=args.num_envs, updates=updates, warn=False)
    if "eps_es" in hparams:
        hparams["eps_es"] = args.eps_es
    curriculum = make_curriculum(args.curriculum, minigrid_dag(), batch_size=args.num_envs, seed=args.seed, **hparams)
    vec = SyncVectorEnv([MiniGridLevels for _ in range(args.num_envs)], autoreset_mode=AutoresetMode.SAME_STEP)
    envs = CurriculumVectorEnv(vec, curriculum, switch=args.switch, gamma=args.gamma, gae_lambda=args.gae_lambda)
    return envs, curriculum


def train(args: Args, envs: CurriculumVectorEnv | None = None, curriculum: Curriculum | None = None,
          on_rollout_end: Callable[[int, Any], None] | None = None) -> dict[str, Any]:
    """The loop; ``on_rollout_end(iteration, result)`` sees what each ``end_rollout`` returned."""
    if envs is None:
        envs, curriculum = make_envs(args)
    rng = np.random.default_rng(args.seed)
    b, t_len = args.num_envs, args.num_steps
    dim = envs.single_observation_space.shape[0] + 1  # + a bias feature
    n_act = envs.single_action_space.n
    w_pi, w_v = np.zeros((dim, n_act)), np.zeros(dim)
    num_iterations = max(1, args.total_timesteps // (b * t_len))
    start, mean_return, updates = time.process_time(), float("nan"), 0

    def features(obs):
        return np.concatenate([obs.astype(np.float64) / 10.0, np.ones((len(obs), 1))], axis=1)

    for iteration in range(num_iterations):
        obs, _ = envs.start_rollout(seed=args.seed * 100_003 + iteration)  # 1. the curriculum's levels
        xs, acts, rews, dones, vals = [], [], [], [], []
        for _ in range(t_len):  # 2. an ordinary rollout
            x = features(obs)
            logits = x @ w_pi
            p = np.exp(logits - logits.max(axis=1, keepdims=True))
            p /= p.sum(axis=1, keepdims=True)
            action = (p.cumsum(axis=1) > rng.random((b, 1))).argmax(axis=1)
            xs.append(x)
            acts.append(action)
            vals.append(x @ w_v)
            obs, reward, terminated, truncated, _ = envs.step(action)
            rews.append(reward)
            dones.append(terminated | truncated)
        values, last_value = np.stack(vals), features(obs) @ w_v
        result = envs.end_rollout(values=values, last_value=last_value)  # 3. scores -> curriculum.update
        if result is not None:
            updates += 1
            done_eps = result.episodes.sum()
            if done_eps:
                mean_return = float((result.returns * result.episodes).sum() / done_eps)
        if on_rollout_end is not None:
            on_rollout_end(iteration, result)
        if envs.batch.train:  # 4. the policy-gradient step (exploratory batches: none)
            adv = gae(np.stack(rews), values, np.stack(dones), last_value, args.gamma, args.gae_lambda)
            target = adv + values
            adv = (adv - adv.mean()) / (adv.std() + 1e-8)
            x = np.concatenate(xs)
            logits = x @ w_pi
            p = np.exp(logits - logits.max(axis=1, keepdims=True))
            p /= p.sum(axis=1, keepdims=True)
            onehot = np.eye(n_act)[np.concatenate(acts)]
            w_pi += args.learning_rate * x.T @ ((onehot - p) * adv.reshape(-1, 1)) / len(x)
            w_v += args.learning_rate * x.T @ (target.reshape(-1) - x @ w_v) / len(x)
    stats = curriculum.stats()
    return {"env_steps": num_iterations * b * t_len, "cpu_s": time.process_time() - start, "updates": updates,
            "mean_return": mean_return, "dropped_episodes": envs.feedback.dropped_episodes,
            "advances": stats.get("advances"), "terminated_paths": stats.get("terminated_paths"),
            "phase": stats.get("phase")}


def parse_args(argv: list[str] | None = None) -> Args:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    for f in dataclasses.fields(Args):
        parser.add_argument("--" + f.name.replace("_", "-"), type=type(f.default), default=f.default)
    return Args(**vars(parser.parse_args(argv)))


if __name__ == "__main__":
    args = parse_args()
    envs, curriculum = make_envs(args)
    out = train(args, envs, curriculum)
    episodes = sum(len(e.unwrapped.finished) for e in envs.unwrapped.envs)
    print({**out, "episodes_completed": episodes})
