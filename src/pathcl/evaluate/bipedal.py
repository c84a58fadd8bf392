"""The paper's BipedalWalker test suites (Section 4.2, Appendix C.2) as pure results, plus PNG and markdown views.

- Robustness: six classes (Basic, Hardcore - Gymnasium's stock envs - and Stairs, PitGap, Stump, Roughness -
  fixed ACCEL configurations of ``pathcl/BipedalWalkerTerrain-v0``), ``n_per_class`` = 128 fixed terrain
  seeds each (:func:`pathcl.envs.bipedal.robustness_suite`); the *deterministic* policy plays one episode
  per terrain. Reported per class: mean return (Table ``tab:bw_envwise_returns``), min-max normalized
  return ([-100, 300] -> [0, 1], each episode clipped, then averaged) and solved rate (return >= 230);
  aggregated (Figure ``fig:bw_robust_statistics``) as the mean over classes of the per-class normalized
  mean and as IQMs (see :func:`robustness` for exactly which values enter each IQM).
- Generalization: 1000 fixed ``(theta, seed)`` terrains, theta an exact 5-vector (roughness, pit gap, stump
  height, stair height, steps) uniform on the full ranges ``[10, 10, 5, 5, 9]``
  (:func:`pathcl.envs.bipedal.generalization_suite`), or on the cropped "solvable subspace" ``[6, 6, 3, 3, 6]``
  (``subspace=True``, Table ``tab:bw_cropped``); one deterministic episode each; reported as mean return
  and solved rate (Table ``tab:bw_general_results``), with the per-terrain 5-vectors and solved flags that
  the radar plot of solved terrains (Figure ``fig:configs_visualize``) needs.

Policies are *batched numpy callables* ``act(obs (n, 24) float32) -> actions (n, 4)`` (a :class:`WalkerPolicy`
or any callable): the trainer wraps its JAX MLP's deterministic mean action (:func:`mlp_mean_policy`,
:func:`jax_policy`). The environment clips actions to [-1, 1] itself.

Cost: an environment step takes about 0.25 ms of one core, so the full robustness suite (768 episodes of up to
1600-2000 steps) is up to ~1.5M steps, about 6 minutes per core for a policy that walks the whole horizon,
and the generalization suite up to 2M steps; ``workers=2`` halves this on two cores. Step limits are each
environment's registered one (``max_steps`` overrides): 2000 for the parameterized env and Hardcore, 1600 for
Gymnasium's ``BipedalWalker-v3`` (Basic), as dcd evaluates them.

Reproducibility: every episode runs in a *fresh* environment (a reused Box2D world keeps internal state that
changes later episodes' returns), reset with the terrain's fixed seed, so a terrain's return depends only on
the terrain and the policy - not on the order, batch size or worker split - as long as the policy maps each
observation row independently of the other rows (all policies here do; :func:`random_policy` is a hash of
the observation for exactly this reason).
"""

from __future__ import annotations

import math
import os
import pickle
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from pathcl.envs.bipedal import (
    ACTION_DIM,
    ENV_ID,
    GENERALIZATION_UPPER,
    OBS_DIM,
    SOLVABLE_UPPER,
    SOLVED_THRESHOLD,
    EvalTerrain,
    WalkerLevel,
    generalization_suite,
    robustness_suite,
    solvable_subspace_suite,
)
from pathcl.envs.bipedal.suites import RETURN_MAX, RETURN_MIN
from pathcl.evaluate.metrics import iqm, mean_and_se, normalized_return, solved_rate

__all__ = [
    "ROBUSTNESS_TERRAINS",
    "GENERALIZATION_TERRAINS",
    "DEFAULT_BATCH",
    "POLICY_ROWS",
    "WalkerPolicy",
    "PolicyLike",
    "as_policy",
    "policy_from_spec",
    "random_policy",
    "zero_policy",
    "jax_policy",
    "mlp_mean_policy",
    "as_terrains",
    "play_episodes",
    "play_terrains",
    "robustness",
    "generalization",
    "markdown_table",
    "policy_of_run",
    "run_suites",
]

