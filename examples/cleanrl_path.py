"""PPO with a PATH curriculum through ``pathcl.integrations.CurriculumVectorEnv``, CleanRL-style, in one file.

Run::

    python examples/cleanrl_path.py                          # 100k steps, about a minute on a laptop CPU
    python examples/cleanrl_path.py --total-timesteps 512    # a smoke test (what the test suite runs)
    python examples/cleanrl_path.py --curriculum dr          # any pathcl curriculum: path, plr, accel, ...

The environment, defined below, is a toy with levels: ``Corridor``, a 1-D corridor whose level is the goal's
signed distance ``g`` in {-8, ..., -1, 1, ..., 8} from the start. The observation shows the agent's position and
the goal; the reward on reaching it is ``1 - 0.9 * t / 24`` (MiniGrid's), 0 if 24 steps run out. Far goals are
hard to find by chance, so the curriculum DAG runs outward from the two neighbours of the start,
``1 -> 2 -> ... -> 8`` and ``-1 -> -2 -> ... -> -8``: PATH walks each chain as the student masters it.

What pathcl adds to an ordinary CleanRL PPO loop is four lines: wrap the vector env, ``start_rollout()`` instead
of ``reset()``, ``end_rollout(values, last_value)`` after the rollout (PATH gets each slot's mean return, episode
count and positive value loss), and no gradient step when ``batch.train`` is False (Robust PLR / ACCEL
exploratory batches). JAX, Flax and Optax, as pathcl's own trainers; no torch.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import flax.linen as nn
import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax.training.train_state import TrainState
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from pathcl.curricula import Curriculum, make_curriculum, paper_hparams
from pathcl.dag import ExplicitDAG
from pathcl.integrations import CurriculumVectorEnv, StickyLevel
from pathcl.scores import gae


@dataclass
class Args:
    """Every setting, with CleanRL's ``ppo.py`` defaults where it has one."""

    seed: int = 0
    curriculum: str = "path"  # any of pathcl.curricula.CURRICULA
    total_timesteps: int = 100_000
    num_envs: int = 8  # = the curriculum's batch size: one level per sub-env
    num_steps: int = 128  # rollout length per sub-env
    learning_rate: float = 2.5e-4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    num_minibatches: int = 4
    update_epochs: int = 4
    clip_coef: float = 0.2
    ent_coef: float = 0.01
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    buffer_size: int = 64  # curriculum level buffer (the paper's 4000 is for 20k updates of 32 workers)


# --- the environment: a corridor whose level is the goal ------------------------------------------------
MAX_GOAL = 8
MAX_STEPS = 24


class Corridor(gymnasium.Env):
    """1-D corridor; the level is the goal's signed distance ``g`` (``reset(options={"level": g})``, default 1).

    Observation ``[position / 8, goal / 8]``; actions 0 (left), 1 (right); the episode ends at the goal (reward
    ``1 - 0.9 t / 24``) or after 24 steps (truncated, reward 0). It reads its level from each reset's options
    only, so ``StickyLevel`` keeps it across autoresets.

    Attributes:
        finished: ``(level, return)`` of each completed episode (for inspection, e.g. by the tests).
    """

    observation_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
    action_space = spaces.Discrete(2)

    def __init__(self):
        self.goal, self.pos, self.t = 1, 0, 0
        self.finished: list[tuple[int, float]] = []

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        goal = int((options or {}).get("level", 1))
        if goal == 0 or abs(goal) > MAX_GOAL:
            raise ValueError(f"level must be a goal in -{MAX_GOAL}..-1 or 1..{MAX_GOAL}, got {goal!r}")
        self.goal, self.pos, self.t = goal, 0, 0
        return self._obs(), {}

    def step(self, action):
        self.pos += 1 if int(action) == 1 else -1
        self.t += 1
        terminated = self.pos == self.goal
        truncated = not terminated and self.t >= MAX_STEPS
        reward = 1.0 - 0.9 * self.t / MAX_STEPS if terminated else 0.0
        if terminated or truncated:
            self.finished.append((self.goal, reward))
        return self._obs(), reward, terminated, truncated, {}

    def _obs(self) -> np.ndarray:
        return np.array([self.pos / MAX_GOAL, self.goal / MAX_GOAL], dtype=np.float32)


