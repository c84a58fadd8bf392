"""PATH on Farama MiniGrid from a CleanRL-style loop: numpy only (no torch, no JAX), one file.

Run (``pip install minigrid``)::

    python examples/cleanrl_minigrid.py                              # 8 envs x 128 steps x 50 iterations
    python examples/cleanrl_minigrid.py --switch episode             # per-episode level switching
    python examples/cleanrl_minigrid.py --total-timesteps 4096 --curriculum dr

A level is a MiniGrid id and a layout seed, ``("MiniGrid-DoorKey-6x6-v0", 2)``: kinds Empty and DoorKey, sizes 5, 6
and 8, seeds 0-3. The curriculum DAG (``minigrid_dag``) runs from the empty 5x5 rooms to larger empty rooms and
to door-and-key rooms of the same size, then to larger door-and-key rooms. The sub-envs are
``pathcl.integrations.KwargsLevels`` (it builds and caches the MiniGrid env of each id, resets it with the level's
seed and keeps the level across autoresets), with a factory that flattens MiniGrid's 7x7x3 view, and
``Recorder``, which notes each episode's level and return for the summary and the tests.

The student is a linear softmax policy and a linear critic on the 7x7x3 egocentric view, trained with GAE
advantages (``pathcl.scores.gae``) by plain policy-gradient steps: a stand-in for your network, small enough for
a laptop. What pathcl adds to the loop is the same four lines as ``examples/cleanrl_path.py``: wrap the vector
env, ``start_rollout()``, ``end_rollout(values, last_value)``, and ``if envs.train`` (the gradient step on the
steps of ``envs.train_mask``).

``--switch episode`` is the mode for episodes longer than a rollout (DoorKey-8x8 allows 640 steps; with 128-step
rollouts per-rollout switching would cut most episodes before they end, and the curriculum would get levels
without a completed episode).

Measured (one run each at the defaults, 51,200 steps, seed 0; a 2-core machine whose cores were both busy with
a training sweep, load average ~6.5, so wall times are ~2x the CPU times):

- ``--switch rollout``: 10.0 CPU-s (16 s wall); 50 curriculum updates, 210 episodes completed (the resets at each
  rollout start cut the rest), PATH advances 49, mean return of the last update 0.65;
- ``--switch episode`` (re-measured after issue 14's at-once switching, same machine and load): 11.9 CPU-s (19 s
  wall); 326 episodes completed, every one delivered to its own slot (no episode is dropped or waits), 40 batches
  complete, PATH advances 41, mean return of the last rollout's episodes 0.03. (The earlier rule, where a batch
  waited for its slowest slot and replayed the others' levels meanwhile, completed 578 mostly short episodes on
  20 batches, 16 advances.)

Per-episode switching plays every episode to its end and hands each sub-env its next level the moment its
episode ends. Fewer episodes end in the same 51,200 steps than under the earlier rule, whose extra episodes were
replays of levels whose slot had already been scored, while PATH's pointers advance more often (41 against 16).
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium
import minigrid  # noqa: F401 - registers the MiniGrid ids
import numpy as np
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from gymnasium.wrappers import FlattenObservation
from minigrid.wrappers import ImgObsWrapper

from pathcl.curricula import Curriculum, make_curriculum, paper_hparams
from pathcl.dag import ExplicitDAG
from pathcl.integrations import CurriculumVectorEnv, KwargsLevels
from pathcl.scores import gae

KINDS = ("Empty", "DoorKey")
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


def minigrid_id(kind: str, size: int) -> str:
    return f"MiniGrid-{kind}-{size}x{size}-v0"


def make_minigrid(env_id: str) -> gymnasium.Env:
    """``KwargsLevels``' factory: the MiniGrid env of ``env_id`` with its 7x7x3 view flattened (uint8, 147)."""
    return FlattenObservation(ImgObsWrapper(gymnasium.make(env_id)))


