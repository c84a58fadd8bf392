"""The Leaper picture in JAX: the observation (64x64) and larger renders share this rasteriser.

Spec ``docs/leaper.md`` section 6. C++ draws the whole world with a fixed camera (``center_agent`` forced off,
L:125), ``size / W`` pixels per cell, y up (row 0 at the image bottom), no antialiasing. This port draws
flat rectangles at hitbox size with pixel-centre rasterisation (a pixel takes an entity's colour when
its centre lies strictly inside the entity's box), in C++'s layer order (B:921-1007):

1. background: one flat colour per level (:data:`BACKGROUND_COLORS`, index ``level.background``);
2. road rows grey 87 with beige stripes on the top and bottom sixth; water rows light blue;
   the finish row a 2x2-per-cell checker of (223, 223, 231) over the background;
3. cars (five colours, with a 0.2-cell lighter nose on the leading side: C++'s sprites show the
   heading), logs (wood brown, no direction cue, as in C++);
4. the frog on top.

No cue C++ lacks is added (no velocity paint, no log direction). The five car colours avoid the frog's
green, unlike Procgen's monochrome palette where car theme 4 equals the frog colour (B:455-481).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .level import FINISH, ROAD, WATER
from .traffic import CAR_RX, CAR_RY, FROG_R, LOG_R, MAX_LANES, WORLD_DIM

__all__ = [
    "OBS_SIZE",
    "BACKGROUND_COLORS",
    "ROAD_COLOR",
    "STRIPE_COLOR",
    "WATER_COLOR",
    "LOG_COLOR",
    "FROG_COLOR",
    "FINISH_COLOR",
    "CAR_COLORS",
    "CAR_NOSE_COLORS",
    "CAR_NOSE",
    "draw_world",
    "FROG_WINDOW",
    "frog_window_shape",
    "frog_window",
]

OBS_SIZE = 64  # 64x64x3 observation (paper P1551; Procgen's res)

# Flat stand-ins for the 9 top-down background textures (resources.cpp:900-911): muted earth, grass
# and stone tones; the per-level index only varies the picture, as the textures do in C++.
BACKGROUND_COLORS = np.array(
    [
        (116, 140, 84),
        (140, 122, 92),
        (98, 112, 78),
        (150, 142, 118),
        (104, 96, 84),
        (128, 146, 112),
        (120, 108, 96),
        (88, 104, 96),
        (146, 130, 100),
    ],
    np.uint8,
)
ROAD_COLOR = np.array((87, 87, 87), np.uint8)  # roadTile6b.png asphalt
STRIPE_COLOR = np.array((208, 202, 178), np.uint8)  # its beige kerbs, top and bottom sixth
WATER_COLOR = np.array((156, 213, 226), np.uint8)  # terrainTile6.png
LOG_COLOR = np.array((159, 109, 61), np.uint8)  # elementWood044.png
FROG_COLOR = np.array((122, 171, 63), np.uint8)  # frog1.png
FINISH_COLOR = np.array((223, 223, 231), np.uint8)  # finish2.png light squares
# yellow, near-black, blue, green, orange (car_yellow_5, car_black_1, car_blue_2, car_green_3, car_red_4)
CAR_COLORS = np.array([(232, 196, 48), (30, 30, 30), (58, 98, 206), (38, 128, 96), (226, 112, 40)], np.uint8)
CAR_NOSE_COLORS = ((CAR_COLORS.astype(np.int32) + 255) // 2).astype(np.uint8)  # halfway to white
CAR_NOSE = np.float32(0.2)  # nose length in cells, on the leading side

_F = np.float32


def _packed(rgb) -> np.ndarray:
    """uint32 ``r | g << 8 | b << 16`` of uint8 colours ``[..., 3]``: the picture is drawn one 32-bit word per pixel
    (3x fewer selects than per byte, ~1.6x faster on a CPU) and bitcast to bytes at the end. The byte order of
    that bitcast is the device's; every JAX backend (x86, ARM, GPUs, TPUs) is little-endian, and
    ``tests/test_leaper_env.py`` checks the picture against a per-byte reference pixel for pixel."""
    c = np.asarray(rgb, np.uint32)
    return c[..., 0] | (c[..., 1] << 8) | (c[..., 2] << 16)


_P_BACKGROUND, _P_CAR, _P_CAR_NOSE = _packed(BACKGROUND_COLORS), _packed(CAR_COLORS), _packed(CAR_NOSE_COLORS)
_P_ROAD, _P_STRIPE, _P_WATER = _packed(ROAD_COLOR), _packed(STRIPE_COLOR), _packed(WATER_COLOR)
_P_LOG, _P_FROG, _P_FINISH = _packed(LOG_COLOR), _packed(FROG_COLOR), _packed(FINISH_COLOR)


class _Grid(NamedTuple):
    """The pixel geometry of one image size, blocked by world row (numpy; nothing depends on the state).

    Pixel rows are grouped by the world row their centre lies in: block ``k`` holds world row ``k``'s
    pixel rows, padded to ``R`` (the most any world row has) by repeating its last one. Per-pixel-row
    arrays are ``[W, R]``; a world row's pixel rows are contiguous in the picture, top-down within the block.
    """

    cx: np.ndarray  # float32[S] world x of each pixel column's centre
    cy: np.ndarray  # float32[W, R] world y of each pixel row's centre
    stripe: np.ndarray  # bool[W, R] pixel row in the top or bottom sixth of its world row (road kerbs)
    car_band: np.ndarray  # bool[W, R] pixel row within CAR_RY of the centre of its world row's road lane
    log_band: np.ndarray  # bool[W, R] pixel row within LOG_R of the centre of its world row's water lane
    checker: np.ndarray  # bool[W, R, S] light square of the finish checker (2x2 per cell)
    rows: tuple[int, ...]  # pixel rows of each world row (block k's first rows[k] rows are real)


@functools.lru_cache(maxsize=16)
def _grid(size: int) -> _Grid:
    """:class:`_Grid` of a ``size`` x ``size`` picture, with the float32 operations of a pixel-centre test."""
    scale = _F(WORLD_DIM) / _F(size)
    cx = (np.arange(size, dtype=np.float32) + _F(0.5)) * scale
    cy = _F(WORLD_DIM) - (np.arange(size, dtype=np.float32) + _F(0.5)) * scale  # pixel row 0 at the top
    row = np.clip(np.floor(cy).astype(np.int32), 0, WORLD_DIM - 1)
    frac = cy - row.astype(np.float32)
    stripe = (frac < _F(1 / 6)) | (frac >= _F(5 / 6))
    # Road row k = 1 + i holds road lane i, centred at f32(i) + 1.5 = k + 0.5; water row k = n_road + 2 + j
    # holds water lane j, centred at (f32(n_road + 2) + f32(j)) + 0.5 = k + 0.5 (small integers: exact), so
    # both bands are static per pixel row (car_band is only used on road rows, log_band on water rows).
    lane_y = row.astype(np.float32) + _F(0.5)
    car_band = np.abs(cy - lane_y) < CAR_RY
    log_band = np.abs(cy - lane_y) < LOG_R
    parity = lambda c: np.floor(c * 2).astype(np.int32) % 2  # noqa: E731 - c > 0 here
    checker = parity(cx)[None, :] == parity(cy)[:, None]  # (floor(2x) + floor(2y)) % 2 == 0

    members = [np.flatnonzero(row == k) for k in range(WORLD_DIM)]
    r_max = max(1, max(len(m) for m in members))
    pad = np.zeros((WORLD_DIM, r_max), np.int32)  # pixel row shown at block position (k, j)
    for k, m in enumerate(members):
        if len(m):
            pad[k] = np.concatenate([m, np.full(r_max - len(m), m[-1])])
    return _Grid(cx, cy[pad], stripe[pad], car_band[pad], log_band[pad], checker[pad], tuple(len(m) for m in members))


def _car_lines(traffic, road_speed, cx):
    """Per road lane and pixel column: ``(covered: bool[3, S], rgb: uint32[3, S])``, the first covering car's
    packed colour, its lighter nose where some covering car's leading 0.2 cells contain the pixel centre."""
    d = cx[None, :, None] - traffic.car_x[:, None, :]  # [3, S, CAR_SLOTS]: one line per lane, not per pixel
    cover = traffic.car_alive[:, None, :] & (jnp.abs(d) < CAR_RX)
    car_idx = jnp.argmax(cover, axis=2)  # first covering car
    color = jnp.take_along_axis(traffic.car_color, car_idx, axis=1)  # [3, S]
    v = road_speed[:, None, None]
    lead = jnp.where(
        v > 0,
        cx[None, :, None] > traffic.car_x[:, None, :] + (CAR_RX - CAR_NOSE),
        cx[None, :, None] < traffic.car_x[:, None, :] - (CAR_RX - CAR_NOSE),
    )
    nose = jnp.any(cover & lead, axis=2)
    rgb = jnp.where(nose, jnp.asarray(_P_CAR_NOSE)[color], jnp.asarray(_P_CAR)[color])
    return jnp.any(cover, axis=2), rgb


