"""The training loop of every trainer (maze, walker, Leaper), one trip per batch (docs/design.md, "The training
loop").

An environment's ``train()`` builds the run - the resolved config, the level family, the curriculum, the run
directory, the network's train state and the loop key - and hands it to :func:`train_loop` with its
:class:`Hooks`: how to roll out a batch of levels and how to take one PPO update, plus what else the
environment keeps between batches. The loop reads::

    restore the checkpoint (resume: the run's own; init_dir: another run's, a new run continuing it)
    while update < config.updates:
        batch = curriculum.sample()                                  # B levels, their slots, batch.train
        levels = family.stack(batch.levels)
        loop_key, rollout_key, update_key = split(loop_key, 3)
        traj, stats, rollout_state = hooks.rollout(params, rollout_state, levels, rollout_key)
            (per-episode replay, hooks.episode_rollout: a replay batch's workers take a new replay draw at
             every episode end, and every level played is scored: _episode_replay)
        if batch.train: train_state, losses = hooks.update(train_state, traj, update_key)    # update += 1
        else: exploratory_batches += 1                               # rolled out and scored, no gradient step
        env_steps += B * T
        curriculum.update(batch, returns=, scores=, episodes=)       # numpy arrays (B,), from stats
        after a PPO update: a metrics line every log_interval, an evaluation every eval_interval,
            a checkpoint every checkpoint_interval (hooks.keep_checkpoints: also a kept copy in
            ckpt/update_<N>/ at every evaluation and curriculum phase change)
    checkpoint, then the line of a last, partial log interval

Contract. ``hooks.rollout(params, rollout_state, levels, key) -> (traj, stats, rollout_state)`` plays the B
levels for T steps (``config.ppo.num_workers`` x ``config.ppo.rollout_len``) and returns what ``hooks.update``
trains on, the per-slot :class:`~pathcl.agents.ppo.SlotStats` (device or host arrays; the loop fetches them)
and the state it carries to the next batch (reward normalization statistics; ``None`` where there is none).
``hooks.update(train_state, traj, key) -> (train_state, losses)`` is one PPO update (``losses``: a dict of
device scalars). Both must be functions of their arguments and of nothing the loop does not checkpoint (the
walker resets its host environments with seeds from the key at every rollout):
that is what makes a resumed run repeat the uninterrupted one bit for bit.

Counting: ``update`` counts PPO updates (batches with ``batch.train``), the paper's x-axis;
``exploratory_batches`` counts the others; ``env_steps`` counts the steps of both. Randomness: the loop key
is the only JAX randomness after initialization, split once per batch. The checkpoint holds the train state,
the loop key and, in its meta, the counters, ``curriculum.state_dict()``, the rollout state (under
``hooks.state_key``), the ``metrics.jsonl`` size and the partial log interval, so a resumed run writes the
same lines, evaluations and checkpoints as an uninterrupted one (but for the wall-clock
:data:`pathcl.train.metrics.TIMING_KEYS`). Ctrl-C or SIGTERM (:class:`~pathcl.train.interrupts.DeferredInterrupt`)
ends the run between two batches with a checkpoint; a second one that lands mid-batch keeps the last periodic
checkpoint.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import jax
import numpy as np

from pathcl.agents.ppo import SlotStats, TrainState
from pathcl.curricula import PATH_FAMILY
from pathcl.curricula.base import level_key
from pathcl.train.checkpoint import load_checkpoint, save_checkpoint
from pathcl.train.interrupts import DeferredInterrupt, keep, raise_pending, writing
from pathcl.train.metrics import (
    ComplexityCache,
    Interval,
    log_row,
    positive_return,
    record_evaluation,
    restate_curriculum,
    write_tb,
)
from pathcl.train.progress import COMPILE_NOTICE, Progress, postfix
from pathcl.train.rundir import RunDir, kept_checkpoint_dir

__all__ = ["Counters", "TrainResult", "Hooks", "Segments", "BRANCHES", "adopt_curriculum", "branch_mismatch",
           "train_loop"]


@dataclass
class Counters:
    """What a run has done so far; checkpointed, and returned as ``TrainResult.counters``."""

    update: int = 0  # PPO updates done
    env_steps: int = 0  # environment steps of all batches
    exploratory_batches: int = 0  # batches with batch.train == False

    def as_dict(self) -> dict[str, int]:
        return dataclasses.asdict(self)


class TrainResult(NamedTuple):
    """What a trainer's ``train`` returns: the final train state, all metrics lines, the run directory, counters."""

    train_state: TrainState
    metrics: list[dict[str, Any]]
    run_dir: Path
    counters: dict[str, int]


