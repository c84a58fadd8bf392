"""Pictures of Leaper levels and episodes as PNG files (the JAX rasteriser at a larger size + matplotlib).

Images are ``uint8[H, W, 3]`` RGB arrays drawn by :func:`~pathcl.envs.leaper.raster.draw_world`, the
same function that draws the 64x64 observation, so a picture shows exactly what the agent sees, sharper.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import partial
from os import PathLike
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from matplotlib import image as mpimg

from .env import EnvState, LeaperParams, reset, transition
from .level import LeaperLevel, LevelArrays, build_level_arrays
from .raster import draw_world

__all__ = ["render_state", "render_level", "render_episode", "save_png", "save_level_grid"]

DEFAULT_SIZE = 288  # 32 px per cell at W = 9
SOLVED = np.array((0, 190, 0), np.uint8)
FAILED = np.array((220, 0, 0), np.uint8)


@partial(jax.jit, static_argnums=1)
def _draw(state: EnvState, size: int) -> jnp.ndarray:
    return draw_world(state.level, state.traffic, state.x, state.y, size)


def _single(level: LeaperLevel | LevelArrays) -> LevelArrays:
    if isinstance(level, LeaperLevel):
        return jax.tree.map(lambda a: a[0], build_level_arrays([level]))
    if np.ndim(level.n_road) != 0:
        raise ValueError("render functions take one level; index a batched LevelArrays first")
    return level


def render_state(state: EnvState, size: int = DEFAULT_SIZE) -> np.ndarray:
    """``uint8[size, size, 3]`` picture of one (unbatched) state."""
    return np.asarray(_draw(state, int(size)))


def render_level(level: LeaperLevel | LevelArrays, size: int = DEFAULT_SIZE) -> np.ndarray:
    """The level at the start of an episode (after the traffic warm-up)."""
    _, state = reset(LeaperParams(), _single(level))
    return render_state(state, size)


def _frame(img: np.ndarray, color: np.ndarray | None, width: int = 4) -> np.ndarray:
    if color is None:
        return img
    out = img.copy()
    out[:width], out[-width:], out[:, :width], out[:, -width:] = color, color, color, color
    return out


def render_episode(
    level: LeaperLevel | LevelArrays,
    actions: Sequence[int],
    params: LeaperParams | None = None,
    every: int = 6,
    size: int = 144,
    columns: int = 8,
) -> np.ndarray:
    """A contact sheet of one episode: the state every ``every`` steps while playing ``actions``.

    The episode stops at the first ``done`` (or when the actions run out); the last frame shows the
    state just before the final step and has a green (goal) or red (car, water, edge, time) border.
    """
    params = params or LeaperParams()
    _, state = reset(params, _single(level))
    step_fn = jax.jit(transition, static_argnums=0)
    frames, outcome = [render_state(state, size)], None
    for t, a in enumerate(actions):
        prev = state
        state, _, done, info = step_fn(params, state, jnp.int32(a))
        if bool(done):
            outcome = SOLVED if bool(info.success) else FAILED
            frames.append(_frame(render_state(prev, size), outcome))
            break
        if (t + 1) % every == 0:
            frames.append(render_state(state, size))
    return _grid(frames, columns)


def _grid(frames: Sequence[np.ndarray], columns: int, pad: int = 4) -> np.ndarray:
    h, w, _ = frames[0].shape
    rows = -(-len(frames) // columns)
    cols = min(columns, len(frames))
    sheet = np.full((rows * (h + pad) + pad, cols * (w + pad) + pad, 3), 255, np.uint8)
    for i, f in enumerate(frames):
        r, c = divmod(i, columns)
        sheet[pad + r * (h + pad) : pad + r * (h + pad) + h, pad + c * (w + pad) : pad + c * (w + pad) + w] = f
    return sheet


def save_level_grid(
    levels: Sequence[LeaperLevel],
    path: str | PathLike,
    solved: Sequence[bool] | None = None,
    size: int = 144,
    columns: int = 10,
) -> Path:
    """Save a grid of level pictures; with ``solved``, each gets a green (solved) or red (failed) border."""
    arrays = build_level_arrays(list(levels))
    frames = []
    for i in range(len(levels)):
        img = render_level(jax.tree.map(lambda a, i=i: a[i], arrays), size)
        frames.append(_frame(img, None if solved is None else (SOLVED if solved[i] else FAILED)))
    return save_png(_grid(frames, columns), path)


def save_png(image: np.ndarray, path: str | PathLike) -> Path:
    """Write an RGB ``uint8`` image to ``path`` (parents created)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    mpimg.imsave(path, np.asarray(image, np.uint8))
    return path
