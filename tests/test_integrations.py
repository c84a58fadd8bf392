"""pathcl inside other people's loops (issue 10, item 1; issue 14): Gymnasium ids, the level convention, the
vector-env wrapper (the documented loop run as written, per-rollout and per-episode switching, vectorised scores,
truncation, checkpoints) and the CleanRL-style example (``examples/cleanrl_path.py``, a few hundred steps).

The SB3 callback has its own file, ``tests/test_integrations_sb3.py``, skipped where SB3 is not installed.
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import gymnasium
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from pathcl.curricula import NAMES, make_curriculum, paper_hparams
from pathcl.dag import ExplicitDAG
from pathcl.integrations import CurriculumVectorEnv, RolloutFeedback, StickyLevel, set_levels
from pathcl.integrations.feedback import SCORES
from pathcl.scores import gae, gae_vectorised, masked_slot_scores, positive_value_loss, slot_scores

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "cleanrl_path.py"
#: the integrations guide, whose "The loop" section shows the vector env's loop (the README links it)
INTEGRATIONS_DOC = Path(__file__).resolve().parents[1] / "docs" / "integrations.md"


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
    """Record every ``update`` the curriculum gets (the batch, the per-slot arrays and the mask, None: all)."""
    calls = []
    update = curriculum.update

    def recording_update(batch, *, returns, scores, episodes, mask=None):
        calls.append({"levels": list(batch.levels), "train": batch.train, "returns": np.array(returns),
                      "scores": np.array(scores), "episodes": np.array(episodes), "token": batch.token,
                      "mask": None if mask is None else np.array(mask)})
        update(batch, returns=returns, scores=scores, episodes=episodes, mask=mask)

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
                          **{**paper_hparams("minigrid", "robust-plr"), "buffer_size": 4})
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
    cur = make_curriculum("path", family, batch_size=2, seed=0,
                          **{**paper_hparams("bipedal", "path"), "buffer_size": 8})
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


# --- issue 14: the documented loops, per-episode switching, vectorised scores, truncation, state ----------------


def _doc_block(text: str, after: str) -> str:
    """The first ``::`` literal block of a docstring after the line containing ``after``."""
    lines = text[text.index(after):].splitlines()
    start = next(i for i, line in enumerate(lines) if line.rstrip().endswith("::")) + 1
    block = []
    for line in lines[start:]:
        if line.strip() and not line.startswith("    "):
            break
        block.append(line)
    return textwrap.dedent("\n".join(block)).strip()


def _guide_block() -> str:
    """The loop of ``docs/integrations.md`` ("## The loop": the python block that builds ``envs``; the block above
    it defines the page's own stand-ins, which these tests replace with theirs)."""
    text = INTEGRATIONS_DOC.read_text()
    section = text[text.index("## The loop"):]
    body = section[section.index("```python\nenvs = CurriculumVectorEnv(") + len("```python"):]
    return body[:body.index("```")].strip()


def _loop_namespace(b, curriculum, seed=0):
    rng = np.random.default_rng(seed)
    trained = []

    def policy(obs):
        return rng.integers(0, 2, size=b), np.full(b, 0.5)

    return {"gymnasium": gymnasium, "np": np, "CurriculumVectorEnv": CurriculumVectorEnv, "B": b, "T": 7,
            "num_iterations": 3, "curriculum": curriculum, "make_env": lambda: StickyLevel(Steps()),
            "policy": policy, "ppo_update": lambda mask: trained.append(mask)}, trained


@pytest.mark.parametrize("where", ["vector.py docstring", "docs/integrations.md"])
def test_the_documented_loop_runs_as_written(where):
    import pathcl.integrations.vector as vector

    code = _doc_block(vector.__doc__, "The loop") if where == "vector.py docstring" else _guide_block()
    for name in ("robust-plr", "path"):
        cur = make_curriculum(name, chain(), batch_size=3, seed=0,
                              **{**paper_hparams("minigrid", name), "buffer_size": 4})
        calls = spy(cur)
        namespace, trained = _loop_namespace(3, cur)
        exec(compile(code, where, "exec"), namespace)
        assert len(calls) == 3 and len(trained) == sum(c["train"] for c in calls)
        assert all(mask.shape == (7, 3) and mask.all() for mask in trained)  # per rollout: train on every step
        assert namespace["envs"].batch.levels == calls[-1]["levels"]  # the batch is readable after end_rollout


def test_the_guide_loop_is_the_docstring_loop():
    import pathcl.integrations.vector as vector

    doc = [line.split("#")[0].rstrip() for line in _doc_block(vector.__doc__, "The loop").splitlines()]
    guide = [line.split("#")[0].rstrip() for line in _guide_block().splitlines()]
    assert [x for x in guide if x] == [x for x in doc if x]


def test_vectorised_scores_equal_the_per_slot_reference():
    rng = np.random.default_rng(0)
    for _ in range(100):
        t, b = int(rng.integers(1, 40)), int(rng.integers(1, 7))
        dones = rng.random((t, b)) < 0.2
        skip = np.zeros((t, b), dtype=bool)
        skip[1:] = dones[:-1] & (rng.random((t - 1, b)) < 0.7)  # NEXT_STEP reset steps follow dones
        dones &= ~skip
        r, v, last = rng.normal(size=(t, b)), rng.normal(size=(t, b)), rng.normal(size=b)
        prior = np.where(rng.random(b) < 0.5, 5 * rng.normal(size=b), -np.inf)
        for score in SCORES:
            for aggregate in ("steps", "episodes"):
                got = masked_slot_scores(r, v, dones, last, gamma=0.9, gae_lambda=0.8, score=score,
                                         aggregate=aggregate, max_return=prior, skip=skip)
                for i in range(b):
                    k = ~skip[:, i]
                    ref = slot_scores(r[k, i], v[k, i], dones[k, i], last[i], gamma=0.9, gae_lambda=0.8, score=score,
                                      aggregate=aggregate, max_return=prior[i:i + 1] if score == "maxmc" else None)
                    for field in range(4):
                        np.testing.assert_allclose(got[field][i], ref[field][0], rtol=1e-9, atol=1e-9)


def test_blocked_gae_equals_the_step_by_step_recursion():
    rng = np.random.default_rng(1)
    for t, b, gamma, lam in ((1, 1, 0.99, 0.95), (7, 3, 0.9, 0.8), (600, 4, 0.99, 0.95), (300, 2, 0.5, 0.5),
                             (50, 3, 1.0, 1.0), (40, 2, 0.9, 0.0), (1000, 2, 0.999, 0.99)):
        r, v, last = rng.normal(size=(t, b)), rng.normal(size=(t, b)), rng.normal(size=b)
        d = rng.random((t, b)) < 0.03
        np.testing.assert_allclose(gae_vectorised(r, v, d, last, gamma, lam), gae(r, v, d, last, gamma, lam),
                                   rtol=1e-10, atol=1e-10)


def test_recorded_arrays_of_the_wrong_shape_are_an_error_and_discard_replays_the_batch():
    cur = make_curriculum("dr", chain(), batch_size=2, seed=0)
    fb = RolloutFeedback(cur)
    batch = fb.begin()
    fb.record(np.zeros(2), np.zeros(2, bool))
    for bad in (np.zeros(3), 1.0):
        with pytest.raises(ValueError, match=r"rewards must have shape \(2,\)"):
            fb.record(bad, np.zeros(2, bool))
    assert fb.num_steps == 1  # the bad steps were not recorded
    fb.discard()
    assert fb.begin() is batch and fb.num_steps == 0  # the curriculum's pending batch is played again
    for _ in range(200):  # past the buffers' first capacity
        fb.record(np.ones(2), np.zeros(2, bool))
    got = fb.finish()
    assert fb.num_steps == 200 and np.all(got.episodes == 0)


def test_slot_scores_name_returns_as_update_does():
    cur = make_curriculum("dr", chain(), batch_size=2, seed=0)
    envs = CurriculumVectorEnv(steps_envs(2), cur)
    envs.start_rollout()
    for _ in range(4):
        envs.step(np.ones(2, dtype=int))
    got = envs.end_rollout(values=np.zeros((4, 2)), last_value=np.zeros(2))
    assert got.returns is got.mean_return
    assert set(got.update_kwargs()) == {"returns", "scores", "episodes"}
    batch = cur.sample()
    cur.update(batch, **got.update_kwargs())  # what the names are for


@pytest.mark.parametrize("mode", [AutoresetMode.SAME_STEP, AutoresetMode.NEXT_STEP])
def test_info_names_each_sub_envs_level(mode):
    cur = make_curriculum("dr", chain(), batch_size=3, seed=0)
    envs = CurriculumVectorEnv(steps_envs(3, mode), cur)
    for _ in range(2):
        envs.start_rollout()
        for _ in range(5):
            _, _, _, _, info = envs.step(np.zeros(3, dtype=int))
            assert list(info["level"]) == list(envs.batch.levels) and info["_level"].all()
        envs.end_rollout()


def test_a_level_reassigned_behind_the_wrappers_back_is_an_error():
    cur = make_curriculum("dr", chain(), batch_size=2, seed=0)
    envs = CurriculumVectorEnv(steps_envs(2), cur)
    envs.start_rollout()
    envs.step(np.zeros(2, dtype=int))
    envs.unwrapped.set_attr("level", [6, 6])
    with pytest.raises(RuntimeError, match="holds level 6 but was given"):
        envs.end_rollout()


# --- truncation ---------------------------------------------------------------------------------------------


class Truncating(Steps):
    """Steps whose episodes end by truncation (a time limit) instead of termination."""

    def step(self, action):
        obs, reward, done, _, info = super().step(action)
        return obs, reward, False, done, info


@pytest.mark.parametrize("mode", [AutoresetMode.SAME_STEP, AutoresetMode.NEXT_STEP])
def test_truncation_is_bootstrapped_from_the_final_observations_value(mode):
    cur = make_curriculum("dr", ExplicitDAG([], nodes=[2]), batch_size=1, seed=0)
    calls = spy(cur)
    envs = CurriculumVectorEnv(SyncVectorEnv([lambda: StickyLevel(Truncating())], autoreset_mode=mode), cur,
                               gamma=0.9, gae_lambda=0.8)
    gamma, lam = 0.9, 0.8
    # SAME_STEP: steps 0, 1 (truncated); NEXT_STEP: 0, 1 (truncated), 2 (reset only)
    n = 3 if mode == AutoresetMode.NEXT_STEP else 2
    values = np.array([[1.0], [2.0], [5.0]])[:n]
    final = np.array([[0.0], [3.0], [0.0]])[:n]
    kept_r, kept_v = np.array([2.0, 2.0]), np.array([1.0, 2.0])

    def pvl(bootstrap):  # the two kept steps, the second truncated with V(s_final) = bootstrap
        r = kept_r + np.array([0.0, gamma * bootstrap])
        return slot_scores(r, kept_v, np.array([0, 1]), 0.0, gamma=gamma, gae_lambda=lam).scores[0]

    for kwargs, bootstrap in (({}, 5.0 if mode == AutoresetMode.NEXT_STEP else 0.0), ({"final_values": final}, 3.0)):
        envs.start_rollout()
        for _ in range(n):
            envs.step(np.array([0]))
        envs.end_rollout(values=values, last_value=np.array([9.0]), **kwargs)
        assert calls[-1]["episodes"][0] == 1 and calls[-1]["returns"][0] == pytest.approx(4.0)
        assert calls[-1]["scores"][0] == pytest.approx(pvl(bootstrap))


# --- per-episode switching ----------------------------------------------------------------------------------


class Logged(Steps):
    """Steps that also records, per finished episode, the index of the reset that began it."""

    def step(self, action):
        out = super().step(action)
        if out[2]:
            self.finished[-1] = (*self.finished[-1], len(self.reset_levels) - 1)
        return out


def long_dag():
    return ExplicitDAG([(5, 6), (6, 7), (7, 8), (8, 9)])  # episodes of 5-9 steps


def spy_samples(curriculum):
    """Record every batch the curriculum samples, by token."""
    batches = {}
    sample = curriculum.sample

    def recording_sample(**kwargs):
        batch = sample(**kwargs)
        batches[batch.token] = batch
        return batch

    curriculum.sample = recording_sample
    return batches


ALL_CURRICULA = NAMES


def _hparams(name):
    if name == "dr":
        return {}
    hp = {**paper_hparams("minigrid", name), "buffer_size": 4}
    if name == "path":
        hp.update(switch_after=0, switch_check_interval=4)  # switches while batches overlap
    if name == "accel":
        hp["generator"] = "uniform"  # long_dag has one source: easy levels alone never fill the buffer
    return hp


@pytest.mark.parametrize("mode", [AutoresetMode.SAME_STEP, AutoresetMode.NEXT_STEP])
@pytest.mark.parametrize("name", ALL_CURRICULA)
def test_at_once_switching_with_episodes_longer_than_the_rollout(mode, name):
    """switch="episode": every episode (5 to 9 steps) spans rollouts of 4 steps; each sub-env takes a new level
    the moment its episode ends, and each level's one episode reaches its slot exactly once, with its return."""
    b, horizon, rollouts = 3, 4, 40
    cur = make_curriculum(name, long_dag(), batch_size=b, seed=3, **_hparams(name))
    calls, sampled = spy(cur), spy_samples(cur)
    envs = CurriculumVectorEnv(SyncVectorEnv([lambda: StickyLevel(Logged()) for _ in range(b)], autoreset_mode=mode),
                               cur, switch="episode", gamma=0.9, gae_lambda=0.8)
    subs = [e.env for e in envs.unwrapped.envs]
    rng = np.random.default_rng(0)
    delivered = []  # EpisodeScores of every rollout
    masks, dones_all = [], []
    for it in range(rollouts):
        envs.start_rollout()
        if it:  # no reset between rollouts: each sub-env's resets are its autoresets, one per finished episode
            for i, s in enumerate(subs):
                pending = mode == AutoresetMode.NEXT_STEP and envs._resetting[i]
                assert len(s.reset_levels) == 1 + len(s.finished) - pending
        dones = []
        for _ in range(horizon):
            _, _, term, trunc, info = envs.step(rng.integers(0, 2, size=b))
            dones.append(term | trunc)
            for i, s in enumerate(subs):  # info["level"]: the level of the episode the step belongs to
                if not (term[i] or trunc[i]) and not (mode == AutoresetMode.NEXT_STEP and s.t == 0):
                    assert info["level"][i] == s.k
        got = envs.end_rollout(values=rng.normal(size=(horizon, b)), last_value=rng.normal(size=b))
        delivered.append(got)
        masks.append(envs.train_mask)
        dones_all.append(np.array(dones))
        assert envs.train_mask.shape == (horizon, b)
        assert len(got) == int(np.array(dones).sum())  # every episode that ended in the rollout, none other
    # each sub-env's finished episodes, in order, are the ones delivered for it: level, return, length
    for i, s in enumerate(subs):
        mine = [(lv, r, n) for got in delivered for lv, e, r, n in
                zip(got.levels, got.envs, got.returns, got.lengths, strict=True) if e == i]
        assert [(lv, r) for lv, r, _ in mine] == [(lv, r) for lv, r, _ in s.finished]
        assert all(n == lv for lv, _, n in mine)  # level k: k steps, the whole episode across rollouts
        assert len(s.finished) >= 10
    # levels are dealt in order, one per episode: every (batch, slot) played once, and the levels are the batches'
    refs = [(int(k), int(j)) for got in delivered for k, j in zip(got.tokens, got.index, strict=True)]
    assert len(refs) == len(set(refs))
    for got in delivered:
        for lv, k, j in zip(got.levels, got.tokens, got.index, strict=True):
            assert sampled[int(k)].levels[int(j)] == lv
    # no slot waits: the batches are sampled as fast as episodes end (B first levels, with SAME_STEP B more ahead)
    ahead = b if mode == AutoresetMode.SAME_STEP else 0
    dealt = b + ahead + len(refs)
    assert sum(len(bt.levels) for bt in sampled.values()) - dealt in range(0, b)
    # the curriculum got each episode once, at its slot, with episodes = 1 and the episode's return and score
    got_all = [(int(k), int(j), r, sc) for got in delivered
               for k, j, r, sc in zip(got.tokens, got.index, got.returns, got.scores, strict=True)]
    from_calls = []
    for c in calls:
        assert c["mask"] is not None and c["mask"].any()
        assert np.all(c["episodes"] == c["mask"])
        for j in np.flatnonzero(c["mask"]):
            from_calls.append((c["token"], int(j), c["returns"][j], c["scores"][j]))
    assert sorted(from_calls) == sorted(got_all)
    complete = [k for k, bt in sampled.items() if not cur.awaiting(bt).any()]
    assert len(complete) >= 5
    assert cur.num_updates == sum(sampled[k].train for k in complete)
    if name.startswith("path"):
        assert cur.stats()["advances"] > 0 and cur.steps == len(complete)  # pointers advance; s counts batches
    # train_mask: per level - each episode's steps carry its batch's train flag
    mask, done = np.concatenate(masks), np.concatenate(dones_all)
    ends = {i: [] for i in range(b)}
    for got in delivered:
        for e, f in zip(got.envs.tolist(), got.train.tolist(), strict=True):
            ends[e].append(f)
    for i in range(b):
        starts = [0] + (np.flatnonzero(done[:, i]) + 1).tolist()
        for start, stop, flag in zip(starts, np.flatnonzero(done[:, i]).tolist(), ends[i], strict=False):
            assert np.all(mask[start:stop + 1, i] == flag)
    if name in ("robust-plr", "accel"):
        assert mask.any() and not mask.all()  # replayed levels train, new levels (and edits) do not
    else:
        assert mask.all()


def test_per_episode_scores_accumulate_the_clipped_advantages_of_every_rollout_an_episode_spans():
    gamma, lam = 0.9, 0.8
    cur = make_curriculum("dr", ExplicitDAG([], nodes=[5]), batch_size=1, seed=0)
    calls = spy(cur)
    envs = CurriculumVectorEnv(steps_envs(1), cur, switch="episode", gamma=gamma, gae_lambda=lam)
    rng = np.random.default_rng(1)
    pieces = []
    for t_len in (3, 2):  # one 5-step episode over two rollouts (SAME_STEP)
        envs.start_rollout()
        for _ in range(t_len):
            envs.step(np.array([1]))
        v, last = rng.normal(size=(t_len, 1)), rng.normal(size=1)
        dones = np.zeros(t_len, dtype=bool)
        dones[-1] = t_len == 2
        # each rollout's GAE, bootstrapped at its cut with its last_value
        pieces.append(positive_value_loss(np.full(t_len, 6.0), v[:, 0], dones, last[0], gamma, lam))
        got = envs.end_rollout(values=v, last_value=last)
        assert len(got) == (t_len == 2)
    assert len(calls) == 1 and calls[0]["mask"].tolist() == [True]
    assert calls[0]["episodes"][0] == 1 and calls[0]["returns"][0] == pytest.approx(30.0)
    assert calls[0]["scores"][0] == pytest.approx(np.concatenate(pieces).mean())
    assert got.lengths[0] == 5 and got.returns[0] == pytest.approx(30.0)


def test_per_episode_maxmc_and_the_fallback_use_the_levels_best_return():
    cur = make_curriculum("dr", ExplicitDAG([], nodes=[2]), batch_size=1, seed=0)
    calls = spy(cur)
    envs = CurriculumVectorEnv(steps_envs(1), cur, switch="episode")
    envs.start_rollout()
    for action in (1, 1, 0, 0):  # two episodes of level 2: returns 6, then 4 (the best so far: 6)
        envs.step(np.array([action]))
    got = envs.end_rollout()
    np.testing.assert_allclose(got.returns, [6.0, 4.0])
    np.testing.assert_allclose(got.scores, [0.0, 2.0])  # R_max - R
    assert [c["returns"][0] for c in calls] == [6.0, 4.0]  # one level per episode: two batches of one slot
    cur = make_curriculum("dr", ExplicitDAG([], nodes=[2]), batch_size=1, seed=0)
    envs = CurriculumVectorEnv(steps_envs(1), cur, switch="episode", score="maxmc")
    envs.start_rollout()
    for action in (1, 1, 0, 0):
        envs.step(np.array([action]))
    got = envs.end_rollout(values=np.array([[1.0], [2.0], [3.0], [5.0]]))
    np.testing.assert_allclose(got.scores, [6.0 - 1.5, 6.0 - 4.0])  # R_max - mean V over the episode


@pytest.mark.parametrize("name", ["robust-plr", "accel"])
def test_exploratory_levels_are_rolled_out_and_scored_but_masked_from_training(name):
    b, horizon = 3, 4
    cur = make_curriculum(name, long_dag(), batch_size=b, seed=1, **_hparams(name))
    sampled = spy_samples(cur)
    envs = CurriculumVectorEnv(steps_envs(b), cur, switch="episode")
    rng = np.random.default_rng(2)
    trains, scored_untrained = [], 0
    for _ in range(30):
        envs.start_rollout()
        for _ in range(horizon):
            envs.step(rng.integers(0, 2, size=b))
        got = envs.end_rollout(values=np.zeros((horizon, b)), last_value=np.zeros(b))
        trains.append(envs.train)
        assert envs.train == bool(envs.train_mask.any())
        scored_untrained += int((~got.train).sum())
        assert all(sampled[int(k)].train == f for k, f in zip(got.tokens, got.train, strict=True))
    assert scored_untrained > 0  # exploratory levels' episodes reach the curriculum
    assert not trains[0]  # Robust PLR / ACCEL start with new levels only: nothing to train on
    assert any(trains)  # once the buffer replays
    kinds = {bt.kind for bt in sampled.values()}
    assert "replay" in kinds and ("edit" in kinds) == (name == "accel")


def test_per_episode_reset_and_mixed_values_are_errors():
    cur = make_curriculum("dr", long_dag(), batch_size=2, seed=0)
    envs = CurriculumVectorEnv(steps_envs(2), cur, switch="episode")
    envs.reset()  # before the first rollout: harmless
    envs.start_rollout()
    envs.step(np.zeros(2, dtype=int))
    envs.end_rollout(values=np.zeros((1, 2)), last_value=np.zeros(2))
    with pytest.raises(RuntimeError, match="cut the episodes"):
        envs.reset()
    with pytest.raises(RuntimeError, match="start_rollout"):
        envs.step(np.zeros(2, dtype=int))  # outside a rollout: an episode that ends would get no level
    envs.start_rollout()
    envs.step(np.zeros(2, dtype=int))
    with pytest.raises(ValueError, match="every finish"):
        envs.end_rollout()
    with pytest.raises(ValueError, match="switch must be one of"):
        CurriculumVectorEnv(steps_envs(2), make_curriculum("dr", chain(), batch_size=2, seed=0), switch="step")


def test_a_discarded_rollouts_levels_are_dealt_again():
    cur = make_curriculum("dr", long_dag(), batch_size=2, seed=0)
    calls = spy(cur)
    fb = RolloutFeedback(cur, switch="episode")
    fb.begin()
    fb.record(np.ones(2), np.array([True, False]))  # sub-env 0 ends an episode on its first level
    ended_ref = fb._ended[0][2:]
    fb.discard()  # e.g. the trainer stopped mid-rollout: that episode is not scored ...
    assert fb.restarted_episodes == 1 and fb._requeue == [ended_ref]  # ... sub-env 1's episode restarts
    fb.begin()
    assert fb.reset_required
    fb.record(np.ones(2), np.array([False, True]))  # sub-env 1 ends: it is dealt the level that was dropped
    assert (int(fb._next_tok[1]), int(fb._next_pos[1])) == ended_ref
    fb.finish()
    assert len(calls) == 1 and calls[0]["mask"].sum() == 1


# --- checkpoints --------------------------------------------------------------------------------------------


def _run(envs, iterations, horizon=6, seed=0):
    """Deterministic rollouts (actions from a seeded generator); per rollout, the batch's levels (switch="rollout")
    or the episodes delivered (switch="episode": level, sub-env, batch token, slot, return, score)."""
    rng = np.random.default_rng(seed)
    seen = []
    for _ in range(iterations):
        envs.start_rollout(seed=0)
        if envs.switch == "rollout":
            seen.append(list(envs.batch.levels))
        values = []
        for _ in range(horizon):
            values.append(rng.normal(size=envs.num_envs))
            envs.step(rng.integers(0, 2, size=envs.num_envs))
        got = envs.end_rollout(values=np.stack(values), last_value=np.zeros(envs.num_envs))
        if envs.switch == "episode":
            seen.append([got.levels, got.envs.tolist(), got.tokens.tolist(), got.index.tolist(),
                         got.returns.tolist(), got.scores.tolist(), envs.train_mask.tolist()])
    return seen


@pytest.mark.parametrize("switch", ["rollout", "episode"])
def test_state_dict_resumes_with_identical_batches(switch):
    hparams = {**paper_hparams("minigrid", "path"), "buffer_size": 6, "switch_after": 2, "switch_check_interval": 3,
               "eps_p": 2, "eps_es": 8.0}

    def make(dag):
        cur = make_curriculum("path", dag, batch_size=3, seed=5, **hparams)
        return CurriculumVectorEnv(steps_envs(3), cur, switch=switch)

    dag = chain() if switch == "rollout" else long_dag()  # per episode: episodes (5-9 steps) outlast the rollouts
    a = make(dag)
    _run(a, 8)
    for _ in range(20):  # per episode: save while a batch has some slots delivered and others running
        if switch == "rollout" or any(any(o["delivered"]) for o in a.curriculum.state_dict()["open"]):
            break
        _run(a, 1)
    state = json.loads(json.dumps(a.state_dict()))  # JSON-safe (also pickle / torch.save)
    b = make(dag)
    b.load_state_dict(state)
    assert b.curriculum.state_dict() == a.curriculum.state_dict()
    if switch == "rollout":
        assert _run(a, 10, seed=1) == _run(b, 10, seed=1)
    else:
        # the open batches, with the results their finished slots got, are in the curriculum's state; the dealer's
        # state (each sub-env's level and next level, the batch being dealt) in the feedback's
        assert state["curriculum"]["open"] and any(any(o["delivered"]) for o in state["curriculum"]["open"])
        playing, assigned = a.feedback.levels, a.feedback.assigned
        c = make(dag)
        c.load_state_dict(state)
        c.start_rollout()  # every sub-env restarts the episode of the level it was playing
        assert [e.env.k for e in c.unwrapped.envs] == playing
        assert list(c.unwrapped.get_attr("level")) == assigned  # SAME_STEP: the next episode's level
        a.load_state_dict(state)  # the saved run resumed from the same state: both go on identically
        assert _run(a, 12, seed=1) == _run(b, 12, seed=1)
        assert a.curriculum.state_dict() == b.curriculum.state_dict()
    with pytest.raises(ValueError, match="switch"):
        other = CurriculumVectorEnv(steps_envs(3), make_curriculum("path", dag, batch_size=3, seed=5, **hparams),
                                    switch="episode" if switch == "rollout" else "rollout")
        other.load_state_dict(state)
    a.start_rollout()
    with pytest.raises(RuntimeError, match="during a rollout"):
        a.state_dict()


# --- AsyncVectorEnv -----------------------------------------------------------------------------------------


def _sticky_steps():
    """A module-level factory: AsyncVectorEnv's spawned workers import it by name."""
    return StickyLevel(Steps())


@pytest.mark.parametrize(("switch", "mode"), [("rollout", AutoresetMode.NEXT_STEP),
                                              ("episode", AutoresetMode.SAME_STEP),
                                              ("episode", AutoresetMode.NEXT_STEP)])
def test_async_vector_env_gives_what_sync_gives(switch, mode):
    """Over an AsyncVectorEnv (sub-envs in worker processes: levels go by set_attr, one round trip per step with
    an episode end) the wrapper deals, scores and updates exactly as over a SyncVectorEnv of the same sub-envs."""
    dag = long_dag() if switch == "episode" else chain()

    def run(vec):
        cur = make_curriculum("robust-plr", dag, batch_size=3, seed=2,
                              **{**paper_hparams("minigrid", "robust-plr"), "buffer_size": 4})
        envs = CurriculumVectorEnv(vec, cur, switch=switch)
        try:
            seen = _run(envs, 12, horizon=4)
            return seen, cur.state_dict(), envs.unwrapped.get_attr("level")
        finally:
            envs.close()

    sync = run(SyncVectorEnv([_sticky_steps] * 3, autoreset_mode=mode))
    asyn = run(gymnasium.vector.AsyncVectorEnv([_sticky_steps] * 3, autoreset_mode=mode, context="spawn"))
    assert asyn[0] == sync[0] and len(sync[0]) == 12
    assert asyn[1] == sync[1]
    assert list(asyn[2]) == list(sync[2])


# --- what the counters mean ---------------------------------------------------------------------------------


@pytest.mark.parametrize("switch", ["rollout", "episode"])
def test_num_updates_is_completed_training_batches_in_both_switch_modes(switch):
    """One meaning for ``num_updates``: batches with train True whose every slot has its result. Per rollout that
    is one per trained rollout; per episode a batch completes when its last level's episode ends, so fewer."""
    b, horizon, rollouts = 3, 4, 30
    cur = make_curriculum("robust-plr", long_dag(), batch_size=b, seed=1, **_hparams("robust-plr"))
    calls, sampled = spy(cur), spy_samples(cur)
    envs = CurriculumVectorEnv(steps_envs(b), cur, switch=switch)
    rng = np.random.default_rng(0)
    for _ in range(rollouts):
        envs.start_rollout()
        for _ in range(horizon):
            envs.step(rng.integers(0, 2, size=b))
        envs.end_rollout(values=np.zeros((horizon, b)), last_value=np.zeros(b))
    delivered: dict[int, int] = {}
    for c in calls:
        delivered[c["token"]] = delivered.get(c["token"], 0) + (b if c["mask"] is None else int(c["mask"].sum()))
    completed = [tok for tok, n in delivered.items() if n == b]
    trained = sum(sampled[tok].train for tok in completed)
    assert cur.num_updates == cur.stats()["num_updates"] == trained
    assert 0 < trained < len(completed)  # Robust PLR's exploratory batches do not count
    if switch == "rollout":
        assert len(completed) == rollouts
    else:
        assert len(completed) < rollouts  # episodes of 5-9 steps outlast the 4-step rollouts


def test_a_resume_counts_the_episodes_in_flight_as_restarted():
    b = 3
    hparams = {**paper_hparams("minigrid", "path"), "buffer_size": 6}

    def make():
        return CurriculumVectorEnv(steps_envs(b), make_curriculum("path", long_dag(), batch_size=b, seed=5, **hparams),
                                   switch="episode")

    a = make()
    _run(a, 4, horizon=3)  # 12 steps into episodes of 5 or more
    in_flight = sum(e.env.t > 0 for e in a.unwrapped.envs)  # SAME_STEP: an ended episode has reset (t = 0)
    assert in_flight > 0
    state = json.loads(json.dumps(a.state_dict()))
    before = state["restarted_episodes"]
    c = make()
    c.load_state_dict(state)
    assert c.feedback.restarted_episodes == before + in_flight
    c.start_rollout()  # the reset that restarts them
    assert all(e.env.t == 0 for e in c.unwrapped.envs)
    assert c.feedback.restarted_episodes == before + in_flight  # counted once
