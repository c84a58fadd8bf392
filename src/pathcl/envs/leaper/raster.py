"""The Leaper picture in JAX: the observation (64x64) and larger renders share this rasteriser.

Spec ``leaper.md`` section 6. C++ draws the whole world with a fixed camera (``center_agent`` forced off,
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

import jax.numpy as jnp
import numpy as np

from .level import FINISH, ROAD, WATER
from .traffic import CAR_RX, CAR_RY, FROG_R, LOG_R, MAX_LANES, WORLD_DIM, road_lane_y, water_lane_y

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


def _pixel_centres(size: int) -> tuple[np.ndarray, np.ndarray]:
    """World x of each pixel column and world y of each pixel row (row 0 at the top: y flipped)."""
    scale = _F(WORLD_DIM) / _F(size)
    cx = (np.arange(size, dtype=np.float32) + _F(0.5)) * scale
    cy = _F(WORLD_DIM) - (np.arange(size, dtype=np.float32) + _F(0.5)) * scale
    return cx, cy


def draw_world(level, traffic, frog_x, frog_y, size: int = OBS_SIZE) -> jnp.ndarray:
    """uint8[size, size, 3] picture of one state (``size`` static; vmap over states for a batch).

    Args:
        level: :class:`~pathcl.envs.leaper.level.LevelArrays` of one level.
        traffic: its :class:`~pathcl.envs.leaper.traffic.Traffic`.
        frog_x, frog_y: the frog's centre in cells.
        size: image side in pixels; 64 for the observation.
    """
    cx_np, cy_np = _pixel_centres(size)
    cx, cy = jnp.asarray(cx_np), jnp.asarray(cy_np)
    row = jnp.clip(jnp.floor(cy).astype(jnp.int32), 0, WORLD_DIM - 1)  # world row of each pixel row
    frac = cy - row.astype(jnp.float32)
    rtype = level.row_type[row]  # [size]

    # 1-2: background, tiles
    bg = jnp.asarray(BACKGROUND_COLORS)[level.background]
    stripe = (frac < _F(1 / 6)) | (frac >= _F(5 / 6))
    road = jnp.where(stripe[:, None], jnp.asarray(STRIPE_COLOR), jnp.asarray(ROAD_COLOR))  # [size, 3]
    checker = ((jnp.floor(cx * 2).astype(jnp.int32)[None, :] + jnp.floor(cy * 2).astype(jnp.int32)[:, None]) % 2) == 0
    img = jnp.broadcast_to(bg, (size, size, 3))
    img = jnp.where((rtype == ROAD)[:, None, None], road[:, None, :], img)
    img = jnp.where((rtype == WATER)[:, None, None], jnp.asarray(WATER_COLOR), img)
    img = jnp.where(((rtype == FINISH)[:, None] & checker)[..., None], jnp.asarray(FINISH_COLOR), img)

    # 3: cars, per (road lane, pixel column), then gathered onto pixel rows
    cover = traffic.car_alive[:, None, :] & (jnp.abs(cx[None, :, None] - traffic.car_x[:, None, :]) < CAR_RX)
    car_idx = jnp.argmax(cover, axis=2)  # first covering car
    color = jnp.take_along_axis(traffic.car_color, car_idx, axis=1)  # [3, size]
    v = level.road_speed[:, None, None]
    lead = jnp.where(
        v > 0,
        cx[None, :, None] > traffic.car_x[:, None, :] + (CAR_RX - CAR_NOSE),
        cx[None, :, None] < traffic.car_x[:, None, :] - (CAR_RX - CAR_NOSE),
    )
    nose = jnp.any(cover & lead, axis=2)
    car_rgb = jnp.where(nose[..., None], jnp.asarray(CAR_NOSE_COLORS)[color], jnp.asarray(CAR_COLORS)[color])
    lane = jnp.clip(row - 1, 0, MAX_LANES - 1)
    in_band = (rtype == ROAD) & (jnp.abs(cy - road_lane_y(level)[lane]) < CAR_RY)
    car_px = in_band[:, None] & jnp.any(cover, axis=2)[lane]
    img = jnp.where(car_px[..., None], car_rgb[lane], img)

    # 3: logs
    cover = traffic.log_alive[:, None, :] & (jnp.abs(cx[None, :, None] - traffic.log_x[:, None, :]) < LOG_R)
    lane = jnp.clip(row - level.n_road - 2, 0, MAX_LANES - 1)
    in_band = (rtype == WATER) & (jnp.abs(cy - water_lane_y(level)[lane]) < LOG_R)
    log_px = in_band[:, None] & jnp.any(cover, axis=2)[lane]
    img = jnp.where(log_px[..., None], jnp.asarray(LOG_COLOR), img)

    # 4: frog
    frog = (jnp.abs(cy - frog_y) < FROG_R)[:, None] & (jnp.abs(cx - frog_x) < FROG_R)[None, :]
    img = jnp.where(frog[..., None], jnp.asarray(FROG_COLOR), img)
    return img.astype(jnp.uint8)