ROBUSTNESS_TERRAINS = 128  # Appendix C.2: 128 terrains (distinct seeds) per class
GENERALIZATION_TERRAINS = 1000  # Appendix C.2: 1000 fixed (theta, seed) terrains
DEFAULT_BATCH = 16  # environments stepped in lockstep per process (see play_episodes)
POLICY_ROWS = 16  # the policy is always called on exactly this many observation rows (see _act)

# A policy spec: (factory, params), the factory a callable or "module:attribute" path; factory(params) -> policy.
PolicySpec = tuple[Callable[[Any], Any] | str, Any]


# --- policies ---------------------------------------------------------------------------------------------
def _rebuild(spec: PolicySpec) -> WalkerPolicy:
    return policy_from_spec(spec)


@dataclass(frozen=True, eq=False)
class WalkerPolicy:
    """A batched deterministic policy: ``policy(obs (n, 24) float32) -> actions (n, 4)`` as numpy.

    :func:`play_episodes` always calls it with ``n = POLICY_ROWS = 16`` (zero rows pad unused slots).

    Attributes:
        name: shown in results and tables.
        act: the batch function; must treat rows independently (see the module docstring).
        spec: optional ``(factory, params)`` that rebuilds this policy; when given, pickling sends only the
            spec (so a jitted JAX function, which does not pickle, still works with ``workers > 1``). The
            factory must be a module-level callable or a ``"module:attribute"`` string, ``params`` picklable
            (numpy arrays; JAX arrays pickle as well).
    """

    name: str
    act: Callable[[np.ndarray], Any]
    spec: PolicySpec | None = None

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return np.asarray(self.act(obs))

    def __reduce__(self):
        if self.spec is not None:
            return _rebuild, (self.spec,)
        return WalkerPolicy, (self.name, self.act, None)


PolicyLike = WalkerPolicy | Callable[[np.ndarray], Any]


def as_policy(policy: PolicyLike, name: str | None = None) -> WalkerPolicy:
    """Wrap a plain batch callable as a :class:`WalkerPolicy` (name: ``name`` or the callable's ``__name__``)."""
    if isinstance(policy, WalkerPolicy):
        return policy
    if not callable(policy):
        raise TypeError(f"a policy must be callable obs (n, {OBS_DIM}) -> actions (n, {ACTION_DIM}), got {policy!r}")
    return WalkerPolicy(name or getattr(policy, "__name__", type(policy).__name__), policy)


def policy_from_spec(spec: PolicySpec) -> WalkerPolicy:
    """``factory(params)`` of a ``(factory, params)`` spec; the factory may be a ``"module:attribute"`` path."""
    factory, params = spec
    if isinstance(factory, str):
        from pathcl.entrypoints import resolve

        factory = resolve(factory, attribute=True)
    return as_policy(factory(params))


def _zeros(obs: np.ndarray) -> np.ndarray:
    return np.zeros((len(obs), ACTION_DIM), dtype=np.float32)


def zero_policy() -> WalkerPolicy:
    """All-zero torques: the walker stands (or slumps) still; fully deterministic, picklable."""
    return WalkerPolicy("zero", _zeros)


def _splitmix64(z: np.ndarray) -> np.ndarray:
    """The splitmix64 finalizer on uint64 arrays (wrapping arithmetic): a good 64-bit mixing hash."""
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


# Weyl-sequence offsets (multiples of the 64-bit golden ratio), as arrays so the products wrap silently.
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_COLUMN_KEYS = _GOLDEN * np.arange(1, OBS_DIM + 1, dtype=np.uint64)
_ACTION_KEYS = _GOLDEN * np.arange(OBS_DIM + 1, OBS_DIM + ACTION_DIM + 1, dtype=np.uint64)


