"""Training, loading a trained policy and benchmarking, the same for every environment: :func:`train`,
:func:`load_policy` and :func:`benchmark`, built on :func:`pathcl.train.loop.train_loop`.

Each takes the environment object (:class:`pathcl.environments.Environment`: its ``trainer_module()`` and its
``init_from`` capability) and reads the environment's parts from its trainer module
(:class:`pathcl.registry.TrainerModule`): ``TrainConfig``, ``make_family(config)``, ``make_network(config)``,
``init_train_state(config, network, key)`` and ``make_hooks(config, network, curriculum) -> Hooks`` (the rollout,
the PPO update and what the environment carries between batches). ``pathcl.train.maze.train`` and the other
trainers' ``train`` / ``load_policy`` are these functions with their environment filled in.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jax
import numpy as np

from pathcl.train.checkpoint import load_checkpoint
from pathcl.train.loop import TrainResult, branch_mismatch, train_loop
from pathcl.train.rundir import RunDir, init_checkpoint_dir, read_config

__all__ = ["train", "load_policy", "benchmark", "perturbed", "checked_family", "BenchRun"]

#: the plug-in trainer modules (dotted paths) whose level family passed check_family in this process
_CHECKED: set[str] = set()


def perturbed(family: Any, p_perturb: float) -> Any:
    """``family`` wrapped in :class:`pathcl.dag.PerturbedFamily` when ``p_perturb > 0`` (``TrainConfig.p_perturb``),
    else ``family`` itself: what every trainer's ``make_family`` returns."""
    if p_perturb > 0:
        from pathcl.dag import PerturbedFamily

        return PerturbedFamily(family, p_perturb)
    return family


def checked_family(env: Any, config: Any) -> Any:
    """``env``'s level family for ``config`` (its trainer's ``make_family``), the first one of a plug-in checked.

    The first family a plug-in's trainer module (one outside pathcl) makes in a process goes through
    :func:`pathcl.dag.check_family`, so a family that breaks the protocol is refused before a run directory is
    written, not found out mid-run. The registry cannot check at :func:`pathcl.register_env`: it names the trainer
    by a dotted path and would have to import it (and JAX). pathcl's own families are not checked here: the tests
    check them (``tests/test_registry.py``, ``tests/test_dag.py``), and every ``pathcl train`` would pay for the
    check's few hundred protocol calls.

    Raises:
        ValueError: one line naming the environment, the family and every problem the check found.
    """
    family = env.trainer_module().make_family(config)
    if env.trainer.startswith("pathcl.") or env.trainer in _CHECKED:
        return family
    from pathcl.dag import check_family

    problems = check_family(family, raise_error=False)
    if problems:
        raise ValueError(f"environment {getattr(env, 'name', env.trainer)!r}: its level family "
                         f"{type(family).__name__} ({env.trainer}.make_family) breaks the level-family protocol "
                         f"(pathcl.dag.check_family): {'; '.join(problems)}")
    _CHECKED.add(env.trainer)
    return family


