"""BipedalWalker test suites and metrics (Section 4.2; Appendix C.2 robustness / generalization tests).

A suite is data: each :class:`EvalTerrain` names a Gymnasium id, a reset seed and (for our parameterized
env) a :class:`WalkerLevel`, so an evaluator - any trainer, any process - makes one env per
:class:`EvalClass` and resets it once per terrain::

    for cls in robustness_suite().values():
        env = cls.make_env()
        for terrain in cls:
            obs, info = terrain.reset(env)
            ...  # one deterministic episode

Metrics: returns are min-max normalized from [-100, 300] to [0, 1] (Figure ``fig:bw_robust_statistics``);
a terrain is solved when the return is at least 230 (Appendix B.2).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .family import ENV_ID, WalkerLevel
from .terrain import PARAM_MAX, params_from_exact

__all__ = [
    "EvalTerrain",
    "EvalClass",
    "ROBUSTNESS_CLASSES",
    "ROBUSTNESS_PARAMS",
    "BASIC_ID",
    "HARDCORE_ID",
    "GENERALIZATION_UPPER",
    "SOLVABLE_UPPER",
    "EXACT_AXES",
    "RETURN_MIN",
    "RETURN_MAX",
    "SOLVED_THRESHOLD",
    "robustness_suite",
    "generalization_suite",
    "solvable_subspace_suite",
    "normalize_return",
    "solved",
    "solved_rate",
]

BASIC_ID = "BipedalWalker-v3"  # Gymnasium's stock env (registered TimeLimit: 1600 steps)
HARDCORE_ID = "BipedalWalkerHardcore-v3"  # Gymnasium's stock hardcore env (TimeLimit: 2000 steps)

#: The four fixed ACCEL classes (Appendix C.2; dcd ``BipedalWalker-Med-*-v0``), as 8-vectors in
#: :data:`~pathcl.envs.bipedal.terrain.PARAM_NAMES` order. Ground roughness is 0 except in Roughness,
#: as dcd's test configs default it to 0.
ROBUSTNESS_PARAMS: dict[str, tuple[float, ...]] = {
    "Stairs": (0.0, 0.0, 0.0, 0.0, 0.0, 2.0, 2.0, 5.0),  # stair height [2, 2], 5 steps
    "PitGap": (0.0, 5.0, 5.0, 0.0, 0.0, 0.0, 0.0, 1.0),  # pit gap [5, 5]
    "Stump": (0.0, 0.0, 0.0, 2.0, 2.0, 0.0, 0.0, 1.0),  # stump height [2, 2]
    "Roughness": (5.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0),  # ground roughness 5
}
ROBUSTNESS_CLASSES: tuple[str, ...] = ("Basic", "Hardcore", "Stairs", "PitGap", "Stump", "Roughness")

#: Axes of the "exact" 5-dim terrains (radar-plot order): each interval collapsed to one value.
EXACT_AXES: tuple[str, ...] = ("roughness", "pit_gap", "stump_height", "stair_height", "stair_steps")
_EXACT_LOWER = (0.0, 0.0, 0.0, 0.0, 1.0)
#: Full space of the generalization test: upper limits [10, 10, 5, 5, 9] (Appendix "Solvable Subspace").
GENERALIZATION_UPPER: tuple[float, ...] = (10.0, 10.0, 5.0, 5.0, 9.0)
#: The cropped "solvable subspace": upper limits [6, 6, 3, 3, 6] on the same axes (Table tab:bw_cropped).
SOLVABLE_UPPER: tuple[float, ...] = (6.0, 6.0, 3.0, 3.0, 6.0)

RETURN_MIN, RETURN_MAX = -100.0, 300.0  # min-max normalization range (Figure fig:bw_robust_statistics)
SOLVED_THRESHOLD = 230.0  # Appendix B.2: "solved if the policy achieves a return of at least 230"

_SEED_HIGH = 2**31


@dataclass(frozen=True)
class EvalTerrain:
    """One test terrain: reset ``env_id`` with ``seed`` (and ``level``, for the parameterized env).

    For Gymnasium's stock envs (``level is None``) the reset seed fixes the terrain; for
    ``pathcl/BipedalWalkerTerrain-v0`` the level's seed fixes the terrain and the reset seed (the same
    number) fixes the walker's initial push, so every evaluation of a terrain is identical.
    """

    suite: str
    name: str
    index: int
    env_id: str
    seed: int
    level: WalkerLevel | None = None

    @property
    def params(self) -> tuple[float, ...] | None:
        return None if self.level is None else self.level.params

    def reset_kwargs(self) -> dict[str, Any]:
        """Keyword arguments for ``env.reset`` (``seed`` and, if any, ``options={"level": ...}``)."""
        if self.level is None:
            return {"seed": self.seed}
        return {"seed": self.seed, "options": {"level": self.level.to_dict()}}

    def reset(self, env: Any) -> tuple[Any, dict]:
        """``env.reset(**self.reset_kwargs())`` - put ``env`` (made for ``env_id``) on this terrain."""
        return env.reset(**self.reset_kwargs())

    def make_env(self, **kwargs: Any) -> Any:
        """``gymnasium.make(env_id, **kwargs)``, e.g. ``render_mode="rgb_array"``."""
        return _make(self.env_id, **kwargs)

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe description for result files."""
        return {
            "suite": self.suite,
            "name": self.name,
            "index": self.index,
            "env_id": self.env_id,
            "seed": self.seed,
            "level": None if self.level is None else self.level.to_dict(),
        }


