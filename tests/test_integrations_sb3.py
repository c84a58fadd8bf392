"""The SB3 callback (``pathcl.integrations.sb3.CurriculumCallback``) with a real PPO; skipped without SB3.

SB3 (and torch) are not among pathcl's test dependencies. To run this file, install the extra into an
environment that has pathcl's dependencies, e.g. a virtual environment that sees them::

    python -m venv --system-site-packages /tmp/sb3 && /tmp/sb3/bin/pip install -e ".[sb3]"
    /tmp/sb3/bin/python -m pytest tests/test_integrations_sb3.py -q
"""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import torch  # noqa: E402

torch.set_num_threads(1)  # small MLPs: one thread is as fast, and leaves the other core to whatever else runs

from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize  # noqa: E402

from pathcl.curricula import make_curriculum, paper_hparams  # noqa: E402
from pathcl.dag import ExplicitDAG  # noqa: E402
from pathcl.integrations import StickyLevel  # noqa: E402
from pathcl.integrations.sb3 import CurriculumCallback  # noqa: E402
from test_integrations import Steps, chain, long_dag, spy  # noqa: E402

N_ENVS, N_STEPS, ROLLOUTS = 4, 16, 5


def _learn(curriculum, *, normalize=False, **callback_kwargs):
    vec = DummyVecEnv([lambda: StickyLevel(Steps()) for _ in range(N_ENVS)])
    subs = [e.env for e in vec.envs]
    env = VecNormalize(vec, norm_obs=False, norm_reward=True) if normalize else vec
    calls = spy(curriculum)
    marks = []  # per rollout: how far each sub-env's logs were before it

    callback = CurriculumCallback(curriculum, **callback_kwargs)
    original = callback._on_rollout_start

    def marked_start():
        original()  # the reset onto the new levels comes first; then the logs of this rollout begin
        marks.append(([len(s.finished) for s in subs], [len(s.reset_levels) - 1 for s in subs]))

    callback._on_rollout_start = marked_start
    model = PPO("MlpPolicy", env, n_steps=N_STEPS, batch_size=32, n_epochs=2, seed=0, device="cpu")
    model.learn(N_ENVS * N_STEPS * ROLLOUTS, callback=callback)
    return model, callback, calls, subs, marks


def test_levels_reach_the_envs_and_the_curriculum_gets_their_returns():
    hparams = {**paper_hparams("minigrid", "path"), "buffer_size": 8}
    cur = make_curriculum("path", chain(), batch_size=N_ENVS, seed=0, **hparams)
    model, callback, calls, subs, marks = _learn(cur)
    assert len(calls) == ROLLOUTS
    ends = marks[1:] + [([len(s.finished) for s in subs], [len(s.reset_levels) for s in subs])]
    for call, (start, end) in zip(calls, zip(marks, ends, strict=True), strict=True):
        for i, sub in enumerate(subs):
            assert set(sub.reset_levels[start[1][i]:end[1][i]]) == {call["levels"][i]}  # sticky across autoresets
            episodes = sub.finished[start[0][i]:end[0][i]]
            assert call["episodes"][i] == len(episodes)
            assert call["returns"][i] == pytest.approx(np.mean([r for _, r in episodes]) if episodes else 0.0)
        assert np.all(np.isfinite(call["scores"])) and np.all(call["scores"] >= 0)  # positive value loss
    assert callback.feedback.gamma == model.gamma and callback.feedback.gae_lambda == model.gae_lambda
    assert "train" not in model.__dict__  # the shadowing of train() ends with learn()


def test_exploratory_batches_are_scored_but_not_trained_on():
    cur = make_curriculum("robust-plr", chain(), batch_size=N_ENVS, seed=0,
                          **{**paper_hparams("minigrid", "robust-plr"), "buffer_size": 4})
    model, callback, calls, _, _ = _learn(cur)
    explored = [c["train"] for c in calls].count(False)
    assert explored >= 1 and callback.skipped_updates == explored
    assert model._n_updates == 2 * (ROLLOUTS - explored)  # n_epochs per trained rollout


def test_returns_are_the_raw_rewards_under_vecnormalize():
    cur = make_curriculum("dr", chain(), batch_size=N_ENVS, seed=0)
    _, _, calls, subs, marks = _learn(cur, normalize=True)
    first = calls[0]
    ends = marks[1][0]
    for i, sub in enumerate(subs):
        episodes = sub.finished[marks[0][0][i]:ends[i]]
        assert first["returns"][i] == pytest.approx(np.mean([r for _, r in episodes]) if episodes else 0.0)


