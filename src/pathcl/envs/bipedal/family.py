"""The BipedalWalker level family: DR sampler, PATH curriculum DAG, ACCEL mutator (Appendix B.2).

A level is ``WalkerLevel(params, seed)``: the 8 terrain parameters of :mod:`.terrain` and a terrain seed.
:class:`BipedalFamily` implements the level-family protocol of :mod:`pathcl.dag`; every random draw uses
the ``numpy.random.Generator`` passed in, so a curriculum's state is its own data plus its generator.

Numbers from Table ``tab:env_parameters`` ("Environment parameter ranges and editing details of ACCEL on
BipedalWalker"), which are dcd's ``PARAM_RANGES_EASY`` / ``PARAM_MUTATIONS`` / ``PARAM_RANGES_FULL``:

==================  =========================  ==============  ============
parameter           initiated value (source)   edit size       max value
==================  =========================  ==============  ============
ground_roughness    Unif(0, 0.6)               Unif(0, 0.6)    10
pit_gap             [0, 0.8]                   0.4             [10, 10]
stump_height        [0, 0.4]                   0.2             [5, 5]
stair_height        [0, 0.4]                   0.2             [5, 5]
stair_steps         1                          1               9
==================  =========================  ==============  ============

Interval parameters are two coordinates each (low and high), so the DAG and the mutator act on 8
coordinates, as dcd's editor does.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .terrain import (
    DEFAULT_PARAMS,
    N_PARAMS,
    PARAM_MAX,
    PARAM_MIN,
    PARAM_NAMES,
    validate_params,
    validate_seed,
)

__all__ = [
    "ENV_ID",
    "MAX_EPISODE_STEPS",
    "OBS_DIM",
    "ACTION_DIM",
    "WalkerLevel",
    "BipedalFamily",
    "EASY_PARAMS",
    "EDIT_SIZES",
    "ROUGHNESS_EDIT",
    "DEFAULT_LEVEL",
    "level_from_dict",
]

#: Gymnasium id of the environment these levels are for (registered by ``import pathcl.envs.bipedal``).
ENV_ID = "pathcl/BipedalWalkerTerrain-v0"
#: Episode limit: Appendix B.2 "within the 2000 step horizon" (dcd registers the same TimeLimit).
MAX_EPISODE_STEPS = 2000
#: Gymnasium's BipedalWalker observation: hull (4) + joints and contacts (10) + 10 lidar readings.
OBS_DIM = 24
#: Its action: hip and knee torques of both legs, in [-1, 1].
ACTION_DIM = 4

#: Source / ACCEL-easy values (Table tab:env_parameters "Initiated Value"; dcd PARAM_RANGES_EASY).
#: The roughness entry is the upper end of its Unif(0, 0.6) draw; the others are fixed.
EASY_PARAMS: tuple[float, ...] = (0.6, 0.0, 0.8, 0.0, 0.4, 0.0, 0.4, 1.0)
#: Edit size per coordinate (Table tab:env_parameters "Edit Size"; dcd PARAM_MUTATIONS); roughness draws
#: its size from Unif(0, ROUGHNESS_EDIT) on every edit.
EDIT_SIZES: tuple[float, ...] = (0.6, 0.4, 0.4, 0.2, 0.2, 0.2, 0.2, 1.0)
ROUGHNESS_EDIT = 0.6
#: Seeds are drawn from [0, 2**31), like dcd's 4-byte ``rand_int_seed``, so they stay exact in any JSON.
SEED_HIGH = 2**31
_PAIRS = ((1, 2), (3, 4), (5, 6))
_ROUND = 10  # decimals kept after arithmetic: 0.2 + 0.2 + 0.2 is stored as 0.6, not 0.6000000000000001


@dataclass(frozen=True)
class WalkerLevel:
    """One BipedalWalker terrain: 8 parameters (:data:`PARAM_NAMES`) and a terrain seed.

    Construction validates and canonicalizes (``ValueError`` on bad input): ``params`` becomes a tuple of
    floats with each ``(low, high)`` pair sorted, ``seed`` a Python int in ``[0, 2**63)``. Hashable, so it
    can key buffers and sets.
    """

    params: tuple[float, ...]
    seed: int

    def __post_init__(self) -> None:
        object.__setattr__(self, "params", validate_params(self.params))
        object.__setattr__(self, "seed", validate_seed(self.seed))

    def to_dict(self) -> dict[str, Any]:
        """``{"params": [8 floats], "seed": int}`` - JSON-safe, accepted by the env's ``reset``."""
        return {"params": list(self.params), "seed": self.seed}

    @classmethod
    def from_dict(cls, data: Any) -> WalkerLevel:
        return level_from_dict(data)

    def named(self) -> dict[str, float]:
        """The parameters by name (:data:`PARAM_NAMES`)."""
        return dict(zip(PARAM_NAMES, self.params, strict=True))