def _no_metrics(rollout_state: Any) -> dict[str, Any]:
    return {}


def _no_close() -> None:
    """Nothing to release (the default of :attr:`Hooks.close`)."""


@dataclass(frozen=True)
class Hooks:
    """What one environment gives :func:`train_loop` (see the module docstring for the contract).

    Attributes:
        rollout: ``(params, rollout_state, levels, key) -> (traj, stats, rollout_state)``.
        update: ``(train_state, traj, key) -> (train_state, losses)``, one PPO update.
        rollout_state: the rollout state of a fresh run, ``None`` (nothing carried from batch to batch).
        state_key: the checkpoint meta key of the rollout state (e.g. ``"reward_norm"``); ``None``: not saved.
        state_to_meta: ``rollout_state -> dict`` of numpy arrays/numbers for the checkpoint (with ``state_key``).
        state_from_meta: ``(rollout_state, saved dict) -> rollout_state``, the inverse.
        metrics: ``rollout_state -> dict`` of extra ``metrics.jsonl`` keys (e.g. ``return_norm_std``), placed
            before the timing keys; none by default.
        is_solved: a slot's mean episodic return (raw units) -> solved, for ``solved_rate``; default > 0.
        keep_checkpoints: also keep a copy of the checkpoint in ``ckpt/update_<N>/`` at every evaluation and
            whenever the curriculum's ``phase`` changes (for another run's ``init_dir``), False.
        episode_rollout: per-episode replay (dcd's runner), None (off): ``(params, rollout_state, levels, queue,
            key) -> (traj, stats, segments, rollout_state)`` plays replay batches with ``levels`` the distinct
            levels of the workers' queues (stacked) and ``queue`` int32 ``(T + 1, B)`` indices into them; worker
            ``b`` starts on ``queue[0, b]`` and moves to ``queue[k + 1, b]`` when an episode ends. ``segments``:
            :class:`Segments` ``(B, T + 1)``. The curriculum must have ``draw_replays`` / ``update_replays``
            (:class:`pathcl.curricula.plr.PLR`); its other batches go through ``rollout``.
        close: releases what the rollout holds (the walker's vector envs), called once when the run ends; by
            default nothing.
    """

    rollout: Callable[[Any, Any, Any, jax.Array], tuple[Any, SlotStats, Any]]
    update: Callable[[TrainState, Any, jax.Array], tuple[TrainState, dict[str, jax.Array]]]
    rollout_state: Any = None
    state_key: str | None = None
    state_to_meta: Callable[[Any], dict[str, Any]] | None = None
    state_from_meta: Callable[[Any, dict[str, Any]], Any] | None = None
    metrics: Callable[[Any], dict[str, Any]] = _no_metrics
    is_solved: Callable[[np.ndarray], np.ndarray] = positive_return
    keep_checkpoints: bool = False
    episode_rollout: Callable[..., tuple[Any, SlotStats, Segments, Any]] | None = None
    close: Callable[[], None] = _no_close


class Segments(NamedTuple):
    """Per-episode replay: what each worker did on each level of its queue, arrays ``(B, K)`` (worker, position in
    its queue); position ``k`` of worker ``b`` is level ``queue[k, b]``. ``steps`` played there (0: never reached),
    ``score_sum`` the sum of ``max(A_t, 0)`` over those steps (the positive value loss is ``score_sum / steps``),
    ``returns`` the sum of rewards, ``completed`` 1 where the episode ended there (0: the rollout's unfinished
    tail)."""

    steps: Any
    score_sum: Any
    returns: Any
    completed: Any