@dataclass(frozen=True)
class _HashedUniform:
    """Uniform [-1, 1] actions drawn by hashing ``(seed, observation row)`` (counter-based, no RNG state).

    Each float32 observation bit pattern is mixed with its column key and the seed (splitmix64), the mixed
    words are summed per row, and the row hash is mixed once more per action dimension: a few whole-array
    operations (tens of microseconds for 16 rows, against ~4 ms to step 16 environments).
    """

    seed: int

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        bits = np.ascontiguousarray(np.asarray(obs, dtype=np.float32).reshape(len(obs), -1)).view(np.uint32)
        salt = _splitmix64(np.array([self.seed], dtype=np.uint64))
        words = _splitmix64(bits.astype(np.uint64) + _COLUMN_KEYS[: bits.shape[1]] + salt)
        row = _splitmix64(words.sum(axis=1, dtype=np.uint64))  # column order enters via the keys
        draws = _splitmix64(row[:, None] + _ACTION_KEYS[None, :])  # one independent draw per action dimension
        unit = (draws >> np.uint64(11)).astype(np.float64) * 2.0**-53  # 53 random bits -> [0, 1)
        return (2.0 * unit - 1.0).astype(np.float32)


def random_policy(seed: int = 0) -> WalkerPolicy:
    """Uniform random actions in [-1, 1]: the floor of every table.

    The actions are a hash of ``(seed, observation)`` rather than draws from a shared generator, so a
    terrain's return does not depend on which other terrains share its batch or worker (a generator's
    stream would be consumed in batch order). Same ``seed`` -> same returns; different seeds -> independent.
    """
    if isinstance(seed, bool) or int(seed) != seed or not 0 <= seed < 2**64:
        raise ValueError(f"seed must be an integer in [0, 2**64), got {seed!r}")
    return WalkerPolicy("random", _HashedUniform(int(seed)))


def jax_policy(
    fn: Callable[[Any, Any], Any], params: Any, name: str = "trained", spec: PolicySpec | None = None
) -> WalkerPolicy:
    """Wrap a JAX ``fn(params, obs) -> actions`` (e.g. an MLP's mean) as a jitted numpy policy.

    ``params`` is a jit argument (not a constant), so one compiled function serves every checkpoint of the
    same shapes. Pass ``spec`` to make the policy usable with ``workers > 1`` (see :class:`WalkerPolicy`).
    """
    import jax

    jitted = jax.jit(fn)
    params = jax.device_put(params)  # once, not on every call

    def act(obs: np.ndarray) -> np.ndarray:
        return np.asarray(jitted(params, obs))

    return WalkerPolicy(name, act, spec)


def mlp_mean_policy(params: Any, hidden: Sequence[int] = (64, 64), name: str = "trained") -> WalkerPolicy:
    """The deterministic (mean) action of :class:`pathcl.agents.networks.MLPGaussianActorCritic` ``params``.

    Args:
        params: the flax parameter tree (``model.init`` / a checkpoint); converted to numpy for the spec.
        hidden: the model's tower widths (default ``(64, 64)``, dcd's BipedalWalker student).
        name: the policy name in results.

    The returned policy carries a spec, so it works with ``workers > 1``.
    """
    import jax

    from pathcl.agents.networks import MLPGaussianActorCritic

    model = MLPGaussianActorCritic(action_dim=ACTION_DIM, hidden=tuple(hidden))
    params_np = jax.tree.map(np.asarray, params)
    spec = (_mlp_mean_from_spec, {"params": params_np, "hidden": tuple(hidden), "name": name})

    def fn(p, obs):
        return model.apply(p, obs)[0]  # (mean, log_std, value) -> mean: the deterministic action

    return jax_policy(fn, params_np, name=name, spec=spec)


def _mlp_mean_from_spec(kwargs: dict[str, Any]) -> WalkerPolicy:
    return mlp_mean_policy(**kwargs)


