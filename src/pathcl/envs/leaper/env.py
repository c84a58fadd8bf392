"""Contextual Leaper as pure JAX functions over explicit state (jit- and vmap-able over levels).

Dynamics follow C++ Procgen's Leaper step by step (``docs/leaper.md`` section 5; ``leaper.cpp`` L,
``basic-abstract-game.cpp`` B, ``game.cpp`` G), in float32 throughout:

1. action ``a`` in 0..14: ``m = a % 9`` (``a >= 9`` -> 4, no-op), ``ax = m // 3 - 1``, ``ay = m % 3 - 1``
   (B:658-705): 0, 1, 2 left; 6, 7, 8 right; 3 down; 5 up; the rest no-op;
2. frog velocity (L:217-240): at rest, ``vx = 0.5 ax`` if ``ax != 0`` else ``vy = 0.5 ay``; then each axis
   decays by 0.1 towards 0. In float32 a hop's speeds are 0.4, 0.3, 0.2, 0.1, 1.49e-8, 0: it takes
   **6** steps and the next input is read at step 7 (exact arithmetic would give 5);
3. cars and logs move ``x += v``; the frog moves in 4 sub-steps per axis (``basic_step_object``,
   B:593-656) with C++'s grid-edge blocking and clamping (:func:`_move_frog`);
4. a car overlapping the frog ends the episode, mid-hop too; the finish line overlapping a frog at rest
   gives ``goal_reward`` and ends it (``handle_agent_collision``, L:77-85);
5. cars and logs fully off screen are erased; 6. frog out of bounds ends the episode (B:1068);
7. spawning (:func:`~pathcl.envs.leaper.traffic.spawn_traffic`); 8. on a log = some log within 0.45 of
   the frog's centre in x and y (L:259-268); 9. the frog drowns if its cell ``(trunc x, trunc y)`` is water,
   it is on no log and at rest: only on landing, never mid-hop (L:270-274); 10. on a log, ``x += v_log``,
   every step, mid-hop too, not edge-blocked (L:276-278); 11. out of bounds again (L:280);
12. ``t += 1``; the episode is truncated at ``t >= max_episode_steps`` (G:120-134).

On ``done`` :func:`step` auto-resets to the same level (the returned observation is the new episode's
first, G:144-154). The traffic at step ``t`` depends only on the level and ``t`` (uniforms from
``fold_in(level.traffic_key, t)``, action-independent as in C++), so every episode of a level sees the
same cars and logs.

Deviation from C++ (spec section 5): when the frog lands, y is snapped to ``f32(k + 0.4)``. In C++ the
four float32 sub-steps of a hop leave y off by ~1e-7 (y = 2.4000003 after two hops), which the
zero-move clamp of a frog carried partly off the grid can turn into a jump of a whole row.

Observation: ``uint8[64, 64, 3]``, the whole world (``raster.py``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .level import FROG_START_Y, WATER, LevelArrays
from .raster import OBS_SIZE, draw_world, frog_window, frog_window_shape
from .traffic import (
    CAR_FROG_X,
    CAR_FROG_Y,
    FROG_R,
    LOG_R,
    MAX_LANES,
    WORLD_DIM,
    Traffic,
    erase_offscreen,
    move_traffic,
    road_lane_y,
    spawn_traffic,
    water_lane_y,
)

__all__ = [
    "NUM_ACTIONS",
    "LEFT",
    "DOWN",
    "NOOP",
    "UP",
    "RIGHT",
    "DEFAULT_MAX_EPISODE_STEPS",
    "PROCGEN_MAX_EPISODE_STEPS",
    "GOAL_REWARD",
    "LeaperParams",
    "VIEWS",
    "EnvState",
    "StepInfo",
    "reset",
    "step",
    "step_with_info",
    "transition",
    "observe",
    "traffic_uniforms",
]

NUM_ACTIONS = 15  # Procgen's action space (B:658)
LEFT, DOWN, NOOP, UP, RIGHT = 1, 3, 4, 5, 7  # representative actions (m // 3 - 1, m % 3 - 1)
DEFAULT_MAX_EPISODE_STEPS = 1000  # C-Procgen max_episode_steps (CL:131, DC:167)
PROCGEN_MAX_EPISODE_STEPS = 500  # C++ Procgen's own Leaper timeout (L:38)
GOAL_REWARD = 10.0  # GOAL_REWARD (L:15), C-Procgen goal_reward (CL:84)

VIEWS = ("world", "frog")  # LeaperParams.view

_F = np.float32
_MAX_SPEED = _F(0.5)  # MAX_SPEED = 2 / (NSTEP - 1) (L:21)
_VEL_DECAY = _F(0.5) / _F(5)  # VEL_DECAY = MAX_SPEED / NSTEP (L:22), 0.1f
_CORNER = FROG_R * _F(0.98)  # sub_step's corner margin rx * 0.98f (B:251)
_FINISH_Y = _F(0.5) + FROG_R  # finish half-height 0.5 (L:182) + frog
_FINISH_X = _F(WORLD_DIM / 2) + FROG_R
_ON_LOG = FROG_R + LOG_R - FROG_R  # has_collision margin -rx (L:259-268): 0.45


@jax.tree_util.register_static
@dataclass(frozen=True)
class LeaperParams:
    """Static environment settings (a pytree without leaves: ``jit`` treats it as a compile-time constant).

    Attributes:
        max_episode_steps: time limit ``T_max`` in steps; default 1000 (C-Procgen, CL:131). C++ Procgen's own
            Leaper uses 500 (L:38, :data:`PROCGEN_MAX_EPISODE_STEPS`): use that to compare with procgen-gym.
        goal_reward: reward for reaching the finish line; default 10 (paper: "0 or 10").
        obs_size: side of the square RGB picture of the whole world in pixels; default 64 (paper). A smaller
            value renders the same world coarser (for cheaper students); the dynamics do not change.
        view: what the observation shows. ``"world"`` (default; C++: the whole world, fixed camera, L:125) is
            the ``obs_size`` x ``obs_size`` picture. ``"frog"`` is a window of that picture that moves with the
            frog (:func:`~pathcl.envs.leaper.raster.frog_window`: 9 cells wide, the frog's row, one below and
            three above); cells outside the world are black. It adds no information C++'s picture lacks
            (it only drops cells far from the frog); it is a student-side choice for the ``cpu`` preset, not
            Procgen's view.
    """

    max_episode_steps: int = DEFAULT_MAX_EPISODE_STEPS
    goal_reward: float = GOAL_REWARD
    obs_size: int = OBS_SIZE
    view: str = "world"

    def __post_init__(self):
        if int(self.max_episode_steps) != self.max_episode_steps or self.max_episode_steps < 1:
            raise ValueError(f"max_episode_steps must be an integer >= 1, got {self.max_episode_steps!r}")
        if int(self.obs_size) != self.obs_size or self.obs_size < 1:
            raise ValueError(f"obs_size must be an integer >= 1, got {self.obs_size!r}")
        if self.view not in VIEWS:
            raise ValueError(f"view must be one of {VIEWS}, got {self.view!r}")
        if self.view == "frog" and self.obs_size % WORLD_DIM:
            raise ValueError(f"view 'frog' needs obs_size a multiple of {WORLD_DIM} (whole pixels per cell), "
                             f"got {self.obs_size}")

    @property
    def obs_shape(self) -> tuple[int, int, int]:
        """``(height, width, 3)`` of one observation."""
        if self.view == "frog":
            return frog_window_shape(self.obs_size // WORLD_DIM)
        return (self.obs_size, self.obs_size, 3)


class EnvState(NamedTuple):
    """Full state: the level, the frog (centre and velocity, cells and cells/step), the traffic, the step count.

    ``t`` is the number of steps taken in the current episode (0 after a reset).
    """

    level: LevelArrays
    x: jnp.ndarray
    y: jnp.ndarray
    vx: jnp.ndarray
    vy: jnp.ndarray
    traffic: Traffic
    t: jnp.ndarray


class StepInfo(NamedTuple):
    """Why a step ended an episode: ``terminated`` (car, drowning, out of bounds or goal), ``truncated``
    (time limit, not terminated), ``success`` (goal reached)."""

    terminated: jnp.ndarray
    truncated: jnp.ndarray
    success: jnp.ndarray


def _start_state(level: LevelArrays) -> EnvState:
    return EnvState(
        level=level,
        x=jnp.asarray(level.frog_x0, jnp.float32),
        y=jnp.asarray(FROG_START_Y, jnp.float32),
        vx=jnp.zeros((), jnp.float32),
        vy=jnp.zeros((), jnp.float32),
        traffic=level.traffic0,
        t=jnp.zeros((), jnp.int32),
    )


def observe(params: LeaperParams, state: EnvState) -> jnp.ndarray:
    """The ``uint8[*params.obs_shape]`` observation of ``state``: the whole world, or the frog's window of it."""
    img = draw_world(state.level, state.traffic, state.x, state.y, params.obs_size)
    if params.view == "frog":
        return frog_window(img, state.x, state.y)
    return img