def _unique(family: Any, levels: list[Any]) -> tuple[list[Any], np.ndarray]:
    """The distinct levels (first-appearance order) and, for each level, its index among them."""
    index: dict[Any, int] = {}
    inverse = np.fromiter((index.setdefault(level_key(family, lv), len(index)) for lv in levels), dtype=np.int32,
                          count=len(levels))
    firsts = np.unique(inverse, return_index=True)[1]
    return [levels[i] for i in firsts.tolist()], inverse


def _episode_replay(curriculum: Any, family: Any, batch: Any, hooks: Hooks, params: Any, rollout_state: Any,
                    key: jax.Array, num_t: int) -> tuple[Any, SlotStats, Any, list[Any]]:
    """One replay batch under per-episode replay (dcd's runner; :meth:`pathcl.curricula.plr.PLR.draw_replays`).

    Each worker plays a queue of levels: its slot's level, then ``T`` more draws from the replay distribution,
    taking the next one whenever an episode ends (``T`` draws suffice: a worker ends at most ``T`` episodes in
    ``T`` steps). The batch's own slots get the results of their worker's first level, as in a full update; every
    later level reached gets its score through ``update_replays`` (worker by worker, in the order played; the
    rollout's unfinished last episode too, scored on its steps as dcd scores it). Returns the rollout's
    ``(traj, stats, rollout_state)`` (``stats`` per worker, over all its episodes, for the metrics) and the
    levels played.
    """
    num_b = len(batch.levels)
    extra_levels, extra_slots = curriculum.draw_replays(num_t * num_b)
    queue_levels = list(batch.levels) + extra_levels  # position k of worker b: index k * B + b
    unique, inverse = _unique(family, queue_levels)
    queue = inverse.reshape(num_t + 1, num_b)
    # the stacked levels are padded to a power of two (with copies of the first, never indexed), so that the
    # jitted rollout compiles once per size class rather than once per count of distinct levels
    size = max(num_b, 1 << (len(unique) - 1).bit_length())
    stacked = family.stack(unique + [unique[0]] * (size - len(unique)))
    traj, stats, segments, rollout_state = hooks.episode_rollout(params, rollout_state, stacked, queue, key)
    steps, score_sum, returns, completed = (np.asarray(x) for x in jax.device_get(segments))
    first_scores = score_sum[:, 0] / steps[:, 0]
    first_episodes = completed[:, 0].astype(np.int64)
    curriculum.update(batch, returns=np.where(first_episodes > 0, returns[:, 0], 0.0), scores=first_scores,
                      episodes=first_episodes)
    b_idx, k_idx = np.nonzero(steps[:, 1:] > 0)  # row-major: worker by worker, each in the order played
    order = k_idx * num_b + b_idx  # index into the extra draws
    curriculum.update_replays([extra_levels[i] for i in order.tolist()], extra_slots[order],
                              score_sum[b_idx, k_idx + 1] / steps[b_idx, k_idx + 1])
    played = np.flatnonzero(steps.T.reshape(-1) > 0)  # positions k * B + b that some step reached
    return traj, stats, rollout_state, [queue_levels[i] for i in played.tolist()]


def adopt_curriculum(state: dict[str, Any], curriculum: Any) -> dict[str, Any] | None:
    """Another run's curriculum state made loadable into ``curriculum``, or None if it cannot be.

    Same curriculum: as is. PATH family (``path``, ``path-random``, ``path-active``, one state format): renamed;
    a PATH:Random child continues in the random phase (the paper's PATH 8k checkpoint continued with
    PATH:Random), a PATH:Active child in the active phase, a PATH child in the parent's phase (from PATH:Random:
    random, and the loop then runs the switch check due at that update, ``PathCurriculum.switch_check``).
    """
    name = state.get("curriculum")
    if name == curriculum.name:
        return state
    if name in PATH_FAMILY and curriculum.name in PATH_FAMILY:
        state = dict(state, curriculum=curriculum.name)
        inner = dict(state["state"])
        if curriculum.name == "path-random":
            inner["phase"] = "random"
        elif curriculum.name == "path-active":
            inner["phase"] = "active"
        state["state"] = inner
        return state
    return None


