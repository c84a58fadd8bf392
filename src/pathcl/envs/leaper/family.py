"""The Leaper level family: PATH's 81-bucket DAG, DR over the 300 training levels, an ACCEL mutator.

Protocol: :class:`pathcl.dag.LevelFamily`. Levels are :class:`~pathcl.envs.leaper.level.LeaperLevel`
(hashable); :meth:`LeaperFamily.stack` turns a list of them into the environment's batched arrays.

- PATH DAG (P1558): nodes are the 3^4 buckets of :mod:`~pathcl.envs.leaper.dataset` over the training set,
  on :class:`pathcl.dag.AxisBucketDAG`; the source is bucket [0, 0, 0, 0]; an edge increments one axis; a
  transition follows one uniform edge (``k_max`` edges if given) and then draws a training level
  uniformly from the target bucket. Empty buckets (spec section 2): an edge ``b -> b + e_i`` whose target
  is empty skips to ``b + 2 e_i`` if that exists and is not empty, else the edge is dropped. With the
  shipped sets only [1, 1, 1, 1] is empty. A bucket without outgoing edges is a sink.
- DR (:meth:`~LeaperFamily.sample_uniform`): uniform over the 300 training levels.
- ACCEL (:meth:`~LeaperFamily.mutate`): see there; :meth:`~LeaperFamily.sample_easy` (ACCEL's new levels)
  draws from the source bucket.
- :meth:`~LeaperFamily.complexity`: the four bucket coordinates and the raw context values.

All randomness comes from the ``numpy.random.Generator`` passed in; the family holds none.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from pathcl.dag import AxisBucketDAG

from .dataset import AXES, PAPER_RANGES, PaperDataset, bucket_of, paper_dataset
from .level import LeaperContext, LeaperLevel, LevelArrays, build_level_arrays

__all__ = ["LeaperFamily", "MUTATIONS"]

Bucket = tuple[int, int, int, int]
SOURCE: Bucket = (0, 0, 0, 0)
MUTATIONS = ("context", "bucket")
# One ACCEL "context" edit moves a maximum speed by a tenth of its paper range (P-range / 10).
_CAR_STEP = (PAPER_RANGES["max_car_speed"][1] - PAPER_RANGES["max_car_speed"][0]) / 10  # 0.015 cells/step
_LOG_STEP = (PAPER_RANGES["max_log_speed"][1] - PAPER_RANGES["max_log_speed"][0]) / 10  # 0.006 cells/step


class _BucketDAG(AxisBucketDAG):
    """:class:`AxisBucketDAG` whose edges skip empty buckets (spec section 2)."""

    def __init__(self, pools: dict[Bucket, tuple[LeaperLevel, ...]], k_max: int):
        super().__init__((3, 3, 3, 3), items=lambda b: pools.get(b, ()), k_max=k_max, axis_names=AXES)
        self.pools = pools
        self.edges: dict[Bucket, tuple[Bucket, ...]] = {}
        for b in self.buckets:
            out = []
            for i in range(4):
                for jump in (1, 2):
                    if b[i] + jump > 2:
                        break
                    target = b[:i] + (b[i] + jump,) + b[i + 1 :]
                    if pools.get(target):
                        out.append(target)
                        break
            self.edges[b] = tuple(out)

    def is_sink(self, level) -> bool:
        return not self.edges[level[0]]

    def sample_successor(self, level, rng: np.random.Generator):
        if self.is_sink(level):
            raise ValueError(f"bucket {level[0]} is a sink: it has no successor")
        bucket = level[0]
        k = 1 if self.k_max == 1 else int(rng.integers(1, self.k_max + 1))
        for _ in range(k):
            if not self.edges[bucket]:
                break
            bucket = self.edges[bucket][int(rng.integers(len(self.edges[bucket])))]
        return self._draw_item(bucket, rng)


class LeaperFamily:
    """Level family of the contextual Leaper (implements :class:`pathcl.dag.LevelFamily`).

    Args:
        dataset: the training/test sets and tier thresholds; default: the shipped paper sets.
        k_max: a DAG transition follows ``K ~ U{1..k_max}`` edges; default 1 (P1558: "one dimension
            incremented").
        mutation: ACCEL's edit, ``"context"`` (default) or ``"bucket"``; see :meth:`mutate`.
    """

    def __init__(self, dataset: PaperDataset | None = None, k_max: int = 1, mutation: str = "context"):
        if int(k_max) != k_max or k_max < 1:
            raise ValueError(f"k_max must be an integer >= 1, got {k_max!r}")
        if mutation not in MUTATIONS:
            raise ValueError(f"mutation must be one of {MUTATIONS}, got {mutation!r}")
        self.dataset = dataset if dataset is not None else paper_dataset()
        self.k_max = int(k_max)
        self.mutation = mutation
        pools: dict[Bucket, list[LeaperLevel]] = {}
        for lv, b in zip(self.dataset.train, self.dataset.train_buckets, strict=True):
            pools.setdefault(tuple(b), []).append(lv)
        if not pools.get(SOURCE):
            raise ValueError("the training set has no level in the source bucket [0, 0, 0, 0]")
        self.pools = {b: tuple(v) for b, v in pools.items()}
        self.dag = _BucketDAG(self.pools, self.k_max)

    # --- buckets -------------------------------------------------------------------------------
    def bucket(self, level: LeaperLevel) -> Bucket:
        """The (car speed, log speed, road, water) tiers of ``level`` under the training thresholds."""
        return bucket_of(level.context, self.dataset.thresholds)

    def successors(self, bucket: Bucket) -> tuple[Bucket, ...]:
        """Buckets one DAG edge away (empty ones skipped, spec section 2)."""
        return self.dag.edges[tuple(bucket)]

    @property
    def empty_buckets(self) -> tuple[Bucket, ...]:
        return tuple(b for b in self.dag.buckets if not self.pools.get(b))

    # --- protocol ------------------------------------------------------------------------------
    def sample_source(self, rng: np.random.Generator) -> LeaperLevel:
        """A uniform training level of bucket [0, 0, 0, 0]."""
        return self.dag.sample_source(rng)[1]

    def sample_easy(self, rng: np.random.Generator) -> LeaperLevel:
        """ACCEL's new levels: the same draw as :meth:`sample_source`."""
        return self.sample_source(rng)

    def is_sink(self, level: LeaperLevel) -> bool:
        return self.dag.is_sink((self.bucket(level), level))

    def sample_successor(self, level: LeaperLevel, rng: np.random.Generator) -> LeaperLevel:
        """One uniform edge from ``level``'s bucket (``K ~ U{1..k_max}``), then a uniform training level there.

        Raises:
            ValueError: ``level``'s bucket is a sink.
        """
        return self.dag.sample_successor((self.bucket(level), level), rng)[1]

    def sample_uniform(self, rng: np.random.Generator) -> LeaperLevel:
        """DR: a uniform level of the 300 training levels."""
        return self.dataset.train[int(rng.integers(len(self.dataset.train)))]

    def mutate(self, level: LeaperLevel, rng: np.random.Generator) -> LeaperLevel:
        """One ACCEL edit. The curriculum calls it ``num_edits`` times.

        ``mutation="context"`` (default; ACCEL edits levels, so its levels may leave the training set but
        stay in the paper's context space, from which the test levels are drawn too): one of five edits,
        uniformly: ``n_road`` +-1, ``n_water`` +-1 (kept in 1..3), ``max_car_speed`` +-0.015 or
        ``max_log_speed`` +-0.006 (a tenth of the paper's range, clipped to it), or a fresh seed (new lane
        speeds, start column and traffic). The sign is uniform; a move that would leave the range is a
        no-op. The seed is kept by the first four edits, so lane ``i``'s speed and the traffic draws stay
        the same uniforms (a small edit of the same level).

        ``mutation="bucket"`` (stays inside the 300 training levels): move one uniform axis by -1 or +1
        and draw a training level uniformly from that bucket; an edit into an empty or missing bucket
        redraws from the level's own bucket.
        """
        if self.mutation == "bucket":
            b = list(self.bucket(level))
            i = int(rng.integers(4))
            b[i] += int(rng.choice((-1, 1)))
            target = tuple(b) if 0 <= b[i] <= 2 and self.pools.get(tuple(b)) else self.bucket(level)
            pool = self.pools.get(target) or (level,)
            return pool[int(rng.integers(len(pool)))]
        ctx = level.context
        edit = int(rng.integers(5))
        sign = int(rng.choice((-1, 1)))
        lo_l, hi_l = PAPER_RANGES["lanes"]
        fields = {
            "n_road": ctx.n_road,
            "n_water": ctx.n_water,
            "min_car_speed": ctx.min_car_speed,
            "max_car_speed": ctx.max_car_speed,
            "min_log_speed": ctx.min_log_speed,
            "max_log_speed": ctx.max_log_speed,
        }
        if edit == 4:
            return LeaperLevel(ctx, int(rng.integers(2**32)))
        if edit in (0, 1):
            name = "n_road" if edit == 0 else "n_water"
            fields[name] = int(np.clip(fields[name] + sign, lo_l, hi_l))
        else:
            name, delta = ("max_car_speed", _CAR_STEP) if edit == 2 else ("max_log_speed", _LOG_STEP)
            lo, hi = PAPER_RANGES[name]
            new = fields[name] + sign * delta
            if lo <= new <= hi:
                fields[name] = new
        return LeaperLevel(LeaperContext(**fields), level.seed)

    def encode(self, level: LeaperLevel) -> dict[str, Any]:
        """JSON-safe ``{"context": {...}, "seed": s}``."""
        return level.to_dict()

    def decode(self, data: Any) -> LeaperLevel:
        """Inverse of :meth:`encode`; ``ValueError`` on malformed data."""
        return LeaperLevel.from_dict(data)

    def complexity(self, level: LeaperLevel) -> dict[str, float]:
        """Bucket coordinates (``car_speed_tier``, ``log_speed_tier``, ``road_tier``, ``water_tier``, their sum
        ``depth``) and the raw context values (``max_car_speed``, ``max_log_speed``, ``n_road``, ``n_water``)."""
        b = self.bucket(level)
        ctx = level.context
        return {
            "car_speed_tier": float(b[0]),
            "log_speed_tier": float(b[1]),
            "road_tier": float(b[2]),
            "water_tier": float(b[3]),
            "depth": float(sum(b)),
            "max_car_speed": float(ctx.max_car_speed),
            "max_log_speed": float(ctx.max_log_speed),
            "n_road": float(ctx.n_road),
            "n_water": float(ctx.n_water),
        }

    def stack(self, levels: Sequence[LeaperLevel]) -> LevelArrays:
        """The levels as one batched :class:`LevelArrays` (warm-up included) for the trainer's workers."""
        return build_level_arrays(levels)
