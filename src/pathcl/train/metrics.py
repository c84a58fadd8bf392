"""What a training run records: the log interval, its ``metrics.jsonl`` row, TensorBoard, evaluations.

One log interval (:class:`Interval`) gathers the host-side numbers of the batches between two ``metrics.jsonl``
lines; :func:`log_row` turns it into the line; :func:`write_tb` sends the line to TensorBoard (``train/<key>``,
``train_by_env_steps/<key>`` for :data:`BY_ENV_STEPS`, ``curriculum/<key>``); :func:`record_evaluation` writes
an evaluation to ``eval/update_<N>.json`` and TensorBoard (``eval/<key>``, ``eval_by_env_steps/<key>``).
The keys themselves are listed in :mod:`pathcl.train.maze`'s module docstring.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import jax
import numpy as np

from pathcl.agents.ppo import SlotStats
from pathcl.train.config import json_safe

if TYPE_CHECKING:
    from collections.abc import Callable

    from pathcl.train.rundir import RunDir

__all__ = [
    "TIMING_KEYS",
    "BY_ENV_STEPS",
    "Interval",
    "ComplexityCache",
    "positive_return",
    "log_row",
    "restate_curriculum",
    "write_tb",
    "record_evaluation",
    "write_eval_tb",
]

#: metrics keys that measure wall-clock time (they differ between otherwise identical runs)
TIMING_KEYS = ("time_s", "updates_per_s", "env_steps_per_s")

#: ``metrics.jsonl`` keys that TensorBoard also gets against environment steps (``train_by_env_steps/``).
BY_ENV_STEPS = ("mean_return", "solved_rate", "score_mean", "episodes_per_slot")


def positive_return(mean_return: np.ndarray) -> np.ndarray:
    """The default solved rule: a slot's mean episodic return is > 0 (the maze's goal reward, Leaper's 10)."""
    return mean_return > 0


@dataclass
class Interval:
    """Accumulates one log interval (host numbers only, plus device loss dicts fetched at log time)."""

    returns: list[np.ndarray] = field(default_factory=list)
    solved: list[np.ndarray] = field(default_factory=list)
    scores: list[np.ndarray] = field(default_factory=list)
    episodes: list[np.ndarray] = field(default_factory=list)
    explore_returns: list[np.ndarray] = field(default_factory=list)
    explore_solved: list[np.ndarray] = field(default_factory=list)
    distinct: list[np.ndarray] = field(default_factory=list)
    losses: list[dict[str, jax.Array]] = field(default_factory=list)
    complexity: dict[str, list[float]] = field(default_factory=dict)
    train_complexity: dict[str, list[float]] = field(default_factory=dict)
    updates: int = 0
    env_steps: int = 0
    exploratory: int = 0
    started: float = field(default_factory=time.perf_counter)

    def add(self, train: bool, stats: SlotStats, complexity: list[dict[str, float]], steps: int,
            is_solved: Callable[[np.ndarray], np.ndarray] = positive_return, distinct: int | None = None) -> None:
        """One batch: its per-slot ``stats`` (numpy, B each), the ``complexity`` dict of each of its levels and
        its ``steps`` (B * T env steps). Only slots with a completed episode count for returns and ``solved``,
        which ``is_solved`` decides from their mean episodic return (default: > 0). ``distinct``: how many
        distinct levels a training batch holds (a replay batch can draw one buffer entry for several slots)."""
        done = stats.episodes > 0
        if train:
            self.returns.append(stats.mean_return[done])
            self.solved.append(is_solved(stats.mean_return[done]))
            self.scores.append(stats.scores)
            self.episodes.append(stats.episodes)
            if distinct is not None:
                self.distinct.append(np.asarray([distinct], np.float64))
            self.updates += 1
        else:
            self.explore_returns.append(stats.mean_return[done])
            self.explore_solved.append(is_solved(stats.mean_return[done]))
            self.exploratory += 1
        self.env_steps += steps
        for row in complexity:
            for k, v in row.items():
                self.complexity.setdefault(k, []).append(float(v))
                if train:
                    self.train_complexity.setdefault(k, []).append(float(v))

    # A checkpoint taken inside a log interval stores the partial interval, so that the resumed run writes
    # the same metrics line as the uninterrupted one.
    _ARRAYS = ("returns", "solved", "scores", "episodes", "explore_returns", "explore_solved", "distinct")

    def state(self) -> dict[str, Any]:
        """The interval as numpy arrays and numbers, for a checkpoint's meta (``started`` is left out: wall clock)."""
        out: dict[str, Any] = {
            name: np.concatenate(getattr(self, name)) if getattr(self, name) else None for name in self._ARRAYS
        }
        out["complexity"] = {k: np.asarray(v, np.float64) for k, v in self.complexity.items()}
        out["train_complexity"] = {k: np.asarray(v, np.float64) for k, v in self.train_complexity.items()}
        fetched = jax.device_get(self.losses)
        out["losses"] = {k: np.stack([np.asarray(d[k]) for d in fetched]) for k in fetched[0]} if fetched else {}
        out.update(updates=self.updates, env_steps=self.env_steps, exploratory=self.exploratory)
        return out

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> Interval:
        """The interval :meth:`state` saved (its clock restarts now)."""
        new = cls()
        for name in cls._ARRAYS:
            if state.get(name) is not None:  # .get: checkpoints written before a key existed
                getattr(new, name).append(np.asarray(state[name]))
        new.complexity = {k: [float(x) for x in v] for k, v in state["complexity"].items()}
        new.train_complexity = {k: [float(x) for x in v] for k, v in state.get("train_complexity", {}).items()}
        losses = state["losses"]
        n = len(next(iter(losses.values()))) if losses else 0
        new.losses = [{k: v[i] for k, v in losses.items()} for i in range(n)]
        new.updates, new.env_steps, new.exploratory = state["updates"], state["env_steps"], state["exploratory"]
        return new