#: (parent, child) curricula a branched run can start from (the child draws as the parent until the branch point,
#: so the branch equals the child trained from scratch), with the child's hyperparameters the parent never reads
BRANCHES: dict[tuple[str, str], frozenset[str]] = {
    ("path-random", "path"): frozenset({"switch_after", "switch_check_interval", "switch_rule"}),
}


def branch_mismatch(parent: dict[str, Any], child: dict[str, Any],
                    defaults: dict[str, Any] | None = None) -> str | None:
    """Why a run of config ``child`` cannot branch from a run of config ``parent`` (resolved config dicts), or
    None. A branch must be the child's run from scratch: the same curriculum, or a pair of :data:`BRANCHES`,
    and every other setting equal but ``updates`` (``defaults``: as for :func:`pathcl.train.rundir.config_diff`)."""
    from pathcl.train.rundir import config_diff

    pc, cc = parent.get("curriculum"), child.get("curriculum")
    if pc != cc and (pc, cc) not in BRANCHES:
        pairs = ", ".join(f"{c} from {p}" for p, c in BRANCHES)
        return (f"a {cc} run cannot branch from a {pc} run: its state would not carry over (a branch takes the same "
                f"curriculum, or {pairs})")
    free = BRANCHES.get((pc, cc), frozenset())
    diff = [k for k in config_diff(parent, child, ignore=("updates", "curriculum"), defaults=defaults)
            if not (k.startswith("curriculum_hparams.") and k.split(".", 1)[1] in free)]
    if diff:
        return (f"the branch differs from the run it branches from in {', '.join(diff)}; only updates (and "
                f"{', '.join(sorted(free)) or 'nothing else'}) may differ")
    return None


def _phase(curriculum: Any) -> Any:
    """The curriculum's phase (``stats()["phase"]``), read without building the whole ``stats()`` where it can be."""
    phase = getattr(curriculum, "phase", None)
    return phase if isinstance(phase, str) else curriculum.stats().get("phase")


def _due(update: int, every: int) -> bool:
    return bool(every) and update % every == 0


def _restore(ckpt_dir: Path, *, own: bool, run: RunDir, config: Any, curriculum: Any, train_state: TrainState,
             hooks: Hooks, keep_interval: bool = False) -> tuple[TrainState, jax.Array, Counters, Any,
                                                               dict[str, Any] | None]:
    """``(train_state, loop_key, counters, rollout_state, interval_state)`` of the checkpoint in ``ckpt_dir``;
    loads the curriculum state into ``curriculum``. ``own``: the run's own checkpoint (resume): the curriculum
    state as saved, the partial log interval, and ``run`` cut back to the checkpoint (metrics lines and
    evaluations written after it) and marked resumed. Otherwise another run's: :func:`adopt_curriculum`, no
    interval (``None``), ``run`` untouched."""
    ckpt = load_checkpoint(ckpt_dir, train_state_template=train_state)
    interval_state = None
    try:
        counters = Counters(**ckpt.meta["counters"])
        cur_state = ckpt.meta["curriculum"] if own else adopt_curriculum(ckpt.meta["curriculum"], curriculum)
        if cur_state is not None:
            curriculum.load_state_dict(cur_state)
            if not own and hasattr(curriculum, "switch_check"):
                curriculum.switch_check()  # PATH from PATH:Random: the check PATH made at this update
        rollout_state = hooks.rollout_state
        if hooks.state_key is not None:
            rollout_state = hooks.state_from_meta(rollout_state, ckpt.meta[hooks.state_key])
        if own:
            metrics_size = int(ckpt.meta["metrics_size"])
        if own or keep_interval:
            interval_state = ckpt.meta["interval"]
    except (KeyError, TypeError) as err:
        raise ValueError(f"corrupt checkpoint in {ckpt_dir}: missing field {err}") from None
    if own:
        run.truncate_metrics(metrics_size)
        run.remove_evals_after(counters.update)
        run.mark_resumed(config.to_dict())
    return ckpt.train_state, ckpt.rng, counters, rollout_state, interval_state


