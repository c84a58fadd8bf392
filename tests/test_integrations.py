"""pathcl inside other people's loops (issue 10, item 1): Gymnasium ids, the level convention, the vector-env
wrapper and the CleanRL-style example (``examples/cleanrl_path.py``, a few hundred steps).

The SB3 callback has its own file, ``tests/test_integrations_sb3.py``, skipped where SB3 is not installed.
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import gymnasium
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from pathcl.curricula import make_curriculum, preset
from pathcl.dag import ExplicitDAG
from pathcl.integrations import CurriculumVectorEnv, RolloutFeedback, StickyLevel, set_levels
from pathcl.scores import slot_scores

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "cleanrl_path.py"


class Steps(gymnasium.Env):
    """Level k: an episode of k steps, reward ``k + action`` per step. Not sticky by itself (the default level 1
    comes back at every reset without a level option), so :class:`StickyLevel` is what keeps levels.

    ``finished``: ``(level, return)`` of every episode it completed, to check what the curriculum is told.
    """

    observation_space = spaces.Box(0.0, 100.0, (1,), np.float32)
    action_space = spaces.Discrete(2)

    def __init__(self):
        self.k, self.t, self.ret = 1, 0, 0.0
        self.finished: list[tuple[int, float]] = []
        self.reset_levels: list[int] = []

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.k = int((options or {}).get("level", 1))
        self.t, self.ret = 0, 0.0
        self.reset_levels.append(self.k)
        return np.array([0.0], np.float32), {}

    def step(self, action):
        self.t += 1
        reward = float(self.k + int(action))
        self.ret += reward
        done = self.t >= self.k
        if done:
            self.finished.append((self.k, self.ret))
        return np.array([self.t], np.float32), reward, done, False, {}


def chain(n=6):
    return ExplicitDAG([(i, i + 1) for i in range(1, n)])


def spy(curriculum):
    """Record every ``update`` the curriculum gets (the batch and the per-slot arrays)."""
    calls = []
    update = curriculum.update

    def recording_update(batch, *, returns, scores, episodes):
        calls.append({"levels": list(batch.levels), "train": batch.train, "returns": np.array(returns),
                      "scores": np.array(scores), "episodes": np.array(episodes)})
        update(batch, returns=returns, scores=scores, episodes=episodes)

    curriculum.update = recording_update
    return calls


def steps_envs(b, mode=AutoresetMode.SAME_STEP):
    return SyncVectorEnv([lambda: StickyLevel(Steps()) for _ in range(b)], autoreset_mode=mode)


@pytest.mark.parametrize("mode", [AutoresetMode.SAME_STEP, AutoresetMode.NEXT_STEP])
def test_levels_reach_the_sub_envs_stick_across_autoresets_and_returns_are_per_slot(mode):
    b, horizon = 4, 13
    cur = make_curriculum("dr", chain(), batch_size=b, seed=1)
    calls = spy(cur)
    envs = CurriculumVectorEnv(steps_envs(b, mode), cur)
    subs = [e.env for e in envs.unwrapped.envs]  # the Steps inside each StickyLevel
    rng = np.random.default_rng(0)
    for it in range(5):
        before = [len(s.finished) for s in subs]
        resets_before = [len(s.reset_levels) for s in subs]
        envs.start_rollout(seed=it)
        batch_levels = list(envs.batch.levels)
        for _ in range(horizon):
            envs.step(rng.integers(0, 2, size=b))
        got = envs.end_rollout()
        assert calls[-1]["levels"] == batch_levels
        for i, sub in enumerate(subs):
            # every reset of the rollout (the first and each autoreset) was onto the slot's level
            assert set(sub.reset_levels[resets_before[i]:]) == {batch_levels[i]}
            episodes = sub.finished[before[i]:]
            assert {lv for lv, _ in episodes} <= {batch_levels[i]}
            assert calls[-1]["episodes"][i] == len(episodes)
            expected = np.mean([r for _, r in episodes]) if episodes else 0.0
            assert calls[-1]["returns"][i] == pytest.approx(expected)
            if mode == AutoresetMode.SAME_STEP:  # k steps per episode; NEXT_STEP adds one reset step each
                assert len(episodes) == horizon // batch_levels[i]
        np.testing.assert_array_equal(got.mean_return, calls[-1]["returns"])
    assert len(calls) == 5


def test_scores_are_pathcl_scores_of_the_values_the_trainer_passes():
    b, horizon = 3, 11
    cur = make_curriculum("dr", chain(), batch_size=b, seed=2)
    calls = spy(cur)
    envs = CurriculumVectorEnv(steps_envs(b), cur, gamma=0.9, gae_lambda=0.8)
    envs.start_rollout(seed=0)
    rewards, dones = [], []
    for _ in range(horizon):
        _, r, term, trunc, _ = envs.step(np.ones(b, dtype=int))
        rewards.append(r)
        dones.append(term | trunc)
    values = np.random.default_rng(0).normal(size=(horizon, b))
    last = np.array([0.5, -1.0, 2.0])
    envs.end_rollout(values=values, last_value=last)
    expected = slot_scores(np.array(rewards), values, np.array(dones), last, gamma=0.9, gae_lambda=0.8)
    np.testing.assert_allclose(calls[-1]["scores"], expected.scores)
    np.testing.assert_allclose(calls[-1]["returns"], expected.mean_return)

    # MaxMC: R_max - V_t, with R_max remembered across rollouts of the same level
    cur = make_curriculum("dr", ExplicitDAG([], nodes=[3]), batch_size=1, seed=0)
    calls = spy(cur)
    envs = CurriculumVectorEnv(steps_envs(1), cur, score="maxmc")
    for action, expected_rmax in ((1, 12.0), (0, 12.0)):  # level 3: return 12 with action 1, 9 with action 0
        envs.start_rollout()
        for _ in range(3):
            envs.step(np.array([action]))
        envs.end_rollout(values=np.zeros((3, 1)))
        assert calls[-1]["scores"][0] == pytest.approx(expected_rmax)


def test_next_step_reset_steps_are_left_out_of_the_score():
    cur = make_curriculum("dr", ExplicitDAG([], nodes=[2]), batch_size=1, seed=0)
    calls = spy(cur)
    envs = CurriculumVectorEnv(steps_envs(1, AutoresetMode.NEXT_STEP), cur, gamma=0.9, gae_lambda=0.8)
    envs.start_rollout()
    for _ in range(5):  # steps 0, 1 (done), 2 (reset only), 3, 4 (done)
        envs.step(np.array([0]))
    values = np.array([[1.0], [2.0], [99.0], [1.0], [2.0]])
    envs.end_rollout(values=values, last_value=np.array([7.0]))
    kept = [0, 1, 3, 4]
    expected = slot_scores(np.full(4, 2.0), values[kept, 0], np.array([0, 1, 0, 1]), 7.0, gamma=0.9, gae_lambda=0.8)
    assert calls[-1]["scores"][0] == pytest.approx(expected.scores[0])
    assert calls[-1]["episodes"][0] == 2 and calls[-1]["returns"][0] == pytest.approx(4.0)


def test_fallback_without_values_is_best_minus_mean_return():
    cur = make_curriculum("dr", ExplicitDAG([], nodes=[2]), batch_size=1, seed=0)
    calls = spy(cur)
    envs = CurriculumVectorEnv(steps_envs(1), cur)
    envs.start_rollout()
    for action in (1, 1, 0, 0):  # two episodes of level 2: returns 6 and 4
        envs.step(np.array([action]))
    envs.end_rollout()
    assert calls[-1]["returns"][0] == 5.0 and calls[-1]["scores"][0] == pytest.approx(1.0)
    envs.start_rollout()
    for _ in range(2):  # one episode, return 4; the level's best so far is 6
        envs.step(np.array([0]))
    envs.end_rollout()
    assert calls[-1]["scores"][0] == pytest.approx(2.0)
    envs.start_rollout()
    envs.step(np.array([0]))  # no episode completed: score 0, episodes 0
    envs.end_rollout()
    assert calls[-1]["episodes"][0] == 0 and calls[-1]["scores"][0] == 0.0


def test_path_through_the_wrapper_and_exploratory_batches():
    b = 4
    cur = make_curriculum("robust-plr", chain(), batch_size=b, seed=0,
                          **{**preset("minigrid", "robust-plr"), "buffer_size": 4})
    calls = spy(cur)
    envs = CurriculumVectorEnv(steps_envs(b), cur)
    trained = 0
    for _ in range(8):
        envs.start_rollout()
        for _ in range(6):
            envs.step(np.zeros(b, dtype=int))
        train = envs.batch.train
        envs.end_rollout(values=np.zeros((6, b)), last_value=np.zeros(b))
        trained += train
    assert [c["train"] for c in calls].count(False) >= 1  # Robust PLR: new levels are only scored
    assert trained == [c["train"] for c in calls].count(True) == cur.num_updates


def test_vector_reset_takes_one_level_per_sub_env_and_set_levels_sticks():
    cur = make_curriculum("dr", chain(), batch_size=3, seed=0)
    envs = CurriculumVectorEnv(steps_envs(3), cur)
    envs.reset(options={"level": [5, 2, 3]})
    assert envs.unwrapped.get_attr("level") == (5, 2, 3)
    subs = [e.env for e in envs.unwrapped.envs]
    assert [s.k for s in subs] == [5, 2, 3]
    for _ in range(6):
        envs.step(np.zeros(3, dtype=int))
    assert [s.k for s in subs] == [5, 2, 3]  # after autoresets too
    set_levels(envs, [1, 1, 4])  # from the next reset on
    envs.reset()
    assert [s.k for s in subs] == [1, 1, 4]
    with pytest.raises(ValueError, match="one entry per sub-environment"):
        set_levels(envs, [1, 2])


def test_misuse_gives_errors_that_say_what_to_do():
    cur = make_curriculum("dr", chain(), batch_size=2, seed=0)
    with pytest.raises(ValueError, match="batch_size"):
        CurriculumVectorEnv(steps_envs(3), cur)
    with pytest.raises(ValueError, match="StickyLevel"):
        CurriculumVectorEnv(SyncVectorEnv([Steps, Steps]), cur)  # no level attribute
    with pytest.raises(ValueError, match="autoreset_mode"):
        CurriculumVectorEnv(SyncVectorEnv([lambda: StickyLevel(Steps())] * 2, autoreset_mode="Disabled"), cur)
    with pytest.raises(ValueError, match="score must be one of"):
        CurriculumVectorEnv(steps_envs(2), cur, score="regret")
    envs = CurriculumVectorEnv(steps_envs(2), cur)
    envs.start_rollout()
    with pytest.raises(RuntimeError, match="end_rollout"):
        envs.reset()
    with pytest.raises(RuntimeError, match="finish"):
        envs.start_rollout()
    envs.step(np.zeros(2, dtype=int))
    with pytest.raises(ValueError, match=r"values must have shape \(1, 2\)"):
        envs.end_rollout(values=np.zeros((2, 2)), last_value=np.zeros(2))
    with pytest.raises(ValueError, match="last_value"):
        envs.end_rollout(values=np.zeros((1, 2)))
    envs.end_rollout(values=np.zeros((1, 2)), last_value=np.zeros(2))
    with pytest.raises(RuntimeError, match="begin"):
        envs.end_rollout()
    with pytest.raises(ValueError, match="curriculum must be"):
        RolloutFeedback("path")


def test_import_pathcl_registers_the_walker_id_without_box2d_or_jax():
    code = (
        "import sys, pathcl, gymnasium\n"
        "heavy = sorted(m for m in sys.modules if m.split('.')[0] in ('Box2D', 'jax', 'pygame', 'flax', 'torch'))\n"
        "assert not heavy, heavy\n"
        "assert 'pathcl/BipedalWalkerTerrain-v0' in gymnasium.registry\n"
        "env = gymnasium.make('pathcl/BipedalWalkerTerrain-v0')\n"
        "assert env.spec.max_episode_steps == 2000 and 'Box2D' in sys.modules\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)
    # Gymnasium >= 1.0 has no plug-in entry points; "module:id" imports pathcl first
    code = "import gymnasium\nenv = gymnasium.make('pathcl:pathcl/BipedalWalkerTerrain-v0')\nenv.reset(seed=0)\n"
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def test_the_walker_takes_curriculum_levels_through_the_wrapper():
    from pathcl.envs.bipedal import BipedalFamily, generate_terrain

    family = BipedalFamily()
    cur = make_curriculum("path", family, batch_size=2, seed=0, **{**preset("bipedal", "path"), "buffer_size": 8})
    calls = spy(cur)
    make = lambda: gymnasium.make("pathcl/BipedalWalkerTerrain-v0", max_episode_steps=30)  # noqa: E731
    envs = CurriculumVectorEnv(SyncVectorEnv([make, make], autoreset_mode=AutoresetMode.SAME_STEP), cur)
    for it in range(2):
        envs.start_rollout(seed=it)
        assert list(envs.unwrapped.get_attr("level")) == list(envs.batch.levels)
        terrains = [e.unwrapped.terrain_data for e in envs.unwrapped.envs]
        for level, terrain in zip(envs.batch.levels, terrains, strict=True):  # each sub-env built its level's terrain
            np.testing.assert_array_equal(terrain.y, generate_terrain(level.params, level.seed).y)
        for _ in range(40):  # past the 30-step limit: an autoreset on the same level
            envs.step(np.zeros((2, 4), np.float32))
        assert list(envs.unwrapped.get_attr("level")) == list(envs.batch.levels)
        envs.end_rollout()
        assert np.all(calls[-1]["episodes"] >= 1)
    envs.close()


def _load_example():
    spec = importlib.util.spec_from_file_location("cleanrl_path", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    sys.modules["cleanrl_path"] = module
    spec.loader.exec_module(module)
    return module


def test_cleanrl_example_trains_with_path_through_the_wrapper():
    example = _load_example()
    args = example.Args(num_envs=4, num_steps=32, total_timesteps=4 * 32 * 4, seed=0)
    envs, curriculum = example.make_envs(args)
    calls = spy(curriculum)
    subs = [e.unwrapped for e in envs.unwrapped.envs]
    logs_before = [0] * args.num_envs
    seen = []

    def check(iteration, batch_levels):
        # what the curriculum got for each slot = the episodes that slot's env played on that slot's level
        for i, sub in enumerate(subs):
            episodes = sub.finished[logs_before[i]:]
            logs_before[i] = len(sub.finished)
            assert {lv for lv, _ in episodes} <= {batch_levels[i]}
            assert calls[-1]["episodes"][i] == len(episodes)
            assert calls[-1]["returns"][i] == pytest.approx(np.mean([r for _, r in episodes]) if episodes else 0.0)
        seen.append(iteration)

    result = example.train(args, envs=envs, curriculum=curriculum, on_rollout_end=check)
    assert seen == list(range(4)) and len(calls) == 4
    assert result["env_steps"] == 4 * 32 * 4 and np.isfinite(result["mean_return"])
    assert sum(c["episodes"].sum() for c in calls) > 0
    assert curriculum.stats()["num_updates"] == 4


def test_cleanrl_example_command_line():
    # `python examples/cleanrl_path.py --total-timesteps 512 ...`: every Args field is a flag with its default
    example = _load_example()
    args = example.parse_args(["--total-timesteps", "512", "--num-envs", "4", "--curriculum", "dr"])
    assert args == example.Args(total_timesteps=512, num_envs=4, curriculum="dr")
    assert example.parse_args([]) == example.Args()
