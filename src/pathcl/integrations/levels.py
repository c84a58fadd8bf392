"""Giving each sub-environment of a Gymnasium vector env its own level, kept across autoresets.

The convention (the walker follows it natively; :class:`StickyLevel` adds it to any environment):

- a single env takes a level at reset, ``env.reset(options={"level": level})``, and **keeps** it: a reset
  without a ``"level"`` option (what a vector env's autoreset does) replays the current level;
- the current level is the attribute ``level``, so a vector env sets one level per sub-env with Gymnasium's
  own per-sub-env setter, a list with one value per sub-env::

      envs.set_attr("level", [level_0, ..., level_{B-1}])   # = set_levels(envs, levels)
      obs, info = envs.reset(seed=seed)                     # every sub-env starts on its level

  Assigned levels take effect at each sub-env's next reset (explicit or automatic) and stay until the next
  assignment. ``options={"level": ...}`` on a *vector* env's ``reset`` cannot work - Gymnasium passes the
  same options to every sub-env - except through :class:`pathcl.integrations.CurriculumVectorEnv`, whose
  ``reset(options={"level": [one per sub-env]})`` does the ``set_attr`` above.

Any environment whose ``reset`` reads ``options["level"]`` gets the convention by one wrapper in its factory::

    envs = gymnasium.vector.SyncVectorEnv([lambda: StickyLevel(MyLevelEnv()) for _ in range(8)])

:class:`StickyLevel` refuses (:class:`LevelIgnoredError`) an env whose ``reset`` never reads ``options["level"]``,
such as ``gymnasium.make("MiniGrid-Empty-5x5-v0")``: its levels would be silently ignored.

An env whose level is *how it is built* - a Gymnasium id or constructor keyword arguments - plus a reset seed
(MiniGrid, most Gymnasium suites) needs no level-reading ``reset`` at all: :class:`KwargsLevels` is the
switching env. A curriculum DAG over MiniGrid ids::

    dag = ExplicitDAG([("MiniGrid-Empty-5x5-v0", "MiniGrid-DoorKey-5x5-v0"),
                       ("MiniGrid-DoorKey-5x5-v0", "MiniGrid-DoorKey-8x8-v0")])
    cur = make_curriculum("path", dag, batch_size=8, seed=0, buffer_size=32)
    envs = CurriculumVectorEnv(gymnasium.vector.SyncVectorEnv(
        [lambda: KwargsLevels("MiniGrid-Empty-5x5-v0") for _ in range(8)]), cur)

(a level ``"MiniGrid-DoorKey-8x8-v0"`` is a fresh random layout of that id every episode; a level
``("MiniGrid-DoorKey-8x8-v0", 7)`` the one layout of reset seed 7; ``({"id": "MiniGrid-Empty-v0", "size": 12}, 3)``
builds ``gymnasium.make(id="MiniGrid-Empty-v0", size=12)``).
"""

from __future__ import annotations

import numbers
import warnings
from collections import OrderedDict
from collections.abc import Callable, Hashable, Mapping, Sequence
from typing import Any

import gymnasium

__all__ = ["LEVEL_ATTR", "LEVEL_OPTION_FLAG", "DictObservationWarning", "KwargsLevels", "LevelIgnoredError",
           "StickyLevel", "set_levels", "check_level_attribute", "split_kwargs_level"]

#: The sub-env attribute (and reset-option key) that holds a level.
LEVEL_ATTR = "level"

#: ``env.metadata[LEVEL_OPTION_FLAG] = True``: the env declares that its ``reset`` reads ``options["level"]``, and
#: :class:`StickyLevel` does not check it (``False``: it declares that it does not, and StickyLevel refuses it).
LEVEL_OPTION_FLAG = "takes_level_option"


class DictObservationWarning(UserWarning):
    """:class:`KwargsLevels` over an env with ``Dict`` observations (MiniGrid's image, direction and mission): SB3's
    ``MlpPolicy`` (and any flat MLP) needs one ``Box``, so the factory should flatten them. The message shows the
    factory; silence it with ``warnings.filterwarnings("ignore", category=DictObservationWarning)`` where a
    ``Dict``-aware policy (SB3's ``MultiInputPolicy``) reads them."""


