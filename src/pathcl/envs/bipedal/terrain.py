"""Terrain of the parameterized BipedalWalker (POET / ACCEL), as plain numpy data.

A terrain is fixed by ``theta`` - eight numbers (Table ``tab:env_parameters``, Appendix B.2) - and an integer
seed. The generator follows POET's ``BipedalWalkerCustom`` as used by ACCEL
(``facebookresearch/dcd:envs/bipedalwalker``), reimplemented here without Box2D so that terrains can be generated,
compared and drawn cheaply; :mod:`pathcl.envs.bipedal.env` turns the result into Box2D bodies.

Parameter vector (index: name, full range; pairs are ``[low, high]`` intervals sampled per obstacle):

====  ===================  ===========  =====================================================
 0    ground_roughness     [0, 10]      scales the random slope changes of the grass
 1-2  pit_gap low/high     [0, 10]      pit width is ``1 + U(low, high)`` terrain steps
 3-4  stump_height low/hi  [0, 5]       stump height ``U(low, high)`` terrain steps (width 1)
 5-6  stair_height low/hi  [0, 5]       step height ``U(low, high)`` terrain steps (width 4)
 7    stair_steps          [1, 9]       integer; a staircase has ``U{0, ..., steps-1}`` steps
====  ===================  ===========  =====================================================

Faithful to dcd (documented because it is surprising):

- an obstacle type is switched off when its interval's high end is below a threshold: stumps if
  ``stump_height_high < 0.2``, pits if ``pit_gap_high < 0.8``, stairs if ``stair_height_high < 0.2``
  (dcd ``BipedalWalkerAdversarialEnv.get_config``);
- the number of steps of one staircase is ``randint(stair_steps)``, i.e. uniform on ``{0, ..., steps-1}``,
  so ``stair_steps = 1`` gives flat "staircases" (dcd passes ``stair_steps=[k]`` to ``randint``);
- the ground's slope noise is multiplied by ``ground_roughness``: roughness 0 is perfectly flat, and
  Gymnasium's ``BipedalWalker-v3`` grass corresponds to roughness 1;
- a ``(low, high)`` pair given in the wrong order is sorted, as dcd's ``_update_params`` does.

All randomness comes from ``numpy.random.default_rng(seed)``, private to one terrain: the same
``(theta, seed)`` always gives the same terrain, whatever else the environment draws.

This module depends on numpy only.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from numbers import Integral, Real

import numpy as np

__all__ = [
    "PARAM_NAMES",
    "PARAM_MIN",
    "PARAM_MAX",
    "DEFAULT_PARAMS",
    "STUMP_MIN_HIGH",
    "PIT_MIN_HIGH",
    "STAIR_MIN_HIGH",
    "SEED_MAX",
    "TerrainConfig",
    "Obstacle",
    "Terrain",
    "validate_params",
    "validate_seed",
    "params_from_exact",
    "generate_terrain",
]

# --- geometry shared with gymnasium.envs.box2d.bipedal_walker (tests check they agree) ----------------
SCALE = 30.0
TERRAIN_STEP = 14 / SCALE  # metres per terrain step
TERRAIN_LENGTH = 200  # terrain steps
TERRAIN_HEIGHT = 400 / SCALE / 4  # metres: the start height of the ground
TERRAIN_GRASS = 10  # grass stretches between obstacles last U{5, ..., 9} steps
TERRAIN_STARTPAD = 20  # flat steps under the walker's start

# --- the parameter space (Table tab:env_parameters "Max Value"; dcd PARAM_RANGES_FULL) -----------------
PARAM_NAMES: tuple[str, ...] = (
    "ground_roughness",
    "pit_gap_low",
    "pit_gap_high",
    "stump_height_low",
    "stump_height_high",
    "stair_height_low",
    "stair_height_high",
    "stair_steps",
)
PARAM_MIN: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)
PARAM_MAX: tuple[float, ...] = (10.0, 10.0, 10.0, 5.0, 5.0, 5.0, 5.0, 9.0)
N_PARAMS = len(PARAM_NAMES)
#: The flat default level: no roughness, no obstacles, ``stair_steps = 1``.
DEFAULT_PARAMS: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)
_PAIRS = ((1, 2), (3, 4), (5, 6))  # (low, high) indices of the interval parameters
_STEPS = 7

# --- obstacle switches (dcd get_config): an obstacle exists only if its interval's high end reaches these
STUMP_MIN_HIGH = 0.2
PIT_MIN_HIGH = 0.8
STAIR_MIN_HIGH = 0.2

# --- fixed obstacle shapes in dcd's ACCEL env (randint(1, 2) == 1, randint(0, 1) == 0, randint(4, 5) == 4)
STUMP_WIDTH = 1  # terrain steps
STAIR_WIDTH = 4  # terrain steps per stair step
PIT_DEPTH = 4  # terrain steps
# Box2D cannot build a polygon thinner than its weld tolerance (0.5 * b2_linearSlop = 2.5 mm); dcd skips
# stairs below this height (STAIR_HEIGHT_EPS) and we skip stumps below it too, instead of dcd's re-seeding.
MIN_BLOCK_HEIGHT = 1e-2  # terrain steps (4.7 mm)

SEED_MAX = 2**63 - 1
_TOL = 1e-9  # float noise tolerated at the range ends (then clipped)

GRASS, STUMP, STAIRS, PIT = "grass", "stump", "stairs", "pit"


def validate_seed(seed: object) -> int:
    """A terrain seed as a Python int in ``[0, 2**63 - 1]``; ``ValueError`` otherwise."""
    if isinstance(seed, bool) or not isinstance(seed, Integral):
        raise ValueError(f"level seed must be an integer in [0, {SEED_MAX}], got {seed!r}")
    seed = int(seed)
    if not 0 <= seed <= SEED_MAX:
        raise ValueError(f"level seed must be an integer in [0, {SEED_MAX}], got {seed}")
    return seed


def validate_params(params: object) -> tuple[float, ...]:
    """Check a parameter vector and return its canonical form.

    Args:
        params: 8 real numbers in the order of :data:`PARAM_NAMES`, each inside
            ``[PARAM_MIN[i], PARAM_MAX[i]]``; ``stair_steps`` an integer in [1, 9].

    Returns:
        A tuple of 8 Python floats with each ``(low, high)`` pair sorted (as dcd does) and values within
        1e-9 of a range end clipped onto it.

    Raises:
        ValueError naming the offending parameter and its allowed range.
    """
    if isinstance(params, str | bytes) or not isinstance(params, Sequence | np.ndarray):
        raise ValueError(f"level params must be a sequence of {N_PARAMS} numbers {PARAM_NAMES}, got {params!r}")
    values = list(params)
    if len(values) != N_PARAMS:
        raise ValueError(f"level params must have {N_PARAMS} numbers {PARAM_NAMES}, got {len(values)}: {values!r}")
    out: list[float] = []
    for name, v, lo, hi in zip(PARAM_NAMES, values, PARAM_MIN, PARAM_MAX, strict=True):
        if isinstance(v, bool) or not isinstance(v, Real) or not math.isfinite(float(v)):
            raise ValueError(f"level param {name} must be a finite number in [{lo:g}, {hi:g}], got {v!r}")
        f = float(v)
        if not lo - _TOL <= f <= hi + _TOL:
            raise ValueError(f"level param {name} must be in [{lo:g}, {hi:g}], got {f!r}")
        out.append(min(max(f, lo), hi))
    steps = out[_STEPS]
    if abs(steps - round(steps)) > 1e-6:
        raise ValueError(f"level param stair_steps must be an integer in [1, 9], got {steps!r}")
    out[_STEPS] = float(round(steps))
    for i, j in _PAIRS:
        if out[i] > out[j]:
            out[i], out[j] = out[j], out[i]
    return tuple(out)


def params_from_exact(
    roughness: float, pit_gap: float, stump_height: float, stair_height: float, stair_steps: float
) -> tuple[float, ...]:
    """The 8-vector of an "exact" terrain: each interval collapsed to one value (low == high).

    The generalization tests (Appendix C.2) draw such 5-dimensional vectors, in the radar-plot order
    ``(roughness, gap, stump, stairs height, steps)``. ``stair_steps`` is rounded to the nearest integer,
    as dcd's ``int(round(.))``.
    """
    steps = float(np.rint(stair_steps))
    return validate_params((roughness, pit_gap, pit_gap, stump_height, stump_height, stair_height, stair_height, steps))


@dataclass(frozen=True)
class TerrainConfig:
    """The obstacle settings a parameter vector resolves to (``None``: that obstacle type is off).

    Intervals are in terrain steps (1 step = 14/30 m); see the module docstring for the thresholds.
    """

    roughness: float
    pit_gap: tuple[float, float] | None
    stump_height: tuple[float, float] | None
    stair_height: tuple[float, float] | None
    stair_steps: int

    @classmethod
    def from_params(cls, params: Sequence[float]) -> TerrainConfig:
        p = validate_params(params)
        return cls(
            roughness=p[0],
            pit_gap=(p[1], p[2]) if p[2] >= PIT_MIN_HIGH else None,
            stump_height=(p[3], p[4]) if p[4] >= STUMP_MIN_HIGH else None,
            stair_height=(p[5], p[6]) if p[6] >= STAIR_MIN_HIGH else None,
            stair_steps=int(p[_STEPS]),
        )

    @property
    def obstacle_kinds(self) -> tuple[str, ...]:
        """Enabled obstacle types, in dcd's state order (stump, stairs, pit); one is drawn uniformly."""
        kinds = []
        if self.stump_height is not None:
            kinds.append(STUMP)
        if self.stair_height is not None:
            kinds.append(STAIRS)
        if self.pit_gap is not None:
            kinds.append(PIT)
        return tuple(kinds)


