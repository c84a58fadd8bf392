"""Train a PPO student on the parametric BipedalWalker with a curriculum (paper Section 4.2, Appendix B.2).

The loop is :func:`pathcl.train.loop.train_loop` (docs/design.md, "The training loop"); this module gives it the
walker's rollout and PPO update, one trip per batch::

    batch   = curriculum.sample()                      # B levels, their slots, batch.train
    rollout = collect(envs, params, levels, key)       # B Gymnasium workers x T steps (JAX samples actions)
    if batch.train: train_state = update_mlp(...)      # one PPO update = epochs x minibatches grad steps
    curriculum.update(batch, returns=, scores=, episodes=)   # numpy arrays (B,)
    log / evaluate / checkpoint every k PPO updates

Student and PPO: :class:`~pathcl.agents.networks.MLPGaussianActorCritic` (dcd's 64x64 tanh towers,
state-independent log std) trained by :func:`pathcl.agents.ppo_mlp.update_mlp`. Defaults are Table
``tab:hyperparams``, BipedalWalker column (:class:`WalkerPPOConfig`): gamma 0.99,
GAE lambda 0.9, 16 workers x 2000 steps (32,000 samples per update), 5 epochs x 32 minibatches over the
flattened, shuffled samples, clip 0.2, Adam 3e-4 (eps 1e-5), gradient norm 0.5, no value clipping, value
coefficient 0.5, entropy 1e-3, return normalization.

Environments. B copies of ``pathcl/BipedalWalkerTerrain-v0`` (2000-step ``TimeLimit``) in a Gymnasium
vector env with ``autoreset_mode=SAME_STEP``. Each worker plays its slot's level for the whole rollout: the
level is set with ``set_attr("level", ...)`` and is sticky, so the autoreset after an episode replays the same
level (with the next walker push from the env's own generator). Every rollout starts from a fresh reset whose
B seeds come from the rollout key (the levels change from one batch to the next). ``TrainConfig.vector``:
``"sync"`` (all workers in this process, :class:`gymnasium.vector.SyncVectorEnv`) or ``"async"`` (one
``spawn``-ed process per worker, :class:`gymnasium.vector.AsyncVectorEnv`; scripts need the usual
``if __name__ == "__main__":`` guard). Sync is the default: on few cores the pipes and process switches of
async cost more than they parallelize; with a core per worker async should win, since each worker's Box2D step
is all CPU (``benchmarks/bipedal_throughput.py`` times both and has the figures).

Return normalization (dcd ``VecNormalize(ob=False, ret=True)``, i.e. baselines'): a running discounted return
``G <- gamma G + r`` per worker (zeroed at episode ends and at each rollout's fresh reset) feeds a running
mean/variance (:class:`ReturnNormalizer`, on :mod:`pathcl.agents.reward_norm`; count initialized to 1e-4); each
reward is divided by ``sqrt(var + 1e-8)`` and clipped to ``[-10, 10]``. The statistics are part of the checkpoint.
The critic, GAE and hence the regret score (positive value loss, :func:`pathcl.agents.ppo.slot_stats`) live on this
normalized scale - the scale the critic sees, as in dcd. The curriculum and the metrics receive *raw*
episodic returns (Gymnasium's rewards summed), so thresholds such as PATH's ``eps_es = 150`` and the solved
threshold 230 are in raw return units. A time-limit truncation bootstraps: the normalized reward of the last
step gets ``+ gamma V(final observation)``; a termination (fall, or reaching the end) does not.

Counting, randomness, resume and metrics are the shared loop's (:mod:`pathcl.train.loop`,
:mod:`pathcl.train.metrics`; described with the maze, :mod:`pathcl.train.maze`): ``update``
counts PPO updates; one ``seed`` seeds the curriculum and the JAX key; every batch splits the loop key into
``(loop, rollout, update)``; the rollout key gives the reset seeds and, folded with the step index, the
action noise. The checkpoint stores the loop key, the train state, the curriculum state, the counters, the
partial log interval and the return normalizer, so a resumed run equals the uninterrupted one bit for bit
(same CPU and software; the environments are reset with explicit seeds at every rollout start, and each
reset builds a fresh Box2D world). ``metrics.jsonl`` has the maze's keys - ``solved_rate`` here is the
fraction of slots (with a completed episode) whose mean raw return is >= 230, ``level_<parameter>`` the mean
of each of the 8 terrain parameters over the interval's sampled levels - plus ``return_norm_std`` (the
normalizer's current ``sqrt(var)``).

Kept checkpoints. Besides ``ckpt/latest.npz``, a copy is kept in ``ckpt/update_<N>/`` at every evaluation
and whenever the curriculum changes phase (PATH's switch), so that another run can start from it
(``init_from``, the paper's "components" experiment: PATH's 8k checkpoint continued with PATH:Random).

Presets: ``paper`` (the table) and ``cpu`` (see :data:`PRESETS`).
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import jax
import jax.numpy as jnp
import numpy as np

from pathcl.agents.networks import MLPGaussianActorCritic, gaussian_log_prob
from pathcl.agents.ppo import PPOConfigBase, SlotStats, TrainState, gae, slot_stats
from pathcl.agents.ppo_mlp import MLPBatch, create_mlp_train_state, update_mlp
from pathcl.agents.reward_norm import RewardNormState, absorb, normalize_rewards
from pathcl.environments.bipedal import Bipedal
from pathcl.envs.bipedal import ACTION_DIM, OBS_DIM, SOLVED_THRESHOLD
from pathcl.train import generic
from pathcl.train.config import RunConfig
from pathcl.train.loop import Hooks, TrainResult
from pathcl.train.metrics import TIMING_KEYS

__all__ = [
    "WalkerPPOConfig",
    "WalkerNetworkConfig",
    "WalkerEnvConfig",
    "TrainConfig",
    "PRESETS",
    "VECTOR_MODES",
    "TIMING_KEYS",
    "TrainResult",
    "ReturnNormalizer",
    "make_network",
    "make_family",
    "make_vector_env",
    "init_train_state",
    "collect_rollout",
    "make_hooks",
    "train",
    "load_policy",
    "benchmark",
]

VECTOR_MODES = ("sync", "async")


@dataclass(frozen=True)
class WalkerPPOConfig(PPOConfigBase):
    """PPO hyperparameters; defaults are Table ``tab:hyperparams`` (BipedalWalker column) of the paper.

    Attributes:
        gamma: discount, 0.99.
        gae_lambda: GAE lambda, 0.9.
        num_workers: parallel workers B (one level each per rollout), 16.
        rollout_len: steps per worker per rollout T, 2000 (one full episode horizon). One PPO update uses
            ``B * T`` = 32,000 env steps.
        epochs: PPO epochs per update, 5.
        minibatches: minibatches per epoch, 32, over the flattened ``B * T`` samples (must divide them).
        clip_eps: PPO ratio clip range, 0.2 (also the value-clipping range when ``clip_value``).
        lr: Adam learning rate, 3e-4 (constant).
        adam_eps: Adam epsilon, 1e-5.
        max_grad_norm: global gradient-norm clip, 0.5.
        clip_value: PPO value clipping, False ("no" in the table's walker column).
        value_coef: value loss coefficient, 0.5.
        entropy_coef: student entropy coefficient, 1e-3.
        normalize_advantages: standardize advantages per minibatch (CleanRL; dcd standardizes once per
            rollout, which is the same up to minibatch noise), True. Not in the table.
        normalize_returns: divide rewards by the running std of the discounted return (dcd
            ``VecNormalize(ob=False, ret=True)``), True ("return normalization: yes").
        reward_clip: the normalized rewards are clipped to ``[-reward_clip, reward_clip]``, 10.0 (baselines).
        score_aggregate: how the positive value loss is averaged per slot (:mod:`pathcl.scores`), ``"steps"``.
    """

    gamma: float = 0.99
    gae_lambda: float = 0.9
    num_workers: int = 16
    rollout_len: int = 2000
    epochs: int = 5
    minibatches: int = 32
    clip_eps: float = 0.2
    lr: float = 3e-4
    adam_eps: float = 1e-5
    max_grad_norm: float = 0.5
    clip_value: bool = False
    value_coef: float = 0.5
    entropy_coef: float = 1e-3
    normalize_advantages: bool = True
    normalize_returns: bool = True
    reward_clip: float = 10.0
    score_aggregate: str = "steps"

    def __post_init__(self):
        self._check_common(positive=("reward_clip",))
        self._check_minibatches_split_samples()


@dataclass(frozen=True)
class WalkerNetworkConfig:
    """Sizes of :class:`~pathcl.agents.networks.MLPGaussianActorCritic`: ``hidden`` tower widths, (64, 64)."""

    hidden: tuple[int, ...] = (64, 64)

    def __post_init__(self):
        hidden = tuple(self.hidden)
        if not hidden or any(isinstance(h, bool) or not isinstance(h, int) or h < 1 for h in hidden):
            raise ValueError(f"WalkerNetworkConfig.hidden must be positive integers, got {self.hidden!r}")
        object.__setattr__(self, "hidden", hidden)  # JSON gives a list


@dataclass(frozen=True)
class WalkerEnvConfig:
    """Environment and level family (Appendix B.2).

    Attributes:
        max_episode_steps: the episode time limit, 2000 ("within the 2000 step horizon").
        k_max: a PATH DAG transition follows ``K ~ U{1..k_max}`` edges, 3.
        dr_params: ``None`` (default) or 8 terrain parameters (order of
            :data:`pathcl.envs.bipedal.PARAM_NAMES`) that every DR draw takes, with a fresh terrain seed: DR over
            one terrain, for checking that the student learns (``--set walker.dr_params=[1,0,0,0,0,0,0,1]`` is
            Gymnasium's ``BipedalWalker-v3`` grass; ``benchmarks/walker_learns.py``). Only DR reads it.
    """

    max_episode_steps: int = 2000
    k_max: int = 3
    dr_params: tuple[float, ...] | None = None

    def __post_init__(self):
        for name in ("max_episode_steps", "k_max"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"WalkerEnvConfig.{name} must be an integer >= 1, got {value!r}")
        if self.dr_params is not None:
            from pathcl.envs.bipedal.terrain import validate_params

            try:
                params = validate_params(self.dr_params)
            except (TypeError, ValueError) as error:
                raise ValueError(f"WalkerEnvConfig.dr_params: {error}") from None
            object.__setattr__(self, "dr_params", params)  # JSON gives a list


@dataclass(frozen=True)
class TrainConfig(RunConfig):
    """Everything that defines a walker training run: :class:`~pathcl.train.config.RunConfig`'s fields (the
    paper's 20k updates, evaluation every 1000) and the walker's own.

    Attributes:
        checkpoint_interval: 20 (an update is ~4 s on a CPU; the common default is 100).
        vector: ``"sync"`` (default, see the module docstring for the measurement) or ``"async"``.
        ppo: :class:`WalkerPPOConfig` (Table ``tab:hyperparams``, BipedalWalker).
        network: :class:`WalkerNetworkConfig`.
        walker: :class:`WalkerEnvConfig`.
    """

    checkpoint_interval: int = 20
    vector: str = "sync"
    ppo: WalkerPPOConfig = field(default_factory=WalkerPPOConfig)
    network: WalkerNetworkConfig = field(default_factory=WalkerNetworkConfig)
    walker: WalkerEnvConfig = field(default_factory=WalkerEnvConfig)

    CURRICULUM_COLUMN: ClassVar[str] = Bipedal.curriculum_column
    SUB_CONFIGS: ClassVar[dict[str, type]] = {"ppo": WalkerPPOConfig, "network": WalkerNetworkConfig,
                                              "walker": WalkerEnvConfig}

    def __post_init__(self):
        super().__post_init__()
        if self.vector not in VECTOR_MODES:
            raise ValueError(f"TrainConfig.vector must be one of {VECTOR_MODES}, got {self.vector!r}")


#: ``paper``: Table ``tab:hyperparams`` (BipedalWalker column), dcd's 64x64 student, 20k updates.
#:
#: ``cpu``: the same algorithm sized for a 2-core CPU: 8 workers (not 16) x the paper's 2000 steps (16,000
#: samples per update, half the paper's), 5 epochs x 16 minibatches (the paper's minibatch size, 1000), 2000
#: updates, evaluation every 250. The rollout keeps the full 2000-step length on purpose: every rollout starts
#: with a fresh reset and the time limit is 2000, so each slot completes at least one episode per rollout and
#: the curriculum gets a return for every level, as in the paper. Shorter rollouts lose this: the student first
#: learns not to fall, its episodes then outlast a short rollout, and PATH's early stop is left without returns.
#: ``benchmarks/bipedal_throughput.py`` has this preset's seconds per update and the shorter rollout's figures.
#:
#: The budget rule (:mod:`pathcl.curricula.budget`) scales the walker's buffer of 1000 to 1000 x (8 x 2000) /
#: (16 x 20k) = 50 for this preset's 2000 updates (draws per slot: the paper's 320). The cpu *sweeps* run 200
#: updates (the walker's ``SweepKnobs.cpu_updates`` in ``pathcl.registry``): there the scaled buffer (5) is
#: below the floor of 4 batches (32), so it is clamped, a ``BudgetWarning`` says so, each slot is drawn 50 times
#: instead of 320, and those sweeps are a *smoke test* of the walker pipeline, not a reproduction.
PRESETS: dict[str, TrainConfig] = {
    "paper": TrainConfig(),
    "cpu": TrainConfig(
        preset="cpu",
        updates=2000,
        log_interval=10,
        eval_interval=250,
        checkpoint_interval=20,
        ppo=WalkerPPOConfig(num_workers=8, rollout_len=2000, minibatches=16),
    ),
}



# --- building blocks -------------------------------------------------------------------------------------
def make_network(config: TrainConfig) -> MLPGaussianActorCritic:
    """The student network of ``config`` (one shared instance per size, so jit reuses compilations)."""
    return _network(tuple(config.network.hidden))


@functools.lru_cache(maxsize=8)
def _network(hidden: tuple[int, ...]) -> MLPGaussianActorCritic:
    return MLPGaussianActorCritic(action_dim=ACTION_DIM, hidden=hidden)


def make_family(config: TrainConfig):
    """:class:`~pathcl.envs.bipedal.BipedalFamily` (``k_max``), wrapped in a perturbation if ``p_perturb``."""
    from pathcl.envs.bipedal import BipedalFamily

    family = BipedalFamily(k_max=config.walker.k_max, dr_params=config.walker.dr_params)
    return generic.perturbed(family, config.p_perturb)


def make_vector_env(num_workers: int, mode: str = "sync", max_episode_steps: int = 2000):
    """B walker environments with ``SAME_STEP`` autoreset (the reset observation comes with the last step,
    the last observation in ``info["final_obs"]``). ``mode``: ``"sync"`` or ``"async"`` (spawned processes)."""
    import gymnasium
    from gymnasium.vector import AutoresetMode

    if mode not in VECTOR_MODES:
        raise ValueError(f"vector mode must be one of {VECTOR_MODES}, got {mode!r}")
    # "module:id" makes gymnasium import the module (which registers the id) in spawned workers too.
    make = functools.partial(gymnasium.make, "pathcl.envs.bipedal:pathcl/BipedalWalkerTerrain-v0",
                             max_episode_steps=max_episode_steps, disable_env_checker=True)
    fns = [make] * num_workers
    if mode == "sync":
        return gymnasium.vector.SyncVectorEnv(fns, autoreset_mode=AutoresetMode.SAME_STEP)
    return gymnasium.vector.AsyncVectorEnv(fns, autoreset_mode=AutoresetMode.SAME_STEP, context="spawn")


def init_train_state(config: TrainConfig, network: MLPGaussianActorCritic, key: jax.Array) -> TrainState:
    """Fresh parameters (from ``key``) and Adam state for ``network``."""
    params = _init_params(network, key, jnp.zeros((1, OBS_DIM), jnp.float32))
    return create_mlp_train_state(network.apply, params, config.ppo)


@functools.partial(jax.jit, static_argnums=0)
def _init_params(network, key, obs):
    return network.init(key, obs)


class ReturnNormalizer:
    """The walker's reward scaling (baselines/dcd ``VecNormalize(ret=True)``) on the host: one step of
    ``scale(rewards, dones)`` is :func:`pathcl.agents.reward_norm.normalize_rewards` over numpy, the statistics
    Python floats and the B discounted returns float64, so it is exact and deterministic. With ``enabled=False``
    it returns the rewards unchanged.
    """

    def __init__(self, num_workers: int, gamma: float, clip: float = 10.0, epsilon: float = 1e-8,
                 enabled: bool = True):
        self.gamma, self.clip, self.epsilon, self.enabled = float(gamma), float(clip), float(epsilon), enabled
        self.mean, self.var, self.count = 0.0, 1.0, 1e-4
        self.ret = np.zeros(num_workers, np.float64)

    @property
    def std(self) -> float:
        return float(np.sqrt(self.var + self.epsilon))

    def reset(self) -> None:
        """A fresh episode in every worker (start of a rollout): zero the discounted returns."""
        self.ret[:] = 0.0

    def _store(self, norm: RewardNormState) -> None:
        self.mean, self.var, self.count = (float(v) for v in norm)

    def update(self, x: np.ndarray) -> None:
        """Absorb the values ``x`` into the running mean and variance."""
        self._store(absorb(RewardNormState(self.mean, self.var, self.count), np.asarray(x, np.float64)))

    def scale(self, rewards: np.ndarray, dones: np.ndarray) -> np.ndarray:
        rewards = np.asarray(rewards, np.float64)
        if not self.enabled:
            return rewards
        norm, self.ret, out = normalize_rewards(RewardNormState(self.mean, self.var, self.count), self.ret, rewards,
                                                np.asarray(dones, bool), self.gamma, self.clip, self.epsilon, xp=np)
        self._store(norm)
        return out

    def state_dict(self) -> dict[str, Any]:
        return {"mean": np.float64(self.mean), "var": np.float64(self.var), "count": np.float64(self.count)}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.mean, self.var, self.count = (float(np.asarray(state[k])) for k in ("mean", "var", "count"))


@functools.partial(jax.jit, static_argnums=0)
def _act(network, params, obs, key, t):
    """Sample ``a ~ N(mean, std)`` for B observations; ``(action, log_prob, value)``."""
    mean, log_std, value = network.apply(params, obs)
    noise = jax.random.normal(jax.random.fold_in(key, t), mean.shape)
    action = mean + jnp.exp(log_std) * noise
    return action, gaussian_log_prob(mean, log_std, action), value


@functools.partial(jax.jit, static_argnums=0)
def _value(network, params, obs):
    return network.apply(params, obs)[2]


@functools.partial(jax.jit, static_argnames=("gamma", "gae_lambda", "aggregate"))
def _finish(scaled, raw, values, dones, last_value, *, gamma, gae_lambda, aggregate):
    """GAE on the normalized rewards; per-slot stats: raw returns, regret on the normalized scale."""
    advantages, targets = gae(scaled, values, dones, last_value, gamma, gae_lambda)
    return advantages, targets, slot_stats(raw, dones, advantages, aggregate)


def collect_rollout(envs, network, params, levels: list[dict[str, Any]], key: jax.Array, ppo: WalkerPPOConfig,
                    normalizer: ReturnNormalizer) -> tuple[MLPBatch, SlotStats, dict[str, float]]:
    """Roll out B workers for ``ppo.rollout_len`` steps on ``levels`` (one level dict per worker).

    Returns the :class:`MLPBatch` (device arrays), the per-slot :class:`SlotStats` (numpy; raw returns) and a
    few rollout figures (``steps``).
    """
    num_b, num_t = ppo.num_workers, ppo.rollout_len
    seed_key, action_key = jax.random.split(key)
    seeds = np.asarray(jax.random.randint(seed_key, (num_b,), 0, 2**31 - 1)).tolist()
    envs.set_attr("level", levels)
    obs, _ = envs.reset(seed=seeds)
    normalizer.reset()

    obs_buf = np.zeros((num_t, num_b, OBS_DIM), np.float32)
    act_buf = np.zeros((num_t, num_b, ACTION_DIM), np.float32)
    logp_buf = np.zeros((num_t, num_b), np.float32)
    val_buf = np.zeros((num_t, num_b), np.float32)
    raw_buf = np.zeros((num_t, num_b), np.float32)
    scaled_buf = np.zeros((num_t, num_b), np.float32)
    done_buf = np.zeros((num_t, num_b), bool)
    for t in range(num_t):
        obs = np.asarray(obs, np.float32)
        action, log_prob, value = jax.device_get(_act(network, params, obs, action_key, t))
        next_obs, reward, terminated, truncated, info = envs.step(action)
        done = terminated | truncated
        scaled = normalizer.scale(reward, done)
        cut = truncated & ~terminated
        if cut.any():  # time limit: bootstrap from the last observation (on the critic's normalized scale)
            final = np.zeros((num_b, OBS_DIM), np.float32)
            for i in np.flatnonzero(cut):
                final[i] = info["final_obs"][i]
            scaled = scaled + ppo.gamma * np.where(cut, np.asarray(_value(network, params, final)), 0.0)
        obs_buf[t], act_buf[t], logp_buf[t], val_buf[t] = obs, action, log_prob, value
        raw_buf[t], scaled_buf[t], done_buf[t] = reward, scaled, done
        obs = next_obs
    last_value = _value(network, params, np.asarray(obs, np.float32))
    advantages, targets, stats = _finish(scaled_buf, raw_buf, val_buf, done_buf, last_value, gamma=ppo.gamma,
                                         gae_lambda=ppo.gae_lambda, aggregate=ppo.score_aggregate)
    batch = MLPBatch(obs_buf, act_buf, logp_buf, val_buf, advantages, targets)
    stats = SlotStats(*(np.asarray(x) for x in jax.device_get(stats)))
    return batch, stats, {"steps": num_b * num_t}


# --- training --------------------------------------------------------------------------------------------
def _solved(mean_return: np.ndarray) -> np.ndarray:
    """Appendix B.2's solved rule for ``solved_rate``: a mean raw return of at least 230."""
    return mean_return >= SOLVED_THRESHOLD


def _load_normalizer(normalizer: ReturnNormalizer, saved: dict[str, Any]) -> ReturnNormalizer:
    normalizer.load_state_dict(saved)
    return normalizer


def make_hooks(config: TrainConfig, network: MLPGaussianActorCritic, curriculum: Any = None) -> Hooks:
    """The walker's rollout (B Gymnasium workers on the host, opened now and closed by the hooks' ``close``) and
    PPO update for :func:`pathcl.train.loop.train_loop`; the return normalizer is the rollout state, checkpointed
    under ``"return_normalizer"`` and logged as ``return_norm_std``; ``solved_rate`` is Appendix B.2's rule, and a
    checkpoint is kept at every evaluation and phase change (for ``init_from``)."""
    ppo = config.ppo
    envs = make_vector_env(ppo.num_workers, config.vector, config.walker.max_episode_steps)

    def rollout(params, normalizer, levels, key):
        # the environments live on the host; the normalizer's statistics are updated in place
        traj, stats, _ = collect_rollout(envs, network, params, levels, key, ppo, normalizer)
        return traj, stats, normalizer

    return Hooks(
        rollout=rollout,
        update=update_mlp,
        rollout_state=ReturnNormalizer(ppo.num_workers, ppo.gamma, ppo.reward_clip, enabled=ppo.normalize_returns),
        state_key="return_normalizer",
        state_to_meta=ReturnNormalizer.state_dict,
        state_from_meta=_load_normalizer,
        metrics=lambda normalizer: {"return_norm_std": normalizer.std},
        is_solved=_solved,
        keep_checkpoints=True,
        close=envs.close,
    )


def train(config: TrainConfig, out_dir: str | Path, **options: Any) -> TrainResult:
    """Train (or resume) a walker run into ``out_dir``: :func:`pathcl.train.generic.train` of the walker, whose
    ``init_from`` continues another run's kept checkpoint (any settings; the curriculum when compatible)."""
    return generic.train(Bipedal, config, out_dir, **options)


def load_policy(run_dir: str | Path) -> tuple[TrainConfig, MLPGaussianActorCritic, Any, dict[str, Any]]:
    """``(config, network, params, counters)`` of the latest checkpoint in a walker run directory
    (:func:`pathcl.train.generic.load_policy`); ``pathcl.evaluate.bipedal.mlp_mean_policy(params,
    config.network.hidden)`` is the trained policy."""
    return generic.load_policy(Bipedal, run_dir)


# --- throughput ------------------------------------------------------------------------------------------
def benchmark(preset: str = "paper", updates: int = 2, *, seed: int = 0, raw_steps: int | None = None,
              **overrides: Any) -> dict[str, Any]:
    """Throughput of the walker trainer on DR levels (:func:`pathcl.train.generic.benchmark`:
    ``train_env_steps_per_s``, ``rollout_s``, ``update_s``, ...), plus ``raw_env_steps_per_s`` (uniform random
    actions, no policy, the preset's vector env and worker count) and ``update_s_32k`` (one paper-sized PPO update
    - 5 epochs x 32 minibatches on 16 x 2000 = 32,000 samples - on synthetic data, median of 3).

    Args:
        preset: ``"paper"`` or ``"cpu"`` (:data:`PRESETS`); ``overrides`` as :meth:`TrainConfig.from_preset`.
        updates: timed rollout + PPO updates after one untimed warm-up (compilation), 2.
        raw_steps: steps per worker of the random-action measurement (default ``min(rollout_len, 500)``).
    """

    def raw(run: generic.BenchRun) -> dict[str, Any]:
        config, ppo = run.config, run.config.ppo
        envs = make_vector_env(ppo.num_workers, config.vector, config.walker.max_episode_steps)
        try:  # random actions in the same vector setup (autoreset onto the same levels)
            steps = raw_steps or min(ppo.rollout_len, 500)
            envs.set_attr("level", run.levels())
            envs.reset(seed=list(range(ppo.num_workers)))
            actions = run.rng.uniform(-1, 1, (steps, ppo.num_workers, ACTION_DIM)).astype(np.float32)
            t0 = time.perf_counter()
            for a in actions:
                envs.step(a)
            raw = steps * ppo.num_workers / (time.perf_counter() - t0)
        finally:
            envs.close()
        return {"vector": config.vector, "minibatches": ppo.minibatches, "epochs": ppo.epochs,
                "raw_env_steps_per_s": raw}

    def paper_sized_update(run: generic.BenchRun) -> dict[str, Any]:
        paper = WalkerPPOConfig()
        state32 = create_mlp_train_state(run.network.apply, run.train_state.params, paper)
        shape = (paper.rollout_len, paper.num_workers)
        r = np.random.default_rng(seed + 1)
        synthetic = MLPBatch(
            obs=jnp.asarray(r.normal(size=(*shape, OBS_DIM)), jnp.float32),
            actions=jnp.asarray(r.normal(size=(*shape, ACTION_DIM)), jnp.float32),
            log_probs=jnp.asarray(r.normal(size=shape) - 5.0, jnp.float32),
            values=jnp.asarray(r.normal(size=shape), jnp.float32),
            advantages=jnp.asarray(r.normal(size=shape), jnp.float32),
            targets=jnp.asarray(r.normal(size=shape), jnp.float32),
        )
        state32, losses = update_mlp(state32, synthetic, run.key)  # compile
        jax.block_until_ready(losses)
        times = []
        for i in range(3):
            t0 = time.perf_counter()
            state32, losses = update_mlp(state32, synthetic, jax.random.fold_in(run.key, i))
            jax.block_until_ready(losses)
            times.append(time.perf_counter() - t0)
        return {"update_s_32k": float(np.median(times))}

    return generic.benchmark(Bipedal, preset, updates, seed=seed, before=raw, after=paper_sized_update, **overrides)
