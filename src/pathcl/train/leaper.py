"""Train a PPO student on the contextual Procgen Leaper with a curriculum (paper Appendix "Leaper").

The loop is :func:`pathcl.train.loop.train_loop` (docs/design.md, "The training loop"); this module gives it the
Leaper's rollout and PPO update, one trip per batch::

    batch   = curriculum.sample()                          # B levels, their slots, batch.train
    levels  = family.stack(batch.levels)                   # LevelArrays with a leading axis of B (warm-up done)
    rollout = rollout_fn(params, norm, levels, key)        # jitted: B workers x T steps, reward scaling, GAE, stats
    if batch.train: train_state = update_impala(...)       # one PPO update = epochs x minibatches grad steps
    curriculum.update(batch, returns=, scores=, episodes=)   # numpy arrays (B,)
    log / evaluate / checkpoint every k PPO updates

Student and PPO: :class:`~pathcl.agents.impala.ImpalaActorCritic` (IMPALA CNN 16-32-32, 256 hidden units) trained
by :func:`pathcl.agents.impala.update_impala` with the PLR paper's Procgen settings
(:class:`LeaperPPOConfig`, spec ``docs/leaper.md`` section 8): gamma 0.999, GAE lambda 0.95,
32 workers x 256 steps, 3 epochs x 8 minibatches over the flattened samples, clip 0.2 for the policy and the
value, Adam 5e-4 (eps 1e-5), gradient norm 0.5, entropy 0.01, batch advantage standardization, reward scaling.

Environment. :func:`pathcl.envs.leaper.step` under ``vmap`` over the B workers and ``scan`` over the T steps,
all inside one ``jit`` with the policy: each worker plays its slot's level for the whole rollout, the environment
auto-resets to the *same* level after an episode (goal, car, drowning, out of bounds, or the time limit), and
every rollout starts from a fresh reset (the levels change from one batch to the next). Time-limit truncations
are treated as terminal, as LR does (``storage.py`` L90-102: no bootstrap). The traffic of a level is a
function of the level and the step (spec section 7), so the environment holds no randomness of its own.

Reward scaling (:func:`pathcl.agents.reward_norm.normalize_rewards`, baselines' ``VecNormalize(ret=True)``): the
running return statistics are carried from rollout to rollout and are part of the checkpoint; the per-worker
discounted return is zeroed at each rollout's fresh reset (as the walker's
:class:`pathcl.train.bipedal.ReturnNormalizer`). The critic, GAE and hence the regret score (positive value
loss) live on the normalized scale; the curriculum and the metrics receive *raw* episodic returns (0 or 10 per
episode), so PATH's ``eps_es = 10.0`` (Appendix "Leaper") means "every finished episode of the slot succeeded".

Counting, randomness, resume and metrics are the shared loop's (:mod:`pathcl.train.loop`,
:mod:`pathcl.train.metrics`; described with the maze, :mod:`pathcl.train.maze`): ``update`` counts PPO
updates; one ``seed`` seeds the curriculum and the JAX key (split into a parameter key and the loop key, which
every batch splits into ``(loop, rollout, update)``); the checkpoint stores the loop key, the train state, the
curriculum state, the counters, the partial log interval and the reward statistics, so a resumed run equals
the uninterrupted one bit for bit (same CPU and software). ``metrics.jsonl`` has the maze's keys - here
``solved_rate`` is the fraction of slots (with a completed episode) that reached the goal at least once in the
rollout, and ``level_<key>`` the means of :meth:`pathcl.envs.leaper.LeaperFamily.complexity` (the four bucket
tiers, their sum ``depth`` and the raw context values) over the interval's sampled levels - plus
``return_norm_std`` (the reward scaler's current ``sqrt(var)``).

Presets: ``paper`` and ``cpu`` (see :data:`PRESETS`).
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import jax
import jax.numpy as jnp
import numpy as np

from pathcl.agents.impala import (
    ImpalaActorCritic,
    ImpalaBatch,
    create_impala_train_state,
    update_impala,
)
from pathcl.agents.networks import categorical_log_prob, categorical_sample
from pathcl.agents.ppo import PPOConfigBase, TrainState, gae, slot_stats
from pathcl.agents.reward_norm import RewardNormState, init_reward_norm, normalize_rewards
from pathcl.environments.leaper import Leaper
from pathcl.train import generic
from pathcl.train.config import RunConfig
from pathcl.train.loop import Hooks, TrainResult
from pathcl.train.metrics import TIMING_KEYS

__all__ = [
    "LeaperPPOConfig",
    "LeaperNetworkConfig",
    "LeaperEnvConfig",
    "TrainConfig",
    "PRESETS",
    "TIMING_KEYS",
    "TrainResult",
    "make_network",
    "make_env_params",
    "make_family",
    "init_train_state",
    "make_rollout",
    "make_hooks",
    "train",
    "load_policy",
    "benchmark",
]


def _positive_int(owner: str, name: str, value: Any) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"{owner}.{name} must be an integer >= 1, got {value!r}")


@dataclass(frozen=True)
class LeaperPPOConfig(PPOConfigBase):
    """PPO hyperparameters of the Leaper student; defaults are the PLR paper's Procgen settings (spec section 8).

    Attributes:
        gamma: discount, 0.999 (LR ``arguments.py``).
        gae_lambda: GAE lambda, 0.95.
        num_workers: parallel workers B (one level each per rollout), 32 (paper Appendix "Leaper").
        rollout_len: steps per worker per rollout T, 256 (Appendix "Leaper"). One PPO update uses ``B * T`` =
            8,192 env steps.
        epochs: PPO epochs per update, 3.
        minibatches: minibatches per epoch over the flattened ``B * T`` samples, 8 (of 1,024; must divide them).
        clip_eps: PPO ratio clip range, 0.2; also the value-clipping range when ``clip_value``.
        lr: Adam learning rate, 5e-4 (constant).
        adam_eps: Adam epsilon, 1e-5.
        max_grad_norm: global gradient-norm clip, 0.5.
        clip_value: PPO value clipping, True (LR ``use_clipped_value_loss``).
        value_coef: value loss coefficient, 0.5.
        entropy_coef: entropy coefficient, 0.01.
        normalize_advantages: standardize the advantages once over the whole batch, True (LR ``algo/ppo.py``).
        normalize_rewards: divide rewards by the running std of a discounted return, True (LR ``envs.py`` L297).
        reward_norm_gamma: the discount of that return, 0.99 (baselines ``VecNormalize``'s default, which LR does
            not override; not the PPO ``gamma``).
        reward_clip: the normalized rewards are clipped to ``[-reward_clip, reward_clip]``, 10.0 (baselines).
        score_aggregate: how the positive value loss is averaged per slot (:mod:`pathcl.scores`), ``"steps"``.
    """

    gamma: float = 0.999
    gae_lambda: float = 0.95
    num_workers: int = 32
    rollout_len: int = 256
    epochs: int = 3
    minibatches: int = 8
    clip_eps: float = 0.2
    lr: float = 5e-4
    adam_eps: float = 1e-5
    max_grad_norm: float = 0.5
    clip_value: bool = True
    value_coef: float = 0.5
    entropy_coef: float = 0.01
    normalize_advantages: bool = True
    normalize_rewards: bool = True
    reward_norm_gamma: float = 0.99
    reward_clip: float = 10.0
    score_aggregate: str = "steps"

    def __post_init__(self):
        self._check_common(positive=("reward_clip",))
        if not 0.0 <= self.reward_norm_gamma <= 1.0:
            raise ValueError(f"LeaperPPOConfig.reward_norm_gamma must be in [0.0, 1.0], got {self.reward_norm_gamma!r}")
        self._check_minibatches_split_samples()


@dataclass(frozen=True)
class LeaperNetworkConfig:
    """Sizes of :class:`~pathcl.agents.impala.ImpalaActorCritic` (spec section 8, LR ``model.py`` "large").

    Attributes:
        channels: convolution widths, one stage each, ``(16, 32, 32)``; ``()`` for no convolution (an MLP on the
            pooled picture).
        hidden: units of the fully connected layer, 256.
        blocks: residual blocks per stage, 2.
        downsample: average-pool factor applied to the observation before the first convolution, 1 (none).
    """

    channels: tuple[int, ...] = (16, 32, 32)
    hidden: int = 256
    blocks: int = 2
    downsample: int = 1

    def __post_init__(self):
        channels = tuple(self.channels) if isinstance(self.channels, list | tuple) else self.channels
        if not isinstance(channels, tuple):
            raise ValueError(f"LeaperNetworkConfig.channels must be a list of integers, got "
                             f"{self.channels!r}")
        for c in channels:
            _positive_int("LeaperNetworkConfig", "channels", c)
        object.__setattr__(self, "channels", channels)  # JSON gives a list
        for name in ("hidden", "blocks", "downsample"):
            _positive_int("LeaperNetworkConfig", name, getattr(self, name))


@dataclass(frozen=True)
class LeaperEnvConfig:
    """Environment and level family (spec ``docs/leaper.md`` sections 2 and 6; paper Appendix "Leaper").

    Attributes:
        max_episode_steps: the episode time limit, 1000 (C-Procgen ``max_episode_steps``, CL:131).
        obs_size: side of the rendered RGB observation in pixels, 64 (paper P1551). A smaller value draws the
            same world coarser (:class:`pathcl.envs.leaper.LeaperParams`); the dynamics do not change.
        k_max: a PATH DAG transition follows ``K ~ U{1..k_max}`` bucket edges, 1 (P1558: "one dimension
            incremented").
        mutation: ACCEL's edit, ``"context"`` or ``"bucket"`` (:meth:`pathcl.envs.leaper.LeaperFamily.mutate`),
            ``"context"``.
        view: ``"world"`` (the whole world, C++'s fixed camera) or ``"frog"`` (a window of the ``obs_size``
            picture around the frog; :class:`pathcl.envs.leaper.LeaperParams`), ``"world"``.
    """

    max_episode_steps: int = 1000
    obs_size: int = 64
    k_max: int = 1
    mutation: str = "context"
    view: str = "world"

    def __post_init__(self):
        from pathcl.envs.leaper.family import MUTATIONS

        for name in ("max_episode_steps", "obs_size", "k_max"):
            _positive_int("LeaperEnvConfig", name, getattr(self, name))
        if self.mutation not in MUTATIONS:
            raise ValueError(f"LeaperEnvConfig.mutation must be one of {MUTATIONS}, got {self.mutation!r}")
        self.env_params()  # the environment's own checks (view, obs_size), named for this config

    def env_params(self):
        """:class:`pathcl.envs.leaper.LeaperParams` of these settings (time limit, picture size, view)."""
        from pathcl.envs.leaper import LeaperParams

        try:
            return LeaperParams(max_episode_steps=self.max_episode_steps, obs_size=self.obs_size, view=self.view)
        except ValueError as err:
            raise ValueError(f"LeaperEnvConfig: {err}") from None


@dataclass(frozen=True)
class TrainConfig(RunConfig):
    """Everything that defines a Leaper training run: :class:`~pathcl.train.config.RunConfig`'s fields and the
    Leaper's own.

    Attributes:
        updates: 1000 PPO updates in total (Appendix "Leaper"; the common default is the maze's 20k).
        eval_interval: 100 (the paper gives no interval for Leaper: ten points over the run).
        checkpoint_interval: 50.
        ppo: :class:`LeaperPPOConfig`, the PLR paper's Procgen settings.
        network: :class:`LeaperNetworkConfig`.
        leaper: :class:`LeaperEnvConfig`.
    """

    updates: int = 1000
    eval_interval: int = 100
    checkpoint_interval: int = 50
    ppo: LeaperPPOConfig = field(default_factory=LeaperPPOConfig)
    network: LeaperNetworkConfig = field(default_factory=LeaperNetworkConfig)
    leaper: LeaperEnvConfig = field(default_factory=LeaperEnvConfig)

    CURRICULUM_COLUMN: ClassVar[str] = Leaper.curriculum_column
    SUB_CONFIGS: ClassVar[dict[str, type]] = {
        "ppo": LeaperPPOConfig,
        "network": LeaperNetworkConfig,
        "leaper": LeaperEnvConfig,
    }

    def __post_init__(self):
        super().__post_init__()
        side = self.leaper.obs_size // self.network.downsample
        if self.leaper.obs_size % self.network.downsample or side < 1:
            raise ValueError(
                f"TrainConfig.network.downsample ({self.network.downsample}) must divide leaper.obs_size "
                f"({self.leaper.obs_size})"
            )


#: ``paper``: the PLR paper's Procgen settings (spec section 8) and Appendix "Leaper": 32 workers x 256 steps, 1000
#: PPO updates, 3 epochs x 8 minibatches, the IMPALA CNN 16-32-32 with 256 hidden units on 64x64 observations
#: (30.6M multiply-adds per observation).
#:
#: ``cpu``: the same run - the same levels, dynamics, time limit, 32 workers x 256 steps, every PPO setting and the
#: paper's 1000 updates, hence the paper's curriculum values unscaled - with a smaller student: the world drawn at
#: 18x18 (2 pixels per cell of the 9x9 world; same world, coarser picture), of which the student sees the frog's
#: window (``view="frog"``: 9 cells wide, centred on the frog, from one row below it to three above; 10x18x3 =
#: 540 pixels; :func:`pathcl.envs.leaper.raster.frog_window`), and no convolution at all: the pixels go straight
#: into the 256-unit Dense layer (``channels=()``, a one-hidden-layer MLP; 0.14M multiply-adds per observation,
#: 220x fewer than the paper's 30.6M). The trade: the paper's CNN sees the whole world through a fixed camera
#: and gets translation equivariance from its convolutions; this MLP has none, so the window supplies it in the
#: one place that matters - the cells around the frog are always the same inputs. It drops what is more than
#: 3 rows above or 4.5 columns beside the frog (at most 0.2 cells per step, a car needs at least 5 steps per
#: cell, so nothing outside the window can reach the frog within three hops), and at 2 pixels per cell a car's
#: 0.2-cell lighter nose (its heading) shows only as a shade at its leading edge. The environment and its 64x64
#: observation are unchanged (``paper`` keeps ``view="world"``).
#:
#: Why this student, and whether it learns (measurements of convolutional students, the MLP on the whole picture
#: and on the frog's window): ``results/leaper-cpu/student.md``; ``pathcl.train.leaper.benchmark("cpu")`` measures
#: the cost again.
PRESETS: dict[str, TrainConfig] = {
    "paper": TrainConfig(),
    "cpu": TrainConfig(
        preset="cpu",
        checkpoint_interval=25,
        network=LeaperNetworkConfig(channels=(), hidden=256, blocks=1, downsample=1),
        leaper=LeaperEnvConfig(obs_size=18, view="frog"),
    ),
}



# --- building blocks -------------------------------------------------------------------------------------
def make_network(config: TrainConfig) -> ImpalaActorCritic:
    """The student network of ``config`` (one shared instance per network config, so jit reuses compilations)."""
    return _network(config.network)


@functools.lru_cache(maxsize=8)
def _network(n: LeaperNetworkConfig) -> ImpalaActorCritic:
    # One instance per config: its bound ``apply`` is a static field of the train state, and bound methods
    # compare by the identity of their instance (see pathcl.train.maze._network).
    from pathcl.envs.leaper import NUM_ACTIONS

    return ImpalaActorCritic(num_actions=NUM_ACTIONS, channels=n.channels, hidden=n.hidden, blocks=n.blocks,
                             downsample=n.downsample)


def make_env_params(config: TrainConfig):
    """:class:`pathcl.envs.leaper.LeaperParams` of ``config.leaper`` (time limit, picture size, view)."""
    return config.leaper.env_params()


def make_family(config: TrainConfig):
    """:class:`~pathcl.envs.leaper.LeaperFamily` (the shipped 300 training levels), perturbed if ``p_perturb``."""
    from pathcl.envs.leaper import LeaperFamily

    family = LeaperFamily(k_max=config.leaper.k_max, mutation=config.leaper.mutation)
    return generic.perturbed(family, config.p_perturb)


def init_train_state(config: TrainConfig, network: ImpalaActorCritic, key: jax.Array) -> TrainState:
    """Fresh parameters (from ``key``) and Adam state for ``network``."""
    shape = make_env_params(config).obs_shape
    params = _init_params(network, key, jnp.zeros((1, *shape), jnp.uint8))
    return create_impala_train_state(network.apply, params, config.ppo)


@functools.partial(jax.jit, static_argnums=0)
def _init_params(network, key, obs):
    return network.init(key, obs)


@functools.lru_cache(maxsize=8)  # one compilation per (network, env, PPO settings) and process
def make_rollout(network: ImpalaActorCritic, env_params: Any, ppo: LeaperPPOConfig) -> Callable:
    """A jitted ``rollout(params, norm, levels, key) -> (ImpalaBatch, SlotStats, norm)``.

    B = ``levels``' leading axis workers run ``ppo.rollout_len`` steps each on their own level from a fresh
    reset, sampling actions from the policy; rewards are scaled by the running return statistics ``norm`` (a
    :class:`~pathcl.agents.reward_norm.RewardNormState`, returned updated) when ``ppo.normalize_rewards``; then GAE
    (``ppo.gamma``, ``ppo.gae_lambda``) on the scaled rewards and the per-slot positive value loss, mean *raw*
    return and completed-episode count, all on the device.
    """
    from pathcl.envs.leaper import reset, step

    v_reset = jax.vmap(reset, in_axes=(None, 0))
    v_step = jax.vmap(step, in_axes=(None, 0, 0))

    def rollout(params, norm: RewardNormState, levels, key):
        obs, state = v_reset(env_params, levels)
        num_b = obs.shape[0]

        def body(c, k):
            obs, state, norm, ret = c
            logits, value = network.apply(params, obs)
            action = categorical_sample(k, logits)
            log_prob = categorical_log_prob(logits, action)
            next_obs, state, reward, done = v_step(env_params, state, action)
            if ppo.normalize_rewards:
                norm, ret, scaled = normalize_rewards(norm, ret, reward, done, ppo.reward_norm_gamma, ppo.reward_clip)
            else:
                scaled = reward
            return (next_obs, state, norm, ret), (obs, action, log_prob, value, reward, scaled, done)

        init = (obs, state, norm, jnp.zeros(num_b, jnp.float32))
        (obs_t, _, norm, _), traj = jax.lax.scan(body, init, jax.random.split(key, ppo.rollout_len))
        _, last_value = network.apply(params, obs_t)
        obs_seq, actions, log_probs, values, rewards, scaled, dones = traj
        advantages, targets = gae(scaled, values, dones, last_value, ppo.gamma, ppo.gae_lambda)
        stats = slot_stats(rewards, dones, advantages, ppo.score_aggregate)
        return ImpalaBatch(obs_seq, actions, log_probs, values, advantages, targets), stats, norm

    return jax.jit(rollout)


def _norm_to_meta(norm: RewardNormState) -> dict[str, np.ndarray]:
    # float32 0-d arrays: the checkpoint stores numpy arrays natively, so the statistics come back bit-exact
    return {k: np.asarray(v, np.float32) for k, v in zip(RewardNormState._fields, jax.device_get(norm), strict=True)}


def _norm_from_meta(data: dict[str, Any]) -> RewardNormState:
    return RewardNormState(*(jnp.asarray(np.asarray(data[k], np.float32)) for k in RewardNormState._fields))


def _norm_metrics(norm: RewardNormState) -> dict[str, float]:
    """``return_norm_std``: the reward scaler's current ``sqrt(var + 1e-8)`` (float64 on the host)."""
    return {"return_norm_std": float(np.sqrt(np.float64(jax.device_get(norm.var)) + 1e-8))}


# --- training --------------------------------------------------------------------------------------------
def make_hooks(config: TrainConfig, network: ImpalaActorCritic, curriculum: Any = None) -> Hooks:
    """The Leaper's rollout and PPO update for :func:`pathcl.train.loop.train_loop`: the jitted rollout takes
    ``(params, norm, levels, key)`` as the loop's hook, carrying the reward scaling statistics from rollout to
    rollout (checkpointed under ``"reward_norm"``, logged as ``return_norm_std``)."""
    return Hooks(
        rollout=make_rollout(network, make_env_params(config), config.ppo),
        update=update_impala,
        rollout_state=init_reward_norm(),
        state_key="reward_norm",
        state_to_meta=_norm_to_meta,
        state_from_meta=lambda _, saved: _norm_from_meta(saved),
        metrics=_norm_metrics,
    )


def train(config: TrainConfig, out_dir: str | Path, **options: Any) -> TrainResult:
    """Train (or resume) a Leaper run into ``out_dir``: :func:`pathcl.train.generic.train` of Leaper (no
    ``init_from``)."""
    return generic.train(Leaper, config, out_dir, **options)


def load_policy(run_dir: str | Path) -> tuple[TrainConfig, ImpalaActorCritic, Any, dict[str, Any]]:
    """``(config, network, params, counters)`` of the latest checkpoint in a Leaper run directory
    (:func:`pathcl.train.generic.load_policy`); ``network.apply(params, obs) -> (logits, value)`` is the trained
    policy, on observations rendered with :func:`make_env_params` of ``config`` (its ``obs_size``)."""
    return generic.load_policy(Leaper, run_dir)


# --- throughput ------------------------------------------------------------------------------------------
@functools.lru_cache(maxsize=8)
def _raw_rollout(env_params: Any, num_t: int) -> Callable:
    """Jitted ``(levels, key) -> rewards``: uniformly random actions, no policy, observations rendered."""
    from pathcl.envs.leaper import NUM_ACTIONS, reset, step

    v_reset = jax.vmap(reset, in_axes=(None, 0))
    v_step = jax.vmap(step, in_axes=(None, 0, 0))

    def run(levels, key):
        obs, state = v_reset(env_params, levels)

        def body(c, k):
            state, checksum = c
            action = jax.random.randint(k, (obs.shape[0],), 0, NUM_ACTIONS)
            o, state, reward, _ = v_step(env_params, state, action)
            # the observation feeds the result, so XLA cannot drop the rendering
            return (state, checksum + o[:, 0, 0, 0].astype(jnp.float32) + reward), None

        (_, checksum), _ = jax.lax.scan(body, (state, jnp.zeros(obs.shape[0])), jax.random.split(key, num_t))
        return checksum

    return jax.jit(run)


def benchmark(preset: str = "paper", updates: int = 3, *, seed: int = 0, **overrides: Any) -> dict[str, Any]:
    """Throughput of the Leaper trainer on DR levels after compilation (:func:`pathcl.train.generic.benchmark`:
    ``train_env_steps_per_s``, ``seconds_per_update``, ``cpu_s_per_update``, ...), plus ``raw_env_steps_per_s``
    (B workers, uniformly random actions, rendering included, no policy) and the student's settings.

    Args:
        preset: ``"paper"`` or ``"cpu"`` (:data:`PRESETS`).
        updates: timed rollout + PPO updates after one untimed warm-up (compilation), 3.
        overrides: :meth:`TrainConfig.from_preset` overrides (e.g. ``ppo={"num_workers": 8}``).
    """

    def raw(run: generic.BenchRun) -> dict[str, Any]:
        config, ppo = run.config, run.config.ppo
        raw_fn = _raw_rollout(make_env_params(config), ppo.rollout_len)
        jax.block_until_ready(raw_fn(run.levels(), run.key))  # compile
        lv = run.levels()
        t0 = time.perf_counter()
        jax.block_until_ready(raw_fn(lv, jax.random.fold_in(run.key, 1)))
        net = config.network
        return {"epochs": ppo.epochs, "minibatches": ppo.minibatches, "channels": list(net.channels),
                "hidden": net.hidden, "blocks": net.blocks, "downsample": net.downsample,
                "obs_size": config.leaper.obs_size, "view": config.leaper.view,
                "raw_env_steps_per_s": ppo.num_workers * ppo.rollout_len / (time.perf_counter() - t0)}

    return generic.benchmark(Leaper, preset, updates, seed=seed, before=raw, **overrides)