def train(
    env: Any,
    config: Any,
    out_dir: str | Path,
    *,
    resume: bool = False,
    evaluate_fn: Callable[[Any], dict[str, Any]] | None = None,
    progress: bool = True,
    init_from: str | Path | dict[str, Any] | None = None,
) -> TrainResult:
    """Train (or resume) a run of environment ``env``; write the run directory ``out_dir``.

    Args:
        env: the environment object (:class:`pathcl.environments.Environment`, class or instance).
        config: the run's ``TrainConfig`` (resolved here; the resolved form goes to ``config.json``).
        out_dir: the run directory. Without ``resume`` it must not exist or be empty.
        resume: continue the run in ``out_dir`` from its checkpoint up to ``config.updates`` PPO updates in
            total; the result equals an uninterrupted run with the same config (exactly, on the same CPU).
        evaluate_fn: ``evaluate_fn(params) -> dict`` (JSON-safe), called every ``config.eval_interval`` PPO
            updates; results go to ``eval/update_<N>.json`` and TensorBoard.
        progress: show a tqdm progress bar (a plain line per log interval off a terminal).
        init_from: start the new run from another run's checkpoint: a run directory (its latest checkpoint) or
            ``{"run_dir": ..., "update": N}`` (the checkpoint kept at update N), for environments whose
            ``init_from`` says how (None: refused). ``"branch"`` (the maze): the branch is the run this config
            would have trained from scratch, so it must have the parent's curriculum, or be PATH from
            PATH:Random (PATH draws as PATH:Random until its switch: the branch then makes the switch check due
            at N), and every other setting but ``updates`` (and PATH's switch settings) equal to the parent's; it
            starts with the parent's ``metrics.jsonl`` lines and evaluations up to N (``config.json`` records
            ``branched_from``) and on the same machine and cores equals the from-scratch run line for line.
            ``"continue"`` (the walker): any settings; the curriculum state is taken over when compatible
            (:func:`pathcl.train.loop.adopt_curriculum`; else a fresh curriculum). Both take the parent's
            parameters, optimizer state, rollout state (reward statistics), loop key and counters. Ignored when
            resuming (the run's own checkpoint already holds it).

    Raises:
        RunDirExistsError (a ValueError): ``out_dir`` holds a run and ``resume`` is False.
        FileNotFoundError: resuming without a run or checkpoint in ``out_dir``; ``init_from`` without its
            checkpoint.
        ValueError: a bad config; resuming with a different config (other than ``updates``); a corrupt
            checkpoint; ``init_from`` for an environment without it, or a branch whose state would not carry
            over (the message says why).
        KeyboardInterrupt: after Ctrl-C or SIGTERM, once a checkpoint of the last finished batch is written.
    """
    from pathcl.curricula import make_curriculum

    trainer = env.trainer_module()
    mode = env.init_from
    if init_from is not None and mode is None:
        raise ValueError(f"init_from is not supported for {env.title}: its trainer cannot start from another run")
    config = config.resolved()
    family = checked_family(env, config)
    curriculum = make_curriculum(  # validates the hyperparameters before anything is written
        config.curriculum, family, batch_size=config.ppo.num_workers, seed=config.seed, **config.curriculum_hparams
    )
    defaults = type(config)().to_dict()
    parent = None
    if init_from is not None and not resume:
        parent_dir, init_dir, at = init_checkpoint_dir(init_from)
        if mode == "branch":
            problem = branch_mismatch(read_config(parent_dir), config.to_dict(), defaults=defaults)
            if problem is not None:
                raise ValueError(f"cannot branch from {parent_dir}: {problem}")
        parent = (parent_dir, init_dir, at)
    network = trainer.make_network(config)
    hooks = trainer.make_hooks(config, network, curriculum)
    try:
        run = RunDir.open(out_dir, config.to_dict(), resume=resume, defaults=defaults)
        branch = parent is not None and mode == "branch"
        if branch:
            run.copy_history(parent[0], parent[2], config.curriculum)
        init_key, loop_key = jax.random.split(jax.random.key(config.seed))
        train_state = trainer.init_train_state(config, network, init_key)
        return train_loop(config, run, family=family, curriculum=curriculum, train_state=train_state,
                          loop_key=loop_key, hooks=hooks, resume=resume, evaluate_fn=evaluate_fn, progress=progress,
                          init_dir=None if parent is None else parent[1], branch=branch)
    finally:
        hooks.close()


def load_policy(env: Any, run_dir: str | Path, *,
                checkpoint_dir: str | Path | None = None) -> tuple[Any, Any, Any, dict[str, Any]]:
    """``(config, network, params, counters)`` of the latest checkpoint of a run directory of ``env`` (or of the
    one in ``checkpoint_dir``, e.g. a kept ``ckpt/update_<N>/``); the trained policy is the suites module's
    ``policy_of_run(config, network, params)``.

    Raises:
        FileNotFoundError: no directory, ``config.json`` or checkpoint; ValueError: a damaged one.
    """
    trainer = env.trainer_module()
    run, config = trainer.TrainConfig.from_run_dir(run_dir)
    network = trainer.make_network(config)
    template = trainer.init_train_state(config, network, jax.random.key(0))
    ckpt = load_checkpoint(run.ckpt_dir if checkpoint_dir is None else Path(checkpoint_dir),
                           train_state_template=template)
    return config, network, ckpt.train_state.params, dict(ckpt.meta.get("counters", {}))


