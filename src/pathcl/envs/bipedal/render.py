"""Pictures of BipedalWalker terrains and the paper's radar plot of solved terrains.

- :func:`save_terrain_examples`: a PNG grid with one terrain per class (default: the first terrain of each
  robustness class, Figure ``fig:bw_robust_examples``). Terrains of our parameterized env are drawn from
  :func:`~pathcl.envs.bipedal.terrain.generate_terrain` with matplotlib (no Box2D, no pygame); stock
  Gymnasium terrains (Basic, Hardcore) are read from a reset env's Box2D bodies.
- :func:`radar_plot`: Figure ``fig:configs_visualize`` - axes clockwise from 12 o'clock Roughness (max 10),
  Gap (10), Stump (5), Stairs (5), Steps (9); one closed polyline per solved terrain.

Figures are built with :class:`matplotlib.figure.Figure` (not pyplot), so no GUI backend is touched.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from .family import WalkerLevel
from .suites import EvalTerrain, robustness_suite
from .terrain import Terrain, generate_terrain

__all__ = ["TerrainOutline", "terrain_outline", "plot_terrain", "save_terrain_examples", "radar_plot", "RADAR_AXES"]

#: (label, maximum) of the radar axes, clockwise from 12 o'clock (Figure fig:configs_visualize).
RADAR_AXES: tuple[tuple[str, float], ...] = (
    ("Roughness", 10.0),
    ("Gap", 10.0),
    ("Stump", 5.0),
    ("Stairs", 5.0),
    ("Steps", 9.0),
)

_SKY, _GROUND, _BLOCK, _BLOCK_EDGE = "#d7d7ff", "#66994c", "#ffffff", "#999999"


@dataclass(frozen=True)
class TerrainOutline:
    """What a terrain picture needs: the ground polyline and the solid blocks (metres)."""

    x: np.ndarray
    y: np.ndarray
    blocks: tuple[np.ndarray, ...]


def _outline_from_env(env: Any) -> TerrainOutline:
    base = env.unwrapped
    blocks = []
    for body in base.terrain:
        for fixture in body.fixtures:
            vertices = getattr(fixture.shape, "vertices", ())
            if len(vertices) > 2:  # polygons; the ground edges (2 vertices) come from terrain_x / terrain_y
                blocks.append(np.asarray([body.transform * v for v in vertices], dtype=np.float64))
    return TerrainOutline(np.asarray(base.terrain_x), np.asarray(base.terrain_y), tuple(blocks))


def terrain_outline(source: Any) -> TerrainOutline:
    """Outline of a :class:`Terrain`, a :class:`WalkerLevel`, an :class:`EvalTerrain` or a reset env."""
    if isinstance(source, WalkerLevel):
        source = generate_terrain(source.params, source.seed)
    if isinstance(source, EvalTerrain):
        if source.level is not None:
            source = generate_terrain(source.level.params, source.level.seed)
        else:
            env = source.make_env()
            try:
                source.reset(env)
                return _outline_from_env(env)
            finally:
                env.close()
    if isinstance(source, Terrain):
        blocks = tuple(np.asarray(o.vertices, dtype=np.float64) for o in source.obstacles)
        return TerrainOutline(np.asarray(source.x), np.asarray(source.y), blocks)
    if hasattr(source, "unwrapped") and hasattr(source.unwrapped, "terrain_x"):
        return _outline_from_env(source)
    raise ValueError(
        f"cannot draw {type(source).__name__}: give a Terrain, WalkerLevel, EvalTerrain or a reset BipedalWalker env"
    )


def plot_terrain(ax: Any, source: Any, title: str | None = None, x_max: float | None = None) -> TerrainOutline:
    """Draw one terrain on a matplotlib ``ax`` (sky, ground filled down to 0, blocks); returns its outline."""
    outline = terrain_outline(source)
    ax.set_facecolor(_SKY)
    ax.fill_between(outline.x, outline.y, 0.0, color=_GROUND, linewidth=0)
    for block in outline.blocks:
        ax.fill(block[:, 0], block[:, 1], facecolor=_BLOCK, edgecolor=_BLOCK_EDGE, linewidth=0.6)
    top = max(float(np.max(outline.y)), max((float(b[:, 1].max()) for b in outline.blocks), default=0.0))
    ax.set_xlim(0.0, x_max if x_max is not None else float(outline.x[-1]))
    ax.set_ylim(0.0, top + 3.0)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    if title:
        ax.set_title(title, fontsize=9)
    return outline


def save_terrain_examples(
    path: str | Path,
    terrains: Mapping[str, Any] | None = None,
    ncols: int = 2,
    dpi: int = 120,
) -> Path:
    """Write a PNG grid of terrains, one panel per ``{title: source}`` (see :func:`terrain_outline`).

    Default: the first terrain of each of the six robustness classes. Returns the path written.
    """
    if terrains is None:
        terrains = {name: cls[0] for name, cls in robustness_suite(n_per_class=1).items()}
    if not terrains:
        raise ValueError("save_terrain_examples needs at least one terrain")
    n = len(terrains)
    ncols = max(1, min(int(ncols), n))
    nrows = -(-n // ncols)
    # Terrains are ~93 m long and ~10 m high (equal aspect), so panels are wide and short.
    fig = Figure(figsize=(6.0 * ncols, 1.15 * nrows), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False)
    for ax, (title, source) in zip(axes.flat, terrains.items(), strict=False):
        plot_terrain(ax, source, title=title)
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    return path


def _radar_values(params: Any) -> np.ndarray:
    """(roughness, gap, stump, stairs, steps) of a level: the high end of each interval.

    Accepts a :class:`WalkerLevel`, an 8-vector (:data:`~pathcl.envs.bipedal.terrain.PARAM_NAMES`) or an
    exact 5-vector. For the generalization suites (low == high) the high end is the exact value.
    """
    if isinstance(params, WalkerLevel):
        params = params.params
    p = np.asarray(params, dtype=np.float64).ravel()
    if p.size == 8:
        return p[[0, 2, 4, 6, 7]]
    if p.size == 5:
        return p
    raise ValueError(f"radar_plot needs 8 terrain parameters or the exact 5-vector, got {p.size} values")


def radar_plot(
    results: Iterable[tuple[Any, bool]],
    path: str | Path | None = None,
    title: str | None = None,
    color: str = "tab:blue",
    ax: Any = None,
) -> Figure:
    """Radar plot of the solved terrains among ``results`` (Figure ``fig:configs_visualize``).

    Args:
        results: ``(params, solved)`` pairs; ``params`` as accepted by :func:`_radar_values`. Only solved
            terrains are drawn, each as a closed polyline with values divided by the axis maximum.
        path: if given, the PNG is written there.
        title: panel title; default ``"<k> solved"``.
        color: line colour (lines are translucent so dense regions show).
        ax: an existing polar axes to draw into (e.g. one panel per algorithm); default a new figure.

    Returns:
        The figure.
    """
    solved_rows = [_radar_values(p) for p, ok in results if bool(ok)]
    labels = [f"{name} (max {m:g})" for name, m in RADAR_AXES]
    maxima = np.asarray([m for _, m in RADAR_AXES])
    angles = np.linspace(0.0, 2.0 * np.pi, len(RADAR_AXES), endpoint=False)
    if ax is None:
        fig = Figure(figsize=(4.5, 4.5))
        ax = fig.add_subplot(projection="polar")
    else:
        fig = ax.figure
    ax.set_theta_offset(np.pi / 2.0)  # first axis at 12 o'clock
    ax.set_theta_direction(-1)  # clockwise
    ax.set_xticks(angles)
    ax.set_xticklabels(labels, fontsize=8)
    ax.set_ylim(0.0, 1.0)
    ax.set_yticks([0.25, 0.5, 0.75, 1.0])
    ax.set_yticklabels([])
    closed = np.append(angles, angles[0])
    alpha = float(np.clip(8.0 / max(len(solved_rows), 1), 0.05, 0.8))
    for row in solved_rows:
        r = np.clip(row / maxima, 0.0, 1.0)
        ax.plot(closed, np.append(r, r[0]), color=color, alpha=alpha, linewidth=0.8)
    ax.set_title(title if title is not None else f"{len(solved_rows)} solved", fontsize=10)
    if path is not None:
        out = Path(path)
        out.parent.mkdir(parents=True, exist_ok=True)
        fig.tight_layout()
        fig.savefig(out, dpi=120)
    return fig