def _flattening_hint(space: gymnasium.spaces.Dict, kwargs: bool) -> str:
    """The one-line advice of :class:`DictObservationWarning` for ``space`` (``kwargs``: the levels are keyword
    dicts, so the factory takes ``**kwargs`` instead of an id)."""
    keys = ", ".join(map(str, space.spaces))
    arg, make = ("**kw", "gymnasium.make(**kw)") if kwargs else ("id", "gymnasium.make(id)")
    if "image" in space.spaces:  # MiniGrid's: a Text mission cannot be flattened, the image alone is the input
        fix = f"factory=lambda {arg}: gymnasium.wrappers.FlattenObservation(minigrid.wrappers.ImgObsWrapper({make}))"
    else:
        fix = f"factory=lambda {arg}: gymnasium.wrappers.FlattenObservation({make})"
    return (f"KwargsLevels: the env has Dict observations ({keys}); SB3's MlpPolicy needs one Box, so flatten them "
            f"in the factory: {fix} (or use a Dict-aware policy: SB3's MultiInputPolicy)")


class LevelIgnoredError(ValueError):
    """:class:`StickyLevel` got an env that ignores ``reset(options={"level": ...})``: levels would be lost."""


class _ReadRecorder(dict):
    """The reset options, noting whether the env read the ``"level"`` key (or went through all keys, as a copy
    ``dict(options)`` or ``{**options}`` does)."""

    def __init__(self, *args: Any, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self.read = False

    def _note(self, key: Any) -> None:
        if key == LEVEL_ATTR:
            self.read = True

    def __getitem__(self, key):
        self._note(key)
        return super().__getitem__(key)

    def get(self, key, default=None):
        self._note(key)
        return super().get(key, default)

    def __contains__(self, key):
        self._note(key)
        return super().__contains__(key)

    def pop(self, key, *default):
        self._note(key)
        return super().pop(key, *default)

    def setdefault(self, key, default=None):
        self._note(key)
        return super().setdefault(key, default)

    def _all(self):
        self.read = True

    def keys(self):
        self._all()
        return super().keys()

    def items(self):
        self._all()
        return super().items()

    def values(self):
        self._all()
        return super().values()

    def __iter__(self):
        self._all()
        return super().__iter__()

    def copy(self):
        self._all()
        return dict(super().items())


def _declared(env: gymnasium.Env) -> bool | None:
    """What ``env`` declares about reading ``options["level"]``: its metadata flag (:data:`LEVEL_OPTION_FLAG`),
    else True when its base env keeps a ``level`` attribute itself (the convention, like the walker), else None."""
    flag = (getattr(env, "metadata", None) or {}).get(LEVEL_OPTION_FLAG)
    if flag is not None:
        return bool(flag)
    return True if hasattr(env.unwrapped, LEVEL_ATTR) else None


def _env_name(env: gymnasium.Env) -> str:
    spec = getattr(env, "spec", None)
    return f"{spec.id!r}" if spec is not None and getattr(spec, "id", None) else type(env.unwrapped).__name__


class StickyLevel(gymnasium.Wrapper):
    """Keep the level of an env whose ``reset`` takes ``options={"level": ...}`` across later resets.

    Every reset passes ``options["level"] = self.level`` to the wrapped env unless the call gives a level
    itself (which then becomes the current one), so a vector env's autoreset replays the level, and
    ``envs.set_attr("level", levels)`` assigns per-sub-env levels (Gymnasium's ``set_wrapper_attr`` finds
    this attribute first).

    The first reset that passes a level checks that the env's ``reset`` reads ``options["level"]`` (the options
    it gets note an access to that key, or a copy of them; nothing is reset twice), and raises
    :class:`LevelIgnoredError` when it does not, e.g. for ``gymnasium.make("MiniGrid-Empty-5x5-v0")``, whose
    ``reset`` ignores ``options``. An env declares itself with ``metadata["takes_level_option"]``
    (:data:`LEVEL_OPTION_FLAG`; ``False`` is refused at construction); a base env with its own ``level`` attribute
    (the walker) is trusted.

    Args:
        env: the environment; its ``reset`` must accept ``options={"level": x}`` for the levels you give.
        level: the starting level; default None: no level option until one is given (the env's own default).
        check: check that the env reads the level (default True); False for an env whose ``reset`` reads it in a
            way the check cannot see (C code reading the dict directly).

    Attributes:
        level: the current level (assign to use it from the next reset).

    Raises:
        LevelIgnoredError (a ``ValueError``): the env declares that it takes no level, or (at the first reset with
            a level) its ``reset`` did not read ``options["level"]``.
    """

    def __init__(self, env: gymnasium.Env, level: Any = None, *, check: bool = True):
        super().__init__(env)
        self.level = level
        declared = _declared(env)
        if check and declared is False:
            raise LevelIgnoredError(self._ignored_message(f'it declares metadata["{LEVEL_OPTION_FLAG}"] = False'))
        self._checked = (not check) or declared is True

    def _ignored_message(self, why: str) -> str:
        return (f"StickyLevel: the env {_env_name(self.env)} ignores reset(options={{'level': ...}}) ({why}), so "
                "its levels would be silently lost. For an env whose level is its constructor arguments or Gymnasium "
                "id plus a reset seed (MiniGrid ids), use pathcl.integrations.KwargsLevels instead of StickyLevel; "
                "otherwise make its reset read options['level'] (and declare "
                f'metadata["{LEVEL_OPTION_FLAG}"] = True, or pass StickyLevel(env, check=False), if it reads it in a '
                "way this check cannot see)")

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        options = dict(options or {})
        if LEVEL_ATTR in options:
            self.level = options[LEVEL_ATTR]
        elif self.level is not None:
            options[LEVEL_ATTR] = self.level
        if self._checked or LEVEL_ATTR not in options:
            return self.env.reset(seed=seed, options=options or None)
        recorder = _ReadRecorder(options)
        out = self.env.reset(seed=seed, options=recorder)
        if not recorder.read:
            raise LevelIgnoredError(self._ignored_message(f"its reset never read options['level'] = {self.level!r}"))
        self._checked = True
        return out


def check_level_attribute(envs: Any) -> None:
    """Raise ``ValueError`` unless every sub-env of ``envs`` has a ``level`` attribute.

    Gymnasium's ``set_attr`` *creates* a missing attribute on the outermost wrapper, where nothing reads it,
    so levels given to an env without the convention would be silently ignored; this check turns that into
    an error that says what to change.
    """
    base = envs.unwrapped
    try:
        base.get_attr(LEVEL_ATTR)
    except Exception as err:  # AttributeError, or whatever an async worker sends back for it
        raise ValueError(
            f"the sub-environments have no {LEVEL_ATTR!r} attribute ({type(err).__name__}: {err}); wrap each one "
            "in pathcl.integrations.StickyLevel in the vector env's factories (its reset must take "
            'options={"level": ...}), give the env a settable, sticky `level` like pathcl/BipedalWalkerTerrain-v0, '
            "or, for an env whose level is a Gymnasium id or constructor kwargs plus a reset seed (MiniGrid), build "
            "each sub-env as pathcl.integrations.KwargsLevels(first_level)"
        ) from None


def set_levels(envs: Any, levels: Sequence[Any]) -> None:
    """Assign ``levels[i]`` to sub-env ``i`` of a Gymnasium vector env (from each sub-env's next reset on).

    ``envs`` may be wrapped (``gymnasium.vector.VectorWrapper``); the levels go to the base Sync/Async
    vector env's ``set_attr("level", ...)``.

    Raises:
        ValueError: ``levels`` does not have one entry per sub-env.
    """
    levels = list(levels)
    if len(levels) != envs.num_envs:
        raise ValueError(f"levels must have one entry per sub-environment ({envs.num_envs}), got {len(levels)}")
    envs.unwrapped.set_attr(LEVEL_ATTR, levels)


def split_kwargs_level(level: Any) -> tuple[str | dict[str, Any], int | None]:
    """A :class:`KwargsLevels` level as ``(constructor, seed)``.

    The forms: a Gymnasium id (``"MiniGrid-DoorKey-8x8-v0"``) or a dict of constructor keyword arguments
    (``{"id": "MiniGrid-Empty-v0", "size": 12}``), each with reset seed None; or a pair ``(id or dict, seed)``
    with ``seed`` an integer >= 0 or None.

    Raises:
        ValueError: anything else (the message shows the forms).
    """
    if isinstance(level, str | Mapping):
        return (level if isinstance(level, str) else dict(level)), None
    if isinstance(level, tuple | list) and len(level) == 2 and isinstance(level[0], str | Mapping):
        ctor, seed = level
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0):
            raise ValueError(f"the seed of KwargsLevels level {level!r} must be an integer >= 0 or None, got {seed!r}")
        return (ctor if isinstance(ctor, str) else dict(ctor)), (None if seed is None else int(seed))
    raise ValueError(f"a KwargsLevels level is a Gymnasium id, a dict of constructor keyword arguments, or a pair "
                     f"(id or dict, reset seed), e.g. ('MiniGrid-DoorKey-8x8-v0', 3); got {level!r}")


