"""Train a PPO student on the MiniGrid maze with a curriculum (paper Section 4.1).

The loop is :func:`pathcl.train.loop.train_loop` (docs/design.md, "The training loop"); this module gives it the
maze's rollout and PPO update, one trip per batch::

    batch   = curriculum.sample()                     # B levels, their slots, batch.train
    levels  = family.stack(batch.levels)              # LevelArrays with a leading axis of B
    rollout = rollout_fn(params, levels, key)         # jitted: B workers x T steps, GAE, per-slot stats
    if batch.train: train_state = ppo.update(...)     # one PPO update = epochs x minibatches grad steps
    curriculum.update(batch, returns=, scores=, episodes=)   # numpy arrays (B,)
    log / evaluate / checkpoint every k PPO updates

Each worker plays its slot's level for the whole rollout: the environment auto-resets to the *same*
level after each episode, and every rollout starts from a fresh reset with a zero LSTM carry (the levels
change from one batch to the next), so nothing is carried from one batch to the next.

Counting. ``update`` in the metrics (and ``TrainConfig.updates``) counts *PPO updates*: batches with
``batch.train``, each one policy-gradient update on ``B * T`` environment steps (the paper's x-axis,
Section 4). Batches with ``batch.train == False`` (Robust PLR's and ACCEL's exploratory batches of new or
edited levels) are rolled out and scored but take no gradient step; they do not count as PPO updates and
are counted separately as ``exploratory_batches``. ``env_steps`` counts the steps of both kinds.

Randomness. One integer ``seed`` seeds everything: the curriculum's numpy Generator
(``make_curriculum(seed=seed)``) and the JAX key ``jax.random.key(seed)``, split once into a
parameter-initialization key and the *loop key*. Every batch splits the loop key into
``(loop key, rollout key, update key)``. The checkpoint stores the loop key, the curriculum's
``state_dict()`` (its Generator state included), the train state and the counters, so a resumed run
repeats exactly what the uninterrupted run would have done (bit-exact on the same CPU and software).

Metrics (one ``metrics.jsonl`` line per ``log_interval`` PPO updates, plus one for a last partial interval;
:mod:`pathcl.train.metrics`): ``update``, ``env_steps``, ``exploratory_batches``; over the interval's training
batches ``mean_return`` (mean over slots with a completed episode of their mean episodic return),
``solved_rate`` (fraction of those slots with return > 0), ``score_mean`` (positive value loss),
``episodes_per_slot``, ``distinct_levels`` (distinct levels per training batch: a replay batch can draw one
buffer entry for several slots); ``explore_mean_return`` and ``explore_solved_rate`` (exploratory batches); the
PPO losses averaged over the
interval's updates (``loss``, ``policy_loss``, ``value_loss``, ``entropy``, ``approx_kl``, ``clip_frac``,
``grad_norm``); ``phase``, ``terminated_paths``, ``buffer_fill`` and the whole ``curriculum.stats()`` under
``curriculum``; ``level_blocks``, ``level_shortest_path``, ``level_solvable``: means over every level sampled in
the interval, and ``train_level_*`` the same over the training batches' levels only (Robust PLR's and ACCEL's
replayed levels); and the wall-clock figures :data:`TIMING_KEYS` (``time_s`` since this process started training,
``updates_per_s``, ``env_steps_per_s``), the only keys that differ between a resumed and an uninterrupted run.
The same numbers go to TensorBoard (``tb/``, tags ``train/<key>``, ``curriculum/<key>``, ``eval/<key>``).

Run directory: :mod:`pathcl.train.rundir`; checkpoints: :mod:`pathcl.train.checkpoint` (the partial log
interval is checkpointed too, so a run stopped between two log lines resumes to the same lines).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import jax
import jax.numpy as jnp

from pathcl.agents.networks import (
    GridLSTMActorCritic,
    categorical_log_prob,
    categorical_sample,
)
from pathcl.agents.ppo import PPOConfigBase, RolloutBatch, TrainState, create_train_state, gae, slot_stats
from pathcl.agents.ppo import update as ppo_update
from pathcl.environments.maze import Maze
from pathcl.train import generic
from pathcl.train.config import RunConfig
from pathcl.train.loop import Hooks, TrainResult
from pathcl.train.metrics import TIMING_KEYS

# Defined here before the shared loop and imported from here elsewhere: still importable (explicit re-exports).
from pathcl.train.metrics import write_eval_tb as write_eval_tb
from pathcl.train.progress import COMPILE_NOTICE as COMPILE_NOTICE
from pathcl.train.progress import Progress as Progress

__all__ = [
    "MazePPOConfig",
    "NetworkConfig",
    "MazeConfig",
    "TrainConfig",
    "PRESETS",
    "TrainResult",
    "TIMING_KEYS",
    "make_network",
    "make_env_params",
    "make_family",
    "init_train_state",
    "make_rollout",
    "make_episode_rollout",
    "make_hooks",
    "train",
    "load_policy",
    "benchmark",
]


@dataclass(frozen=True)
class MazePPOConfig(PPOConfigBase):
    """PPO hyperparameters; defaults are Table ``tab:hyperparams`` (MiniGrid column) of the paper.

    Attributes:
        gamma: discount, 0.995.
        gae_lambda: GAE lambda, 0.95.
        num_workers: parallel workers B (one level each per rollout), 32.
        rollout_len: steps per worker per rollout T, 256. One PPO update uses ``B * T`` = 8192 env steps.
        epochs: PPO epochs per update, 5.
        minibatches: minibatches per epoch, 1; they split the *workers* (``num_workers`` must divide).
        clip_eps: PPO ratio clip range, 0.2; also the value-clipping range when ``clip_value``.
        lr: Adam learning rate, 1e-4 (constant).
        adam_eps: Adam epsilon, 1e-5.
        max_grad_norm: global gradient-norm clip, 0.5.
        clip_value: PPO value clipping, True ("yes").
        value_coef: value loss coefficient, 0.5.
        entropy_coef: student entropy coefficient, 0.0.
        normalize_advantages: standardize advantages per minibatch (dcd, JaxUED), True. Not in the table.
        score_aggregate: how the positive value loss is averaged per slot, ``"steps"`` or ``"episodes"``
            (:mod:`pathcl.scores`); ``"steps"`` (the paper's 1/T sum over the rollout). Not in the table.
        bootstrap_time_limits: an episode that ends at the time limit is truncated, not terminal: GAE bootstraps
            from the critic there (:func:`gae`'s ``truncated``; dcd's ``handle_timelimits``, true in its shipped
            MiniGrid configs). False: the time limit is terminal (JaxUED; not in the paper's table).
    """

    gamma: float = 0.995
    gae_lambda: float = 0.95
    num_workers: int = 32
    rollout_len: int = 256
    epochs: int = 5
    minibatches: int = 1
    clip_eps: float = 0.2
    lr: float = 1e-4
    adam_eps: float = 1e-5
    max_grad_norm: float = 0.5
    clip_value: bool = True
    value_coef: float = 0.5
    entropy_coef: float = 0.0
    normalize_advantages: bool = True
    score_aggregate: str = "steps"
    bootstrap_time_limits: bool = False

    def __post_init__(self):
        self._check_common()
        self._check_minibatches_split_workers()


@dataclass(frozen=True)
class NetworkConfig:
    """Sizes of :class:`~pathcl.agents.networks.GridLSTMActorCritic` (dcd / JaxUED student).

    Attributes:
        conv_features: 16; direction_features: 5; lstm_features: 256; head_features: 32.
        num_actions: the policy's action count, 3 (turn left, turn right, forward: the maze's only actions with
            an effect) or 7 (MiniGrid's whole action set, as dcd's and JaxUED's maze students have; the other 4
            are no-ops that still take a time step, :mod:`pathcl.envs.maze.env`).
    """

    conv_features: int = 16
    direction_features: int = 5
    lstm_features: int = 256
    head_features: int = 32
    num_actions: int = 3

    def __post_init__(self):
        if self.num_actions not in NUM_ACTIONS_CHOICES:
            raise ValueError(f"network.num_actions must be 3 (the maze's actions) or 7 (MiniGrid's whole set, as dcd "
                             f"and JaxUED), got {self.num_actions!r}")


NUM_ACTIONS_CHOICES = (3, 7)
REPLAY_MODES = ("rollout", "episode")


@dataclass(frozen=True)
class MazeConfig:
    """Maze environment and level family (paper Section 4.1, Appendix "Implementation Details / MiniGrid").

    Attributes:
        max_steps: episode time limit T_max, 250.
        reward_penalty: ``c`` in the goal reward ``1 - c t / T_max``, 1.0 (paper; dcd uses 0.9).
        max_blocks: most interior blocks, 60.
        k_max: a DAG transition adds ``K ~ U{1..k_max}`` blocks, 5.
    """

    max_steps: int = 250
    reward_penalty: float = 1.0
    max_blocks: int = 60
    k_max: int = 5


@dataclass(frozen=True)
class TrainConfig(RunConfig):
    """Everything that defines a maze training run: :class:`~pathcl.train.config.RunConfig`'s fields (the paper's
    20k updates, evaluation every 1000) and the maze's own.

    Attributes:
        replay_mode: how PLR, Robust PLR and ACCEL replay, ``"rollout"`` (default: each worker plays its drawn
            level for the whole rollout, as JaxUED) or ``"episode"`` (dcd's runner: in a replay batch a worker whose
            episode ends takes a new draw from the replay distribution, and every episode played, the rollout's
            unfinished last one included, scores its level; :func:`pathcl.train.loop.train_loop`'s
            ``episode_rollout``). Exploratory batches (new and edited levels) keep one level per worker in both,
            as in dcd. Other curricula refuse ``"episode"``.
        ppo: :class:`MazePPOConfig`, Table ``tab:hyperparams`` MiniGrid column.
        network: :class:`NetworkConfig`.
        maze: :class:`MazeConfig`.
    """

    replay_mode: str = "rollout"
    ppo: MazePPOConfig = field(default_factory=MazePPOConfig)
    network: NetworkConfig = field(default_factory=NetworkConfig)
    maze: MazeConfig = field(default_factory=MazeConfig)

    CURRICULUM_COLUMN: ClassVar[str] = Maze.curriculum_column
    SUB_CONFIGS: ClassVar[dict[str, type]] = {"ppo": MazePPOConfig, "network": NetworkConfig, "maze": MazeConfig}

    def __post_init__(self):
        super().__post_init__()
        if self.replay_mode not in REPLAY_MODES:
            raise ValueError(f"TrainConfig.replay_mode must be one of {', '.join(map(repr, REPLAY_MODES))}, got "
                             f"{self.replay_mode!r}")


#: ``paper``: Table ``tab:hyperparams`` (MiniGrid column) and the dcd/JaxUED network (LSTM 256), 20k updates.
#:
#: ``cpu``: the same algorithm sized for a 2-core laptop CPU: 16 workers (not 32) x 256 steps (the paper's
#: rollout length, so a whole 250-step episode fits in a rollout), LSTM 64 (not 256), Adam lr 3e-4 (not 1e-4)
#: and 2000 updates, so that a run takes minutes, not hours. Its throughput and first learning curves are in
#: ``benchmarks/maze_throughput.py``, the cpu-scale sweeps' results in ``results/maze-cpu``.
PRESETS: dict[str, TrainConfig] = {
    "paper": TrainConfig(),
    "cpu": TrainConfig(
        preset="cpu",
        updates=2000,
        log_interval=10,
        eval_interval=250,
        checkpoint_interval=50,
        ppo=MazePPOConfig(num_workers=16, rollout_len=256, lr=3e-4),
        network=NetworkConfig(lstm_features=64),
    ),
}



# --- building blocks -------------------------------------------------------------------------------
def make_network(config: TrainConfig) -> GridLSTMActorCritic:
    """The student network of ``config`` (one shared instance per network config, see :func:`_network`)."""
    return _network(config.network)


@functools.lru_cache(maxsize=8)
def _network(n: NetworkConfig) -> GridLSTMActorCritic:
    # One instance per config: its bound ``apply`` is a static field of the train state, and bound methods
    # compare by the identity of their instance, so sharing it lets jit reuse compilations.
    return GridLSTMActorCritic(
        num_actions=n.num_actions,
        conv_features=n.conv_features,
        direction_features=n.direction_features,
        lstm_features=n.lstm_features,
        head_features=n.head_features,
    )


def make_env_params(config: TrainConfig):
    from pathcl.envs.maze import MazeParams

    return MazeParams(max_steps=config.maze.max_steps, reward_penalty=config.maze.reward_penalty)


def make_family(config: TrainConfig):
    """The maze level family, wrapped in :class:`pathcl.dag.PerturbedFamily` when ``config.p_perturb > 0``."""
    from pathcl.envs.maze import MazeFamily

    family = MazeFamily(max_blocks=config.maze.max_blocks, k_max=config.maze.k_max, max_steps=config.maze.max_steps)
    return generic.perturbed(family, config.p_perturb)


def init_train_state(config: TrainConfig, network: GridLSTMActorCritic, key: jax.Array) -> TrainState:
    """Fresh parameters (from ``key``) and Adam state for ``network``."""
    from pathcl.envs.maze import MazeObs

    view = 5
    b = config.ppo.num_workers
    obs = MazeObs(image=jnp.zeros((1, b, view, view, 3), jnp.uint8), direction=jnp.zeros((1, b), jnp.int32))
    params = _init_params(network, key, obs, jnp.ones((1, b), bool), network.initial_carry(b))
    return create_train_state(network.apply, params, config.ppo)


@functools.partial(jax.jit, static_argnums=0)
def _init_params(network, key, obs, resets, carry):
    return network.init(key, obs, resets, carry)


def time_limited(rewards, dones, ppo):
    """The steps whose episode ended at the time limit, where ``ppo.bootstrap_time_limits`` (else None: every episode
    end is terminal). The maze pays a positive reward only at the goal, so an episode that ends on a reward of 0 ran
    out of time (a goal reached on the very last step at ``reward_penalty`` 1 also pays 0 and counts as a time-out:
    its value target is then the critic's own, as dcd's ``bad_masks`` would have it for any time-out)."""
    return (dones & (rewards <= 0)) if ppo.bootstrap_time_limits else None


@functools.lru_cache(maxsize=8)  # one compilation per (network, env, PPO settings) and process
def make_rollout(network: GridLSTMActorCritic, env_params: Any, ppo: MazePPOConfig) -> Callable:
    """A jitted ``rollout(params, levels, key) -> (RolloutBatch, SlotStats)``.

    B = ``levels``' leading axis workers run ``ppo.rollout_len`` steps each on their own level, starting
    from a reset and a zero LSTM carry; then GAE (``ppo.gamma``, ``ppo.gae_lambda``) and the per-slot
    positive value loss, mean return and completed-episode count are computed on the device.
    """
    from pathcl.envs.maze import reset, step

    num_t = ppo.rollout_len
    v_reset = jax.vmap(reset, in_axes=(None, 0))
    v_step = jax.vmap(step, in_axes=(None, 0, 0))

    def rollout(params, levels, key):
        obs, state = v_reset(env_params, levels)
        num_b = obs.direction.shape[0]
        carry0 = network.initial_carry(num_b)

        def body(c, k):
            obs, state, carry, resets = c
            carry, logits, value = network.apply(params, jax.tree.map(lambda x: x[None], obs), resets[None], carry)
            logits, value = logits[0], value[0]
            action = categorical_sample(k, logits)
            log_prob = categorical_log_prob(logits, action)
            next_obs, state, reward, done = v_step(env_params, state, action)
            return (next_obs, state, carry, done), (obs, action, log_prob, value, reward, done, resets)

        init = (obs, state, carry0, jnp.ones(num_b, bool))
        (obs_t, _, carry_t, resets_t), traj = jax.lax.scan(body, init, jax.random.split(key, num_t))
        _, _, last_value = network.apply(params, jax.tree.map(lambda x: x[None], obs_t), resets_t[None], carry_t)
        obs_seq, actions, log_probs, values, rewards, dones, resets = traj
        advantages, targets = gae(rewards, values, dones, last_value[0], ppo.gamma, ppo.gae_lambda,
                                  time_limited(rewards, dones, ppo))
        stats = slot_stats(rewards, dones, advantages, ppo.score_aggregate)
        batch = RolloutBatch(obs_seq, actions, log_probs, values, resets, advantages, targets, carry0)
        return batch, stats

    return jax.jit(rollout)


@functools.lru_cache(maxsize=8)  # one compilation per (network, env, PPO settings) and process
def make_episode_rollout(network: GridLSTMActorCritic, env_params: Any, ppo: MazePPOConfig) -> Callable:
    """A jitted ``rollout(params, levels, queue, key) -> (RolloutBatch, SlotStats, Segments)`` for per-episode
    replay (``TrainConfig.replay_mode="episode"``; dcd's runner).

    ``levels``: the distinct levels of the workers' queues, stacked (a leading axis of any size U); ``queue``:
    int32 ``(K, B)`` indices into them. Worker ``b`` starts on ``queue[0, b]`` (from a reset, zero LSTM carry,
    as :func:`make_rollout`) and, whenever an episode ends, starts the next episode on the next level of its
    queue (the last one repeats if the queue runs out; ``K = T + 1`` never does). GAE runs over each worker's
    whole stream (a done cuts it at every episode end, as in :func:`make_rollout`); ``SlotStats`` are per worker
    over all its episodes (for the metrics), and :class:`~pathcl.train.loop.Segments` ``(B, K)`` hold, per
    queue position, the steps played, the sum of ``max(A_t, 0)`` over them, the rewards and whether the episode
    ended there (0 for the unfinished tail, whose advantages bootstrap from the last value).
    """
    from pathcl.envs.maze import reset, step
    from pathcl.train.loop import Segments

    num_t = ppo.rollout_len
    v_reset = jax.vmap(reset, in_axes=(None, 0))
    v_step = jax.vmap(step, in_axes=(None, 0, 0))

    def take(levels, idx):
        return jax.tree.map(lambda x: x[idx], levels)

    def rollout(params, levels, queue, key):
        num_k, num_b = queue.shape
        workers = jnp.arange(num_b)
        obs, state = v_reset(env_params, take(levels, queue[0]))
        carry0 = network.initial_carry(num_b)

        def body(c, k):
            obs, state, carry, resets, pos = c
            carry, logits, value = network.apply(params, jax.tree.map(lambda x: x[None], obs), resets[None], carry)
            logits, value = logits[0], value[0]
            action = categorical_sample(k, logits)
            log_prob = categorical_log_prob(logits, action)
            next_obs, stepped, reward, done = v_step(env_params, state, action)
            # an ended episode's worker starts on the next level of its queue (step reset it to the same level)
            new_pos = jnp.minimum(pos + done.astype(jnp.int32), num_k - 1)
            fresh_obs, fresh = v_reset(env_params, take(levels, queue[new_pos, workers]))

            def pick(a, b):
                return jnp.where(done.reshape(done.shape + (1,) * (a.ndim - 1)), a, b)

            next_obs, state = jax.tree.map(pick, fresh_obs, next_obs), jax.tree.map(pick, fresh, stepped)
            return (next_obs, state, carry, done, new_pos), (obs, action, log_prob, value, reward, done, resets, pos)

        init = (obs, state, carry0, jnp.ones(num_b, bool), jnp.zeros(num_b, jnp.int32))
        (obs_t, _, carry_t, resets_t, _), traj = jax.lax.scan(body, init, jax.random.split(key, num_t))
        _, _, last_value = network.apply(params, jax.tree.map(lambda x: x[None], obs_t), resets_t[None], carry_t)
        obs_seq, actions, log_probs, values, rewards, dones, resets, positions = traj
        advantages, targets = gae(rewards, values, dones, last_value[0], ppo.gamma, ppo.gae_lambda,
                                  time_limited(rewards, dones, ppo))
        stats = slot_stats(rewards, dones, advantages, ppo.score_aggregate)
        segment = (workers[None, :] * num_k + positions).reshape(-1)

        def per_segment(x):
            flat = jnp.zeros(num_b * num_k, jnp.float32).at[segment].add(x.reshape(-1).astype(jnp.float32))
            return flat.reshape(num_b, num_k)

        segments = Segments(per_segment(jnp.ones_like(rewards)), per_segment(jnp.maximum(advantages, 0.0)),
                            per_segment(rewards), per_segment(dones))
        batch = RolloutBatch(obs_seq, actions, log_probs, values, resets, advantages, targets, carry0)
        return batch, stats, segments

    return jax.jit(rollout)


# --- training -----------------------------------------------------------------------------------------
def make_hooks(config: TrainConfig, network: GridLSTMActorCritic, curriculum: Any) -> Hooks:
    """The maze's rollout (``replay_mode="episode"``: also the per-episode replay rollout) and PPO update for
    :func:`pathcl.train.loop.train_loop`; ``curriculum`` (None in a benchmark) is checked against the replay mode.

    The maze carries nothing from one batch to the next (every rollout starts from a reset and a zero LSTM carry),
    and keeps a checkpoint at every evaluation and phase change: the points other runs branch from (``init_from``).
    """
    if config.replay_mode == "episode" and curriculum is not None and not hasattr(curriculum, "draw_replays"):
        raise ValueError(f"replay_mode='episode' is per-episode replay from a PLR buffer (plr, robust-plr, accel); "
                         f"curriculum {config.curriculum!r} has none: leave replay_mode at 'rollout'")
    rollout_fn = make_rollout(network, make_env_params(config), config.ppo)

    def rollout(params, rollout_state, levels, key):
        traj, stats = rollout_fn(params, levels, key)
        return traj, stats, rollout_state

    episode_rollout = None
    if config.replay_mode == "episode":
        episode_fn = make_episode_rollout(network, make_env_params(config), config.ppo)

        def episode_rollout(params, rollout_state, levels, queue, key):
            traj, stats, segments = episode_fn(params, levels, jnp.asarray(queue, jnp.int32), key)
            return traj, stats, segments, rollout_state

    return Hooks(rollout=rollout, update=ppo_update, episode_rollout=episode_rollout, keep_checkpoints=True)


def train(config: TrainConfig, out_dir: str | Path, **options: Any) -> TrainResult:
    """Train (or resume) a maze run into ``out_dir``: :func:`pathcl.train.generic.train` of the maze, whose
    ``init_from`` branches (the branch equals the run trained from scratch)."""
    return generic.train(Maze, config, out_dir, **options)


def load_policy(run_dir: str | Path) -> tuple[TrainConfig, GridLSTMActorCritic, Any, dict[str, Any]]:
    """``(config, network, params, counters)`` of the latest checkpoint in a run directory
    (:func:`pathcl.train.generic.load_policy`); ``pathcl.evaluate.maze.trained_policy(network, params,
    network.initial_carry)`` is the trained policy."""
    return generic.load_policy(Maze, run_dir)


def benchmark(preset: str = "paper", updates: int = 5, *, seed: int = 0, **overrides: Any) -> dict[str, Any]:
    """Throughput of rollout + PPO update on DR levels after compilation (:func:`pathcl.train.generic.benchmark`:
    ``env_steps_per_s``, ``rollout_s``, ``update_s``, ...), plus ``lstm_features``.

    Args:
        preset: ``"paper"`` or ``"cpu"`` (:data:`PRESETS`).
        updates: timed PPO updates after one untimed warm-up update, 5.
        overrides: :meth:`TrainConfig.from_preset` overrides (e.g. ``ppo={"num_workers": 8}``).
    """
    return generic.benchmark(Maze, preset, updates, seed=seed,
                             before=lambda run: {"lstm_features": run.config.network.lstm_features}, **overrides)