def corridor_dag() -> ExplicitDAG:
    """Outward chains from the start's neighbours: 1 -> 2 -> ... -> 8 and -1 -> ... -> -8."""
    edges = [(s * d, s * (d + 1)) for s in (1, -1) for d in range(1, MAX_GOAL)]
    return ExplicitDAG(edges, complexity_fn=lambda g: {"distance": float(abs(g))})


def make_envs(args: Args) -> tuple[CurriculumVectorEnv, Curriculum]:
    """The wrapped vector env and its curriculum (the paper's MiniGrid hyperparameters, a smaller buffer)."""
    hparams = paper_hparams("minigrid", args.curriculum)
    if "buffer_size" in hparams:
        hparams["buffer_size"] = args.buffer_size
    curriculum = make_curriculum(args.curriculum, corridor_dag(), batch_size=args.num_envs, seed=args.seed, **hparams)
    # SAME_STEP: the observation after a done is the next episode's first one, as the GAE below assumes
    base = SyncVectorEnv([lambda: StickyLevel(Corridor()) for _ in range(args.num_envs)],
                         autoreset_mode=AutoresetMode.SAME_STEP)
    envs = CurriculumVectorEnv(base, curriculum, gamma=args.gamma, gae_lambda=args.gae_lambda)
    return envs, curriculum


# --- the agent --------------------------------------------------------------------------------------
class ActorCritic(nn.Module):
    """CleanRL's 64-64 tanh MLP, separate actor and critic."""

    num_actions: int

    @nn.compact
    def __call__(self, x):
        def mlp(out, scale):
            h = nn.tanh(nn.Dense(64, kernel_init=nn.initializers.orthogonal(np.sqrt(2)))(x))
            h = nn.tanh(nn.Dense(64, kernel_init=nn.initializers.orthogonal(np.sqrt(2)))(h))
            return nn.Dense(out, kernel_init=nn.initializers.orthogonal(scale))(h)

        return mlp(self.num_actions, 0.01), mlp(1, 1.0)[..., 0]


def make_functions(network: ActorCritic, args: Args):
    @jax.jit
    def act(params, obs, key):
        logits, value = network.apply(params, obs)
        action = jax.random.categorical(key, logits)
        logprob = jax.nn.log_softmax(logits)[jnp.arange(action.shape[0]), action]
        return action, logprob, value

    @jax.jit
    def value_fn(params, obs):
        return network.apply(params, obs)[1]

    @jax.jit
    def update_minibatch(state: TrainState, mb: dict[str, jax.Array]):
        def loss_fn(params):
            logits, value = network.apply(params, mb["obs"])
            logp_all = jax.nn.log_softmax(logits)
            logprob = logp_all[jnp.arange(mb["actions"].shape[0]), mb["actions"]]
            ratio = jnp.exp(logprob - mb["logprobs"])
            adv = (mb["advantages"] - mb["advantages"].mean()) / (mb["advantages"].std() + 1e-8)
            pg_loss = jnp.maximum(-adv * ratio, -adv * jnp.clip(ratio, 1 - args.clip_coef, 1 + args.clip_coef)).mean()
            v_loss = 0.5 * ((value - mb["returns"]) ** 2).mean()
            entropy = -(jnp.exp(logp_all) * logp_all).sum(-1).mean()
            return pg_loss - args.ent_coef * entropy + args.vf_coef * v_loss

        grads = jax.grad(loss_fn)(state.params)
        return state.apply_gradients(grads=grads)

    return act, value_fn, update_minibatch


