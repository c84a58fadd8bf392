"""Summary statistics in the rliable conventions (Agarwal et al., 2021), on numpy and scipy.

rliable itself pulls in arch and statsmodels and pins old numpy releases; the few estimators we need
are short on top of ``scipy.stats`` (trimmed mean, percentile bootstrap), so we use scipy and keep the
conventions: IQM = 25%-trimmed mean over all (run, task) scores; 95% stratified bootstrap confidence
intervals resample runs with replacement independently within each task.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy import stats

__all__ = [
    "iqm",
    "mean_and_se",
    "stratified_bootstrap_ci",
    "probability_of_improvement",
    "normalized_return",
    "solved_rate",
]


def iqm(scores: np.ndarray) -> float:
    """Interquartile mean: the mean of the middle 50% of all values (25% trimmed from each end)."""
    flat = np.asarray(scores, dtype=np.float64).reshape(-1)
    if flat.size == 0:
        raise ValueError("iqm of an empty array")
    return float(stats.trim_mean(flat, 0.25))


def mean_and_se(values: np.ndarray) -> tuple[float, float]:
    """Mean and standard error (sample std / sqrt(n), 0 for a single value) over the first axis."""
    v = np.asarray(values, dtype=np.float64)
    if v.size == 0:
        raise ValueError("mean_and_se of an empty array")
    se = float(v.std(ddof=1) / np.sqrt(len(v))) if len(v) > 1 else 0.0
    return float(v.mean()), se


def stratified_bootstrap_ci(scores: np.ndarray, statistic: Callable[[np.ndarray], float] = iqm,
                            reps: int = 2000, confidence: float = 0.95, seed: int = 0) -> tuple[float, float]:
    """Percentile CI of ``statistic`` over a (runs, tasks) matrix, resampling runs within each task."""
    x = np.asarray(scores, dtype=np.float64)
    if x.ndim == 1:
        x = x[:, None]
    runs, tasks = x.shape
    rng = np.random.default_rng(seed)
    idx = rng.integers(runs, size=(reps, runs, tasks))
    samples = np.take_along_axis(np.broadcast_to(x, (reps, runs, tasks)), idx, axis=1)
    values = np.array([statistic(s) for s in samples])
    alpha = (1.0 - confidence) / 2
    return float(np.quantile(values, alpha)), float(np.quantile(values, 1 - alpha))


def probability_of_improvement(x: np.ndarray, y: np.ndarray) -> float:
    """P(X > Y): per task the Mann-Whitney U statistic / (m n), averaged over tasks (rliable).

    ``x`` and ``y`` are (runs, tasks) score matrices of two algorithms on the same tasks.
    """
    x = np.atleast_2d(np.asarray(x, dtype=np.float64).T).T
    y = np.atleast_2d(np.asarray(y, dtype=np.float64).T).T
    if x.shape[1] != y.shape[1]:
        raise ValueError(f"x and y must have the same number of tasks, got {x.shape[1]} and {y.shape[1]}")
    per_task = []
    for t in range(x.shape[1]):
        u = stats.mannwhitneyu(x[:, t], y[:, t], alternative="two-sided").statistic
        per_task.append(u / (len(x) * len(y)))
    return float(np.mean(per_task))


def normalized_return(returns: np.ndarray, low: float = -100.0, high: float = 300.0) -> np.ndarray:
    """Min-max normalization to [0, 1] (BipedalWalker: [-100, 300], Section 4.2), clipped."""
    return np.clip((np.asarray(returns, dtype=np.float64) - low) / (high - low), 0.0, 1.0)


def solved_rate(returns: np.ndarray, threshold: float = 0.0, strict: bool = True) -> float:
    """Fraction of episodes solved: return > threshold (maze, strict) or >= threshold (walker: 230)."""
    r = np.asarray(returns, dtype=np.float64)
    return float(np.mean(r > threshold if strict else r >= threshold)) if r.size else 0.0
