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

import functools

import numpy as np

SCORE_TRANSFORMS = ("rank", "power", "proportional")


def _ranks_power(s: np.ndarray, exponent: float, hint: dict | None = None) -> np.ndarray:
    """``rank(s_i) ** exponent`` with rank = 1 + number of strictly higher scores (ties share the best rank).

    One sort, then O(N): after sorting, a tie group ends where the next value differs, and every member of a
    group has rank ``N - end + 1`` (``end``: one past the group's last sorted position, which is what
    ``np.searchsorted(ascending, ascending, side="right")`` returns, at a third of its cost). The powers come from
    a table cached per (N, exponent), the same floats as ``ranks ** exponent`` computed elementwise.

    ``hint``: a dict the caller keeps between calls (key ``"order"``: the last sort order). A buffer changes in a
    few dozen entries per batch, so the last order leaves the scores nearly sorted, and a stable sort (timsort)
    of nearly sorted data is ~2x faster than a fresh ``argsort``. Ranks depend on the values only, so any
    order that sorts ``s`` gives the same result.
    """
    n = len(s)
    if s.min() == s.max():  # every score tied, rank 1 (PATH's buffer of weight-1 newcomers): 1 ** exponent = 1
        return np.ones(n, dtype=np.float64)
    order = _sort_order(s, hint)
    ascending = s[order]
    group_end = np.empty(n, dtype=bool)
    group_end[-1] = True
    np.not_equal(ascending[1:], ascending[:-1], out=group_end[:-1])
    h = np.empty(n, dtype=np.float64)
    if np.count_nonzero(group_end) == n:  # no ties: sorted position i has rank n - i
        h[order] = _rank_powers(n, exponent)[::-1]
        return h
    ends = group_end.nonzero()[0] + 1  # one past each tie group, ascending
    sizes = np.empty(len(ends), dtype=np.int64)  # = np.diff(ends, prepend=0), without its Python overhead
    sizes[0] = ends[0]
    np.subtract(ends[1:], ends[:-1], out=sizes[1:])
    h[order] = np.repeat(_rank_powers(n, exponent)[n - ends], sizes)
    return h


def _sort_order(s: np.ndarray, hint: dict | None) -> np.ndarray:
    """An order that sorts ``s`` ascending, reusing ``hint["order"]`` when it leaves ``s`` nearly sorted."""
    last = None if hint is None else hint.get("order")
    order = None
    if last is not None and len(last) == len(s):
        near = s[last]
        descents = np.count_nonzero(near[1:] < near[:-1])
        if descents == 0:
            order = last
        elif descents * 16 < len(s):  # a few dozen moved entries; else timsort would lose to a fresh argsort
            order = last[near.argsort(kind="stable")]
    if order is None:
        order = s.argsort()
    if hint is not None:
        hint["order"] = order
    return order


@functools.lru_cache(maxsize=16)
def _rank_powers(n: int, exponent: float) -> np.ndarray:
    """``rank ** exponent`` for rank = 1..n, in rank order (read-only; cached per buffer size and temperature).

    The same floats as ``ranks ** exponent`` computed elementwise: one ufunc, one float64 input per element."""
    table = np.arange(1, n + 1, dtype=np.float64) ** exponent
    table.flags.writeable = False
    return table


def score_distribution(scores: np.ndarray, valid: np.ndarray, transform: str, temperature: float,
                       hint: dict | None = None) -> np.ndarray:
    """P_S over the buffer (zeros on invalid entries). ``hint``: see :func:`_ranks_power` (rank transform)."""
    n_valid = int(valid.sum())
    if n_valid == 0:
        return np.zeros(len(scores), dtype=np.float64)
    everywhere = n_valid == len(scores)  # a full buffer (always, for PATH): no masking copies
    s = scores if everywhere else scores[valid]
    if transform == "rank":
        h = _ranks_power(s, -1.0 / temperature, hint)
    elif transform == "power":
        h = np.maximum(s, 0.0) ** (1.0 / temperature)
    else:
        h = np.maximum(s, 0.0)
    total = h.sum()
    if everywhere:
        return h / total if total > 0 and np.isfinite(total) else np.full(n_valid, 1.0 / n_valid)
    out = np.zeros(len(scores), dtype=np.float64)
    out[valid] = h / total if total > 0 and np.isfinite(total) else 1.0 / n_valid
    return out


def staleness_distribution(last_sampled: np.ndarray, now: int, valid: np.ndarray) -> np.ndarray:
    """P_C: proportional to ``now - last_sampled`` over the valid entries."""
    n_valid = int(valid.sum())
    if n_valid == 0:
        return np.zeros(len(last_sampled), dtype=np.float64)
    everywhere = n_valid == len(last_sampled)
    age = np.maximum(now - (last_sampled if everywhere else last_sampled[valid]), 0).astype(np.float64)
    total = age.sum()
    if everywhere:
        return age / total if total > 0 else np.full(n_valid, 1.0 / n_valid)
    out = np.zeros(len(last_sampled), dtype=np.float64)
    out[valid] = age / total if total > 0 else 1.0 / n_valid
    return out


def replay_distribution(scores: np.ndarray, last_sampled: np.ndarray, now: int, valid: np.ndarray,
                        transform: str, temperature: float, staleness: float, hint: dict | None = None) -> np.ndarray:
    """(1 - rho) P_S + rho P_C; sums to 1 over the valid entries.

    ``hint``: a dict kept by the caller between calls, which makes the rank transform cheaper (:func:`_ranks_power`);
    the result is the same with or without it."""
    p = score_distribution(scores, valid, transform, temperature, hint)
    if staleness > 0:  # in place: the same operations as (1 - rho) * p + rho * q, without temporaries
        q = staleness_distribution(last_sampled, now, valid)
        p *= 1.0 - staleness
        q *= staleness
        p += q
    p /= p.sum()
    return p


def draw(rng: np.random.Generator, p: np.ndarray, size: int) -> np.ndarray:
    """``size`` indices drawn with replacement from ``p``: the same draws as ``rng.choice(len(p), size, p=p)``.

    It is numpy's own algorithm for that call (inverse CDF: ``cumsum``, normalised by its last value, and
    ``searchsorted`` of ``size`` uniforms, side ``"right"``) without ``choice``'s validation of ``p`` (a sum
    check and a sign check over N entries, ~40 us at N = 4000, which a distribution built here never fails).
    """
    cdf = p.cumsum()
    cdf /= cdf[-1]
    return cdf.searchsorted(rng.random(size), side="right").astype(np.int64, copy=False)