def _by_world_row(lanes):
    """Road-lane rows ``[3, ...]`` placed on world rows ``[W, ...]`` (road lane i is row 1 + i; other rows get a
    copy of a neighbour, masked by the caller), by static slicing: no gather."""
    n_above = WORLD_DIM - 1 - MAX_LANES
    return jnp.concatenate([lanes[:1], lanes, jnp.broadcast_to(lanes[-1:], (n_above, *lanes.shape[1:]))], axis=0)


def draw_world(level, traffic, frog_x, frog_y, size: int = OBS_SIZE) -> jnp.ndarray:
    """uint8[size, size, 3] picture of one state (``size`` static; vmap over states for a batch).

    Args:
        level: :class:`~pathcl.envs.leaper.level.LevelArrays` of one level.
        traffic: its :class:`~pathcl.envs.leaper.traffic.Traffic`.
        frog_x, frog_y: the frog's centre in cells.
        size: image side in pixels; 64 for the observation.

    The state is first reduced to small tables - per world row its flat colour and one line of ``size``
    pixels for its cars or logs, the frog's rows and columns - which are materialised (an
    ``optimization_barrier``, so XLA does not recompute them per pixel); the picture is then one
    elementwise pass of broadcasts and selects over world-row blocks (:class:`_Grid`, static per
    ``size``), one packed 32-bit colour per pixel (:func:`_packed`), stacked top-down by static slices and
    bitcast to RGB bytes.
    """
    g = _grid(size)
    cx = jnp.asarray(g.cx)
    rt = level.row_type  # [W]
    road, water, finish = rt == ROAD, rt == WATER, rt == FINISH

    # per world row: a line of its cars (road row k = lane k - 1) or logs (water row k = lane k - n_road - 2)
    car_cov, car_rgb = _car_lines(traffic, level.road_speed, cx)
    log_lane = jnp.clip(np.arange(WORLD_DIM) - level.n_road - 2, 0, MAX_LANES - 1)
    log_x, log_alive = traffic.log_x[log_lane], traffic.log_alive[log_lane]  # [W, LOG_SLOTS]
    log_cov = jnp.any(log_alive[:, None, :] & (jnp.abs(cx[None, :, None] - log_x[:, None, :]) < LOG_R), axis=2)
    car_cov, car_rgb = _by_world_row(car_cov), _by_world_row(car_rgb)
    obj_cov = (road[:, None] & car_cov) | (water[:, None] & log_cov)  # [W, S]
    obj_rgb = jnp.where(road[:, None], car_rgb, _P_LOG)  # [W, S]
    bg = jnp.asarray(_P_BACKGROUND)[level.background]
    obj_cov, obj_rgb, bg = jax.lax.optimization_barrier((obj_cov, obj_rgb, bg))

    # per block row (k, j): flat colour, in its lane's band, frog rows; per column: frog columns
    road_kj, water_kj = road[:, None], water[:, None]  # [W, 1]
    flat = jnp.where(road_kj, np.where(g.stripe, _P_STRIPE, _P_ROAD), jnp.where(water_kj, _P_WATER, bg))  # [W, R]
    band = (road_kj & g.car_band) | (water_kj & g.log_band)  # [W, R]
    frog_r = jnp.abs(jnp.asarray(g.cy) - frog_y) < FROG_R  # [W, R]
    frog_c = jnp.abs(cx - frog_x) < FROG_R  # [S]

    img = jnp.where(finish[:, None, None] & g.checker, _P_FINISH, flat[:, :, None])
    img = jnp.where(band[..., None] & obj_cov[:, None, :], obj_rgb[:, None], img)
    img = jnp.where(frog_r[..., None] & frog_c, _P_FROG, img)  # [W, R, S]
    # world row W - 1 is at the top; static slices keep the batch axis first under vmap (a gather would not)
    img = jnp.concatenate([img[k, :n] for k, n in reversed(list(enumerate(g.rows)))], axis=0)
    return jax.lax.bitcast_convert_type(img, jnp.uint8)[..., :3]  # little-endian: r, g, b, 0