@dataclass(frozen=True)
class Obstacle:
    """One solid block: a pit wall, a stump or a stair step; ``vertices`` are 4 ``(x, y)`` in metres."""

    kind: str
    vertices: tuple[tuple[float, float], ...]


@dataclass(frozen=True)
class Terrain:
    """A generated terrain.

    Attributes:
        x, y: the ground polyline, ``TERRAIN_LENGTH`` points in metres (read-only arrays).
        obstacles: solid blocks on top of / under the polyline, in generation order.
        config: the resolved obstacle settings.
        params, seed: what it was generated from (canonical form).
    """

    x: np.ndarray
    y: np.ndarray
    obstacles: tuple[Obstacle, ...]
    config: TerrainConfig
    params: tuple[float, ...]
    seed: int

    @property
    def hardcore(self) -> bool:
        """Whether any obstacle type is enabled (Gymnasium's flag of the same name)."""
        return bool(self.config.obstacle_kinds)

    def count(self, kind: str) -> int:
        """Number of blocks of ``kind`` (``"pit"`` counts 2 walls per pit)."""
        return sum(1 for o in self.obstacles if o.kind == kind)

    def same_as(self, other: Terrain) -> bool:
        """Exact equality of the polyline and every block."""
        return np.array_equal(self.x, other.x) and np.array_equal(self.y, other.y) and self.obstacles == other.obstacles