@dataclass(frozen=True)
class EvalClass:
    """A named group of terrains that share one environment id (one env can serve all of them)."""

    name: str
    env_id: str
    terrains: tuple[EvalTerrain, ...] = field(repr=False)

    def make_env(self, **kwargs: Any) -> Any:
        """``gymnasium.make(env_id, **kwargs)``; Gymnasium's registered time limit unless overridden."""
        return _make(self.env_id, **kwargs)

    def __len__(self) -> int:
        return len(self.terrains)

    def __iter__(self) -> Iterator[EvalTerrain]:
        return iter(self.terrains)

    def __getitem__(self, i: int) -> EvalTerrain:
        return self.terrains[i]


def _make(env_id: str, **kwargs: Any) -> Any:
    import gymnasium

    from . import register

    register()  # our id is registered on package import; this makes a bare suites import safe too
    return gymnasium.make(env_id, **kwargs)


def _check_count(name: str, n: int) -> int:
    if isinstance(n, bool) or int(n) != n or n < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {n!r}")
    return int(n)


def robustness_suite(n_per_class: int = 128, seed: int = 0) -> dict[str, EvalClass]:
    """The six robustness classes of Appendix C.2, ``n_per_class`` fixed terrains each.

    ``Basic`` and ``Hardcore`` are Gymnasium's ``BipedalWalker-v3`` / ``BipedalWalkerHardcore-v3``;
    ``Stairs`` (stair height [2, 2], 5 steps), ``PitGap`` ([5, 5]), ``Stump`` ([2, 2]) and ``Roughness``
    (5) are levels of ``pathcl/BipedalWalkerTerrain-v0`` (:data:`ROBUSTNESS_PARAMS`).

    Args:
        n_per_class: terrains per class (paper: 128).
        seed: picks the ``n_per_class`` distinct terrain seeds of each class (default 0: the fixed set).

    Returns:
        ``{name: EvalClass}`` in the order Basic, Hardcore, Stairs, PitGap, Stump, Roughness.
    """
    n = _check_count("n_per_class", n_per_class)
    rng = np.random.default_rng(seed)
    out: dict[str, EvalClass] = {}
    for name in ROBUSTNESS_CLASSES:
        seeds = rng.choice(_SEED_HIGH, size=n, replace=False).tolist()
        if name in ROBUSTNESS_PARAMS:
            env_id, params = ENV_ID, ROBUSTNESS_PARAMS[name]
        else:
            env_id, params = (BASIC_ID if name == "Basic" else HARDCORE_ID), None
        terrains = tuple(
            EvalTerrain(
                suite="robustness",
                name=name,
                index=i,
                env_id=env_id,
                seed=s,
                level=None if params is None else WalkerLevel(params, s),
            )
            for i, s in enumerate(seeds)
        )
        out[name] = EvalClass(name=name, env_id=env_id, terrains=terrains)
    return out