#: The frog's window in cells: ``(columns, rows below the frog's row, rows above it)``. 9 columns = the world's
#: width, so a frog at the centre sees the whole lane; at speed <= 0.2 cells per step a car covers at most 1.2
#: cells during a 6-step hop, so the cells that can matter for the next hops are all inside it.
FROG_WINDOW = (9, 1, 3)


def frog_window_shape(pixels_per_cell: int) -> tuple[int, int, int]:
    """``(height, width, 3)`` of :func:`frog_window` at ``pixels_per_cell``."""
    cols, below, above = FROG_WINDOW
    return ((below + 1 + above) * pixels_per_cell, cols * pixels_per_cell, 3)


def frog_window(img: jnp.ndarray, frog_x, frog_y) -> jnp.ndarray:
    """The part of the whole-world picture ``img`` (``uint8[S, S, 3]``, S a multiple of W) around the frog.

    The window is :data:`FROG_WINDOW` cells, placed on whole pixels: horizontally centred on the frog's centre,
    vertically from one cell below the frog's cell to three above it (the frog's centre sits 0.4 cells above
    its cell's bottom at rest, so the offset is taken from ``frog_y - 0.4``, rounded to a pixel: mid-hop the
    window moves with the frog). Outside the world the window is black (0). One ``dynamic_slice`` of a padded
    picture (a small gather under vmap).
    """
    size = img.shape[0]
    ppc = size // WORLD_DIM
    cols, below, above = FROG_WINDOW
    h, w, _ = frog_window_shape(ppc)
    pad_top, pad_bottom, pad_side = (above + 1) * ppc, (below + 1) * ppc, (cols // 2 + 1) * ppc
    padded = jnp.pad(img, ((pad_top, pad_bottom), (pad_side, pad_side), (0, 0)))
    # picture rows run top-down from world y = W; the window's top edge is at world y = cell + 1 + above
    top_y = frog_y - _F(0.4) + _F(1 + above)
    row0 = jnp.round((_F(WORLD_DIM) - top_y) * ppc).astype(jnp.int32) + pad_top
    col0 = jnp.round((frog_x - _F(cols / 2)) * ppc).astype(jnp.int32) + pad_side
    return jax.lax.dynamic_slice(padded, (row0, col0, 0), (h, w, 3))