def _freeze(value: Any) -> Hashable:
    """A hashable stand-in for constructor kwargs (dicts as sorted items, lists as tuples; others by repr)."""
    if isinstance(value, Mapping):
        return tuple(sorted((str(k), _freeze(v)) for k, v in value.items()))
    if isinstance(value, list | tuple):
        return tuple(_freeze(v) for v in value)
    try:
        hash(value)
    except TypeError:
        return repr(value)
    return value


def _same_structure(a: gymnasium.Space, b: gymnasium.Space) -> bool:
    """Equal spaces, or the same structure: Dict / Tuple of the same keys / length, Box of the same shape and dtype,
    Discrete / MultiDiscrete of the same sizes, any other space of the same type (bounds and MiniGrid's mission
    text spaces may differ: the levels' envs still stack into one vector env)."""
    from gymnasium import spaces

    if a == b:
        return True
    if type(a) is not type(b):
        return False
    if isinstance(a, spaces.Dict):
        return a.spaces.keys() == b.spaces.keys() and all(_same_structure(a[k], b[k]) for k in a.spaces)
    if isinstance(a, spaces.Tuple):
        return len(a) == len(b) and all(_same_structure(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, spaces.Box):
        return a.shape == b.shape and a.dtype == b.dtype
    if isinstance(a, spaces.Discrete | spaces.MultiDiscrete | spaces.MultiBinary):
        return False  # their sizes are all they are, and they differ
    return True


class KwargsLevels(gymnasium.Env):
    """A switching env for levels that are constructor arguments plus a reset seed (MiniGrid and the like).

    A **level** is ``(constructor, seed)`` (:func:`split_kwargs_level`): ``constructor`` a Gymnasium id (built with
    ``factory(id)``) or a dict of keyword arguments (built with ``factory(**kwargs)``), ``seed`` the reset seed of
    the level's episodes (None: the built env's own random stream, a new layout every episode; a bare id or dict is
    a level with seed None). The default ``factory`` is ``gymnasium.make``, so ``"MiniGrid-DoorKey-8x8-v0"``,
    ``("MiniGrid-DoorKey-8x8-v0", 7)`` and ``({"id": "MiniGrid-Empty-v0", "size": 12}, 3)`` are levels.

    The env follows the level convention of this module (no :class:`StickyLevel` needed): the current level is
    the attribute ``level`` (``envs.set_attr("level", levels)``, or ``reset(options={"level": ...})``); it takes
    effect at the next reset and stays across autoresets. Each reset builds the level's env, or takes it from a
    cache of the last ``cache_size`` constructors used (the least recently used is closed beyond that), and resets
    it with the level's seed (the reset call's ``seed`` only when the level's seed is None). Other reset options
    go to the built env. ``info["level"]`` of every reset and step is the level of the episode being played.

    The observation and action spaces, ``metadata`` and ``render_mode`` are those of the first level's env; every
    other level must build an env with spaces of the same structure (shapes, dtypes, sizes; Box bounds and MiniGrid's
    mission spaces may differ), as a vector env stacks them into one. Where they are a ``Dict`` (MiniGrid's bare
    ids), construction warns once, in one line (:class:`DictObservationWarning`), with the flattening factory SB3's
    ``MlpPolicy`` needs: ``FlattenObservation(ImgObsWrapper(gymnasium.make(id)))`` for MiniGrid (the factory of
    ``examples/cleanrl_minigrid.py``, which ``examples/sb3_minigrid.py`` uses too), ``FlattenObservation`` alone for
    other ``Dict`` spaces.

    Args:
        level: the first level (required: it defines the spaces).
        factory: ``factory(id)`` / ``factory(**kwargs) -> gymnasium.Env``; default ``gymnasium.make``. Fixed
            arguments for every level go in a partial, e.g. ``functools.partial(gymnasium.make,
            render_mode="rgb_array")``, or a factory that adds wrappers (``ImgObsWrapper``).
        cache_size: built envs kept, at least 1; default 8.

    Attributes:
        level: the current level (assign to use it from the next reset).
        env: the built env of the episode being played (the first level's before any reset).

    Raises:
        ValueError: a level not of the forms above, ``cache_size < 1``, or a level whose env has other spaces.
    """

    def __init__(self, level: Any, *, factory: Callable[..., gymnasium.Env] = gymnasium.make, cache_size: int = 8):
        if isinstance(cache_size, bool) or not isinstance(cache_size, int) or cache_size < 1:
            raise ValueError(f"cache_size must be an integer >= 1, got {cache_size!r}")
        self._factory = factory
        self._cache_size = cache_size
        self._cache: OrderedDict[Hashable, gymnasium.Env] = OrderedDict()
        self.level = level
        self._active = level
        ctor = split_kwargs_level(level)[0]
        first = self._env_for(ctor)
        self.env = first
        self.observation_space = first.observation_space
        self.action_space = first.action_space
        self.metadata = {**(first.metadata or {}), LEVEL_OPTION_FLAG: True}
        self.render_mode = first.render_mode
        if isinstance(self.observation_space, gymnasium.spaces.Dict):
            warnings.warn(_flattening_hint(self.observation_space, isinstance(ctor, dict)), DictObservationWarning,
                          stacklevel=2)

    def _env_for(self, ctor: str | dict[str, Any]) -> gymnasium.Env:
        key = ("id", ctor) if isinstance(ctor, str) else ("kwargs", _freeze(ctor))
        if key in self._cache:
            self._cache.move_to_end(key)
            return self._cache[key]
        env = self._factory(ctor) if isinstance(ctor, str) else self._factory(**ctor)
        if hasattr(self, "observation_space"):
            for what in ("observation_space", "action_space"):
                if not _same_structure(getattr(env, what), getattr(self, what)):
                    env.close()
                    raise ValueError(f"KwargsLevels: the env of constructor {ctor!r} has {what} {getattr(env, what)}, "
                                     f"but the first level's is {getattr(self, what)}; every level must build an env "
                                     "with the same shapes and dtypes (make them equal in the factory, e.g. with a "
                                     "wrapper)")
        self._cache[key] = env
        while len(self._cache) > self._cache_size:
            _, old = self._cache.popitem(last=False)  # never the one just built (the newest)
            old.close()
        return env

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        options = dict(options or {})
        if LEVEL_ATTR in options:
            self.level = options.pop(LEVEL_ATTR)
        ctor, level_seed = split_kwargs_level(self.level)
        self.env = self._env_for(ctor)
        self._active = self.level
        obs, info = self.env.reset(seed=seed if level_seed is None else level_seed, options=options or None)
        return obs, {**info, LEVEL_ATTR: self._active}

    def step(self, action: Any):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, terminated, truncated, {**info, LEVEL_ATTR: self._active}

    def render(self):
        return self.env.render()

    def close(self):
        for env in self._cache.values():
            env.close()
        self._cache.clear()
        super().close()
