"""Levels for other people's envs (issue 14, items 4 and 6): KwargsLevels switches envs whose level is a Gymnasium id
or constructor kwargs plus a reset seed; StickyLevel refuses an env whose reset ignores ``options["level"]``.

Toy envs stand in for MiniGrid (registered as Gymnasium ids here); the MiniGrid tests run where it is installed.
"""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from pathcl.curricula import make_curriculum
from pathcl.dag import ExplicitDAG
from pathcl.integrations import (
    CurriculumVectorEnv,
    DictObservationWarning,
    KwargsLevels,
    LevelIgnoredError,
    StickyLevel,
    set_levels,
    split_kwargs_level,
)


class Corridor(gymnasium.Env):
    """A corridor of ``length`` steps (a constructor kwarg, like MiniGrid's ``size``); the reset seed draws a
    ``goal`` number (the layout). Observation ``[length, goal, t]``. Its reset ignores ``options``, as MiniGrid's."""

    observation_space = spaces.Box(0.0, 1000.0, (3,), np.float32)
    action_space = spaces.Discrete(2)
    built = 0
    closed = 0

    def __init__(self, length: int = 3):
        Corridor.built += 1
        self.length, self.t, self.goal = int(length), 0, 0

    def _obs(self):
        return np.array([self.length, self.goal, self.t], np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.goal, self.t = int(self.np_random.integers(0, 1000)), 0
        return self._obs(), {"layout": self.goal}

    def step(self, action):
        self.t += 1
        return self._obs(), 1.0, self.t >= self.length, False, {}

    def close(self):
        Corridor.closed += 1


class LevelReader(Corridor):
    """Reads the level from ``options`` the way many envs do: a copy of the options, then a lookup."""

    def reset(self, *, seed=None, options=None):
        opts = dict(options or {})
        self.length = int(opts.get("level", self.length))
        return super().reset(seed=seed)


class Wide(Corridor):
    observation_space = spaces.Box(0.0, 1000.0, (4,), np.float32)


for _id, _entry, _kwargs in (("pathcl-test/Corridor3-v0", Corridor, {"length": 3}),
                             ("pathcl-test/Corridor5-v0", Corridor, {"length": 5}),
                             ("pathcl-test/Corridor-v0", Corridor, {}),
                             ("pathcl-test/Reader-v0", LevelReader, {}),
                             ("pathcl-test/Wide-v0", Wide, {})):
    if _id not in gymnasium.registry:
        gymnasium.register(id=_id, entry_point=_entry, kwargs=_kwargs, max_episode_steps=50)

C3, C5 = "pathcl-test/Corridor3-v0", "pathcl-test/Corridor5-v0"


def goal_of_seed(seed: int) -> int:
    return int(np.random.default_rng(seed).integers(0, 1000))  # what Env.reset(seed=) gives np_random


# --- KwargsLevels ----------------------------------------------------------------------------------------------
def test_a_level_is_an_id_or_kwargs_plus_a_seed():
    assert split_kwargs_level(C3) == (C3, None)
    assert split_kwargs_level((C3, 7)) == (C3, 7)
    assert split_kwargs_level(({"id": C3, "length": 9}, np.int64(2))) == ({"id": C3, "length": 9}, 2)
    assert split_kwargs_level({"id": C3}) == ({"id": C3}, None)
    for bad in (3, (C3, -1), (C3, 1.5), (C3, True), (C3, 1, 2), None):
        with pytest.raises(ValueError, match="KwargsLevels level"):
            split_kwargs_level(bad)


def test_levels_build_cache_and_seed_the_env_and_stick_across_resets():
    built = Corridor.built
    env = KwargsLevels((C3, 7))
    obs, info = env.reset()
    assert obs.tolist() == [3, goal_of_seed(7), 0] and info["level"] == (C3, 7) and info["layout"] == goal_of_seed(7)
    again, _ = env.reset(seed=123)  # the level's seed wins over the call's
    np.testing.assert_array_equal(again, obs)
    obs, info = env.reset(options={"level": (C5, 7)})
    assert obs.tolist() == [5, goal_of_seed(7), 0] and env.level == (C5, 7)
    obs, *_ = env.reset()  # kept: a reset without a level replays the current one
    assert obs[0] == 5
    env.level = (C3, 8)  # the attribute (what set_attr assigns) takes effect at the next reset
    obs, *_ = env.reset()
    assert obs.tolist() == [3, goal_of_seed(8), 0]
    assert Corridor.built == built + 2  # the Corridor3 env was cached, not built again
    obs, *_ = env.reset(options={"level": ({"id": "pathcl-test/Corridor-v0", "length": 9}, 1)})
    assert obs.tolist() == [9, goal_of_seed(1), 0]
    # seed None: the call's seed, then the env's own stream (a new layout every episode)
    first, _ = env.reset(seed=4, options={"level": C5})
    assert first[1] == goal_of_seed(4)
    layouts = {env.reset()[0][1] for _ in range(5)}
    assert len(layouts) > 1
    # every step says which level is played
    _, _, _, _, info = env.step(0)
    assert info["level"] == C5
    env.close()


def test_the_cache_keeps_the_last_constructors_and_closes_the_others():
    closed = Corridor.closed
    env = KwargsLevels(C3, cache_size=1)
    env.reset(options={"level": C5})
    assert Corridor.closed == closed + 1  # the Corridor3 env is closed when the Corridor5 one is built
    env.close()
    assert Corridor.closed == closed + 2
    with pytest.raises(ValueError, match="cache_size"):
        KwargsLevels(C3, cache_size=0)


def test_a_level_with_other_spaces_is_refused():
    env = KwargsLevels(C3)
    with pytest.raises(ValueError, match="same shapes and dtypes"):
        env.reset(options={"level": "pathcl-test/Wide-v0"})


def test_a_factory_builds_kwargs_levels():
    env = KwargsLevels(({"length": 4}, 0), factory=lambda **kw: Corridor(**kw))
    obs, _ = env.reset()
    assert obs[0] == 4


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_levels_stick_across_autoresets_in_a_vector_env(mode):
    envs = SyncVectorEnv([lambda: KwargsLevels(C3) for _ in range(2)], autoreset_mode=mode)
    set_levels(envs, [(C3, 1), (C5, 2)])
    obs, info = envs.reset()
    assert obs[:, 0].tolist() == [3, 5] and list(info["level"]) == [(C3, 1), (C5, 2)]
    for _ in range(12):  # several episodes of both: every autoreset replays each sub-env's level
        obs, _, _, _, info = envs.step(np.zeros(2, dtype=int))
        assert obs[:, 0].tolist() == [3, 5]
        assert obs[0, 1] == goal_of_seed(1) and obs[1, 1] == goal_of_seed(2)
    envs.close()


def test_a_curriculum_over_gymnasium_ids_needs_no_switching_env_of_ones_own():
    dag = ExplicitDAG([((C3, 0), (C3, 1)), ((C3, 1), (C5, 0)), ((C5, 0), (C5, 1))])
    cur = make_curriculum("path", dag, batch_size=4, seed=0, buffer_size=16)
    envs = CurriculumVectorEnv(SyncVectorEnv([lambda: KwargsLevels((C3, 0)) for _ in range(4)]), cur)
    for _ in range(3):
        obs, _ = envs.start_rollout()
        lengths = [3 if level[0] == C3 else 5 for level in envs.batch.levels]
        assert obs[:, 0].tolist() == lengths
        for _ in range(8):
            obs, *_ = envs.step(np.zeros(4, dtype=int))
            assert obs[:, 0].tolist() == lengths
        envs.end_rollout()
    envs.close()


# --- StickyLevel refuses an env that ignores the level ------------------------------------------------------------
def test_sticky_level_refuses_an_env_whose_reset_ignores_the_level():
    env = StickyLevel(gymnasium.make(C3))  # Gymnasium's wrappers pass the options on; Corridor ignores them
    env.reset(seed=0)  # no level given yet: nothing to check
    with pytest.raises(LevelIgnoredError, match="KwargsLevels") as err:
        env.reset(options={"level": 5})
    assert "pathcl-test/Corridor3-v0" in str(err.value) and "options['level']" in str(err.value)
    assert isinstance(err.value, ValueError)
    with pytest.raises(LevelIgnoredError):
        StickyLevel(Corridor(), level=5).reset()


def test_sticky_level_accepts_an_env_that_reads_the_level_and_declared_ones():
    env = StickyLevel(gymnasium.make("pathcl-test/Reader-v0"), level=4)
    obs, _ = env.reset()
    assert obs[0] == 4
    obs, _ = env.reset()  # checked once; the level sticks
    assert obs[0] == 4
    StickyLevel(Corridor(), level=5, check=False).reset()  # the caller's word
    declared = Corridor()
    declared.metadata = {"takes_level_option": True}
    StickyLevel(declared, level=5).reset()
    refusing = Corridor()
    refusing.metadata = {"takes_level_option": False}
    with pytest.raises(LevelIgnoredError, match="declares"):
        StickyLevel(refusing)


def test_the_walker_is_trusted_without_a_check():
    pytest.importorskip("Box2D")
    import pathcl  # noqa: F401  (registers the id)
    from pathcl.envs.bipedal import DEFAULT_LEVEL

    env = StickyLevel(gymnasium.make("pathcl/BipedalWalkerTerrain-v0"), level=DEFAULT_LEVEL)
    env.reset(seed=0)
    env.reset()  # the level sticks through the wrapper
    assert env.unwrapped.level == DEFAULT_LEVEL
    env.close()


# --- MiniGrid (where installed: pip install "minigrid>=3.2"; see the README) ---------------------------------------
def test_minigrid_ids_through_kwargs_levels_and_sticky_level_refusing_them():
    pytest.importorskip("minigrid")
    with pytest.raises(LevelIgnoredError, match="MiniGrid-Empty-5x5-v0"):
        StickyLevel(gymnasium.make("MiniGrid-Empty-5x5-v0")).reset(options={"level": 3})
    with pytest.warns(DictObservationWarning, match="ImgObsWrapper"):  # a bare id: Dict observations
        env = KwargsLevels(("MiniGrid-Empty-5x5-v0", 0))
    a, _ = env.reset(options={"level": ("MiniGrid-DoorKey-8x8-v0", 3)})
    b, info = env.reset()
    np.testing.assert_array_equal(a["image"], b["image"])  # the level's seed: the same layout again
    assert info["level"] == ("MiniGrid-DoorKey-8x8-v0", 3) and env.unwrapped.env.unwrapped.width == 8
    env.close()


def test_minigrid_dict_observations_warn_with_the_factory_that_flattens_them():
    pytest.importorskip("minigrid")
    import warnings

    from gymnasium.wrappers import FlattenObservation
    from minigrid.wrappers import ImgObsWrapper

    with pytest.warns(DictObservationWarning, match="MlpPolicy") as got:
        KwargsLevels(("MiniGrid-Empty-5x5-v0", 0)).close()
    (message,) = [str(w.message) for w in got if w.category is DictObservationWarning]
    assert "\n" not in message and "MlpPolicy" in message  # one line, saying who needs what
    assert "FlattenObservation(minigrid.wrappers.ImgObsWrapper(gymnasium.make(id)))" in message
    # the factory it shows (examples/cleanrl_minigrid.py's) gives one flat Box, and no warning
    with warnings.catch_warnings():
        warnings.simplefilter("error", DictObservationWarning)
        env = KwargsLevels(("MiniGrid-Empty-5x5-v0", 0),
                           factory=lambda id: FlattenObservation(ImgObsWrapper(gymnasium.make(id))))
    assert isinstance(env.observation_space, spaces.Box) and env.observation_space.shape == (147,)
    env.close()


class DictCorridor(Corridor):
    observation_space = spaces.Dict({"pos": spaces.Box(0.0, 1000.0, (3,), np.float32), "dir": spaces.Discrete(4)})

    def _obs(self):
        return {"pos": super()._obs(), "dir": 0}


def test_dict_observations_warn_once_in_one_line_and_box_ones_do_not():
    import warnings

    with pytest.warns(DictObservationWarning, match=r"\(dir, pos\)") as got:
        KwargsLevels(({"length": 3}, 0), factory=DictCorridor).close()
    (message,) = [str(w.message) for w in got if w.category is DictObservationWarning]
    assert "\n" not in message and "(dir, pos)" in message
    # a keyword-dict level: the factory takes keywords
    assert "lambda **kw: gymnasium.wrappers.FlattenObservation(gymnasium.make(**kw))" in message
    assert "ImgObsWrapper" not in message
    with warnings.catch_warnings():
        warnings.simplefilter("error", DictObservationWarning)
        KwargsLevels((C3, 0)).close()  # a Box: nothing to say
        flat = KwargsLevels(({"length": 3}, 0), factory=lambda **kw: gymnasium.wrappers.FlattenObservation(
            DictCorridor(**kw)))
    assert isinstance(flat.observation_space, spaces.Box)
    flat.close()
