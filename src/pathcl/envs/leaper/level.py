"""Leaper levels: the hashable Python form curricula keep, and the JAX arrays the environment runs on.

A level is ``(context, seed)`` (``docs/leaper.md`` section 2, a proposed choice taken here): the context
fixes the lane counts and the speed ranges, the seed fixes everything else (lane speeds and directions,
the frog's start column, the background, the whole traffic). C++ Procgen reseeds with the level seed at
every reset (``game.cpp`` G:111), so a level replays identically; here the traffic is a function of
``(level, t)`` (:func:`traffic_uniforms`), which gives the same property.

World (spec section 3; ``leaper.cpp`` L:146-182): ``WORLD_DIM`` x ``WORLD_DIM`` cells, y up, cell ``k`` spans
``[k, k + 1)``. Row 0 is the start (safe); rows ``1..R`` are road (``R = n_road``); row ``R + 1`` is the
safe median; rows ``R + 2 .. R + L + 1`` are water (``L = n_water``); row ``F = R + L + 2`` holds the finish
line; rows above are safe and unreachable. ``F <= WORLD_DIM - 1`` requires ``R + L <= 6``.

The 360-step traffic warm-up of ``leaper.cpp`` L:177-180 runs once, in :func:`build_level_arrays`; its
result is part of :class:`LevelArrays`, so an auto-reset under ``vmap`` (a select, not a branch) costs
nothing (spec section 7).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .traffic import (
    CAR_SLOTS,
    LOG_SLOTS,
    MAX_LANES,
    WORLD_DIM,
    Traffic,
    empty_traffic,
    erase_offscreen,
    move_traffic,
    spawn_traffic,
)

__all__ = [
    "SAFE",
    "ROAD",
    "WATER",
    "FINISH",
    "NUM_BACKGROUNDS",
    "FROG_START_Y",
    "LeaperContext",
    "LeaperLevel",
    "LevelArrays",
    "build_level_arrays",
    "stack_levels",
    "warmup_iterations",
]

# Row types of LevelArrays.row_type.
SAFE, ROAD, WATER, FINISH = 0, 1, 2, 3
NUM_BACKGROUNDS = 9  # topdown_backgrounds: 9 textures (resources.cpp:900-911), index U{0..8} (B:767)
FROG_START_Y = np.float32(0.4)  # agent->y = agent->ry (L:127)
_FROG_R = np.float32(0.4)  # a_r = 0.4f (B:778)
_SEED_MAX = 2**32 - 1


def _check_int(name: str, value: Any, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or not lo <= int(value) <= hi:
        raise ValueError(f"{name} must be an integer in {lo}..{hi}, got {value!r}")
    return int(value)


def _check_speed(name: str, value: Any) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not (math.isfinite(v) and 0.0 < v <= 1.0):
        raise ValueError(f"{name} must be in (0, 1] cells/step, got {value!r}")
    return v


@dataclass(frozen=True)
class LeaperContext:
    """C-Procgen's Leaper context (``default_context.py`` DC:167-182), the part a curriculum varies.

    Attributes:
        n_road: road lanes, 0..3 (C-Procgen ``min_road = max_road = n_road``, clamp CL:171-173).
        n_water: water lanes, 0..3 (``min_log = max_log = n_water``, CL:188-190); ``n_road + n_water <= 6``.
        min_car_speed / max_car_speed: each road lane's speed is ``+-U[min, max)`` cells/step (L:158).
        min_log_speed / max_log_speed: each water lane's speed is ``c (-1)^i U[min, max)`` (L:167-170).

    Speeds are stored as float32 values (what the environment computes with), so a context survives a
    JSON round trip exactly.
    """

    n_road: int
    n_water: int
    min_car_speed: float
    max_car_speed: float
    min_log_speed: float
    max_log_speed: float

    def __post_init__(self):
        n_road = _check_int("n_road", self.n_road, 0, MAX_LANES)
        n_water = _check_int("n_water", self.n_water, 0, MAX_LANES)
        if n_road + n_water > WORLD_DIM - 3:
            raise ValueError(f"n_road + n_water must be <= {WORLD_DIM - 3}, got {n_road} + {n_water}")
        object.__setattr__(self, "n_road", n_road)
        object.__setattr__(self, "n_water", n_water)
        for name in ("min_car_speed", "max_car_speed", "min_log_speed", "max_log_speed"):
            object.__setattr__(self, name, float(np.float32(_check_speed(name, getattr(self, name)))))
        if self.min_car_speed > self.max_car_speed:
            raise ValueError(f"min_car_speed {self.min_car_speed} > max_car_speed {self.max_car_speed}")
        if self.min_log_speed > self.max_log_speed:
            raise ValueError(f"min_log_speed {self.min_log_speed} > max_log_speed {self.max_log_speed}")

    @property
    def finish_row(self) -> int:
        """Row ``F = n_road + n_water + 2`` of the finish line."""
        return self.n_road + self.n_water + 2


@dataclass(frozen=True)
class LeaperLevel:
    """One Leaper level: a context and a 32-bit seed (hashable, compared by value).

    ``jax.random.PRNGKey(seed)`` is the level key of spec section 2.
    """

    context: LeaperContext
    seed: int

    def __post_init__(self):
        if not isinstance(self.context, LeaperContext):
            raise ValueError(f"context must be a LeaperContext, got {self.context!r}")
        object.__setattr__(self, "seed", _check_int("seed", self.seed, 0, _SEED_MAX))

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe ``{"context": {...}, "seed": s}``."""
        return {"context": asdict(self.context), "seed": self.seed}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> LeaperLevel:
        """Inverse of :meth:`to_dict`; raises ``ValueError`` on a malformed dict."""
        if not isinstance(data, Mapping) or set(data) != {"context", "seed"}:
            raise ValueError(f"an encoded Leaper level is a dict with keys 'context' and 'seed', got {data!r:.100}")
        ctx = data["context"]
        fields = {"n_road", "n_water", "min_car_speed", "max_car_speed", "min_log_speed", "max_log_speed"}
        if not isinstance(ctx, Mapping) or set(ctx) != fields:
            raise ValueError(f"a Leaper context needs exactly the keys {sorted(fields)}, got {ctx!r:.100}")
        return cls(LeaperContext(**ctx), data["seed"])


