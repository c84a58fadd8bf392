"""Replay distributions shared by PLR, Robust PLR, ACCEL and PATH:Active.

PLR (Jiang et al., facebookresearch/dcd ``level_sampler.py``) samples a buffer entry with probability

    P = (1 - rho) * P_S + rho * P_C,

where ``P_S`` is a transform of the scores with temperature ``beta`` and ``P_C`` is proportional to
staleness (time since the entry was last sampled). Transforms:

- ``"rank"``: h_i = 1 / rank(score_i) ** (1 / beta), rank 1 = highest score. Tied scores share the
  best rank of the tie ("1224" competition ranking), so equal scores get equal probability. dcd breaks ties
  by argsort order, which after PATH's switch (every weight 1) would put most of the mass on one entry;
- ``"power"``: h_i = max(score_i, 0) ** (1 / beta);
- ``"proportional"``: h_i = max(score_i, 0) (the literal ``p(i) = w_i / sum_j w_j`` of Algorithm 2).

When every h_i (or every staleness) is 0 the corresponding term is uniform over the valid entries.
"""

from __future__ import annotations

import numpy as np

SCORE_TRANSFORMS = ("rank", "power", "proportional")


def score_distribution(scores: np.ndarray, valid: np.ndarray, transform: str, temperature: float) -> np.ndarray:
    """P_S over the buffer (zeros on invalid entries)."""
    n_valid = int(valid.sum())
    out = np.zeros(len(scores), dtype=np.float64)
    if n_valid == 0:
        return out
    s = scores[valid]
    if transform == "rank":
        # rank = 1 + number of strictly higher scores (ties share the best rank); searchsorted on sorted
        # queries is ~2x faster than on the unsorted scores (numpy 2.x, N = 4000: 0.3 ms vs 0.7 ms)
        order = np.argsort(s)
        ascending = s[order]
        ranks = np.empty(len(s), dtype=np.float64)
        ranks[order] = len(s) - np.searchsorted(ascending, ascending, side="right") + 1
        h = ranks ** (-1.0 / temperature)
    elif transform == "power":
        h = np.clip(s, 0.0, None) ** (1.0 / temperature)
    else:
        h = np.clip(s, 0.0, None)
    total = h.sum()
    out[valid] = h / total if total > 0 and np.isfinite(total) else 1.0 / n_valid
    return out


def staleness_distribution(last_sampled: np.ndarray, now: int, valid: np.ndarray) -> np.ndarray:
    """P_C: proportional to ``now - last_sampled`` over the valid entries."""
    out = np.zeros(len(last_sampled), dtype=np.float64)
    n_valid = int(valid.sum())
    if n_valid == 0:
        return out
    age = np.clip(now - last_sampled[valid], 0, None).astype(np.float64)
    total = age.sum()
    out[valid] = age / total if total > 0 else 1.0 / n_valid
    return out


def replay_distribution(scores: np.ndarray, last_sampled: np.ndarray, now: int, valid: np.ndarray,
                        transform: str, temperature: float, staleness: float) -> np.ndarray:
    """(1 - rho) P_S + rho P_C; sums to 1 over the valid entries."""
    p = score_distribution(scores, valid, transform, temperature)
    if staleness > 0:
        p = (1.0 - staleness) * p + staleness * staleness_distribution(last_sampled, now, valid)
    return p / p.sum()
