"""The SB3 callback (``pathcl.integrations.sb3.CurriculumCallback``) with a real PPO; skipped without SB3.

SB3 (and torch) are not among pathcl's test dependencies. To run this file, install the extra into an
environment that has pathcl's dependencies, e.g. a virtual environment that sees them::

    python -m venv --system-site-packages /tmp/sb3 && /tmp/sb3/bin/pip install -e ".[sb3]"
    /tmp/sb3/bin/python -m pytest tests/test_integrations_sb3.py -q
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize  # noqa: E402

from pathcl.curricula import make_curriculum, preset  # noqa: E402
from pathcl.integrations import StickyLevel  # noqa: E402
from pathcl.integrations.sb3 import CurriculumCallback  # noqa: E402
from test_integrations import Steps, chain, spy  # noqa: E402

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
    hparams = {**preset("minigrid", "path"), "buffer_size": 8}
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
                          **{**preset("minigrid", "robust-plr"), "buffer_size": 4})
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
