"""Evaluation suites: the 10 dcd robustness layouts and the uniform generalization test set.

The robustness layouts (Appendix "Robustness Test", from Jiang et al. 2022 / dcd ``envs/multigrid/maze.py``)
are read from the packaged ``data/maze_robustness_suite.json``; each keeps its dcd start, goal,
direction (right) and ``max_steps`` (450 = 2 * 15 * 15, dcd's default for these envs).
"""

from __future__ import annotations

import json
from functools import cache
from importlib import resources
from typing import Any

import numpy as np

from .family import MazeFamily
from .level import MazeLevel

__all__ = ["robustness_layouts", "small_corridor_variants", "generalization_layouts"]

_SUITE_FILE = "maze_robustness_suite.json"


@cache
def _suite() -> dict[str, Any]:
    text = resources.files(__package__).joinpath("data", _SUITE_FILE).read_text(encoding="utf-8")
    return json.loads(text)["layouts"]


def _level(spec: dict[str, Any], goal: tuple[int, int] | None = None) -> MazeLevel:
    level = MazeLevel.from_rows(spec["rows"], spec["agent_dir"], spec["max_steps"], goal_pos=goal)
    if tuple(spec["agent_start"]) != level.agent_pos:
        raise ValueError(f"suite file: agent_start {spec['agent_start']} does not match the 'A' in the rows")
    return level


def small_corridor_variants() -> list[MazeLevel]:
    """SmallCorridor with each of its 10 possible goals, in the data file's order.

    dcd draws one of these goals uniformly when an env instance is built and keeps it for that
    instance's lifetime; averaging over the 10 variants reproduces dcd's expected solved rate.
    """
    spec = _suite()["SmallCorridor"]
    return [_level(spec, tuple(goal)) for goal in spec["goal_choices"]]


def robustness_layouts(small_corridor_goal: int = 0) -> dict[str, MazeLevel]:
    """The 10 robustness layouts by dcd name (NineRooms, ..., Maze3), in the paper's table order.

    Args:
        small_corridor_goal: which of SmallCorridor's 10 goal choices the fixed SmallCorridor level uses
            (the paper holds every goal fixed; dcd draws it per env instance); default 0, interior
            (5, 2). See :func:`small_corridor_variants` for all of them.
    """
    layouts: dict[str, MazeLevel] = {}
    for name, spec in _suite().items():
        if spec.get("goal") is None:
            choices, i = spec["goal_choices"], small_corridor_goal
            if not 0 <= i < len(choices):
                raise ValueError(f"small_corridor_goal must be in 0..{len(choices) - 1}, got {i!r}")
            layouts[name] = _level(spec, tuple(choices[i]))
        else:
            layouts[name] = _level(spec)
            if tuple(spec["goal"]) != layouts[name].goal_pos:
                raise ValueError(f"suite file: {name} goal {spec['goal']} does not match the 'G' in the rows")
    return layouts


def generalization_layouts(n: int = 1000, seed: int = 0) -> list[MazeLevel]:
    """``n`` DR levels drawn with :meth:`MazeFamily.sample_uniform` from ``numpy.random.default_rng(seed)``.

    Defaults: 1000 levels (Appendix "Generalization Test"), seed 0. Unsolvable draws are kept, as in
    a uniform sample of Theta; filter with ``MazeFamily().complexity(level)["solvable"]`` if needed.
    """
    rng = np.random.default_rng(seed)
    family = MazeFamily()
    return [family.sample_uniform(rng) for _ in range(n)]