class ComplexityCache:
    """``family.complexity`` memoized per level (replayed levels recur; a maze BFS per level is ~0.5 ms).

    Args:
        family: the level family (its ``complexity(level) -> dict[str, float]``).
        max_size: levels remembered, 20,000; the memo is emptied when full (levels are small, this bounds memory).
    """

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


def _json_scalar(v: Any) -> Any:
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v if isinstance(v, int | float | str | bool) or v is None else str(v)


def log_row(counters: Any, interval: Interval, cur_stats: dict[str, Any], elapsed: float,
            extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """The ``metrics.jsonl`` line of a log interval.

    Args:
        counters: the run's counters so far (``update``, ``env_steps``, ``exploratory_batches``).
        interval: the interval's numbers; its PPO losses are fetched from the device here (averaged over its
            updates).
        cur_stats: ``curriculum.stats()`` now (``phase``, ``terminated_paths``, ``buffer_fill`` are lifted out).
        elapsed: seconds since this process started training (``time_s``).
        extra: an environment's own keys (e.g. ``return_norm_std``), placed just before the timing keys.

    Returns:
        The row, with :data:`TIMING_KEYS` last; the rates are over the interval's wall time.
    """
    losses: dict[str, float] = {}
    if interval.losses:
        fetched = jax.device_get(interval.losses)
        for k in fetched[0]:
            losses[k] = float(np.mean([d[k] for d in fetched]))
    dt = max(time.perf_counter() - interval.started, 1e-9)
    return {
        "update": counters.update,
        "env_steps": counters.env_steps,
        "exploratory_batches": counters.exploratory_batches,
        "mean_return": _mean(interval.returns),
        "solved_rate": _mean(interval.solved),
        "score_mean": _mean(interval.scores),
        "episodes_per_slot": _mean(interval.episodes),
        "explore_mean_return": _mean(interval.explore_returns),
        "explore_solved_rate": _mean(interval.explore_solved),
        "distinct_levels": _mean(interval.distinct),
        **losses,
        "phase": cur_stats.get("phase"),
        "terminated_paths": cur_stats.get("terminated_paths"),
        "buffer_fill": cur_stats.get("buffer_fill"),
        **{f"level_{k}": float(np.mean(v)) for k, v in interval.complexity.items()},
        **{f"train_level_{k}": float(np.mean(v)) for k, v in interval.train_complexity.items()},
        "curriculum": {k: _json_scalar(v) for k, v in cur_stats.items()},
        **(extra or {}),
        "time_s": elapsed,
        "updates_per_s": interval.updates / dt,
        "env_steps_per_s": interval.env_steps / dt,
    }


def restate_curriculum(row: dict[str, Any], cur_stats: dict[str, Any]) -> dict[str, Any]:
    """``row`` (a :func:`log_row` line) with its curriculum numbers replaced by ``cur_stats``: a run branched at
    this line's update restates the state it continues from (e.g. PATH after the switch check due there). The
    statistics of the interval's last batch (``level_*_mean``) stay: a restored curriculum has no last batch."""
    out = dict(row)
    out.update(phase=cur_stats.get("phase"), terminated_paths=cur_stats.get("terminated_paths"),
               buffer_fill=cur_stats.get("buffer_fill"))
    out["curriculum"] = {**row.get("curriculum", {}), **{k: _json_scalar(v) for k, v in cur_stats.items()}}
    return out


def write_tb(writer: Any, row: dict[str, Any]) -> None:
    """A :func:`log_row` line in TensorBoard against PPO updates: numbers as ``train/<key>``, the curriculum's
    as ``curriculum/<key>``, and :data:`BY_ENV_STEPS` again as ``train_by_env_steps/<key>`` against env steps."""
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


def record_evaluation(evaluate_fn: Callable[[Any], dict[str, Any]], params: Any, update: int, env_steps: int,
                      run: RunDir, writer: Any) -> dict[str, Any]:
    """Evaluate ``params`` and record it: ``eval/update_<update>.json`` (``update``, ``env_steps`` and the
    results, JSON-safe) and TensorBoard (:func:`write_eval_tb`). Returns the results.

    Raises:
        ValueError: ``evaluate_fn`` returned something other than a dict.
    """
    results = evaluate_fn(params)
    if not isinstance(results, dict):
        raise ValueError(f"evaluate_fn must return a dict, got {type(results).__name__}")
    record = {"update": update, "env_steps": env_steps, **results}
    run.write_eval(update, json_safe(record))
    write_eval_tb(writer, results, update, env_steps)
    return results


def write_eval_tb(writer: Any, results: dict[str, Any], update: int, env_steps: int | None) -> None:
    """An evaluation's numbers in TensorBoard: ``eval/...`` against PPO updates and ``eval_by_env_steps/...``
    against environment steps (left out when ``env_steps`` is None); nested dicts become ``a/b`` tags."""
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