class LevelArrays(NamedTuple):
    """A level as JAX arrays (one level; :func:`stack_levels` adds a leading axis).

    Attributes:
        n_road, n_water: int32 lane counts.
        road_speed, water_speed: float32[3] lane speeds in cells/step (0 for absent lanes); road lane ``i``
            is row ``1 + i``, water lane ``j`` is row ``n_road + 2 + j``.
        row_type: int32[WORLD_DIM] per row: SAFE, ROAD, WATER or FINISH.
        finish_row: int32 row ``F``.
        frog_x0: float32 start x of the frog, ``U[0.4, W - 0.4)`` (B:781); start y is 0.4.
        background: int32 background index 0..8 (rendering only).
        traffic_key: uint32[2] key of the episode traffic (:func:`traffic_uniforms`).
        traffic0: the cars and logs after the warm-up, i.e. at ``t = 0`` of every episode.
    """

    n_road: jnp.ndarray
    n_water: jnp.ndarray
    road_speed: jnp.ndarray
    water_speed: jnp.ndarray
    row_type: jnp.ndarray
    finish_row: jnp.ndarray
    frog_x0: jnp.ndarray
    background: jnp.ndarray
    traffic_key: jnp.ndarray
    traffic0: Traffic


def warmup_iterations(min_car_speed: jnp.ndarray, min_log_speed: jnp.ndarray) -> jnp.ndarray:
    """``#{i : i < W / min(min_car, min_log)}`` spawn+move iterations (L:177), 360 for 0.03 / 0.025."""
    return jnp.ceil(jnp.float32(WORLD_DIM) / jnp.minimum(min_car_speed, min_log_speed)).astype(jnp.int32)


def _uniform_range(key, lo, hi, shape):
    """``randrange(lo, hi)`` = ``lo + u (hi - lo)`` in float32, ``u ~ U[0, 1)``."""
    return lo + jax.random.uniform(key, shape, jnp.float32) * (hi - lo)