def test_a_batch_size_mismatch_is_an_error():
    cur = make_curriculum("dr", chain(), batch_size=3, seed=0)
    env = DummyVecEnv([lambda: StickyLevel(Steps()) for _ in range(N_ENVS)])
    with pytest.raises(ValueError, match="batch_size"):
        PPO("MlpPolicy", env, n_steps=N_STEPS, batch_size=32, device="cpu").learn(64, callback=CurriculumCallback(cur))


# --- issue 14 ---------------------------------------------------------------------------------------------------


def test_the_docstring_example_runs_as_written(tmp_path):
    import pathcl.integrations.sb3 as sb3
    from test_integrations import _doc_block

    code = _doc_block(sb3.__doc__, "Install the extra")
    import warnings

    from pathcl.curricula.budget import BudgetWarning

    namespace = {"MyLevelEnv": Steps, "family": chain(), "total_timesteps": 2 * 8 * 128}
    with warnings.catch_warnings():  # far below the paper's budget, but a user's own budget is scaled silently
        warnings.simplefilter("error", BudgetWarning)
        exec(compile(code, "sb3.py docstring", "exec"), namespace)
    cur = namespace["curriculum"]
    assert cur.num_updates == 2 and cur.buffer_size < 4000  # the budget-scaled buffer, not the paper's 4000
    assert namespace["callback"].feedback.last is not None


