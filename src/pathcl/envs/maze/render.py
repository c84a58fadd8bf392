"""Pictures of maze levels and episodes (numpy + matplotlib; no JAX).

Tiles in MiniGrid's style: black floor, grey walls, green goal, the agent a red triangle pointing
in its direction. Images are ``uint8[H, W, 3]`` RGB arrays.
"""

from __future__ import annotations

from collections.abc import Sequence
from os import PathLike
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib import image as mpimg
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .level import DIR_TO_VEC, GRID_SIZE, MazeLevel

__all__ = ["render_level", "render_episode", "save_png", "save_layout_grid"]

FLOOR = (0, 0, 0)
GRID_LINE = (40, 40, 40)
WALL = (100, 100, 100)  # MiniGrid grey
GOAL = (0, 255, 0)
AGENT = (255, 0, 0)
SOLVED = (0, 190, 0)
FAILED = (220, 0, 0)


def _triangle_mask(tile: int, direction: int) -> np.ndarray:
    """``bool[tile, tile]``: MiniGrid's agent triangle, pointing along ``direction``."""
    y, x = (np.mgrid[0:tile, 0:tile] + 0.5) / tile - 0.5  # pixel centres in [-0.5, 0.5)
    d_row, d_col = DIR_TO_VEC[direction]
    ahead = x * d_col + y * d_row  # coordinate along the facing direction
    side = x * d_row - y * d_col  # ... and across it
    # Apex at ahead = +0.37, base at ahead = -0.38 with half-width 0.31 (MiniGrid's proportions).
    half_width = 0.31 * (0.37 - ahead) / 0.75
    return (ahead >= -0.38) & (ahead <= 0.37) & (np.abs(side) <= half_width)


def _board(level: MazeLevel, tile: int) -> np.ndarray:
    walls = level.full_walls()
    cells = np.where(walls[..., None], np.array(WALL, np.uint8), np.array(FLOOR, np.uint8))
    gr, gc = level.goal_pos[0] + 1, level.goal_pos[1] + 1
    cells[gr, gc] = GOAL
    img = np.repeat(np.repeat(cells, tile, axis=0), tile, axis=1)
    if tile >= 8:  # thin grid lines, as MiniGrid draws them
        for lines in (img[::tile, :], img[:, ::tile]):  # views into img
            lines[(lines == FLOOR).all(axis=-1)] = GRID_LINE
    return img


def _paint_agent(img: np.ndarray, row: int, col: int, direction: int, tile: int) -> None:
    patch = img[row * tile : (row + 1) * tile, col * tile : (col + 1) * tile]
    patch[_triangle_mask(tile, direction)] = AGENT


def _frame(img: np.ndarray, solved: bool | None, width: int) -> np.ndarray:
    if solved is None:
        return img
    color = np.array(SOLVED if solved else FAILED, np.uint8)
    out = np.empty((img.shape[0] + 2 * width, img.shape[1] + 2 * width, 3), np.uint8)
    out[:] = color
    out[width:-width, width:-width] = img
    return out