def reset(params: LeaperParams, level: LevelArrays) -> tuple[jnp.ndarray, EnvState]:
    """Start an episode on ``level``: ``(obs, state)``, traffic as after the level's warm-up."""
    state = _start_state(level)
    return observe(params, state), state


def traffic_uniforms(level: LevelArrays, t: jnp.ndarray) -> jnp.ndarray:
    """float32[3, 3] uniforms of the spawns at step ``t`` (see ``spawn_traffic``): a function of ``(level, t)``."""
    return jax.random.uniform(jax.random.fold_in(level.traffic_key, t), (3, MAX_LANES), jnp.float32)


def _decay(v):
    """``decay_vel`` (L:226-232): ``sign(v) * max(|v| - 0.1f, 0)`` in float32."""
    return jnp.sign(v) * jnp.maximum(jnp.abs(v) - _VEL_DECAY, _F(0))


def _blocked(x, y):
    """A frog corner ``(x +- 0.392, y +- 0.392)`` outside ``[0, W)^2`` (``get_obj_from_floats``, B:183)."""
    w = _F(WORLD_DIM)
    out = lambda c: (c - _CORNER < 0) | (c + _CORNER >= w)  # noqa: E731 - floor(c) >= W  <=>  c >= W
    return out(x) | out(y)


