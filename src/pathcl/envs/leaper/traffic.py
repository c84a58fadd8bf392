"""Cars and logs: fixed-size slot arrays per lane, spawned, moved and erased as in ``leaper.cpp``.

Spec ``docs/leaper.md`` section 4. Each road lane holds up to ``CAR_SLOTS`` cars, each water lane up to
``LOG_SLOTS`` logs (the most that fit: cars are at least 1.0 apart over a span of W + 0.75 cells, logs 0.9
apart over W + 0.9 cells). A lane's entities all share the lane's speed, so only x positions are stored.

Geometry (half-sizes): car ``(0.5, 0.25)`` at ``y = row + 0.5``, log ``(0.45, 0.45)``, frog ``(0.4, 0.4)``.
Overlap is strict, ``|dx| < rx1 + rx2 and |dy| < ry1 + ry2`` (``has_collision``, B:1145), with the sums
taken in float32 as C++ does.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

__all__ = [
    "WORLD_DIM",
    "MAX_LANES",
    "CAR_SLOTS",
    "LOG_SLOTS",
    "NUM_CAR_COLORS",
    "CAR_RX",
    "CAR_RY",
    "LOG_R",
    "FROG_R",
    "Traffic",
    "empty_traffic",
    "road_lane_y",
    "water_lane_y",
    "spawn_traffic",
    "move_traffic",
    "erase_offscreen",
]

WORLD_DIM = 9  # easy-mode world (L:103-116) and C-Procgen's default world_dim (CL:117)
MAX_LANES = 3  # most road / water lanes of a context
CAR_SLOTS = WORLD_DIM + 1
LOG_SLOTS = 12
NUM_CAR_COLORS = 5  # five car sprites (L:48-53), one drawn per spawn (choose_random_theme)

F32 = np.float32
CAR_RX, CAR_RY = F32(0.5), F32(0.25)  # Entity(x, y, v, 0, 2 * MONSTER_RADIUS, MONSTER_RADIUS) (L:193)
LOG_R = F32(0.45)  # LOG_RADIUS (L:13)
FROG_R = F32(0.4)  # a_r (B:778)
_CAR_SPAWN_DX = F32(0.25)  # cars spawn at -MONSTER_RADIUS or W + MONSTER_RADIUS (L:192), not at -rx
# Overlap thresholds, summed in float32 like has_collision's (e1->rx + e2->rx) + margin.
CAR_CAR_X = CAR_RX + CAR_RX
LOG_LOG_X = LOG_R + LOG_R
CAR_FROG_X, CAR_FROG_Y = CAR_RX + FROG_R, CAR_RY + FROG_R
LOG_FROG = LOG_R + FROG_R


class Traffic(NamedTuple):
    """Cars and logs of one level (slot arrays; a dead slot's x is meaningless).

    Attributes:
        car_x: float32[3, CAR_SLOTS] car centres (cells), per road lane.
        car_alive: bool[3, CAR_SLOTS].
        car_color: int32[3, CAR_SLOTS] sprite index 0..4 (rendering only).
        log_x: float32[3, LOG_SLOTS] log centres, per water lane.
        log_alive: bool[3, LOG_SLOTS].
    """

    car_x: jnp.ndarray
    car_alive: jnp.ndarray
    car_color: jnp.ndarray
    log_x: jnp.ndarray
    log_alive: jnp.ndarray


def empty_traffic() -> Traffic:
    return Traffic(
        car_x=jnp.zeros((MAX_LANES, CAR_SLOTS), jnp.float32),
        car_alive=jnp.zeros((MAX_LANES, CAR_SLOTS), bool),
        car_color=jnp.zeros((MAX_LANES, CAR_SLOTS), jnp.int32),
        log_x=jnp.zeros((MAX_LANES, LOG_SLOTS), jnp.float32),
        log_alive=jnp.zeros((MAX_LANES, LOG_SLOTS), bool),
    )


def road_lane_y(level) -> jnp.ndarray:
    """float32[3] centre y of road lanes: ``bottom_road_y + lane + 0.5`` with bottom_road_y = 1 (L:147, L:193)."""
    return jnp.arange(MAX_LANES, dtype=jnp.float32) + F32(1.5)


def water_lane_y(level) -> jnp.ndarray:
    """float32[3] centre y of water lanes: ``n_road + 2 + lane + 0.5`` (L:163, L:209)."""
    return (level.n_road + 2).astype(jnp.float32) + jnp.arange(MAX_LANES, dtype=jnp.float32) + F32(0.5)


def _insert(x, alive, extra, attempt, x_new, blocked, extra_new):
    """Put ``x_new`` into the first free slot of each lane where ``attempt & ~blocked`` and a slot is free."""
    slot = jnp.argmin(alive, axis=1)  # first False (0 if all alive; guarded by has_free)
    has_free = ~jnp.all(alive, axis=1)
    ok = attempt & ~blocked & has_free
    onehot = (jnp.arange(x.shape[1])[None, :] == slot[:, None]) & ok[:, None]
    x = jnp.where(onehot, x_new[:, None], x)
    alive = alive | onehot
    if extra is not None:
        extra = jnp.where(onehot, extra_new[:, None], extra)
    return x, alive, extra


def spawn_traffic(traffic: Traffic, level, u: jnp.ndarray, frog_x, frog_y) -> Traffic:
    """One ``spawn_entities()`` call (L:185-215).

    Args:
        traffic: current cars and logs.
        level: a :class:`~pathcl.envs.leaper.level.LevelArrays` (speeds and lane counts are used).
        u: float32[3, 3] uniforms in [0, 1): row 0 per road lane (spawn test), row 1 per water lane (spawn
            test), row 2 per road lane (car colour).
        frog_x, frog_y: the frog's centre; a spawn overlapping the frog is dropped.

    Road lane ``i`` spawns a car with probability ``|v| / 6`` at ``x = -0.25`` (``v > 0``) or ``W + 0.25``;
    water lane ``j`` a log with probability ``|v| / 2`` at ``-0.45`` or ``W + 0.45``. A spawn is dropped if it
    overlaps any entity (``has_any_collision``, B:1114): only same-lane entities and the frog can overlap
    (lanes are a cell apart, more than any half-height sum; the finish line is added after the warm-up
    and a row away from the top water lane).
    """
    lanes = jnp.arange(MAX_LANES)
    w = F32(WORLD_DIM)
    # cars
    v = level.road_speed
    attempt = (lanes < level.n_road) & (u[0] < jnp.abs(v) / F32(6.0))
    x_new = jnp.where(v > 0, -_CAR_SPAWN_DX, w + _CAR_SPAWN_DX)
    same_lane = jnp.any(traffic.car_alive & (jnp.abs(x_new[:, None] - traffic.car_x) < CAR_CAR_X), axis=1)
    on_frog = (jnp.abs(x_new - frog_x) < CAR_FROG_X) & (jnp.abs(road_lane_y(level) - frog_y) < CAR_FROG_Y)
    color = jnp.minimum((u[2] * NUM_CAR_COLORS).astype(jnp.int32), NUM_CAR_COLORS - 1)
    car_x, car_alive, car_color = _insert(
        traffic.car_x, traffic.car_alive, traffic.car_color, attempt, x_new, same_lane | on_frog, color
    )
    # logs
    v = level.water_speed
    attempt = (lanes < level.n_water) & (u[1] < jnp.abs(v) / F32(2.0))
    x_new = jnp.where(v > 0, -LOG_R, w + LOG_R)
    same_lane = jnp.any(traffic.log_alive & (jnp.abs(x_new[:, None] - traffic.log_x) < LOG_LOG_X), axis=1)
    on_frog = (jnp.abs(x_new - frog_x) < LOG_FROG) & (jnp.abs(water_lane_y(level) - frog_y) < LOG_FROG)
    log_x, log_alive, _ = _insert(traffic.log_x, traffic.log_alive, None, attempt, x_new, same_lane | on_frog, None)
    return Traffic(car_x, car_alive, car_color, log_x, log_alive)


def move_traffic(traffic: Traffic, level) -> Traffic:
    """``x += v`` for every car and log (``Entity::step``, entity.cpp); no wrap-around."""
    return traffic._replace(
        car_x=traffic.car_x + level.road_speed[:, None],
        log_x=traffic.log_x + level.water_speed[:, None],
    )


def erase_offscreen(traffic: Traffic) -> Traffic:
    """Erase cars and logs fully outside the world: ``x + rx < 0`` or ``x - rx > W`` (``is_out_of_bounds``)."""
    w = F32(WORLD_DIM)
    car_in = ~((traffic.car_x + CAR_RX < 0) | (traffic.car_x - CAR_RX > w))
    log_in = ~((traffic.log_x + LOG_R < 0) | (traffic.log_x - LOG_R > w))
    return traffic._replace(car_alive=traffic.car_alive & car_in, log_alive=traffic.log_alive & log_in)