def _box(x0: float, x1: float, y0: float, y1: float) -> tuple[tuple[float, float], ...]:
    """The 4 corners of an axis-aligned block, counter-clockwise from the lower left (Box2D winding)."""
    return ((x0, y0), (x1, y0), (x1, y1), (x0, y1))


def generate_terrain(params: Sequence[float], seed: int) -> Terrain:
    """Generate the terrain of ``(params, seed)`` (deterministic; see the module docstring).

    The walk goes left to right over ``TERRAIN_LENGTH`` points in a small state machine: after the start
    pad, grass alternates with obstacles. Each stretch lasts a random number of steps (``counter``); when
    it runs out, grass is followed by a uniformly chosen enabled obstacle and an obstacle by grass. On
    the step an obstacle starts (``entering``) its blocks are laid down; while it lasts, the polyline
    follows it (down into a pit, up/down a staircase, flat beside a stump).
    """
    config = TerrainConfig.from_params(params)
    seed = validate_seed(seed)
    rng = np.random.default_rng(seed)
    kinds = config.obstacle_kinds
    step = TERRAIN_STEP

    xs = [i * step for i in range(TERRAIN_LENGTH)]
    ys: list[float] = []
    blocks: list[Obstacle] = []

    state, entering = GRASS, False
    counter = TERRAIN_STARTPAD
    y, velocity = TERRAIN_HEIGHT, 0.0
    base_y = y  # ground height where the current obstacle began
    pit_overhang = 0.0  # how far (steps) the last pit point must move left onto the far wall
    stair_h, stair_dir, stair_n = 0.0, 1, 0

    for i in range(TERRAIN_LENGTH):
        x = xs[i]
        if state == GRASS:
            if not entering:
                # A damped random walk in the slope, pulled back towards the start height.
                velocity = 0.8 * velocity + 0.01 * float(np.sign(TERRAIN_HEIGHT - y))
                if i > TERRAIN_STARTPAD:
                    velocity += rng.uniform(-1.0, 1.0) / SCALE
                y += config.roughness * velocity
        elif state == PIT:
            if entering:
                width = 1.0 + rng.uniform(*config.pit_gap)  # steps between the two walls' left edges
                counter = math.ceil(width)
                pit_overhang = counter - width
                wall = _box(x, x + step, y - PIT_DEPTH * step, y)
                blocks.append(Obstacle(PIT, wall))
                blocks.append(Obstacle(PIT, tuple((px + width * step, py) for px, py in wall)))
                counter += 2
                base_y = y
            else:
                y = base_y - PIT_DEPTH * step if counter > 1 else base_y
                if counter == 1:
                    # The ground comes back up at the far wall's right edge, not on the step grid.
                    xs[i] -= pit_overhang * step
        elif state == STUMP:
            if entering:
                height = rng.uniform(*config.stump_height)
                if height > MIN_BLOCK_HEIGHT:
                    blocks.append(Obstacle(STUMP, _box(x, x + STUMP_WIDTH * step, y, y + height * step)))
                # The stump stretch keeps the counter drawn for it: flat ground next to the stump.
        elif state == STAIRS:
            if entering:
                stair_h = rng.uniform(*config.stair_height)
                stair_dir = 1 if rng.random() > 0.5 else -1
                stair_n = int(rng.integers(0, config.stair_steps))  # dcd: randint(stair_steps)
                base_y = y
                if stair_h > MIN_BLOCK_HEIGHT:
                    for s in range(stair_n):
                        top = y + s * stair_h * stair_dir * step
                        x0 = x + s * STAIR_WIDTH * step
                        blocks.append(Obstacle(STAIRS, _box(x0, x0 + STAIR_WIDTH * step, top - stair_h * step, top)))
                    counter = stair_n * STAIR_WIDTH + 1
            else:
                k = (stair_n * STAIR_WIDTH - counter) // STAIR_WIDTH  # index of the step under this point
                drop = stair_h if stair_dir == -1 else 0.0
                y = base_y + (k * stair_h * stair_dir - drop) * step
        entering = False
        ys.append(y)
        counter -= 1
        if counter == 0:
            counter = int(rng.integers(TERRAIN_GRASS // 2, TERRAIN_GRASS))
            if state == GRASS and kinds:
                state = kinds[int(rng.integers(len(kinds)))]
            else:
                state = GRASS
            entering = True

    x_arr = np.asarray(xs, dtype=np.float64)
    y_arr = np.asarray(ys, dtype=np.float64)
    x_arr.flags.writeable = False
    y_arr.flags.writeable = False
    return Terrain(
        x=x_arr,
        y=y_arr,
        obstacles=tuple(blocks),
        config=config,
        params=validate_params(params),
        seed=seed,
    )