def _sub_step(x, y, dx, dy):
    """``sub_step`` (B:240-300) for the frog, one axis at a time (one of ``dx``, ``dy`` is 0).

    A blocked move is clamped against the cell edge: ``+x -> floor(x + r) - r``, ``-x -> ceil(x - r) + r``;
    moves with ``dx == 0`` count as vertical (``is_horizontal = _vx != 0``), so a blocked zero move
    clamps y, ``-y`` (and zero) as ``ceil(y - r) + r``. Returns ``(x, y, blocked)``.
    """
    nx, ny = x + dx, y + dy
    block = _blocked(nx, ny)
    horizontal = dx != 0
    cx = jnp.where(dx > 0, jnp.floor(nx + FROG_R) - FROG_R, jnp.ceil(nx - FROG_R) + FROG_R)
    cy = jnp.where(dy > 0, jnp.floor(ny + FROG_R) - FROG_R, jnp.ceil(ny - FROG_R) + FROG_R)
    nx = jnp.where(block & horizontal, cx, nx)
    ny = jnp.where(block & ~horizontal, cy, ny)
    return nx, ny, block


def _move_frog(x, y, vx, vy, ax, ay):
    """``basic_step_object`` (B:593-656): 4 sub-steps of ``v / 4`` per axis, stopping when both are blocked.

    The player steps y first if ``ay != 0``, else x first if ``ax != 0``, else the axis with the larger
    ``|v|`` first (a tie only happens at rest, where the order does not matter). Afterwards each velocity
    is scaled by the fraction of its sub-steps that were not blocked, so a hop into the edge stops.
    """
    x_first = jnp.where(ay != 0, False, jnp.where(ax != 0, True, jnp.abs(vx) > jnp.abs(vy)))
    dx, dy = vx * _F(0.25), vy * _F(0.25)
    zero = jnp.zeros((), jnp.float32)
    nx_ok = jnp.zeros((), jnp.float32)
    ny_ok = jnp.zeros((), jnp.float32)
    stopped = jnp.zeros((), bool)
    for _ in range(4):
        # x then y ...
        x1, y1, bx1 = _sub_step(x, y, dx, zero)
        x1, y1, by1 = _sub_step(x1, y1, zero, dy)
        # ... or y then x
        x2, y2, by2 = _sub_step(x, y, zero, dy)
        x2, y2, bx2 = _sub_step(x2, y2, dx, zero)
        nx = jnp.where(x_first, x1, x2)
        ny = jnp.where(x_first, y1, y2)
        bx = jnp.where(x_first, bx1, bx2)
        by = jnp.where(x_first, by1, by2)
        x = jnp.where(stopped, x, nx)
        y = jnp.where(stopped, y, ny)
        nx_ok = nx_ok + jnp.where(stopped | bx, _F(0), _F(1))
        ny_ok = ny_ok + jnp.where(stopped | by, _F(0), _F(1))
        stopped = stopped | (bx & by)
    return x, y, vx * (nx_ok / _F(4)), vy * (ny_ok / _F(4))


def _out_of_bounds(x, y):
    """``is_out_of_bounds`` (B:1068) of the frog: entirely outside ``[0, W]`` on some axis."""
    w = _F(WORLD_DIM)
    return (x + FROG_R < 0) | (y + FROG_R < 0) | (x - FROG_R > w) | (y - FROG_R > w)


def transition(
    params: LeaperParams, state: EnvState, action: jnp.ndarray
) -> tuple[EnvState, jnp.ndarray, jnp.ndarray, StepInfo]:
    """:func:`step` without the observation: ``(next_state, reward, done, info)``, auto-resetting.

    For planners and evaluation loops that read the state, not the picture (drawing is most of a step's cost).
    """
    return transition_with_uniforms(params, state, action, traffic_uniforms(state.level, state.t))