# --- the loop -------------------------------------------------------------------------------------------
def train(args: Args, *, envs: CurriculumVectorEnv | None = None, curriculum: Curriculum | None = None,
          on_rollout_end: Callable[[int, list[Any]], None] | None = None, verbose: bool = False) -> dict[str, Any]:
    """Train for ``args.total_timesteps``; returns the env steps, the last rollout's mean return and the
    curriculum's stats. ``on_rollout_end(iteration, levels)`` is called after each ``end_rollout``."""
    if envs is None or curriculum is None:
        envs, curriculum = make_envs(args)
    batch_size = args.num_envs * args.num_steps
    num_iterations = max(1, args.total_timesteps // batch_size)
    minibatch_size = batch_size // args.num_minibatches
    key = jax.random.key(args.seed)
    network = ActorCritic(int(envs.single_action_space.n))
    key, init_key = jax.random.split(key)
    obs_dim = envs.single_observation_space.shape[0]
    state = TrainState.create(
        apply_fn=network.apply, params=network.init(init_key, jnp.zeros((1, obs_dim))),
        tx=optax.chain(optax.clip_by_global_norm(args.max_grad_norm), optax.adam(args.learning_rate, eps=1e-5)))
    act, value_fn, update_minibatch = make_functions(network, args)
    rng = np.random.default_rng(args.seed)
    shape = (args.num_steps, args.num_envs)
    env_steps, mean_return, start = 0, float("nan"), time.time()

    for iteration in range(num_iterations):
        # 1. the curriculum picks one level per sub-env; every sub-env resets onto its level
        obs, _ = envs.start_rollout(seed=args.seed * 100_003 + iteration)
        batch = envs.batch
        buf = {"obs": np.zeros((*shape, obs_dim), np.float32), "actions": np.zeros(shape, np.int32),
               "logprobs": np.zeros(shape, np.float32), "values": np.zeros(shape, np.float32),
               "rewards": np.zeros(shape, np.float32), "dones": np.zeros(shape, bool)}
        # 2. an ordinary rollout (the wrapper records each slot's rewards and episode ends)
        for t in range(args.num_steps):
            key, step_key = jax.random.split(key)
            action, logprob, value = jax.device_get(act(state.params, obs, step_key))
            buf["obs"][t], buf["actions"][t], buf["logprobs"][t], buf["values"][t] = obs, action, logprob, value
            obs, reward, terminated, truncated, _ = envs.step(action)
            buf["rewards"][t], buf["dones"][t] = reward, terminated | truncated
        last_value = np.asarray(value_fn(state.params, obs))
        # 3. feedback: per-slot mean return, episodes and positive value loss -> curriculum.update
        fed = envs.end_rollout(values=buf["values"], last_value=last_value)
        env_steps += batch_size
        mean_return = float(fed.mean_return[fed.episodes > 0].mean()) if fed.episodes.any() else mean_return
        if on_rollout_end is not None:
            on_rollout_end(iteration, list(batch.levels))
        # 4. PPO on training batches only (time-limit ends count as terminal, as in pathcl.scores)
        if batch.train:
            advantages = gae(buf["rewards"], buf["values"], buf["dones"], last_value, args.gamma, args.gae_lambda)
            flat = {"obs": buf["obs"].reshape(batch_size, obs_dim), "actions": buf["actions"].reshape(-1),
                    "logprobs": buf["logprobs"].reshape(-1), "advantages": advantages.reshape(-1).astype(np.float32),
                    "returns": (advantages + buf["values"]).reshape(-1).astype(np.float32)}
            for _ in range(args.update_epochs):
                order = rng.permutation(batch_size)
                for lo in range(0, batch_size, minibatch_size):
                    idx = order[lo:lo + minibatch_size]
                    state = update_minibatch(state, {k: v[idx] for k, v in flat.items()})
        stats = curriculum.stats()
        print(f"iteration {iteration + 1}/{num_iterations} steps {env_steps} return {mean_return:.3f} "
              f"phase {stats.get('phase', '-')} levels {sorted(batch.levels)} "
              f"({env_steps / (time.time() - start):.0f} steps/s)", flush=True)
    envs.close()
    return {"env_steps": env_steps, "mean_return": mean_return, "curriculum": curriculum.stats()}


def parse_args(argv: list[str] | None = None) -> Args:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    for f in dataclasses.fields(Args):
        parser.add_argument(f"--{f.name.replace('_', '-')}", type=type(f.default), default=f.default)
    return Args(**vars(parser.parse_args(argv)))


if __name__ == "__main__":
    train(parse_args())