class Recorder(gymnasium.Wrapper):
    """Notes each reset's level (``resets``) and each finished episode's ``(level, return, reset_index)``
    (``finished``); the level itself lives in the wrapped :class:`KwargsLevels`."""

    def __init__(self, env: gymnasium.Env):
        super().__init__(env)
        self.resets: list[tuple[str, int]] = []
        self.finished: list[tuple[tuple[str, int], float, int]] = []
        self._ret = 0.0

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.resets.append(info["level"])
        self._ret = 0.0
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._ret += float(reward)
        if terminated or truncated:
            self.finished.append((info["level"], self._ret, len(self.resets) - 1))
        return obs, reward, terminated, truncated, info


def make_sub_env() -> gymnasium.Env:
    return Recorder(KwargsLevels((minigrid_id("Empty", 5), 0), factory=make_minigrid))


def minigrid_dag() -> ExplicitDAG:
    """Empty n -> Empty n' (next size), Empty n -> DoorKey n, DoorKey n -> DoorKey n'; any seed to any seed."""
    edges = []
    for i, n in enumerate(SIZES):
        for s in SEEDS:
            for s2 in SEEDS:
                edges.append(((minigrid_id("Empty", n), s), (minigrid_id("DoorKey", n), s2)))
                if i + 1 < len(SIZES):
                    edges.append(((minigrid_id("Empty", n), s), (minigrid_id("Empty", SIZES[i + 1]), s2)))
                    edges.append(((minigrid_id("DoorKey", n), s), (minigrid_id("DoorKey", SIZES[i + 1]), s2)))
    return ExplicitDAG(edges)


def make_envs(args: Args) -> tuple[CurriculumVectorEnv, Curriculum]:
    updates = max(1, args.total_timesteps // (args.num_envs * args.num_steps))
    hparams = paper_hparams("minigrid", args.curriculum, batch_size=args.num_envs, updates=updates)
    if "eps_es" in hparams:
        hparams["eps_es"] = args.eps_es
    curriculum = make_curriculum(args.curriculum, minigrid_dag(), batch_size=args.num_envs, seed=args.seed, **hparams)
    vec = SyncVectorEnv([make_sub_env for _ in range(args.num_envs)], autoreset_mode=AutoresetMode.SAME_STEP)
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
    start, mean_return, updates, delivered = time.process_time(), float("nan"), 0, 0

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
        done_eps = result.episodes.sum()
        if done_eps or args.switch == "rollout":  # per episode: no episode ended, nothing for the curriculum
            updates += 1
        if done_eps:
            delivered += int(done_eps)
            mean_return = float((result.returns * result.episodes).sum() / done_eps)
        if on_rollout_end is not None:
            on_rollout_end(iteration, result)
        if envs.train:  # 4. the policy-gradient step, on the steps of training levels (exploratory ones: none)
            adv = gae(np.stack(rews), values, np.stack(dones), last_value, args.gamma, args.gae_lambda)
            target = adv + values
            adv = (adv - adv.mean()) / (adv.std() + 1e-8)
            keep = envs.train_mask.reshape(-1)  # (T, B) -> the rows of the flattened rollout
            x = np.concatenate(xs)[keep]
            adv, target = adv.reshape(-1)[keep], target.reshape(-1)[keep]
            logits = x @ w_pi
            p = np.exp(logits - logits.max(axis=1, keepdims=True))
            p /= p.sum(axis=1, keepdims=True)
            onehot = np.eye(n_act)[np.concatenate(acts)[keep]]
            w_pi += args.learning_rate * x.T @ ((onehot - p) * adv.reshape(-1, 1)) / len(x)
            w_v += args.learning_rate * x.T @ (target - x @ w_v) / len(x)
    stats = curriculum.stats()
    return {"env_steps": num_iterations * b * t_len, "cpu_s": time.process_time() - start, "updates": updates,
            "mean_return": mean_return, "episodes_delivered": delivered,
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
    episodes = sum(len(e.finished) for e in envs.unwrapped.envs)
    print({**out, "episodes_completed": episodes})