@dataclass
class BenchRun:
    """What a benchmark's ``before`` / ``after`` callbacks see: the config, network and train state of the timed
    run, its key, its numpy Generator and ``levels()`` (B fresh DR levels, stacked)."""

    config: Any
    network: Any
    train_state: Any
    key: jax.Array
    rng: np.random.Generator
    levels: Callable[[], Any]


def benchmark(env: Any, preset: str = "paper", updates: int = 3, *, seed: int = 0,
              before: Callable[[BenchRun], dict[str, Any]] | None = None,
              after: Callable[[BenchRun], dict[str, Any]] | None = None, **overrides: Any) -> dict[str, Any]:
    """Throughput of ``env``'s trainer on DR levels: its rollout + PPO update (the trainer's ``make_hooks``), timed
    after one untimed warm-up (compilation).

    Args:
        env: the environment object.
        preset: a trainer preset of ``env`` (``"paper"``, ``"cpu"``).
        updates: timed rollout + PPO updates.
        before / after: the environment's own measurements, called before the warm-up and after the timed
            updates with a :class:`BenchRun`; their figures join the result.
        overrides: ``TrainConfig.from_preset`` overrides (e.g. ``ppo={"num_workers": 8}``).

    Returns:
        ``preset``, ``device``, ``num_workers``, ``rollout_len``, ``steps_per_update`` (B*T), ``updates_timed``,
        ``compile_s`` (the warm-up's wall seconds), ``rollout_s`` and ``update_s`` (median wall seconds),
        ``seconds_per_update`` (median of rollout + update), ``cpu_s_per_update`` (median process CPU seconds of
        rollout + update, all threads: on a shared machine the cost that does not depend on the other jobs),
        ``env_steps_per_s`` (B*T over the median, also as ``train_env_steps_per_s``), ``env_steps_per_s_best``
        (over the fastest), then the ``before`` and ``after`` figures.
    """
    trainer = env.trainer_module()
    config = trainer.TrainConfig.from_preset(preset, curriculum="dr", seed=seed, **overrides)
    ppo = config.ppo
    family = checked_family(env, config)
    network = trainer.make_network(config)
    rng = np.random.default_rng(seed)
    key = jax.random.key(seed)
    train_state = trainer.init_train_state(config, network, key)

    def levels():
        return family.stack([family.sample_uniform(rng) for _ in range(ppo.num_workers)])

    run = BenchRun(config, network, train_state, key, rng, levels)
    figures = dict(before(run)) if before is not None else {}
    hooks = trainer.make_hooks(config, network, None)
    try:
        state = hooks.rollout_state
        t0 = time.perf_counter()
        traj, stats, state = hooks.rollout(train_state.params, state, levels(), key)
        jax.block_until_ready(stats)
        train_state, losses = hooks.update(train_state, traj, key)
        jax.block_until_ready(losses)
        compile_s = time.perf_counter() - t0

        rollout_times, update_times, totals, cpu = [], [], [], []
        for i in range(updates):
            lv = levels()
            k = jax.random.fold_in(key, i)
            c0, t0 = time.process_time(), time.perf_counter()
            traj, stats, state = hooks.rollout(train_state.params, state, lv, k)
            jax.block_until_ready((traj, stats))
            t1 = time.perf_counter()
            train_state, losses = hooks.update(train_state, traj, k)
            jax.block_until_ready(losses)
            t2 = time.perf_counter()
            cpu.append(time.process_time() - c0)
            rollout_times.append(t1 - t0)
            update_times.append(t2 - t1)
            totals.append(t2 - t0)
    finally:
        hooks.close()
    run.train_state = train_state
    steps = ppo.num_workers * ppo.rollout_len
    median = float(np.median(totals))
    return {
        "preset": preset,
        "device": str(jax.devices()[0]),
        "num_workers": ppo.num_workers,
        "rollout_len": ppo.rollout_len,
        "steps_per_update": steps,
        "updates_timed": updates,
        "compile_s": compile_s,
        "rollout_s": float(np.median(rollout_times)),
        "update_s": float(np.median(update_times)),
        "seconds_per_update": median,
        "cpu_s_per_update": float(np.median(cpu)),
        "env_steps_per_s": steps / median,
        "train_env_steps_per_s": steps / median,
        "env_steps_per_s_best": steps / float(np.min(totals)),
        **figures,
        **(after(run) if after is not None else {}),
    }