# --- playing episodes -------------------------------------------------------------------------------------
def as_terrains(terrains: Iterable[EvalTerrain | WalkerLevel | Mapping[str, Any]]) -> list[EvalTerrain]:
    """A list of :class:`EvalTerrain`; levels (or level dicts) become terrains of ``pathcl/BipedalWalkerTerrain-v0``
    reset with the level's own seed (so the walker's initial push is fixed per level too)."""
    out = []
    for i, t in enumerate(terrains):
        if isinstance(t, EvalTerrain):
            out.append(t)
            continue
        level = t if isinstance(t, WalkerLevel) else WalkerLevel.from_dict(t)
        out.append(EvalTerrain(suite="levels", name="level", index=i, env_id=ENV_ID, seed=level.seed, level=level))
    return out


def _act(policy: PolicyLike, obs_rows: Sequence[np.ndarray]) -> np.ndarray:
    """Actions for the stacked ``obs_rows``, calling the policy on chunks of exactly ``POLICY_ROWS`` rows.

    A fixed call shape (zero rows pad the last chunk) matters twice: a jitted policy compiles one shape, not
    one per live-environment count, and XLA's CPU matmul rounds differently for different batch shapes
    (e.g. 1 row vs 16), so a variable shape would make a terrain's return depend on ``batch``.
    """
    k = len(obs_rows)
    chunks = -(-k // POLICY_ROWS)
    obs = np.zeros((chunks * POLICY_ROWS, OBS_DIM), dtype=np.float32)
    obs[:k] = np.stack(obs_rows)
    out = []
    for c in range(chunks):
        actions = np.asarray(policy(obs[c * POLICY_ROWS : (c + 1) * POLICY_ROWS]))
        if actions.shape != (POLICY_ROWS, ACTION_DIM):
            raise ValueError(
                f"the policy returned actions of shape {actions.shape} for {POLICY_ROWS} observations, "
                f"expected ({POLICY_ROWS}, {ACTION_DIM})"
            )
        out.append(actions)
    return np.concatenate(out)[:k]


def _lockstep(
    policy: PolicyLike, terrains: Sequence[EvalTerrain], max_steps: int | None, batch: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One episode per terrain, ``batch`` fresh environments stepped in lockstep (the core loop).

    Each step stacks the observations of the live environments and calls the policy on them (see
    :func:`_act`). A finished environment is closed and its slot refilled with the next terrain, so the batch
    stays full until the terrains run out.
    """
    n = len(terrains)
    returns = np.zeros(n, dtype=np.float64)
    lengths = np.zeros(n, dtype=np.int64)
    terminated = np.zeros(n, dtype=bool)
    pending = iter(range(n))
    slots: list[tuple[int, Any]] = []  # (terrain index, env)
    obs_rows: list[np.ndarray] = []

    def start(i: int) -> None:
        t = terrains[i]
        kwargs: dict[str, Any] = {"disable_env_checker": True}
        if max_steps is not None:
            kwargs["max_episode_steps"] = int(max_steps)  # replaces the registered TimeLimit
        env = t.make_env(**kwargs)
        obs, _ = t.reset(env)
        slots.append((i, env))
        obs_rows.append(np.asarray(obs, dtype=np.float32))

    try:
        for i in pending:
            start(i)
            if len(slots) == batch:
                break
        while slots:
            actions = _act(policy, obs_rows)
            done_slots = []
            for s, ((i, env), action) in enumerate(zip(slots, actions, strict=True)):
                obs, reward, term, trunc, _ = env.step(action)
                returns[i] += float(reward)
                lengths[i] += 1
                obs_rows[s] = np.asarray(obs, dtype=np.float32)
                if term or trunc:
                    terminated[i] = bool(term)
                    done_slots.append(s)
            for s in reversed(done_slots):  # drop finished envs (back to front keeps indices valid) ...
                slots.pop(s)[1].close()
                obs_rows.pop(s)
            for _ in done_slots:  # ... and refill the batch from the pending terrains
                i = next(pending, None)
                if i is None:
                    break
                start(i)
    finally:
        for _, env in slots:
            env.close()
    return returns, lengths, terminated


def _worker_init() -> None:
    """Runs first in each worker: one XLA thread per process, since the workers already split the cores (a
    16-row MLP gains nothing from intra-op threads). Set before the policy is unpickled, which imports JAX."""
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_cpu_multi_thread_eigen" not in flags:
        os.environ["XLA_FLAGS"] = f"{flags} --xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1".strip()


def _worker(policy: PolicyLike, terrains: Sequence[EvalTerrain], max_steps: int | None, batch: int):
    return _lockstep(policy, terrains, max_steps, batch)


def play_episodes(
    policy: PolicyLike,
    terrains: Iterable[EvalTerrain | WalkerLevel | Mapping[str, Any]],
    *,
    max_steps: int | None = None,
    batch: int = DEFAULT_BATCH,
    workers: int = 1,
) -> dict[str, np.ndarray]:
    """One deterministic episode per terrain: ``{"returns" (float64), "lengths" (steps), "terminated" (bool)}``.

    Args:
        policy: a :class:`WalkerPolicy` or batch callable ``obs (16, 24) float32 -> actions (16, 4)``; it is
            always called with exactly :data:`POLICY_ROWS` = 16 rows (zero rows pad the last chunk).
        terrains: :class:`EvalTerrain` (any suite, stock or parameterized env) or :class:`WalkerLevel` / level dicts.
        max_steps: episode step limit; default ``None`` = each environment's registered limit (2000 for the
            parameterized env and Hardcore; 1600 for Gymnasium's ``BipedalWalker-v3``, which dcd evaluates
            as registered). A smaller value truncates episodes (fast tests).
        batch: environments stepped in lockstep per process (default 16). Batching amortizes the policy call
            (a jitted JAX call costs tens of microseconds, an environment step about 250); results do not
            depend on it.
        workers: processes (``spawn`` context); terrains are dealt round-robin, so each worker gets a similar
            mix of classes, and each worker runs the lockstep loop. ``workers > 1`` needs a picklable policy:
            :func:`random_policy`, :func:`zero_policy`, a policy with a ``spec`` (:func:`mlp_mean_policy`), or a
            module-level callable. Results equal ``workers=1``. Each worker pays a start-up of a few seconds
            (imports; JAX import and compile for a JAX policy), so use it for full suites (minutes), not for
            a handful of terrains.

    Returns:
        Arrays in the order of ``terrains``; an episode's return sums Gymnasium's rewards (forward progress,
        torque cost, -100 on a fall).
    """
    terrains = as_terrains(terrains)
    if isinstance(batch, bool) or int(batch) != batch or batch < 1:
        raise ValueError(f"batch must be an integer >= 1, got {batch!r}")
    if isinstance(workers, bool) or int(workers) != workers or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    if max_steps is not None and (isinstance(max_steps, bool) or int(max_steps) != max_steps or max_steps < 1):
        raise ValueError(f"max_steps must be None or an integer >= 1, got {max_steps!r}")
    batch, workers = int(batch), min(int(workers), max(len(terrains), 1))
    if not terrains:
        return {"returns": np.zeros(0), "lengths": np.zeros(0, np.int64), "terminated": np.zeros(0, bool)}
    if workers == 1:
        returns, lengths, terminated = _lockstep(policy, terrains, max_steps, batch)
    else:
        try:  # fail here with a clear message rather than inside the pool
            pickle.dumps(policy)
        except Exception as err:
            raise TypeError(
                f"workers > 1 needs a picklable policy (random_policy, zero_policy, a WalkerPolicy with a spec such as "
                f"mlp_mean_policy, or a module-level callable); {_policy_name(policy)!r} is not: {err}"
            ) from err
        n = len(terrains)
        returns, lengths, terminated = np.zeros(n), np.zeros(n, np.int64), np.zeros(n, bool)
        with ProcessPoolExecutor(workers, mp_context=get_context("spawn"), initializer=_worker_init) as pool:
            futures = {w: pool.submit(_worker, policy, terrains[w::workers], max_steps, batch) for w in range(workers)}
            for w, future in futures.items():
                returns[w::workers], lengths[w::workers], terminated[w::workers] = future.result()
    return {"returns": returns, "lengths": lengths, "terminated": terminated}


def play_terrains(
    policy: PolicyLike,
    terrains: Iterable[EvalTerrain | WalkerLevel | Mapping[str, Any]],
    *,
    max_steps: int | None = None,
    batch: int = DEFAULT_BATCH,
    workers: int = 1,
) -> np.ndarray:
    """The returns (float64, one per terrain, in order) of :func:`play_episodes`."""
    return play_episodes(policy, terrains, max_steps=max_steps, batch=batch, workers=workers)["returns"]


# --- suites -> results ------------------------------------------------------------------------------------
def _policy_name(policy: PolicyLike) -> str:
    return policy.name if isinstance(policy, WalkerPolicy) else getattr(policy, "__name__", type(policy).__name__)


def robustness(
    policy: PolicyLike,
    n_per_class: int = ROBUSTNESS_TERRAINS,
    *,
    seed: int = 0,
    max_steps: int | None = None,
    batch: int = DEFAULT_BATCH,
    workers: int = 1,
    png: str | Path | None = None,
) -> dict[str, Any]:
    """The robustness test (Appendix C.2): one deterministic episode on each of ``n_per_class`` terrains of
    each of the six classes.

    Args:
        policy: see :func:`play_episodes`.
        n_per_class: terrains per class (paper: 128).
        seed: picks the suite's terrain seeds (default 0: the fixed set every run is tested on).
        max_steps, batch, workers: see :func:`play_episodes`.
        png: if given, a PNG of the first terrain of each class, titled with the class's mean return.

    Returns:
        A JSON-safe dict; per class (``{class: value}``, classes in the order Basic, Hardcore, Stairs,
        PitGap, Stump, Roughness):

        - ``mean_return``, ``se_return``: mean and standard error of the episode returns;
        - ``normalized``: mean of the per-episode min-max normalized returns (each clipped to [0, 1] first);
        - ``solved_rate``: fraction of episodes with return >= 230;
        - ``returns``: the per-terrain returns (suite order), for re-aggregation across runs.

        Aggregates:

        - ``normalized_mean``: mean over classes of ``normalized`` (with equal class sizes this equals the
          mean over all pooled episodes);
        - ``normalized_iqm``: IQM (25% trimmed mean) of all ``6 * n_per_class`` per-episode normalized
          returns pooled - the single-run analogue of rliable's IQM over all scores;
        - ``normalized_iqm_classes``: IQM of the six per-class ``normalized`` values - rliable's IQM over
          (run, task) scores with one run and task = class, the value to pool across runs for the figure.
    """
    classes = robustness_suite(n_per_class=n_per_class, seed=seed)
    names = list(classes)
    terrains = [t for cls in classes.values() for t in cls]
    res = play_episodes(policy, terrains, max_steps=max_steps, batch=batch, workers=workers)
    per_class = res["returns"].reshape(len(names), n_per_class)
    norm = normalized_return(per_class, RETURN_MIN, RETURN_MAX)
    stats = [mean_and_se(r) for r in per_class]
    normalized = {n: float(v.mean()) for n, v in zip(names, norm, strict=True)}
    result = {
        "suite": "robustness",
        "policy": _policy_name(policy),
        "terrains_per_class": int(n_per_class),
        "suite_seed": int(seed),
        "deterministic": True,
        "max_steps": None if max_steps is None else int(max_steps),
        "classes": names,
        "mean_return": {n: s[0] for n, s in zip(names, stats, strict=True)},
        "se_return": {n: s[1] for n, s in zip(names, stats, strict=True)},
        "normalized": normalized,
        "solved_rate": {
            n: solved_rate(r, SOLVED_THRESHOLD, strict=False) for n, r in zip(names, per_class, strict=True)
        },
        "normalized_mean": float(np.mean(list(normalized.values()))),
        "normalized_iqm": iqm(norm),
        "normalized_iqm_classes": iqm(np.array(list(normalized.values()))),
        "mean_episode_length": {
            n: float(v.mean()) for n, v in zip(names, res["lengths"].reshape(len(names), n_per_class), strict=True)
        },
        "returns": {n: [float(x) for x in r] for n, r in zip(names, per_class, strict=True)},
    }
    if png is not None:
        from pathcl.envs.bipedal.render import save_terrain_examples

        save_terrain_examples(png, {f"{n} (mean return {result['mean_return'][n]:.1f})": classes[n][0] for n in names})
    return result


def generalization(
    policy: PolicyLike,
    n: int = GENERALIZATION_TERRAINS,
    *,
    subspace: bool = False,
    seed: int = 0,
    max_steps: int | None = None,
    batch: int = DEFAULT_BATCH,
    workers: int = 1,
    png: str | Path | None = None,
) -> dict[str, Any]:
    """The generalization test (Appendix C.2): one deterministic episode on each of ``n`` fixed terrains.

    Args:
        policy: see :func:`play_episodes`.
        n: number of terrains (paper: 1000).
        subspace: ``False`` (default): theta uniform on the full ranges ``[10, 10, 5, 5, 9]``
            (suite ``"generalization"``); ``True``: on the cropped solvable subspace ``[6, 6, 3, 3, 6]``
            (suite ``"generalization-solvable"``, Appendix "Solvable Subspace").
        seed: the suite draw (default 0: the fixed test set).
        max_steps, batch, workers: see :func:`play_episodes`.
        png: if given, the radar plot of the solved terrains (Figure ``fig:configs_visualize``).

    Returns:
        A JSON-safe dict: ``mean_return``, ``se_return``, ``solved_rate`` (return >= 230), ``normalized_mean``;
        per terrain, in suite order: ``params`` (the exact 5-vectors ``[roughness, pit_gap, stump_height,
        stair_height, stair_steps]``), ``seeds``, ``returns`` and ``solved`` (bools).
    """
    suite = solvable_subspace_suite(n, seed) if subspace else generalization_suite(n, seed)
    terrains = list(suite)
    returns = play_episodes(policy, terrains, max_steps=max_steps, batch=batch, workers=workers)["returns"]
    solved_flags = returns >= SOLVED_THRESHOLD
    # The suites store exact terrains (each interval collapsed, low == high): keep one value per axis.
    params = [[float(t.level.params[j]) for j in (0, 2, 4, 6, 7)] for t in terrains]
    mean, se = mean_and_se(returns)
    name = _policy_name(policy)
    result = {
        "suite": "generalization-solvable" if subspace else "generalization",
        "policy": name,
        "terrains": int(n),
        "suite_seed": int(seed),
        "upper": list(SOLVABLE_UPPER if subspace else GENERALIZATION_UPPER),
        "deterministic": True,
        "max_steps": None if max_steps is None else int(max_steps),
        "mean_return": mean,
        "se_return": se,
        "solved_rate": solved_rate(returns, SOLVED_THRESHOLD, strict=False),
        "normalized_mean": float(normalized_return(returns, RETURN_MIN, RETURN_MAX).mean()),
        "params": params,
        "seeds": [int(t.seed) for t in terrains],
        "returns": [float(r) for r in returns],
        "solved": [bool(s) for s in solved_flags],
    }
    if png is not None:
        from pathcl.envs.bipedal.render import radar_plot

        radar_plot(
            zip(params, result["solved"], strict=True),
            path=png,
            title=f"{name}: {int(solved_flags.sum())} of {n} solved",
        )
    return result


def markdown_table(results: Mapping[str, Mapping[str, Any]] | Iterable[Mapping[str, Any]]) -> str:
    """Markdown tables of robustness (per class + aggregates) and generalization results.

    ``results``: ``{suite: result}`` (as the maze counterpart) or an iterable of result dicts (keyed by their
    ``"suite"``); recognized suites are ``robustness``, ``generalization`` and ``generalization-solvable``.
    """
    if isinstance(results, Mapping):
        by_suite = dict(results)
    else:
        by_suite = {r["suite"]: r for r in results}
    lines: list[str] = []
    rob = by_suite.get("robustness")
    if rob is not None:
        lines += [
            f"Robustness ({rob['policy']} policy, {rob['terrains_per_class']} terrains per class, "
            "one deterministic episode each)",
            "",
            "| Class | Mean return | Normalized | Solved rate |",
            "|---|---|---|---|",
        ]
        for c in rob["mean_return"]:
            se = rob.get("se_return", {}).get(c)
            ret = f"{rob['mean_return'][c]:.1f}" + (f" ± {se:.1f}" if se is not None and math.isfinite(se) else "")
            lines.append(f"| {c} | {ret} | {rob['normalized'][c]:.3f} | {rob['solved_rate'][c]:.2f} |")
        lines += [
            f"| **Mean** | | **{rob['normalized_mean']:.3f}** | |",
            f"| **IQM** (pooled episodes) | | **{rob['normalized_iqm']:.3f}** | |",
            "",
        ]
    for key, label in (("generalization", "full ranges"), ("generalization-solvable", "solvable subspace")):
        gen = by_suite.get(key)
        if gen is None:
            continue
        upper = ", ".join(f"{u:g}" for u in gen["upper"])
        lines += [
            f"Generalization, {label} [{upper}] ({gen['policy']} policy, {gen['terrains']} terrains, "
            f"deterministic): mean return **{gen['mean_return']:.2f}** ± {gen['se_return']:.2f}, "
            f"solved rate **{gen['solved_rate']:.3f}**",
            "",
        ]
    return "\n".join(lines)


# --- what the commands call (pathcl.registry: this module is the walker's ``suites``) ------------------
def policy_of_run(config: Any, network: Any, params: Any) -> WalkerPolicy:
    """The trained policy of a run: the MLP's deterministic mean action (:func:`mlp_mean_policy`) with the hidden
    sizes of ``config.network.hidden``; ``network`` is unused (the policy rebuilds it in each worker)."""
    return mlp_mean_policy(params, config.network.hidden)


def run_suites(policy: PolicyLike, suite: str = "all", *, episodes: int = ROBUSTNESS_TERRAINS,
               layouts: int = GENERALIZATION_TERRAINS, max_steps: int | None = None,
               png: Callable[[str], Path | None] | None = None, workers: int | None = 1) -> dict[str, Any]:
    """``{"robustness": ..., "generalization": ..., "generalization-solvable": ...}`` (those of ``suite``:
    ``"robustness"``, ``"generalization"`` or ``"all"``); the second generalization set is the cropped solvable
    subspace ``[6, 6, 3, 3, 6]`` (Appendix "Solvable Subspace").

    ``episodes``: robustness terrains per class (128); ``layouts``: terrains per generalization set (1000);
    ``max_steps``: an episode limit (default: 2000); ``png(name)``: where suite ``name``'s picture goes (None:
    none); ``workers``: evaluation processes, 1 (training evaluates in its own process); None: every core when
    there are 64 episodes or more, else 1.
    """
    import os

    png = png or (lambda name: None)
    if workers is None:
        n = (6 * episodes if suite != "generalization" else 0) + (layouts if suite != "robustness" else 0)
        workers = (os.cpu_count() or 1) if n >= 64 else 1
    results: dict[str, Any] = {}
    if suite in ("robustness", "all"):
        results["robustness"] = robustness(policy, episodes, max_steps=max_steps, workers=workers,
                                           png=png("robustness"))
    if suite in ("generalization", "all"):
        results["generalization"] = generalization(policy, layouts, max_steps=max_steps, workers=workers,
                                                   png=png("generalization"))
        results["generalization-solvable"] = generalization(policy, layouts, subspace=True, max_steps=max_steps,
                                                            workers=workers, png=png("generalization-solvable"))
    return results
