"""Gymnasium BipedalWalker whose terrain is a level ``(theta, seed)`` (POET / ACCEL parameterization).

:class:`BipedalWalkerTerrain` subclasses Gymnasium's own ``BipedalWalker`` and replaces only its terrain
generation, so physics, the 24-dim observation, the 4-dim action, the reward (forward progress, torque
cost, -100 on a fall) and termination are Gymnasium's. The terrain comes from
:func:`pathcl.envs.bipedal.terrain.generate_terrain`, seeded by the level's seed alone; the env's
``np_random`` (seeded by ``reset(seed=...)``) still draws the walker's initial push and the clouds, so
pass both a level and a reset seed to reproduce an episode exactly. Every ``reset`` builds a fresh Box2D
world, so an episode is reproducible in a reused environment too (Gymnasium's own env reuses its world,
whose internal state then depends on earlier episodes).

Giving a level (registered as ``pathcl/BipedalWalkerTerrain-v0`` with a 2000-step ``TimeLimit``)::

    env = gymnasium.make("pathcl/BipedalWalkerTerrain-v0")
    obs, info = env.reset(seed=0, options={"level": {"params": [8 floats], "seed": 123}})

The level is *sticky*: a ``reset`` without a ``"level"`` option replays the current level (initially the
flat default, or the ``level`` constructor argument), so a vector env's autoreset repeats each worker's
level. ``options={"level": None}`` goes back to the default. Per-worker levels in a vector env::

    envs.set_attr("level", family.stack(levels))   # takes effect at the next reset
    envs.reset(seed=seeds)
"""

from __future__ import annotations

from typing import Any

import Box2D
from gymnasium.envs.box2d.bipedal_walker import BipedalWalker
from gymnasium.utils import EzPickle

from .family import DEFAULT_LEVEL, ENV_ID, MAX_EPISODE_STEPS, WalkerLevel, level_from_dict
from .terrain import TERRAIN_LENGTH, Terrain, generate_terrain

__all__ = ["BipedalWalkerTerrain", "ENV_ID", "MAX_EPISODE_STEPS"]


# Gymnasium's colours (0-255), so rendered terrains look like the stock environment.
_BLOCK_FILL, _BLOCK_EDGE = (255, 255, 255), (153, 153, 153)
_GROUND_FILL = (102, 153, 76)


class BipedalWalkerTerrain(BipedalWalker):
    """BipedalWalker on a parameterized terrain.

    Args:
        render_mode: ``None``, ``"rgb_array"`` (400 x 600 x 3 uint8 frames) or ``"human"``.
        level: the starting level, a :class:`WalkerLevel` or ``{"params": [...], "seed": int}``;
            default: the flat level (all zeros, ``stair_steps = 1``, seed 0).

    Attributes:
        level: the current :class:`WalkerLevel` (assign a level or dict to use it from the next reset).
        terrain_data: the :class:`~pathcl.envs.bipedal.terrain.Terrain` of the last reset.
    """

    def __init__(self, render_mode: str | None = None, level: WalkerLevel | dict | None = None):
        super().__init__(render_mode=render_mode, hardcore=False)
        # Gymnasium's EzPickle recorded (render_mode, hardcore); record our own arguments instead so that
        # a pickled / copied env is rebuilt with the right constructor signature.
        start = DEFAULT_LEVEL if level is None else self._parse(level)
        EzPickle.__init__(self, render_mode=render_mode, level=start)
        self._level: WalkerLevel = start
        self.terrain_data: Terrain | None = None

    @staticmethod
    def _parse(level: Any) -> WalkerLevel:
        return level_from_dict(level)

    @property
    def level(self) -> WalkerLevel:
        return self._level

    @level.setter
    def level(self, value: WalkerLevel | dict | None) -> None:
        self._level = DEFAULT_LEVEL if value is None else self._parse(value)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Reset onto ``options["level"]`` if given (else the current level); see the module docstring.

        Raises:
            ValueError: the level dict is malformed (wrong keys, length, range or seed).
        """
        if options is not None and "level" in options:
            self.level = options["level"]
        # A fresh Box2D world per episode. Gymnasium destroys the old bodies and builds the new ones in the
        # *same* world, whose broad-phase tree and contact lists keep their history (proxy ids, pair order),
        # so the same level and seed could give a different episode in a reused env (e.g. after an episode
        # on another level, as in a vector env's worker). A new world makes each episode depend only on
        # (level, reset seed, actions).
        self._destroy()
        self.world = Box2D.b2World()
        return super().reset(seed=seed, options=options)

    def _generate_terrain(self, hardcore: bool) -> None:
        """Build Box2D bodies for the current level's terrain (replaces Gymnasium's generator).

        ``hardcore`` (Gymnasium's flag) is ignored: the level decides which obstacles exist.
        """
        terrain = generate_terrain(self._level.params, self._level.seed)
        self.terrain_data = terrain
        self.hardcore = terrain.hardcore
        self.terrain = []
        for block in terrain.obstacles:
            self.fd_polygon.shape.vertices = list(block.vertices)
            body = self.world.CreateStaticBody(fixtures=self.fd_polygon)
            body.color1, body.color2 = _BLOCK_FILL, _BLOCK_EDGE
            self.terrain.append(body)
        self.terrain_x = terrain.x.tolist()
        self.terrain_y = terrain.y.tolist()
        self.terrain_poly = []
        for i in range(TERRAIN_LENGTH - 1):
            segment = [(self.terrain_x[i], self.terrain_y[i]), (self.terrain_x[i + 1], self.terrain_y[i + 1])]
            self.fd_edge.shape.vertices = segment
            body = self.world.CreateStaticBody(fixtures=self.fd_edge)
            color = (76, 255 if i % 2 == 0 else 204, 76)
            body.color1 = body.color2 = color
            self.terrain.append(body)
            self.terrain_poly.append((segment + [(segment[1][0], 0), (segment[0][0], 0)], _GROUND_FILL))
        # Gymnasium draws the edges first and the blocks over them.
        self.terrain.reverse()