def train_loop(
    config: Any,
    run: RunDir,
    *,
    family: Any,
    curriculum: Any,
    train_state: TrainState,
    loop_key: jax.Array,
    hooks: Hooks,
    resume: bool = False,
    init_dir: Path | None = None,
    branch: bool = False,
    evaluate_fn: Callable[[Any], dict[str, Any]] | None = None,
    progress: bool = True,
) -> TrainResult:
    """Train from ``train_state`` and ``loop_key`` up to ``config.updates`` PPO updates, writing ``run``.

    Args:
        config: the resolved run config (:class:`~pathcl.train.config.RunConfig`: ``updates``, ``log_interval``,
            ``eval_interval``, ``checkpoint_interval``, ``ppo.num_workers``, ``ppo.rollout_len``, ``to_dict()``).
        run: the opened run directory.
        family: the level family (``stack``, ``complexity``); curriculum: built on it with ``batch_size`` B.
        train_state, loop_key: a fresh run's; replaced by the checkpoint's when resuming or starting from one.
        hooks: the environment's :class:`Hooks`.
        resume: continue from the checkpoint in ``run`` (cutting off metrics lines and evaluations written after
            it; the run continues its partial log interval).
        init_dir: (a new run, not ``resume``) a checkpoint directory of another run to start from: its train
            state, loop key, counters and rollout state, and its curriculum state where
            :func:`adopt_curriculum` can (else the fresh curriculum).
        branch: with ``init_dir``: the new run *is* the other run up to there (its history is copied into ``run``,
            :meth:`RunDir.copy_history`), so the checkpoint's partial log interval carries over too.
        evaluate_fn: ``evaluate_fn(params) -> dict`` (JSON-safe), called every ``config.eval_interval`` PPO
            updates (0 = never); results go to ``eval/update_<N>.json`` and TensorBoard.
        progress: show progress (:class:`~pathcl.train.progress.Progress`).

    Raises:
        FileNotFoundError: no checkpoint to resume from. ValueError: a corrupt checkpoint; ``evaluate_fn``
        returned no dict. KeyboardInterrupt: after Ctrl-C or SIGTERM, once a checkpoint of the last finished
        batch is written.
    """
    counters, rollout_state, interval_state = Counters(), hooks.rollout_state, None
    if resume or init_dir is not None:
        train_state, loop_key, counters, rollout_state, interval_state = _restore(
            run.ckpt_dir if resume else init_dir, own=resume, run=run, config=config, curriculum=curriculum,
            train_state=train_state, hooks=hooks, keep_interval=branch)
        rows = run.read_metrics() if branch else []
        if rows and rows[-1]["update"] == counters.update:  # the branch point's line, as the branch's curriculum
            run.replace_last_metrics(restate_curriculum(rows[-1], curriculum.stats()))  # has it now

    steps_per_batch = config.ppo.num_workers * config.ppo.rollout_len
    per_episode_replay = hooks.episode_rollout is not None
    if per_episode_replay and not hasattr(curriculum, "draw_replays"):
        raise ValueError(f"per-episode replay needs a curriculum with a replay buffer (plr, robust-plr, accel), not "
                         f"{getattr(curriculum, 'name', type(curriculum).__name__)!r}")
    complexity = ComplexityCache(family)

    def checkpoint(where: Path | None = None) -> None:
        meta: dict[str, Any] = {"counters": counters.as_dict(), "curriculum": curriculum.state_dict()}
        if hooks.state_key is not None:
            meta[hooks.state_key] = hooks.state_to_meta(rollout_state)
        meta.update(metrics_size=run.metrics_size(), interval=interval.state(), config=config.to_dict())
        with writing():  # the checkpoint and what a hard exit says it keeps change together
            save_checkpoint(run.ckpt_dir if where is None else where, train_state=train_state, rng=loop_key,
                            meta=meta)
            if where is None:
                keep(f"the checkpoint of PPO update {counters.update} in {run.ckpt_dir} (--resume continues it)")

    def log(interval: Interval) -> None:
        row = log_row(counters, interval, curriculum.stats(), time.perf_counter() - run_start,
                      extra=hooks.metrics(rollout_state))
        run.append_metrics(row)
        write_tb(writer, row)
        bar.set_postfix(postfix(row), refresh=False)

    from tensorboardX import SummaryWriter

    raise_pending()  # a signal during start-up whose exception was swallowed ends the run here
    if resume:
        keep(f"the checkpoint of PPO update {counters.update} in {run.ckpt_dir} (--resume continues it)")
    else:
        keep(f"no checkpoint of {run.path} yet")
    writer = SummaryWriter(str(run.tb_dir), purge_step=counters.update + 1 if resume else None)
    bar = Progress(config.updates, counters.update, enabled=progress)
    if progress and counters.update < config.updates:
        bar.write(COMPILE_NOTICE)
    interval = Interval.from_state(interval_state) if interval_state is not None else Interval()
    run_start = time.perf_counter()
    consistent = True
    try:
        with DeferredInterrupt() as interrupt:
            while counters.update < config.updates:
                # 1. the curriculum proposes B levels
                consistent = False  # from here until curriculum.update the state is mid-batch
                batch = curriculum.sample()
                phase = _phase(curriculum) if hooks.keep_checkpoints else None
                loop_key, rollout_key, update_key = jax.random.split(loop_key, 3)

                # 2. roll out B workers for T steps; the curriculum needs the per-slot numbers on the host
                #    (per-episode replay: a worker whose episode ends takes the next level of its queue, and the
                #    curriculum hears of every level played at once)
                per_episode = per_episode_replay and batch.kind == "replay"
                if per_episode:
                    traj, stats, rollout_state, played = _episode_replay(
                        curriculum, family, batch, hooks, train_state.params, rollout_state, rollout_key,
                        config.ppo.rollout_len)
                else:
                    traj, stats, rollout_state = hooks.rollout(train_state.params, rollout_state,
                                                               family.stack(batch.levels), rollout_key)
                    played = batch.levels
                stats = SlotStats(*(np.asarray(x) for x in jax.device_get(stats)))

                # 3. one PPO update, only for training batches (JAX dispatches it asynchronously: the host
                #    work below overlaps with it)
                losses = None
                if batch.train:
                    train_state, losses = hooks.update(train_state, traj, update_key)
                    counters.update += 1
                else:
                    counters.exploratory_batches += 1
                counters.env_steps += steps_per_batch
                del traj

                # 4. feed the per-slot numbers (raw returns) back to the curriculum (done above per episode)
                if not per_episode:
                    curriculum.update(batch, returns=stats.mean_return, scores=stats.scores,
                                      episodes=stats.episodes)
                consistent = True
                interval.add(batch.train, stats, [complexity(lv) for lv in played], steps_per_batch,
                             is_solved=hooks.is_solved, distinct=len({level_key(family, lv) for lv in played}))
                if losses is not None:
                    interval.losses.append(losses)

                # 5. log / evaluate / checkpoint at PPO-update boundaries
                if batch.train:
                    bar.update(1)
                    if _due(counters.update, config.log_interval):
                        log(interval)
                        interval = Interval()
                    evaluated = evaluate_fn is not None and _due(counters.update, config.eval_interval)
                    if evaluated:
                        record_evaluation(evaluate_fn, train_state.params, counters.update, counters.env_steps,
                                          run, writer)
                    if hooks.keep_checkpoints and (evaluated or _phase(curriculum) != phase):
                        checkpoint(kept_checkpoint_dir(run.ckpt_dir, counters.update))
                    if _due(counters.update, config.checkpoint_interval):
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