def _exact_suite(suite: str, n: int, seed: int, upper: Sequence[float]) -> EvalClass:
    n = _check_count("n", n)
    upper = tuple(float(u) for u in upper)
    full = (PARAM_MAX[0], PARAM_MAX[2], PARAM_MAX[4], PARAM_MAX[6], PARAM_MAX[7])
    if len(upper) != len(EXACT_AXES) or any(
        not lo <= u <= hi for lo, u, hi in zip(_EXACT_LOWER, upper, full, strict=True)
    ):
        raise ValueError(
            f"upper must give {len(EXACT_AXES)} limits {EXACT_AXES} within the full ranges {full}, got {upper}"
        )
    rng = np.random.default_rng(seed)
    values = rng.uniform(np.asarray(_EXACT_LOWER), np.asarray(upper), size=(n, len(EXACT_AXES)))
    seeds = rng.integers(0, _SEED_HIGH, size=n).tolist()
    terrains = tuple(
        EvalTerrain(
            suite=suite,
            name=suite,
            index=i,
            env_id=ENV_ID,
            seed=s,
            level=WalkerLevel(params_from_exact(*row), s),
        )
        for i, (row, s) in enumerate(zip(values.tolist(), seeds, strict=True))
    )
    return EvalClass(name=suite, env_id=ENV_ID, terrains=terrains)


def generalization_suite(n: int = 1000, seed: int = 0, upper: Sequence[float] = GENERALIZATION_UPPER) -> EvalClass:
    """``n`` fixed terrains drawn from the continuous full ranges (Appendix C.2 "Generalization Test").

    Each terrain is an exact 5-vector (roughness, pit gap, stump height, stair height, steps) - intervals
    collapsed to one value, "without one input of intervals" - drawn uniformly on ``[0, upper]``
    (steps on ``[1, upper]``, rounded to an integer as dcd does) and paired with a random seed.

    Args:
        n: number of terrains (paper: 1000).
        seed: the draw (default 0: the fixed test set).
        upper: upper limits on the 5 axes; default the full space ``[10, 10, 5, 5, 9]``.
    """
    return _exact_suite("generalization", n, seed, upper)


def solvable_subspace_suite(n: int = 1000, seed: int = 0, upper: Sequence[float] = SOLVABLE_UPPER) -> EvalClass:
    """The cropped generalization test: upper limits ``[6, 6, 3, 3, 6]`` on (roughness, gap, stump,
    stairs height, steps) (Appendix "BipedalWalker Generalization in the Solvable Subspace")."""
    return _exact_suite("solvable_subspace", n, seed, upper)


def normalize_return(returns: Any, low: float = RETURN_MIN, high: float = RETURN_MAX, clip: bool = True):
    """Min-max normalize episode returns from ``[low, high]`` (default [-100, 300]) to [0, 1].

    With ``clip`` (default) values are clipped into [0, 1] (a perfect run can score slightly above 300).
    Returns a float for a scalar input, else an array.
    """
    out = (np.asarray(returns, dtype=np.float64) - low) / (high - low)
    if clip:
        out = np.clip(out, 0.0, 1.0)
    return float(out) if out.ndim == 0 else out


def solved(returns: Any, threshold: float = SOLVED_THRESHOLD):
    """``return >= threshold`` (default 230, Appendix B.2); bool for a scalar, else a bool array."""
    out = np.asarray(returns, dtype=np.float64) >= threshold
    return bool(out) if out.ndim == 0 else out


def solved_rate(returns: Any, threshold: float = SOLVED_THRESHOLD) -> float:
    """Fraction of terrains with ``return >= threshold``."""
    arr = np.asarray(returns, dtype=np.float64).ravel()
    if arr.size == 0:
        raise ValueError("solved_rate needs at least one return")
    return float(np.mean(arr >= threshold))