#: The flat level an environment uses until it is given one (all zeros, ``stair_steps = 1``, seed 0).
DEFAULT_LEVEL = WalkerLevel(DEFAULT_PARAMS, 0)


def level_from_dict(data: Any) -> WalkerLevel:
    """Parse ``{"params": [8 numbers], "seed": int}`` (or pass a :class:`WalkerLevel` through).

    Raises:
        ValueError naming the missing / unknown key or the bad value.
    """
    if isinstance(data, WalkerLevel):
        return data
    if not isinstance(data, Mapping):
        raise ValueError(f'a level must be a dict {{"params": [{N_PARAMS} floats], "seed": int}}, got {data!r}')
    missing = {"params", "seed"} - set(data)
    unknown = set(data) - {"params", "seed"}
    if missing or unknown:
        raise ValueError(
            f'a level dict has exactly the keys "params" and "seed"; missing {sorted(missing)}, '
            f"unknown {sorted(map(str, unknown))}"
        )
    return WalkerLevel(data["params"], data["seed"])


def _canonical(values: Sequence[float], seed: int) -> WalkerLevel:
    return WalkerLevel(tuple(round(float(v), _ROUND) for v in values), seed)


class BipedalFamily:
    """BipedalWalker terrains as a level family (see :mod:`pathcl.dag`).

    Args:
        k_max: a PATH transition follows ``K ~ U{1, ..., k_max}`` edges (Appendix B.2: ``K ~ Unif{1,2,3}``).
        dr_params: ``None`` (default: DR draws the full ranges) or 8 terrain parameters that every DR draw
            (:meth:`sample_uniform`) takes, with a fresh seed. It turns DR into training on one terrain:
            the student check of the walker (``WalkerEnvConfig.dr_params``), e.g. ``(1, 0, 0, 0, 0, 0, 0, 1)``,
            Gymnasium's ``BipedalWalker-v3`` grass without obstacles. The other samplers are unchanged.

    Sampling rules (each documented where the paper leaves a choice):

    - ``sample_uniform`` (DR): every coordinate uniform on its full range (Table ``tab:env_parameters``
      max values), drawn independently and then each ``(low, high)`` pair sorted - exactly dcd's
      ``reset_random`` + ``_update_params``; ``stair_steps`` uniform on [1, 9] rounded to the nearest
      integer (dcd's ``int(round(.))``, so 1 and 9 have half the weight of 2..8); a uniform seed.
    - ``sample_source`` (PATH) and ``sample_easy`` (ACCEL's ``base_levels="easy"``): the "initiated
      values" - roughness ``Unif(0, 0.6)``, pit gap [0, 0.8], stump and stair height [0, 0.4], 1 step,
      i.e. dcd's ``BipedalWalker-Adversarial-Easy-v0`` ``reset_random`` - and a uniform seed.
    - ``sample_successor`` (PATH DAG): ``K`` edges; one edge picks a coordinate uniformly among those
      *not yet at their maximum* (so every edge changes the level) and adds its edit size, capped at the
      maximum (roughness adds ``Unif(0, 0.6)``). The seed is kept. After an edit of a pair coordinate the
      pair is re-sorted, which keeps both ends non-decreasing. A sink is a level with every coordinate at
      its maximum; a transition stops early there.
    - ``mutate`` (ACCEL, one edit; the curriculum applies ``num_edits = 3``): a uniform coordinate moves by
      ``-1``, ``0`` or ``+1`` (uniform) times its edit size, clipped to its range, then a new seed. Editing
      one end of a sorted pair and re-sorting has the same distribution as dcd's edit of its unsorted
      vector.
    """

    param_names: tuple[str, ...] = PARAM_NAMES
    param_min: tuple[float, ...] = PARAM_MIN
    param_max: tuple[float, ...] = PARAM_MAX

    def __init__(self, k_max: int = 3, dr_params: Sequence[float] | None = None):
        if isinstance(k_max, bool) or int(k_max) != k_max or k_max < 1:
            raise ValueError(f"k_max must be an integer >= 1, got {k_max!r}")
        self.k_max = int(k_max)
        self.dr_params = None if dr_params is None else validate_params(dr_params)

    # --- helpers ------------------------------------------------------------------------------------
    @staticmethod
    def _seed(rng: np.random.Generator) -> int:
        return int(rng.integers(0, SEED_HIGH))

    @staticmethod
    def _edit_size(j: int, rng: np.random.Generator) -> float:
        return float(rng.uniform(0.0, ROUGHNESS_EDIT)) if j == 0 else EDIT_SIZES[j]

    @staticmethod
    def _open_coordinates(level: WalkerLevel) -> list[int]:
        return [j for j in range(N_PARAMS) if level.params[j] < PARAM_MAX[j]]

    # --- level-family protocol ----------------------------------------------------------------------
    def sample_easy(self, rng: np.random.Generator) -> WalkerLevel:
        """An ACCEL starting level (dcd ``base_levels="easy"``): the table's initiated values."""
        params = list(EASY_PARAMS)
        params[0] = float(rng.uniform(0.0, EASY_PARAMS[0]))
        return _canonical(params, self._seed(rng))

    def sample_source(self, rng: np.random.Generator) -> WalkerLevel:
        """A PATH source: the initiated values with a fresh seed (same law as :meth:`sample_easy`)."""
        return self.sample_easy(rng)

    def is_sink(self, level: WalkerLevel) -> bool:
        """Every coordinate at its maximum (roughness 10, pit [10, 10], stump and stairs [5, 5], 9 steps)."""
        return not self._open_coordinates(level)

    def one_edge(self, level: WalkerLevel, rng: np.random.Generator) -> WalkerLevel:
        """Follow one uniformly chosen outgoing DAG edge (``ValueError`` at a sink)."""
        open_coords = self._open_coordinates(level)
        if not open_coords:
            raise ValueError(f"level {level.params} is the sink: every parameter is at its maximum")
        j = open_coords[int(rng.integers(len(open_coords)))]
        params = list(level.params)
        params[j] = min(params[j] + self._edit_size(j, rng), PARAM_MAX[j])
        return _canonical(params, level.seed)

    def sample_successor(self, level: WalkerLevel, rng: np.random.Generator) -> WalkerLevel:
        """``K ~ U{1..k_max}`` successive :meth:`one_edge` steps (stops early at the sink); same seed."""
        if self.is_sink(level):
            raise ValueError(f"level {level.params} is the sink: it has no successor")
        k = int(rng.integers(1, self.k_max + 1))
        for _ in range(k):
            if self.is_sink(level):
                break
            level = self.one_edge(level, rng)
        return level

    def sample_uniform(self, rng: np.random.Generator) -> WalkerLevel:
        """A DR level: uniform over the full ranges (pairs sorted, steps rounded), uniform seed; with
        ``dr_params``, those parameters and a uniform seed."""
        if self.dr_params is not None:
            return WalkerLevel(self.dr_params, self._seed(rng))
        values = rng.uniform(np.asarray(PARAM_MIN), np.asarray(PARAM_MAX))
        values[7] = np.rint(values[7])
        return _canonical(values.tolist(), self._seed(rng))

    def mutate(self, level: WalkerLevel, rng: np.random.Generator, num_edits: int = 1) -> WalkerLevel:
        """ACCEL edits (default one): a uniform coordinate moves by ``{-1, 0, +1}`` edit sizes, clipped
        to its range; the result gets a new seed."""
        params = list(level.params)
        for _ in range(int(num_edits)):
            j = int(rng.integers(N_PARAMS))
            direction = int(rng.integers(-1, 2))
            params[j] = float(np.clip(params[j] + direction * self._edit_size(j, rng), PARAM_MIN[j], PARAM_MAX[j]))
            for lo, hi in _PAIRS:  # keep pairs sorted between edits, as the next edit reads the sorted form
                if params[lo] > params[hi]:
                    params[lo], params[hi] = params[hi], params[lo]
        return _canonical(params, self._seed(rng))

    def encode(self, level: WalkerLevel) -> dict[str, Any]:
        """``{"params": [8 floats], "seed": int}`` (JSON-safe)."""
        return level.to_dict()

    def decode(self, data: Any) -> WalkerLevel:
        """Inverse of :meth:`encode`; ``ValueError`` on a malformed or out-of-range level."""
        return level_from_dict(data)

    def complexity(self, level: WalkerLevel) -> dict[str, float]:
        """The 8 terrain parameters by name (what the paper's radar plots and complexity curves show)."""
        return level.named()

    # --- batching for vector environments -----------------------------------------------------------
    def stack(self, levels: Iterable[WalkerLevel]) -> list[dict[str, Any]]:
        """One level dict per vector-env worker, for ``env.reset(options={"level": d})`` or
        ``vector_env.set_attr("level", dicts)``."""
        return [self.encode(level) for level in levels]