def _build(n_road, n_water, min_car, max_car, min_log, max_log, seed) -> LevelArrays:
    """One level from context scalars and a uint32 seed (jit/vmap-able)."""
    keys = jax.random.split(jax.random.PRNGKey(seed), 8)
    k_frog, k_bg, k_rsign, k_rmag, k_wsign, k_wmag, k_warm, k_traffic = keys
    lane = jnp.arange(MAX_LANES)
    # Road lanes: a fair random sign each (L:158; C-Procgen's car_left_prob is parsed but unused, CL:177).
    road_sign = jnp.where(jax.random.uniform(k_rsign, (MAX_LANES,)) < 0.5, 1.0, -1.0).astype(jnp.float32)
    road_speed = jnp.where(lane < n_road, road_sign * _uniform_range(k_rmag, min_car, max_car, (MAX_LANES,)), 0.0)
    # Water lanes alternate direction from a random start sign c (L:167-170).
    c = jnp.where(jax.random.uniform(k_wsign, ()) < 0.5, 1.0, -1.0).astype(jnp.float32)
    alternating = c * jnp.where(lane % 2 == 0, 1.0, -1.0).astype(jnp.float32)
    water_speed = jnp.where(lane < n_water, alternating * _uniform_range(k_wmag, min_log, max_log, (MAX_LANES,)), 0.0)

    rows = jnp.arange(WORLD_DIM)
    finish_row = (n_road + n_water + 2).astype(jnp.int32)
    is_road = (rows >= 1) & (rows <= n_road)
    is_water = (rows >= n_road + 2) & (rows < finish_row)
    row_type = jnp.where(is_road, ROAD, jnp.where(is_water, WATER, jnp.where(rows == finish_row, FINISH, SAFE)))

    frog_x0 = _uniform_range(k_frog, _FROG_R, jnp.float32(WORLD_DIM) - _FROG_R, ())  # B:781
    background = jax.random.randint(k_bg, (), 0, NUM_BACKGROUNDS, jnp.int32)
    level = LevelArrays(
        n_road=jnp.asarray(n_road, jnp.int32),
        n_water=jnp.asarray(n_water, jnp.int32),
        road_speed=road_speed.astype(jnp.float32),
        water_speed=water_speed.astype(jnp.float32),
        row_type=row_type.astype(jnp.int32),
        finish_row=finish_row,
        frog_x0=frog_x0,
        background=background,
        traffic_key=k_traffic,
        traffic0=empty_traffic(),
    )

    # Warm-up (L:177-180): spawn, then move, W / min_speed times. The frog stands at its start (it is an
    # entity during the warm-up, so spawns overlapping it would be dropped; none can reach row 0).
    # C++ erases nothing during the warm-up; erasing the cars and logs that left the screen is equivalent
    # (they can never overlap a new spawn at the opposite edge) and keeps the slot arrays small.
    def body(i, traffic):
        u = jax.random.uniform(jax.random.fold_in(k_warm, i), (3, MAX_LANES))
        traffic = spawn_traffic(traffic, level, u, frog_x0, FROG_START_Y)
        return erase_offscreen(move_traffic(traffic, level))

    traffic0 = jax.lax.fori_loop(0, warmup_iterations(min_car, min_log), body, empty_traffic())
    return level._replace(traffic0=traffic0)


_build_batch = jax.jit(jax.vmap(_build))


def build_level_arrays(levels: Sequence[LeaperLevel]) -> LevelArrays:
    """The levels as one :class:`LevelArrays` with a leading axis of ``len(levels)``, warm-up included.

    One jitted, vmapped call; 32 levels take a few milliseconds. The batch is padded to the next power of
    two (with copies of the first level, sliced off again), so only a handful of batch sizes ever compile.
    """
    n = len(levels)
    if n == 0:
        raise ValueError("build_level_arrays needs at least one level")
    levels = list(levels) + [levels[0]] * ((1 << (n - 1).bit_length()) - n)
    cols = {
        "n_road": np.array([lv.context.n_road for lv in levels], np.int32),
        "n_water": np.array([lv.context.n_water for lv in levels], np.int32),
        "min_car": np.array([lv.context.min_car_speed for lv in levels], np.float32),
        "max_car": np.array([lv.context.max_car_speed for lv in levels], np.float32),
        "min_log": np.array([lv.context.min_log_speed for lv in levels], np.float32),
        "max_log": np.array([lv.context.max_log_speed for lv in levels], np.float32),
        "seed": np.array([lv.seed for lv in levels], np.uint32),
    }
    out = _build_batch(**cols)
    return out if len(levels) == n else jax.tree.map(lambda a: a[:n], out)


def stack_levels(levels: Sequence[LeaperLevel]) -> LevelArrays:
    """Alias of :func:`build_level_arrays` (the maze's name for the same step)."""
    return build_level_arrays(levels)


__all__ += ["CAR_SLOTS", "LOG_SLOTS", "MAX_LANES", "WORLD_DIM"]