def render_level(level: MazeLevel, solved: bool | None = None, tile: int = 16) -> np.ndarray:
    """The full 15x15 grid of ``level`` with the agent at its start.

    Args:
        level: the layout.
        solved: draw a green (True) or red (False) frame around the picture; ``None`` (default): no frame.
        tile: pixels per cell; default 16, giving 240x240 (+ ``2 * max(2, tile // 4)`` with a frame).

    Returns:
        ``uint8[15 * tile (+ frame), 15 * tile (+ frame), 3]`` RGB.
    """
    img = _board(level, tile)
    _paint_agent(img, level.agent_pos[0] + 1, level.agent_pos[1] + 1, level.agent_dir, tile)
    return _frame(img, solved, max(2, tile // 4))


def render_episode(
    level: MazeLevel,
    grid_positions: Sequence[Sequence[int]] | np.ndarray,
    solved: bool | None = None,
    tile: int = 16,
) -> np.ndarray:
    """``level`` with the path an episode took drawn on it.

    Args:
        grid_positions: the agent's ``(row, col)`` per step in *full-grid* coordinates (as in
            ``EnvState.agent_pos``, interior + 1), shape ``[T, 2]``. Each visited cell gets a square dot
            coloured by time (viridis: dark = early, yellow = late).
        solved: optional green/red frame, as in :func:`render_level`.
        tile: pixels per cell.

    Returns:
        ``uint8`` RGB of the same shape as :func:`render_level`'s.
    """
    positions = np.asarray(grid_positions, dtype=np.int64).reshape(-1, 2)
    if positions.size and (positions.min() < 0 or positions.max() >= GRID_SIZE):
        raise ValueError(f"grid_positions must lie in 0..{GRID_SIZE - 1} (full-grid coordinates)")
    img = _board(level, tile)
    colors = matplotlib.colormaps["viridis"](np.linspace(0.0, 1.0, max(len(positions), 1)))[:, :3]
    lo, hi = int(tile * 0.3), int(np.ceil(tile * 0.7))
    for (r, c), color in zip(positions, colors, strict=False):
        img[r * tile + lo : r * tile + hi, c * tile + lo : c * tile + hi] = (color * 255).astype(np.uint8)
    _paint_agent(img, level.agent_pos[0] + 1, level.agent_pos[1] + 1, level.agent_dir, tile)
    return _frame(img, solved, max(2, tile // 4))


def save_png(array: np.ndarray, path: str | PathLike) -> Path:
    """Write an RGB ``uint8[H, W, 3]`` array as a PNG (parent folders are created); returns the path."""
    array = np.asarray(array)
    if array.ndim != 3 or array.shape[2] != 3 or array.dtype != np.uint8:
        raise ValueError(f"save_png needs a uint8[H, W, 3] array, got {array.dtype}{list(array.shape)}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    mpimg.imsave(path, array, format="png")
    return path


def save_layout_grid(
    levels: Sequence[MazeLevel],
    names: Sequence[str],
    solved_flags: Sequence[bool | None] | None,
    path: str | PathLike,
    ncols: int = 5,
    tile: int = 16,
    caption: str | None = None,
) -> Path:
    """A PNG grid of layouts, each titled with its name and, where given, "solved"/"failed" + frame.

    Args:
        levels, names: one name per level.
        solved_flags: one ``bool`` (or ``None`` for no mark) per level, or ``None`` for no marks at all.
        path: output PNG (parent folders are created).
        ncols: layouts per row; default 5 (10 robustness layouts -> 2 rows).
        tile: pixels per cell of each layout.
        caption: a line under the grid, e.g. what the frame colour means (default, when flags are given: green
            "solved", red "failed").
    """
    if len(names) != len(levels):
        raise ValueError(f"names has {len(names)} entries for {len(levels)} levels")
    flags = [None] * len(levels) if solved_flags is None else list(solved_flags)
    if len(flags) != len(levels):
        raise ValueError(f"solved_flags has {len(flags)} entries for {len(levels)} levels")
    if not levels:
        raise ValueError("save_layout_grid needs at least one level")
    ncols = max(1, min(int(ncols), len(levels)))
    nrows = -(-len(levels) // ncols)
    fig = Figure(figsize=(2.4 * ncols, 2.7 * nrows), dpi=100)
    FigureCanvasAgg(fig)
    for i, (level, name, flag) in enumerate(zip(levels, names, flags, strict=True)):
        ax = fig.add_subplot(nrows, ncols, i + 1)
        ax.imshow(render_level(level, solved=flag, tile=tile))
        ax.set_axis_off()
        mark = "" if flag is None else (" - solved" if flag else " - failed")
        color = "black" if flag is None else ("green" if flag else "red")
        ax.set_title(f"{name}{mark}", fontsize=9, color=color)
    if caption is None and any(f is not None for f in flags):
        caption = "frame: green = solved, red = failed"
    if caption:
        fig.text(0.5, 0.005, caption, ha="center", va="bottom", fontsize=9)
    fig.tight_layout(rect=(0, 0.04 if caption else 0, 1, 1))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png")
    return path
