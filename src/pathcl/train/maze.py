"""Train a PPO student on the MiniGrid maze with a curriculum (paper Section 4.1).

The loop, one trip per batch (DESIGN.md, "One PPO update, as data")::

    batch   = curriculum.sample()                     # B levels, their slots, batch.train
    levels  = family.stack(batch.levels)              # LevelArrays with a leading axis of B
    rollout = rollout_fn(params, levels, key)         # jitted: B workers x T steps, GAE, per-slot stats
    if batch.train: train_state = ppo.update(...)     # one PPO update = epochs x minibatches grad steps
    curriculum.update(batch, returns=, scores=, episodes=)   # numpy arrays (B,)
    log / evaluate / checkpoint every k PPO updates

Each worker plays its slot's level for the whole rollout: the environment auto-resets to the *same*
level after each episode, and every rollout starts from a fresh reset with a zero LSTM carry (the levels
change from one batch to the next).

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

Metrics (one ``metrics.jsonl`` line per ``log_interval`` PPO updates, plus one for a last partial interval):
``update``, ``env_steps``, ``exploratory_batches``; over the interval's training batches ``mean_return``
(mean over slots with a completed episode of their mean episodic return), ``solved_rate`` (fraction of
those slots with return > 0), ``score_mean`` (positive value loss), ``episodes_per_slot``;
``explore_mean_return`` (exploratory batches); the PPO losses averaged over the interval's updates
(``loss``, ``policy_loss``, ``value_loss``, ``entropy``, ``approx_kl``, ``clip_frac``, ``grad_norm``);
``phase``, ``terminated_paths``, ``buffer_fill`` and the whole ``curriculum.stats()`` under ``curriculum``;
``level_blocks``, ``level_shortest_path``, ``level_solvable``: means over every level sampled in the interval;
and the wall-clock figures :data:`TIMING_KEYS` (``time_s`` since this process started training,
``updates_per_s``, ``env_steps_per_s``), the only keys that differ between a resumed and an uninterrupted run.
The same numbers go to TensorBoard (``tb/``, tags ``train/<key>``, ``curriculum/<key>``, ``eval/<key>``).

Run directory: :mod:`pathcl.train.rundir`; checkpoints: :mod:`pathcl.train.checkpoint` (the partial log
interval is checkpointed too, so a run stopped between two log lines resumes to the same lines).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from pathcl.agents.networks import (
    MazeActorCritic,
    categorical_log_prob,
    categorical_sample,
)
from pathcl.agents.ppo import PPOConfig, RolloutBatch, SlotStats, TrainState, create_train_state, gae, slot_stats
from pathcl.agents.ppo import update as ppo_update
from pathcl.train.checkpoint import load_checkpoint, save_checkpoint
from pathcl.train.config import RunConfig, json_safe
from pathcl.train.interrupts import DeferredInterrupt, raise_pending
from pathcl.train.rundir import RunDir

__all__ = [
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
    "train",
    "load_run",
    "benchmark",
]

#: metrics keys that measure wall-clock time (they differ between otherwise identical runs)
TIMING_KEYS = ("time_s", "updates_per_s", "env_steps_per_s")


@dataclass(frozen=True)
class NetworkConfig:
    """Sizes of :class:`~pathcl.agents.networks.MazeActorCritic` (dcd / JaxUED student).

    Attributes:
        conv_features: 16; direction_features: 5; lstm_features: 256; head_features: 32.
    """

    conv_features: int = 16
    direction_features: int = 5
    lstm_features: int = 256
    head_features: int = 32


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
    """Everything that defines a maze training run (written out whole to ``config.json``).

    Attributes:
        preset: name of the preset the other fields started from (``"paper"`` or ``"cpu"``); informative.
        env: ``"maze"``.
        curriculum: one of ``path``, ``path-random``, ``path-active``, ``dr``, ``plr``, ``robust-plr``,
            ``accel``.
        curriculum_hparams: keyword hyperparameters of the curriculum; :meth:`resolved` fills in the
            paper's (``pathcl.curricula.presets``, MiniGrid) and then the curriculum's own defaults.
        seed: the one seed of the run.
        updates: PPO updates to train in total (paper: 20k, Section 4.1).
        log_interval: PPO updates per ``metrics.jsonl`` line, 10.
        eval_interval: PPO updates between evaluations (when an ``evaluate_fn`` is given); 0 = never.
            Default 1000 (the paper evaluates every 1k updates).
        checkpoint_interval: PPO updates between checkpoints, 100 (also at the end and on Ctrl-C).
        p_perturb: DAG misspecification, 0.0: with this probability a successor draw (PATH's DAG edges)
            returns a uniform DR level instead (:class:`pathcl.dag.PerturbedFamily`; Appendix "Robustness to
            DAG Misspecification" uses 0.1, 0.3, 0.5). Curricula that never draw successors are unaffected.
        ppo: :class:`~pathcl.agents.ppo.PPOConfig`, Table ``tab:hyperparams`` MiniGrid column.
        network: :class:`NetworkConfig`.
        maze: :class:`MazeConfig`.
    """

    preset: str = "paper"
    env: str = "maze"
    curriculum: str = "path"
    curriculum_hparams: dict[str, Any] = field(default_factory=dict)
    seed: int = 0
    updates: int = 20_000
    log_interval: int = 10
    eval_interval: int = 1000
    checkpoint_interval: int = 100
    p_perturb: float = 0.0
    ppo: PPOConfig = field(default_factory=PPOConfig)
    network: NetworkConfig = field(default_factory=NetworkConfig)
    maze: MazeConfig = field(default_factory=MazeConfig)

    ENV: ClassVar[str] = "maze"
    CURRICULUM_PRESET: ClassVar[str] = "minigrid"
    SUB_CONFIGS: ClassVar[dict[str, type]] = {"ppo": PPOConfig, "network": NetworkConfig, "maze": MazeConfig}

    def __post_init__(self):
        self._check_common()


#: ``paper``: Table ``tab:hyperparams`` (MiniGrid column) and the dcd/JaxUED network (LSTM 256), 20k updates.
#:
#: ``cpu``: the same algorithm sized for a 2-core laptop CPU: 16 workers (not 32) x 256 steps (the paper's
#: rollout length, so a whole 250-step episode fits in a rollout), LSTM 64 (not 256), Adam lr 3e-4 (not 1e-4)
#: and 2000 updates. Measured on a shared 2-core Xeon (Sapphire Rapids, other jobs running): 15k-18k env
#: steps/s in the training loop, ~3.5 PPO updates/s. Mean training return (completed episodes on the sampled
#: levels), seed 0: PATH 0.17 at update 20 -> 0.80 at update 100 (45 s) -> 0.84 at 1800 (8.3 min), the sampled
#: levels growing from 0 to 19 blocks; DR 0.09 -> 0.62 at 320 -> 0.71 at 1800 (7.8 min). A uniformly random
#: policy scores 0.13 on PATH's empty rooms and 0.12 on DR levels.
PRESETS: dict[str, TrainConfig] = {
    "paper": TrainConfig(),
    "cpu": TrainConfig(
        preset="cpu",
        updates=2000,
        log_interval=10,
        eval_interval=250,
        checkpoint_interval=50,
        ppo=PPOConfig(num_workers=16, rollout_len=256, lr=3e-4),
        network=NetworkConfig(lstm_features=64),
    ),
}


#: Measured wall-clock seconds per PPO update of one run, by preset, on a shared 2-core CPU with one run per core
#: (~0.2-0.32 s, :mod:`pathcl.experiments.presets`). Read by ``pathcl sweep --dry-run`` for its estimated wall
#: time; presets without a figure are left out of it.
SECONDS_PER_UPDATE: dict[str, float] = {"cpu": 0.3}


# --- building blocks -------------------------------------------------------------------------------
def make_network(config: TrainConfig) -> MazeActorCritic:
    """The student network of ``config`` (one shared instance per network config, see :func:`_network`)."""
    return _network(config.network)


@functools.lru_cache(maxsize=8)
def _network(n: NetworkConfig) -> MazeActorCritic:
    # One instance per config: its bound ``apply`` is a static field of the train state, and bound methods
    # compare by the identity of their instance, so sharing it lets jit reuse compilations.
    from pathcl.envs.maze import NUM_ACTIONS

    return MazeActorCritic(
        num_actions=NUM_ACTIONS,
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
    from pathcl.dag import PerturbedFamily
    from pathcl.envs.maze import MazeFamily

    family = MazeFamily(max_blocks=config.maze.max_blocks, k_max=config.maze.k_max, max_steps=config.maze.max_steps)
    return PerturbedFamily(family, config.p_perturb) if config.p_perturb > 0 else family


def init_train_state(config: TrainConfig, network: MazeActorCritic, key: jax.Array) -> TrainState:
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


@functools.lru_cache(maxsize=8)  # one compilation per (network, env, PPO settings) and process
def make_rollout(network: MazeActorCritic, env_params: Any, ppo: PPOConfig) -> Callable:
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
        advantages, targets = gae(rewards, values, dones, last_value[0], ppo.gamma, ppo.gae_lambda)
        stats = slot_stats(rewards, dones, advantages, ppo.score_aggregate)
        batch = RolloutBatch(obs_seq, actions, log_probs, values, resets, advantages, targets, carry0)
        return batch, stats

    return jax.jit(rollout)


# --- the loop ------------------------------------------------------------------------------------------
class TrainResult(NamedTuple):
    """What :func:`train` returns: the final train state, all metrics lines, the run directory, counters."""

    train_state: TrainState
    metrics: list[dict[str, Any]]
    run_dir: Path
    counters: dict[str, int]


@dataclass
class _Counters:
    update: int = 0  # PPO updates done
    env_steps: int = 0  # environment steps of all batches
    exploratory_batches: int = 0  # batches with batch.train == False

    def as_dict(self) -> dict[str, int]:
        return dataclasses.asdict(self)


@dataclass
class _Interval:
    """Accumulates one log interval (host numbers only, plus device loss dicts fetched at log time)."""

    returns: list[np.ndarray] = field(default_factory=list)
    solved: list[np.ndarray] = field(default_factory=list)
    scores: list[np.ndarray] = field(default_factory=list)
    episodes: list[np.ndarray] = field(default_factory=list)
    explore_returns: list[np.ndarray] = field(default_factory=list)
    losses: list[dict[str, jax.Array]] = field(default_factory=list)
    complexity: dict[str, list[float]] = field(default_factory=dict)
    updates: int = 0
    env_steps: int = 0
    exploratory: int = 0
    started: float = field(default_factory=time.perf_counter)

    def add(self, train: bool, stats: SlotStats, complexity: list[dict[str, float]], steps: int) -> None:
        done = stats.episodes > 0
        if train:
            self.returns.append(stats.mean_return[done])
            self.solved.append(stats.mean_return[done] > 0)
            self.scores.append(stats.scores)
            self.episodes.append(stats.episodes)
            self.updates += 1
        else:
            self.explore_returns.append(stats.mean_return[done])
            self.exploratory += 1
        self.env_steps += steps
        for row in complexity:
            for k, v in row.items():
                self.complexity.setdefault(k, []).append(float(v))

    # A checkpoint taken inside a log interval stores the partial interval, so that the resumed run writes
    # the same metrics line as the uninterrupted one.
    _ARRAYS = ("returns", "solved", "scores", "episodes", "explore_returns")

    def state(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            name: np.concatenate(getattr(self, name)) if getattr(self, name) else None for name in self._ARRAYS
        }
        out["complexity"] = {k: np.asarray(v, np.float64) for k, v in self.complexity.items()}
        fetched = jax.device_get(self.losses)
        out["losses"] = {k: np.stack([np.asarray(d[k]) for d in fetched]) for k in fetched[0]} if fetched else {}
        out.update(updates=self.updates, env_steps=self.env_steps, exploratory=self.exploratory)
        return out

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> _Interval:
        new = cls()
        for name in cls._ARRAYS:
            if state[name] is not None:
                getattr(new, name).append(np.asarray(state[name]))
        new.complexity = {k: [float(x) for x in v] for k, v in state["complexity"].items()}
        losses = state["losses"]
        n = len(next(iter(losses.values()))) if losses else 0
        new.losses = [{k: v[i] for k, v in losses.items()} for i in range(n)]
        new.updates, new.env_steps, new.exploratory = state["updates"], state["env_steps"], state["exploratory"]
        return new


class _ComplexityCache:
    """``family.complexity`` memoized per level (replayed levels recur; a BFS per level is ~0.5 ms)."""

    def __init__(self, family: Any, max_size: int = 20_000):
        self.family, self.max_size, self.cache = family, max_size, {}

    def __call__(self, level: Any) -> dict[str, float]:
        try:
            return self.cache[level]
        except KeyError:
            pass
        except TypeError:  # unhashable levels: no memo
            return self.family.complexity(level)
        if len(self.cache) >= self.max_size:
            self.cache.clear()
        out = self.cache[level] = self.family.complexity(level)
        return out


def _mean(parts: list[np.ndarray]) -> float | None:
    if not parts:
        return None
    x = np.concatenate(parts).astype(np.float64)
    return float(x.mean()) if x.size else None


def train(
    config: TrainConfig,
    out_dir: str | Path,
    *,
    resume: bool = False,
    evaluate_fn: Callable[[Any], dict[str, Any]] | None = None,
    progress: bool = True,
) -> TrainResult:
    """Train (or resume) a maze run; write the run directory ``out_dir``.

    Args:
        config: the run's :class:`TrainConfig` (resolved here; the resolved form goes to ``config.json``).
        out_dir: the run directory. Without ``resume`` it must not exist or be empty.
        resume: continue the run in ``out_dir`` from its checkpoint up to ``config.updates`` PPO updates in
            total; the result equals an uninterrupted run with the same config (exactly, on the same CPU).
        evaluate_fn: ``evaluate_fn(params) -> dict`` (JSON-safe), called every ``config.eval_interval`` PPO
            updates; results go to ``eval/update_<N>.json`` and TensorBoard.
        progress: show a tqdm progress bar.

    Raises:
        RunDirExistsError (a ValueError): ``out_dir`` holds a run and ``resume`` is False.
        FileNotFoundError: resuming without a run or checkpoint in ``out_dir``.
        ValueError: a bad config; resuming with a different config (other than ``updates``); a corrupt
            checkpoint.
        KeyboardInterrupt: after Ctrl-C, once a checkpoint of the last finished batch is written.
    """
    from pathcl.curricula import make_curriculum

    config = config.resolved()
    ppo = config.ppo
    family = make_family(config)
    curriculum = make_curriculum(  # validates the hyperparameters before anything is written
        config.curriculum, family, batch_size=ppo.num_workers, seed=config.seed, **config.curriculum_hparams
    )
    run = RunDir.open(out_dir, config.to_dict(), resume=resume)
    network = make_network(config)
    init_key, loop_key = jax.random.split(jax.random.key(config.seed))
    train_state = init_train_state(config, network, init_key)
    counters = _Counters()
    interval_state: dict[str, Any] = {}

    if resume:
        ckpt = load_checkpoint(run.ckpt_dir, train_state_template=train_state)
        train_state, loop_key = ckpt.train_state, ckpt.rng
        try:
            counters = _Counters(**ckpt.meta["counters"])
            curriculum.load_state_dict(ckpt.meta["curriculum"])
            metrics_size = int(ckpt.meta["metrics_size"])
            interval_state = ckpt.meta["interval"]
        except (KeyError, TypeError) as err:
            raise ValueError(f"corrupt checkpoint in {run.ckpt_dir}: missing field {err}") from None
        run.truncate_metrics(metrics_size)
        run.remove_evals_after(counters.update)
        run.mark_resumed(config.to_dict())

    rollout_fn = make_rollout(network, make_env_params(config), ppo)
    steps_per_batch = ppo.num_workers * ppo.rollout_len
    complexity = _ComplexityCache(family)

    def checkpoint() -> None:
        save_checkpoint(
            run.ckpt_dir,
            train_state=train_state,
            rng=loop_key,
            meta={
                "counters": counters.as_dict(),
                "curriculum": curriculum.state_dict(),
                "metrics_size": run.metrics_size(),
                "interval": interval.state(),
                "config": config.to_dict(),
            },
        )

    def log(interval: _Interval) -> None:
        row = _log_row(counters, interval, curriculum.stats(), time.perf_counter() - run_start)
        run.append_metrics(row)
        _write_tb(writer, row)
        bar.set_postfix(_postfix(row), refresh=False)

    from tensorboardX import SummaryWriter

    raise_pending()  # a signal during start-up whose exception was swallowed ends the run here
    writer = SummaryWriter(str(run.tb_dir), purge_step=counters.update + 1 if resume else None)
    bar = Progress(config.updates, counters.update, enabled=progress)
    if progress and counters.update < config.updates:
        bar.write(COMPILE_NOTICE)
    interval = _Interval.from_state(interval_state) if resume else _Interval()
    run_start = time.perf_counter()
    consistent = True
    try:
        with DeferredInterrupt() as interrupt:
            while counters.update < config.updates:
                # 1. the curriculum proposes B levels
                consistent = False  # from here until curriculum.update the state is mid-batch
                batch = curriculum.sample()
                levels = family.stack(batch.levels)
                loop_key, rollout_key, update_key = jax.random.split(loop_key, 3)

                # 2. roll out B workers for T steps (jitted; GAE and per-slot stats on the device)
                traj, stats = rollout_fn(train_state.params, levels, rollout_key)
                stats = SlotStats(*(np.asarray(x) for x in jax.device_get(stats)))

                # 3. one PPO update, only for training batches (dispatched asynchronously: the host
                #    work below overlaps with it)
                losses = None
                if batch.train:
                    train_state, losses = ppo_update(train_state, traj, update_key)
                    counters.update += 1
                else:
                    counters.exploratory_batches += 1
                counters.env_steps += steps_per_batch
                del traj

                # 4. feed the per-slot numbers back to the curriculum
                curriculum.update(batch, returns=stats.mean_return, scores=stats.scores, episodes=stats.episodes)
                consistent = True
                interval.add(batch.train, stats, [complexity(lv) for lv in batch.levels], steps_per_batch)
                if losses is not None:
                    interval.losses.append(losses)

                # 5. log / evaluate / checkpoint at PPO-update boundaries
                if batch.train:
                    bar.update(1)
                    if counters.update % config.log_interval == 0:
                        log(interval)
                        interval = _Interval()
                    if evaluate_fn is not None and config.eval_interval and (
                        counters.update % config.eval_interval == 0
                    ):
                        _evaluate(evaluate_fn, train_state, counters, run, writer)
                    if counters.update % config.checkpoint_interval == 0:
                        checkpoint()
                if interrupt.requested:
                    raise KeyboardInterrupt
    except KeyboardInterrupt:
        # Between batches every counter, the keys and the curriculum are in step and can be saved. A second
        # Ctrl-C (or one outside the main thread) can land mid-batch: then the last periodic checkpoint stays.
        if consistent:
            bar.write(f"interrupted at PPO update {counters.update}: writing a checkpoint to {run.ckpt_dir}")
            checkpoint()
        else:
            bar.write(f"interrupted mid-batch: keeping the last checkpoint in {run.ckpt_dir}")
        raise
    finally:
        bar.close()
        writer.close()

    # The final checkpoint comes before the line of a last, partial log interval: a run resumed from it
    # cuts that line off (metrics size) and continues the interval (its saved state), exactly as if the
    # run had never stopped.
    checkpoint()
    if interval.updates:
        log(interval)
    jax.block_until_ready(train_state)
    return TrainResult(train_state, run.read_metrics(), run.path, counters.as_dict())


#: What a trainer prints before its first batch, so that the first ETA (compilation included) is not read as the
#: run's.
COMPILE_NOTICE = "compiling the rollout and PPO update (about 15 s on first use; the first ETA includes it) ..."


class Progress:
    """A training loop's progress: a tqdm bar on a terminal; elsewhere (a sweep's ``log.txt``, CI, a pipe) one
    plain line per log interval instead of a redrawn bar. The interface is the part of tqdm the trainers use:
    ``update``, ``set_postfix``, ``write``, ``close``.

    The bar shows one rate, tqdm's PPO updates per second (and its ETA); the postfix (:func:`_postfix`) adds the
    env steps so far, the latest mean training return, the curriculum phase and ``paths``, the number of PATH's
    paths terminated so far (``terminated_paths`` of ``metrics.jsonl``; ``None`` for other curricula).
    """

    def __init__(self, total: int, initial: int = 0, *, enabled: bool = True, stream: Any = None,
                 tty: bool | None = None):
        import sys

        self.total, self.n = total, initial
        self.enabled = enabled
        self.stream = sys.stderr if stream is None else stream
        if tty is None:
            tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.tty = tty
        self._bar = None
        self._last = (time.perf_counter(), initial)
        self._postfix: dict[str, str] = {}
        if enabled and tty:
            from tqdm.auto import tqdm

            self._bar = tqdm(total=total, initial=initial, unit="upd", dynamic_ncols=True, file=self.stream)

    def update(self, n: int = 1) -> None:
        self.n += n
        if self._bar is not None:
            self._bar.update(n)

    def set_postfix(self, postfix: dict[str, str], refresh: bool = False) -> None:
        self._postfix = dict(postfix)
        if self._bar is not None:
            self._bar.set_postfix(postfix, refresh=refresh)
        elif self.enabled:
            self._line()

    def _line(self) -> None:
        now, n = time.perf_counter(), self.n
        t0, n0 = self._last
        self._last = (now, n)
        rate = (n - n0) / max(now - t0, 1e-9)
        eta = f", ETA {_duration((self.total - n) / rate)}" if rate > 0 and n < self.total else ""
        extra = "".join(f", {k} {v}" for k, v in self._postfix.items())
        self.write(f"update {n}/{self.total} ({100 * n / max(self.total, 1):.0f}%), {rate:.2f} upd/s{eta}{extra}")

    def write(self, message: str) -> None:
        """Print ``message`` on its own line (above the bar), even when the progress display is off."""
        if self._bar is not None:
            self._bar.write(message, file=self.stream)
        else:
            print(message, file=self.stream, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None


def _duration(seconds: float) -> str:
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}h{m:02d}m" if h else f"{m}m{s:02d}s" if m else f"{s}s"


def _log_row(counters: _Counters, interval: _Interval, cur_stats: dict[str, Any], elapsed: float) -> dict:
    losses: dict[str, float] = {}
    if interval.losses:
        fetched = jax.device_get(interval.losses)
        for k in fetched[0]:
            losses[k] = float(np.mean([d[k] for d in fetched]))
    dt = max(time.perf_counter() - interval.started, 1e-9)
    row: dict[str, Any] = {
        "update": counters.update,
        "env_steps": counters.env_steps,
        "exploratory_batches": counters.exploratory_batches,
        "mean_return": _mean(interval.returns),
        "solved_rate": _mean(interval.solved),
        "score_mean": _mean(interval.scores),
        "episodes_per_slot": _mean(interval.episodes),
        "explore_mean_return": _mean(interval.explore_returns),
        **losses,
        "phase": cur_stats.get("phase"),
        "terminated_paths": cur_stats.get("terminated_paths"),
        "buffer_fill": cur_stats.get("buffer_fill"),
        **{f"level_{k}": float(np.mean(v)) for k, v in interval.complexity.items()},
        "curriculum": {k: _json_scalar(v) for k, v in cur_stats.items()},
        "time_s": elapsed,
        "updates_per_s": interval.updates / dt,
        "env_steps_per_s": interval.env_steps / dt,
    }
    return row


def _json_scalar(v: Any) -> Any:
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v if isinstance(v, int | float | str | bool) or v is None else str(v)


#: ``metrics.jsonl`` keys that TensorBoard also gets against environment steps (``train_by_env_steps/``).
BY_ENV_STEPS = ("mean_return", "solved_rate", "score_mean", "episodes_per_slot")


def _write_tb(writer: Any, row: dict[str, Any]) -> None:
    step = row["update"]
    for k, v in row.items():
        if k == "curriculum":
            for ck, cv in v.items():
                if isinstance(cv, int | float) and not isinstance(cv, bool):
                    writer.add_scalar(f"curriculum/{ck}", cv, step)
        elif isinstance(v, int | float) and not isinstance(v, bool) and k != "update":
            writer.add_scalar(f"train/{k}", v, step)
            if k in BY_ENV_STEPS:  # the same numbers against environment steps (TensorBoard: one axis per tag)
                writer.add_scalar(f"train_by_env_steps/{k}", v, row["env_steps"])
    writer.flush()


def _postfix(row: dict[str, Any]) -> dict[str, str]:
    """The bar's postfix: no rate (the bar has its own, one is enough); ``paths``: PATH's terminated paths."""
    ret = row["mean_return"]
    steps = row["env_steps"]
    return {
        "steps": f"{steps / 1e6:.2f}M" if steps >= 1e5 else str(steps),
        "return": "-" if ret is None else f"{ret:.3f}",
        "phase": str(row["phase"]),
        "paths": str(row["terminated_paths"]),
    }


def _evaluate(evaluate_fn, train_state: TrainState, counters: _Counters, run: RunDir, writer: Any) -> None:
    results = evaluate_fn(train_state.params)
    if not isinstance(results, dict):
        raise ValueError(f"evaluate_fn must return a dict, got {type(results).__name__}")
    record = {"update": counters.update, "env_steps": counters.env_steps, **results}
    run.write_eval(counters.update, json_safe(record))
    write_eval_tb(writer, results, counters.update, counters.env_steps)


def write_eval_tb(writer: Any, results: dict[str, Any], update: int, env_steps: int | None) -> None:
    """An evaluation's numbers in TensorBoard: ``eval/...`` against PPO updates and ``eval_by_env_steps/...``
    against environment steps."""
    for k, v in _flat_numbers(results).items():
        writer.add_scalar(f"eval/{k}", v, update)
        if env_steps is not None:
            writer.add_scalar(f"eval_by_env_steps/{k}", v, env_steps)
    writer.flush()


def _flat_numbers(d: dict[str, Any], prefix: str = "") -> dict[str, float]:
    out: dict[str, float] = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat_numbers(v, f"{prefix}{k}/"))
        elif isinstance(v, int | float | np.number) and not isinstance(v, bool):
            out[f"{prefix}{k}"] = float(v)
    return out


def load_run(run_dir: str | Path) -> tuple[TrainConfig, MazeActorCritic, Any, dict[str, Any]]:
    """``(config, network, params, counters)`` of the latest checkpoint in a run directory.

    ``network.apply(params, obs, resets, carry)`` is the trained policy (e.g. for
    ``pathcl.evaluate.maze.trained_policy(network, params, network.initial_carry)``).

    Raises:
        FileNotFoundError: no directory, ``config.json`` or checkpoint; ValueError: a damaged one.
    """
    run, config = TrainConfig.from_run_dir(run_dir)
    network = make_network(config)
    template = init_train_state(config, network, jax.random.key(0))
    ckpt = load_checkpoint(run.ckpt_dir, train_state_template=template)
    return config, network, ckpt.train_state.params, dict(ckpt.meta.get("counters", {}))


# --- throughput ------------------------------------------------------------------------------------------
def benchmark(preset: str = "paper", updates: int = 5, *, seed: int = 0, **overrides: Any) -> dict[str, Any]:
    """Throughput of rollout + PPO update on DR levels (after compilation).

    Args:
        preset: ``"paper"`` or ``"cpu"`` (:data:`PRESETS`).
        updates: timed PPO updates after one untimed warm-up update.
        overrides: :meth:`TrainConfig.from_preset` overrides (e.g. ``ppo={"num_workers": 8}``).

    Returns:
        ``env_steps_per_s`` (B*T steps per rollout+update, wall clock), ``rollout_s`` and ``update_s``
        (median seconds per update), ``compile_s``, ``steps_per_update``, the device and the preset.
    """
    config = TrainConfig.from_preset(preset, curriculum="dr", seed=seed, **overrides)
    ppo = config.ppo
    family = make_family(config)
    network = make_network(config)
    rng = np.random.default_rng(seed)
    key = jax.random.key(seed)
    train_state = init_train_state(config, network, key)
    rollout_fn = make_rollout(network, make_env_params(config), ppo)

    def levels():
        return family.stack([family.sample_uniform(rng) for _ in range(ppo.num_workers)])

    t0 = time.perf_counter()
    traj, stats = rollout_fn(train_state.params, levels(), key)
    jax.block_until_ready(stats)
    train_state, losses = ppo_update(train_state, traj, key)
    jax.block_until_ready(losses)
    compile_s = time.perf_counter() - t0

    rollout_times, update_times, totals = [], [], []
    for i in range(updates):
        lv = levels()
        k = jax.random.fold_in(key, i)
        t0 = time.perf_counter()
        traj, stats = rollout_fn(train_state.params, lv, k)
        jax.block_until_ready(stats)
        t1 = time.perf_counter()
        train_state, losses = ppo_update(train_state, traj, k)
        jax.block_until_ready(losses)
        t2 = time.perf_counter()
        rollout_times.append(t1 - t0)
        update_times.append(t2 - t1)
        totals.append(t2 - t0)
    steps = ppo.num_workers * ppo.rollout_len
    return {
        "preset": preset,
        "device": str(jax.devices()[0]),
        "num_workers": ppo.num_workers,
        "rollout_len": ppo.rollout_len,
        "lstm_features": config.network.lstm_features,
        "steps_per_update": steps,
        "updates_timed": updates,
        "compile_s": compile_s,
        "rollout_s": float(np.median(rollout_times)),
        "update_s": float(np.median(update_times)),
        "env_steps_per_s": steps / float(np.median(totals)),
        "env_steps_per_s_best": steps / float(np.min(totals)),
    }