def test_scores_are_the_positive_part_of_sb3s_own_advantages_with_time_limit_bootstraps():
    from gymnasium.wrappers import TimeLimit

    cur = make_curriculum("dr", ExplicitDAG([], nodes=[9]), batch_size=N_ENVS, seed=0)
    calls = spy(cur)
    vec = DummyVecEnv([lambda: StickyLevel(TimeLimit(Steps(), 3)) for _ in range(N_ENVS)])  # every episode truncated
    model = PPO("MlpPolicy", vec, n_steps=N_STEPS, batch_size=32, n_epochs=1, seed=0, device="cpu")
    model.learn(N_ENVS * N_STEPS * 2, callback=CurriculumCallback(cur))
    # the last rollout's advantages; train() flattened them env-major: (n_envs * n_steps, 1)
    advantages = model.rollout_buffer.advantages.reshape(N_ENVS, N_STEPS)
    np.testing.assert_allclose(calls[-1]["scores"], np.maximum(advantages, 0).mean(axis=1), rtol=1e-5)
    assert np.all(calls[-1]["episodes"] == N_STEPS // 3) and np.allclose(calls[-1]["returns"], 27.0 + 3 * 0.0, atol=3)


def test_an_env_without_the_level_convention_is_an_error():
    from test_integrations import Steps as Plain

    cur = make_curriculum("dr", chain(), batch_size=N_ENVS, seed=0)
    env = DummyVecEnv([Plain for _ in range(N_ENVS)])
    with pytest.raises(ValueError, match="StickyLevel"):
        PPO("MlpPolicy", env, n_steps=N_STEPS, batch_size=32, device="cpu").learn(64, callback=CurriculumCallback(cur))


def test_a_level_changed_behind_the_callbacks_back_is_an_error():
    from stable_baselines3.common.callbacks import BaseCallback

    class Meddle(BaseCallback):
        def _on_step(self):
            self.training_env.env_method("set_wrapper_attr", "level", 6, indices=[0])
            return True

    cur = make_curriculum("dr", chain(), batch_size=N_ENVS, seed=0)
    env = DummyVecEnv([lambda: StickyLevel(Steps()) for _ in range(N_ENVS)])
    model = PPO("MlpPolicy", env, n_steps=N_STEPS, batch_size=32, device="cpu")
    cur.sample = lambda _s=cur.sample: _pin(_s(), 2)
    with pytest.raises(RuntimeError, match="holds level 6 but was given 2"):
        model.learn(N_ENVS * N_STEPS, callback=[CurriculumCallback(cur), Meddle()])


def _pin(batch, level):
    batch.levels = [level] * len(batch.levels)
    return batch


def test_phase_mean_return_and_score_reach_sb3s_logger(tmp_path):
    from stable_baselines3.common.logger import configure

    hparams = {**paper_hparams("minigrid", "path"), "buffer_size": 8, "switch_after": 0, "switch_check_interval": 2}
    cur = make_curriculum("path", chain(), batch_size=N_ENVS, seed=0, **hparams)
    calls = spy(cur)
    env = DummyVecEnv([lambda: StickyLevel(Steps()) for _ in range(N_ENVS)])
    model = PPO("MlpPolicy", env, n_steps=N_STEPS, batch_size=32, n_epochs=1, seed=0, device="cpu")
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(N_ENVS * N_STEPS * 4, callback=CurriculumCallback(cur))
    import csv

    rows = list(csv.DictReader(open(tmp_path / "progress.csv")))
    assert len(rows) == 4
    assert [float(r["curriculum/phase"]) for r in rows] == [0.0, 1.0, 1.0, 1.0]  # PATH's switch after update 2
    for row, call in zip(rows, calls, strict=True):
        eps = call["episodes"]
        assert float(row["curriculum/mean_return"]) == pytest.approx((call["returns"] * eps).sum() / eps.sum())
        assert float(row["curriculum/mean_score"]) == pytest.approx(call["scores"].mean())


def test_checkpoint_files_resume_with_the_batch_the_saved_run_sampled_next(tmp_path):
    hparams = {**paper_hparams("minigrid", "path"), "buffer_size": 8, "eps_p": 2, "eps_es": 8.0}

    def setup():
        cur = make_curriculum("path", chain(), batch_size=N_ENVS, seed=0, **hparams)
        env = DummyVecEnv([lambda: StickyLevel(Steps()) for _ in range(N_ENVS)])
        return cur, spy(cur), PPO("MlpPolicy", env, n_steps=N_STEPS, batch_size=32, n_epochs=1, seed=0, device="cpu")

    cur, calls, model = setup()
    callback = CurriculumCallback(cur, save_freq=2 * N_STEPS, save_path=tmp_path, name_prefix="ppo")
    model.learn(N_ENVS * N_STEPS * 5, callback=callback)
    files = sorted(p.name for p in tmp_path.iterdir())
    assert files == [f"ppo_curriculum_{k * N_ENVS * N_STEPS}_steps.json" for k in (2, 4)]  # CheckpointCallback's
    # the file of step 2 * n_steps: the state after rollout 1, so the next batch is the one rollout 2 played
    cur_b, calls_b, model_b = setup()
    resumed = CurriculumCallback(cur_b).load(tmp_path / files[0])
    model_b.learn(N_ENVS * N_STEPS, callback=resumed)
    assert calls_b[0]["levels"] == calls[1]["levels"]
    # after learn(): the live state, also with save()
    callback.save(tmp_path / "now.json")
    other = make_curriculum("path", chain(), batch_size=N_ENVS, seed=0, **hparams)
    state = json.loads((tmp_path / "now.json").read_text())
    assert CurriculumCallback(other).load(tmp_path / "now.json").state_dict() == state  # loaded at learn()
    assert state["curriculum"] == json.loads(json.dumps(cur.state_dict()))


def test_per_episode_switching_in_sb3_with_episodes_longer_than_n_steps():
    from test_integrations import Logged, long_dag

    n_steps = 4  # episodes of 5 to 9 steps: every one spans rollouts
    cur = make_curriculum("path", long_dag(), batch_size=N_ENVS, seed=0, **{**paper_hparams("minigrid", "path"),
                                                                             "buffer_size": 8})
    calls = spy(cur)
    vec = DummyVecEnv([lambda: StickyLevel(Logged()) for _ in range(N_ENVS)])
    subs = [e.env for e in vec.envs]
    callback = CurriculumCallback(cur, switch="episode")
    delivered = []
    original = callback._on_rollout_end

    def kept_end():
        original()
        delivered.append(callback.feedback.last)

    callback._on_rollout_end = kept_end
    model = PPO("MlpPolicy", vec, n_steps=n_steps, batch_size=16, n_epochs=1, seed=0, device="cpu")
    model.learn(N_ENVS * n_steps * 30, callback=callback)
    # resets: SB3's own at learn(), the callback's onto the first levels, then one autoreset per finished episode
    assert all(len(s.reset_levels) == 2 + len(s.finished) for s in subs)
    for i, s in enumerate(subs):  # each finished episode reached the curriculum once, in order, with its return
        mine = [(lv, r) for got in delivered for lv, e, r in zip(got.levels, got.envs, got.returns, strict=True)
                if e == i]
        assert mine == [(lv, pytest.approx(r)) for lv, r, _ in s.finished] and len(mine) >= 10
        assert all(s.reset_levels[start] == lv for lv, _, start in s.finished)  # each played on its dealt level
    refs = [(k, j) for got in delivered for k, j in zip(got.tokens.tolist(), got.index.tolist(), strict=True)]
    assert len(refs) == len(set(refs)) == sum(int(c["mask"].sum()) for c in calls)
    assert cur.stats()["advances"] > 0 and cur.num_updates >= 3
    assert callback.skipped_updates == 0 and callback.untrained_steps == 0


def test_per_episode_exploratory_levels_are_left_out_of_sb3s_minibatches(monkeypatch):
    from stable_baselines3.common.buffers import RolloutBuffer

    from test_integrations import long_dag

    n_steps = 4
    cur = make_curriculum("robust-plr", long_dag(), batch_size=N_ENVS, seed=0,
                          **{**paper_hparams("minigrid", "robust-plr"), "buffer_size": 4})
    vec = DummyVecEnv([lambda: StickyLevel(Steps()) for _ in range(N_ENVS)])
    callback = CurriculumCallback(cur, switch="episode")
    masks, drawn = [], []
    original_end, original_samples = callback._on_rollout_end, RolloutBuffer._get_samples

    def kept_end():
        original_end()
        masks.append(callback.feedback.train_mask)
        drawn.append([])

    def recording_samples(buf, batch_inds, env=None):
        drawn[-1].append(np.asarray(batch_inds))
        return original_samples(buf, batch_inds, env)

    callback._on_rollout_end = kept_end
    monkeypatch.setattr(RolloutBuffer, "_get_samples", recording_samples)
    model = PPO("MlpPolicy", vec, n_steps=n_steps, batch_size=8, n_epochs=2, seed=0, device="cpu")
    model.learn(N_ENVS * n_steps * 40, callback=callback)
    mixed = trained = 0
    for mask, rows in zip(masks, drawn, strict=True):
        keep = set(np.flatnonzero(mask.T).tolist())  # SB3's flattened rows: env * n_steps + t
        if not mask.any():
            assert rows == []  # train() skipped
            continue
        trained += 1
        if not mask.all():
            rows = rows[1:]  # the size-1 draw that makes SB3 flatten its buffer first
        per_epoch = np.concatenate(rows)
        assert set(per_epoch.tolist()) == keep  # every training step, and only those, each epoch
        assert len(per_epoch) == 2 * len(keep)  # n_epochs
        mixed += not mask.all()
    assert mixed >= 1 and trained >= 1
    assert callback.skipped_updates == sum(not m.any() for m in masks) >= 1
    assert callback.untrained_steps == sum(int(m.size - m.sum()) for m in masks)
    assert "get" not in model.rollout_buffer.__dict__  # the shadowing of get() ends with each train()


def test_the_sb3_minigrid_example_runs_and_pairs_its_checkpoints(tmp_path):
    pytest.importorskip("minigrid")
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "examples" / "sb3_minigrid.py"
    spec = importlib.util.spec_from_file_location("sb3_minigrid", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    out = module.main(["--total-timesteps", "1024", "--num-envs", "4", "--n-steps", "32", "--batch-size", "64",
                       "--switch", "episode",
                       "--save-dir", str(tmp_path)])
    assert out["env_steps"] == 1024 and out["curriculum_updates"] >= 1
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["ppo_1024_steps.zip", "ppo_512_steps.zip", "ppo_curriculum_1024_steps.json",
                     "ppo_curriculum_512_steps.json"]


# --- issue 25: reports at the right time, with one meaning ------------------------------------------------------


def _saved_state(tmp_path, switch="rollout"):
    """A callback file of a short PATH run (buffer 8) with ``switch``."""
    hparams = {**paper_hparams("minigrid", "path"), "buffer_size": 8}
    cur = make_curriculum("path", chain() if switch == "rollout" else long_dag(), batch_size=N_ENVS, seed=0,
                          **hparams)
    env = DummyVecEnv([lambda: StickyLevel(Steps()) for _ in range(N_ENVS)])
    callback = CurriculumCallback(cur, switch=switch)
    PPO("MlpPolicy", env, n_steps=N_STEPS, batch_size=32, n_epochs=1, seed=0, device="cpu").learn(
        N_ENVS * N_STEPS * 2, callback=callback)
    path = tmp_path / f"{switch}.json"
    callback.save(path)
    return path, hparams


def test_load_refuses_a_state_that_does_not_fit_at_once_saying_what_to_change(tmp_path):
    path, hparams = _saved_state(tmp_path)
    fits = make_curriculum("path", chain(), batch_size=N_ENVS, seed=0, **hparams)
    CurriculumCallback(fits).load(path)  # the same build: accepted
    cases = [
        (CurriculumCallback(make_curriculum("path", chain(), batch_size=N_ENVS, seed=0, **hparams), switch="episode"),
         "switch='rollout'"),
        (CurriculumCallback(make_curriculum("plr", chain(), batch_size=N_ENVS, seed=0, buffer_size=8)),
         r"make_curriculum\('path'"),
        (CurriculumCallback(make_curriculum("path", chain(), batch_size=N_ENVS, seed=0,
                                            **{**hparams, "buffer_size": 16})), "buffer_size=8"),
        (CurriculumCallback(make_curriculum("path", ExplicitDAG([("a", "b")]), batch_size=N_ENVS, seed=0,
                                            **hparams)), "does not fit"),  # levels of another family
    ]
    for callback, says in cases:
        with pytest.raises(ValueError, match=says) as err:
            callback.load(path)  # refused here, before any learn()
        assert str(err.value).startswith(str(path)) and callback._to_load is None
        assert "\n" not in str(err.value)


def test_a_resume_from_a_file_logs_the_episodes_it_restarted(tmp_path):
    from stable_baselines3.common.logger import configure

    n_steps = 3  # episodes of 5 to 9 steps: the save falls inside episodes
    cur = make_curriculum("path", long_dag(), batch_size=N_ENVS, seed=0, **{**paper_hparams("minigrid", "path"),
                                                                        "buffer_size": 8})
    vec = DummyVecEnv([lambda: StickyLevel(Steps()) for _ in range(N_ENVS)])
    callback = CurriculumCallback(cur, switch="episode")
    PPO("MlpPolicy", vec, n_steps=n_steps, batch_size=12, n_epochs=1, seed=0, device="cpu").learn(
        N_ENVS * n_steps * 3, callback=callback)
    in_flight = sum(e.env.t > 0 for e in vec.envs)  # SB3 autoresets in the step: an ended episode has t = 0
    assert in_flight > 0
    callback.save(tmp_path / "state.json")
    saved = json.loads((tmp_path / "state.json").read_text())["restarted_episodes"]
    other = make_curriculum("path", long_dag(), batch_size=N_ENVS, seed=0, **{**paper_hparams("minigrid", "path"),
                                                                          "buffer_size": 8})
    resumed = CurriculumCallback(other, switch="episode").load(tmp_path / "state.json")
    vec_b = DummyVecEnv([lambda: StickyLevel(Steps()) for _ in range(N_ENVS)])
    model = PPO("MlpPolicy", vec_b, n_steps=n_steps, batch_size=12, n_epochs=1, seed=0, device="cpu")
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(N_ENVS * n_steps * 4, callback=resumed)
    import csv

    rows = [r for r in csv.DictReader(open(tmp_path / "progress.csv")) if r.get("curriculum/restarted_episodes")]
    assert rows and float(rows[0]["curriculum/restarted_episodes"]) == saved + in_flight


def test_dr_logs_no_phase_and_updates_is_the_curriculums_completed_batches(tmp_path):
    from stable_baselines3.common.logger import configure

    cur = make_curriculum("dr", chain(), batch_size=N_ENVS, seed=0)
    env = DummyVecEnv([lambda: StickyLevel(Steps()) for _ in range(N_ENVS)])
    model = PPO("MlpPolicy", env, n_steps=N_STEPS, batch_size=32, n_epochs=1, seed=0, device="cpu")
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(N_ENVS * N_STEPS * 3, callback=CurriculumCallback(cur))
    import csv

    rows = list(csv.DictReader(open(tmp_path / "progress.csv")))
    assert len(rows) == 3 and "curriculum/phase" not in rows[0]  # DR has no phases
    assert [int(float(r["curriculum/updates"])) for r in rows] == [1, 2, 3] == list(range(1, cur.num_updates + 1))
