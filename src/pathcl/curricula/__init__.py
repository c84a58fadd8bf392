"""Curricula over a level family: PATH, PATH:Random, PATH:Active, DR, PLR, Robust PLR and ACCEL.

All share one interface (:class:`~pathcl.curricula.base.Curriculum`)::

    cur = make_curriculum("path", family, batch_size=32, seed=0, **paper_hparams("minigrid", "path"))
    batch = cur.sample()                       # batch.levels, batch.slots, batch.train
    ...                                        # roll out batch.levels, update the policy if batch.train
    cur.update(batch, returns=R, scores=S, episodes=K)   # per-slot numpy arrays of length B

``paper_hparams(column, curriculum, batch_size=, updates=)`` gives the paper's hyperparameters of one curriculum
hyperparameter column (:mod:`pathcl.curricula.columns`), scaled to a budget (:mod:`pathcl.curricula.budget`;
``updates`` counts curriculum updates, which :func:`curriculum_updates` gives for per-rollout and per-episode
switching).

Workers that finish their levels at different times (per-episode switching in :mod:`pathcl.integrations`) use
partial updates: ``cur.sample(overlap=True)`` while earlier batches still run, and ``cur.update(batch, ...,
mask=M)`` for the slots where ``M`` is True (:class:`~pathcl.curricula.base.Curriculum` says what each curriculum
does with them).

This package imports numpy only: any trainer (JAX, PyTorch, SB3, RLlib) can drive it.
"""

from __future__ import annotations

import inspect
from typing import Any

from pathcl.curricula.base import NOT_IN_BUFFER, Batch, Curriculum, CurriculumWarning
from pathcl.curricula.budget import curriculum_updates
from pathcl.curricula.columns import COLUMNS, paper_hparams, register_column
from pathcl.curricula.dr import DomainRandomization
from pathcl.curricula.path import PathActive, PathCurriculum, PathRandom
from pathcl.curricula.plr import ACCEL, PLR, RobustPLR
from pathcl.dag import LevelFamily

#: The name table: each curriculum under its class's ``name``, PATH's family first (the order ``pathcl train
#: --curriculum``, the sweeps and the errors list them).
CURRICULA: dict[str, type[Curriculum]] = {
    cls.name: cls for cls in (PathCurriculum, PathRandom, PathActive, DomainRandomization, PLR, RobustPLR, ACCEL)
}
#: PATH and its two phases run alone: one state format, so a run of one can start from another's checkpoint.
PATH_FAMILY: tuple[str, ...] = tuple(name for name, cls in CURRICULA.items() if issubclass(cls, PathCurriculum))
#: All seven in the paper's order, as its tables and plots (and the simulation and overhead figures) list them: the
#: baselines, then PATH:Random, PATH:Active and PATH.
NAMES: tuple[str, ...] = (*(n for n in CURRICULA if n not in PATH_FAMILY), *PATH_FAMILY[1:], PATH_FAMILY[0])


def hyperparameters(name: str) -> dict[str, Any]:
    """The keyword hyperparameters of curriculum ``name`` and their defaults."""
    cls = _lookup(name)
    names: dict[str, Any] = {}
    for klass in reversed(cls.__mro__):
        if "__init__" not in vars(klass):
            continue
        for p in inspect.signature(klass.__init__).parameters.values():
            if p.kind is p.KEYWORD_ONLY:
                names[p.name] = p.default
    return names


def check_curriculum(name: Any) -> str:
    """``name`` if it names a curriculum (:data:`CURRICULA`); else the one ValueError every layer raises for it."""
    if not isinstance(name, str) or name not in CURRICULA:
        raise ValueError(f"unknown curriculum {name!r}; choose one of {', '.join(CURRICULA)}")
    return name


def _lookup(name: str) -> type[Curriculum]:
    return CURRICULA[check_curriculum(name)]


def make_curriculum(name: str, family: LevelFamily, *, batch_size: int, seed: int = 0,
                    **hparams: Any) -> Curriculum:
    """Build curriculum ``name`` over ``family`` for ``batch_size`` workers.

    Raises ValueError for an unknown name, an unknown hyperparameter or a bad value (the message names
    the parameter and what is allowed).
    """
    cls = _lookup(name)
    allowed = hyperparameters(name)
    unknown = sorted(set(hparams) - set(allowed))
    if unknown:
        raise ValueError(f"unknown hyperparameter(s) {', '.join(unknown)} for curriculum {name!r}; "
                         f"allowed: {', '.join(allowed) or 'none'}")
    return cls(family, batch_size, seed, **hparams)


__all__ = [
    "ACCEL", "PLR", "Batch", "COLUMNS", "CURRICULA", "Curriculum", "CurriculumWarning", "DomainRandomization",
    "NAMES", "NOT_IN_BUFFER", "PATH_FAMILY", "PathActive", "PathCurriculum", "PathRandom", "RobustPLR",
    "hyperparameters", "make_curriculum", "paper_hparams", "register_column", "check_curriculum",
    "curriculum_updates",
]