def transition_with_uniforms(
    params: LeaperParams, state: EnvState, action: jnp.ndarray, u: jnp.ndarray
) -> tuple[EnvState, jnp.ndarray, jnp.ndarray, StepInfo]:
    """:func:`transition` with the spawn uniforms ``u = traffic_uniforms(state.level, state.t)`` (float32[3, 3])
    given: a planner stepping many copies of one state at the same ``t`` draws them once, not once per copy
    (the draw is most of a transition's cost). Any other ``u`` is a different traffic."""
    level = state.level
    a = jnp.asarray(action, jnp.int32)
    m = jnp.where(a >= 9, 4, a % 9)
    ax = (m // 3 - 1).astype(jnp.float32)
    ay = (m % 3 - 1).astype(jnp.float32)

    # 2. velocity (update_agent_velocity, L:234-240); diagonal actions hop horizontally
    rest = (state.vx == 0) & (state.vy == 0)
    vx = jnp.where(rest & (ax != 0), _MAX_SPEED * ax, state.vx)
    vy = jnp.where(rest & (ax == 0) & (ay != 0), _MAX_SPEED * ay, state.vy)
    vx, vy = _decay(vx), _decay(vy)

    # 3. move cars and logs, then the frog (no entity blocks the frog: is_blocked, B:441)
    traffic = move_traffic(state.traffic, level)
    x, y, vx, vy = _move_frog(state.x, state.y, vx, vy, ax, ay)
    y = jnp.where(vy == 0, jnp.round(y - FROG_R) + FROG_R, y)  # landing snap (module docstring)
    at_rest = (vx == 0) & (vy == 0)

    # 4. collisions with cars (any time) and the finish line (at rest)
    lane_y = road_lane_y(level)
    hit = traffic.car_alive & (jnp.abs(x - traffic.car_x) < CAR_FROG_X) & (jnp.abs(y - lane_y)[:, None] < CAR_FROG_Y)
    hit_car = jnp.any(hit)
    finish_y = level.finish_row.astype(jnp.float32) + _F(0.5)
    goal = at_rest & (jnp.abs(y - finish_y) < _FINISH_Y) & (jnp.abs(x - _F(WORLD_DIM / 2)) < _FINISH_X)

    # 5-6. erase off-screen traffic; frog out of bounds
    traffic = erase_offscreen(traffic)
    out1 = _out_of_bounds(x, y)

    # 7. spawn (against the frog's new position)
    traffic = spawn_traffic(traffic, level, u, x, y)

    # 8-10. on a log? drown on landing in water; ride the log
    wy = water_lane_y(level)
    on = traffic.log_alive & (jnp.abs(x - traffic.log_x) < _ON_LOG) & (jnp.abs(y - wy)[:, None] < _ON_LOG)
    on_lane = jnp.any(on, axis=1)
    on_log = jnp.any(on_lane)
    log_v = level.water_speed[jnp.argmax(on_lane)]
    cx, cy = jnp.trunc(x).astype(jnp.int32), jnp.trunc(y).astype(jnp.int32)  # get_obj(int(x), int(y))
    inside = (cx >= 0) & (cx < WORLD_DIM) & (cy >= 0) & (cy < WORLD_DIM)
    in_water = inside & (level.row_type[jnp.clip(cy, 0, WORLD_DIM - 1)] == WATER)
    drown = in_water & ~on_log & at_rest
    x = jnp.where(on_log, x + log_v, x)
    out2 = _out_of_bounds(x, y)

    # 12. time
    t = state.t + 1
    terminated = hit_car | goal | out1 | drown | out2
    truncated = ~terminated & (t >= params.max_episode_steps)
    done = terminated | truncated
    success = goal & ~hit_car
    reward = jnp.where(success, _F(params.goal_reward), _F(0))

    stepped = EnvState(level, x, y, vx, vy, traffic, t)
    next_state = jax.tree.map(lambda a0, b: jnp.where(done, a0, b), _start_state(level), stepped)
    return next_state, reward, done, StepInfo(terminated=terminated, truncated=truncated, success=success)


def step_with_info(
    params: LeaperParams, state: EnvState, action: jnp.ndarray
) -> tuple[jnp.ndarray, EnvState, jnp.ndarray, jnp.ndarray, StepInfo]:
    """:func:`step` plus a :class:`StepInfo` saying how the episode ended."""
    next_state, reward, done, info = transition(params, state, action)
    return observe(params, next_state), next_state, reward, done, info


def step(
    params: LeaperParams, state: EnvState, action: jnp.ndarray
) -> tuple[jnp.ndarray, EnvState, jnp.ndarray, jnp.ndarray]:
    """One time step: ``(obs, next_state, reward: float32, done: bool)``, auto-resetting on ``done``.

    On ``done`` the returned state and observation are those of :func:`reset` on the same level, while
    ``reward`` and ``done`` describe the step that ended the episode.
    """
    obs, next_state, reward, done, _ = step_with_info(params, state, action)
    return obs, next_state, reward, done
