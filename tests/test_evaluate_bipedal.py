"""BipedalWalker test suites -> results (pathcl.evaluate.bipedal): keys, determinism, batching, thresholds."""

import math
import pickle

import gymnasium
import numpy as np
import pytest

import pathcl.evaluate.bipedal as ev
from pathcl.envs.bipedal import (
    ACTION_DIM,
    ENV_ID,
    GENERALIZATION_UPPER,
    OBS_DIM,
    SOLVABLE_UPPER,
    WalkerLevel,
    generalization_suite,
    robustness_suite,
)
from pathcl.envs.bipedal.suites import ROBUSTNESS_CLASSES

STEPS = 50  # episode limit in these tests: enough to fall or walk a little, fast


@pytest.fixture(scope="module")
def random_result():
    return ev.robustness(ev.random_policy(0), n_per_class=2, max_steps=STEPS)


def _mixed_terrains(n_per_class=2):
    """Terrains of all six classes (stock Gymnasium and parameterized envs), interleaved."""
    classes = robustness_suite(n_per_class=n_per_class)
    return [cls[i] for i in range(n_per_class) for cls in classes.values()]


def _fake_play(returns):
    """A stand-in for play_episodes that returns fixed returns (to test the aggregation alone)."""

    def play(policy, terrains, **kwargs):
        terrains = list(terrains)
        r = np.resize(np.asarray(returns, dtype=np.float64), len(terrains))
        return {"returns": r, "lengths": np.ones(len(terrains), np.int64), "terminated": np.zeros(len(terrains), bool)}

    return play


# --- robustness --------------------------------------------------------------------------------------------
def test_random_policy_runs_every_robustness_class(random_result):
    r = random_result
    per_class = ("mean_return", "se_return", "normalized", "solved_rate", "mean_episode_length", "returns")
    assert set(r) == {
        "suite",
        "policy",
        "terrains_per_class",
        "suite_seed",
        "deterministic",
        "max_steps",
        "classes",
        "normalized_mean",
        "normalized_iqm",
        "normalized_iqm_classes",
        *per_class,
    }
    assert (r["suite"], r["policy"], r["terrains_per_class"], r["deterministic"], r["max_steps"]) == (
        "robustness",
        "random",
        2,
        True,
        STEPS,
    )
    assert r["classes"] == list(ROBUSTNESS_CLASSES)
    for key in per_class:
        assert list(r[key]) == list(ROBUSTNESS_CLASSES), key
    for c in ROBUSTNESS_CLASSES:
        assert len(r["returns"][c]) == 2 and all(math.isfinite(x) for x in r["returns"][c])
        assert math.isfinite(r["mean_return"][c]) and math.isfinite(r["se_return"][c])
        assert 0.0 <= r["normalized"][c] <= 1.0
        assert r["solved_rate"][c] == 0.0  # 50 random steps cannot earn 230
        assert 1 <= r["mean_episode_length"][c] <= STEPS
    for key in ("normalized_mean", "normalized_iqm", "normalized_iqm_classes"):
        assert 0.0 <= r[key] <= 1.0
    # random flailing for 50 steps earns little but is not all falls: the floor is well below 0.25 + a bit
    assert r["normalized_mean"] < 0.3


def test_robustness_is_deterministic(random_result):
    again = ev.robustness(ev.random_policy(0), n_per_class=2, max_steps=STEPS)
    assert again["returns"] == random_result["returns"]
    other = ev.robustness(ev.random_policy(1), n_per_class=2, max_steps=STEPS)
    assert other["returns"] != random_result["returns"]


def test_robustness_normalization_and_solved_threshold(monkeypatch):
    # per class, 4 terrains: clipped below, on the threshold, just below it, clipped above
    raw = [-250.0, 230.0, 229.9, 450.0]
    monkeypatch.setattr(ev, "play_episodes", _fake_play(raw))
    r = ev.robustness(ev.zero_policy(), n_per_class=4)
    norm = np.array([0.0, 330 / 400, 329.9 / 400, 1.0])
    for c in ROBUSTNESS_CLASSES:
        assert r["mean_return"][c] == pytest.approx(np.mean(raw))
        assert r["normalized"][c] == pytest.approx(norm.mean())  # per-episode clip, then mean
        assert r["solved_rate"][c] == 0.5  # >= 230 counts, 229.9 does not
    assert r["normalized_mean"] == pytest.approx(norm.mean())
    assert r["normalized_iqm"] == pytest.approx(np.mean(np.sort(np.tile(norm, 6))[6:18]))  # pooled 24 episodes
    assert r["normalized_iqm_classes"] == pytest.approx(norm.mean())


def test_robustness_iqm_pools_episodes_and_mean_averages_classes(monkeypatch):
    # class k (k = 0..5) returns 60 k - 100 and 300 on its two terrains: normalized 0.15 k and 1
    raw = np.concatenate([[60.0 * k - 100.0, 300.0] for k in range(6)])
    monkeypatch.setattr(ev, "play_episodes", _fake_play(raw))
    r = ev.robustness(ev.zero_policy(), n_per_class=2)
    norm = np.array([[0.15 * k, 1.0] for k in range(6)])
    assert list(r["normalized"].values()) == pytest.approx(norm.mean(axis=1).tolist())
    assert r["normalized_mean"] == pytest.approx(norm.mean())
    # IQM over the 12 pooled episodes: scipy trims 3 from each end
    assert r["normalized_iqm"] == pytest.approx(np.sort(norm.ravel())[3:9].mean())
    # IQM over the 6 class means: 1 trimmed from each end
    assert r["normalized_iqm_classes"] == pytest.approx(np.sort(norm.mean(axis=1))[1:5].mean())
    assert r["normalized_iqm"] != pytest.approx(r["normalized_iqm_classes"])


# --- playing: batching, workers, inputs ---------------------------------------------------------------------
def _reference_returns(policy, terrains, max_steps):
    """One env per terrain, one observation per policy call, no evaluate code: the plain Gymnasium loop."""
    out = []
    for t in terrains:
        env = gymnasium.make(t.env_id, max_episode_steps=max_steps)
        obs, _ = env.reset(**t.reset_kwargs())
        total = 0.0
        while True:
            action = np.asarray(policy(np.asarray(obs, np.float32)[None]))[0]
            obs, reward, term, trunc, _ = env.step(action)
            total += float(reward)
            if term or trunc:
                break
        env.close()
        out.append(total)
    return np.array(out)


def test_lockstep_batch_equals_one_at_a_time():
    terrains = _mixed_terrains(2)
    policy = ev.zero_policy()
    one = ev.play_terrains(policy, terrains, max_steps=60, batch=1)
    full = ev.play_terrains(policy, terrains, max_steps=60, batch=16)
    odd = ev.play_terrains(policy, terrains[::-1], max_steps=60, batch=5)[::-1]  # refills mid-run, other order
    np.testing.assert_array_equal(one, full)
    np.testing.assert_array_equal(one, odd)
    np.testing.assert_array_equal(one, _reference_returns(policy, terrains, 60))


def test_random_policy_returns_do_not_depend_on_batching():
    terrains = _mixed_terrains(1)
    policy = ev.random_policy(3)
    np.testing.assert_array_equal(
        ev.play_terrains(policy, terrains, max_steps=40, batch=1),
        ev.play_terrains(policy, terrains, max_steps=40, batch=4),
    )


def test_play_episodes_lengths_and_step_limit():
    res = ev.play_episodes(ev.zero_policy(), _mixed_terrains(1), max_steps=25)
    assert set(res) == {"returns", "lengths", "terminated"}
    assert res["returns"].dtype == np.float64 and res["returns"].shape == (6,)
    assert np.all((res["lengths"] >= 1) & (res["lengths"] <= 25))
    assert np.all(res["terminated"] == (res["lengths"] < 25))  # truncated exactly at the limit otherwise


def test_levels_are_accepted_as_terrains():
    levels = [WalkerLevel((0.0, 0, 0, 0, 0, 0, 0, 1), 7), {"params": [5.0, 0, 0, 0, 0, 0, 0, 1], "seed": 8}]
    terrains = ev.as_terrains(levels)
    assert [t.env_id for t in terrains] == [ENV_ID, ENV_ID] and [t.seed for t in terrains] == [7, 8]
    np.testing.assert_array_equal(
        ev.play_terrains(ev.zero_policy(), levels, max_steps=20),
        ev.play_terrains(ev.zero_policy(), terrains, max_steps=20),
    )


def test_workers_match_one_process():
    terrains = _mixed_terrains(1)
    policy = ev.random_policy(2)
    one = ev.play_episodes(policy, terrains, max_steps=30)
    two = ev.play_episodes(policy, terrains, max_steps=30, workers=2)  # round-robin split, spawned processes
    for key in one:
        np.testing.assert_array_equal(one[key], two[key])


@pytest.fixture(scope="module")
def mlp_policy():
    jax = pytest.importorskip("jax")
    from pathcl.agents.networks import MLPGaussianActorCritic

    params = MLPGaussianActorCritic().init(jax.random.PRNGKey(0), np.zeros((1, OBS_DIM), np.float32))
    return ev.mlp_mean_policy(params)


def test_jax_mlp_policy_pickles_via_its_spec_and_ignores_batching(mlp_policy):
    obs = np.random.default_rng(0).normal(size=(ev.POLICY_ROWS, OBS_DIM)).astype(np.float32)
    restored = pickle.loads(pickle.dumps(mlp_policy))  # only the spec travels: rebuilt and re-jitted
    assert restored.name == "trained" and restored.spec is not None
    np.testing.assert_array_equal(restored(obs), mlp_policy(obs))
    # the policy is called on fixed 16-row chunks, so XLA's shape-dependent rounding cannot leak into returns
    terrains = _mixed_terrains(1)
    np.testing.assert_array_equal(
        ev.play_terrains(mlp_policy, terrains, max_steps=30, batch=1),
        ev.play_terrains(mlp_policy, terrains, max_steps=30, batch=16),
    )


@pytest.mark.slow
def test_workers_with_a_jax_mlp_policy(mlp_policy):
    terrains = _mixed_terrains(1)
    np.testing.assert_array_equal(
        ev.play_terrains(mlp_policy, terrains, max_steps=30),
        ev.play_terrains(mlp_policy, terrains, max_steps=30, workers=2),
    )


def test_policy_helpers_and_validation():
    obs = np.zeros((ev.POLICY_ROWS, OBS_DIM), np.float32)
    assert ev.zero_policy()(obs).shape == (ev.POLICY_ROWS, ACTION_DIM)
    big = ev.random_policy(0)(np.random.default_rng(0).normal(size=(4000, OBS_DIM)).astype(np.float32))
    assert big.min() >= -1.0 and big.max() <= 1.0 and abs(big.mean()) < 0.03 and abs(big.std() - 3**-0.5) < 0.02
    assert pickle.loads(pickle.dumps(ev.random_policy(5)))(obs[:2]).tolist() == ev.random_policy(5)(obs[:2]).tolist()

    def stand(o):
        return np.zeros((len(o), 4))

    assert ev.as_policy(stand).name == "stand"
    with pytest.raises(ValueError, match="shape"):
        ev.play_terrains(lambda o: np.zeros((len(o), 3)), _mixed_terrains(1)[:1], max_steps=5)
    with pytest.raises(ValueError):
        ev.random_policy(-1)
    with pytest.raises(ValueError):
        ev.play_terrains(ev.zero_policy(), [], max_steps=0)
    with pytest.raises(ValueError):
        ev.play_terrains(ev.zero_policy(), [], batch=0)
    with pytest.raises(TypeError):
        ev.as_policy(3)
    assert ev.play_terrains(ev.zero_policy(), []).shape == (0,)


# --- generalization ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("subspace", [False, True])
def test_generalization_returns_params_and_solved(subspace):
    r = ev.generalization(ev.zero_policy(), n=6, subspace=subspace, max_steps=30)
    assert r["suite"] == ("generalization-solvable" if subspace else "generalization")
    assert r["upper"] == list(SOLVABLE_UPPER if subspace else GENERALIZATION_UPPER)
    assert (r["terrains"], r["deterministic"], r["policy"]) == (6, True, "zero")
    assert len(r["params"]) == len(r["solved"]) == len(r["returns"]) == len(r["seeds"]) == 6
    suite = list(generalization_suite(6, upper=r["upper"]))
    for row, t, seed in zip(r["params"], suite, r["seeds"], strict=True):
        assert len(row) == 5 and all(0.0 <= v <= u for v, u in zip(row, r["upper"], strict=True))
        p = t.level.params
        assert row == [p[0], p[2], p[4], p[6], p[7]] and seed == t.seed
    assert r["solved"] == [False] * 6 and r["solved_rate"] == 0.0
    assert r["mean_return"] == pytest.approx(np.mean(r["returns"])) and math.isfinite(r["se_return"])


def test_generalization_solved_threshold(monkeypatch):
    monkeypatch.setattr(ev, "play_episodes", _fake_play([229.99, 230.0, 310.0, -100.0]))
    r = ev.generalization(ev.zero_policy(), n=8)
    assert r["solved"] == [False, True, True, False] * 2
    assert r["solved_rate"] == 0.5
    assert r["mean_return"] == pytest.approx(np.mean([229.99, 230.0, 310.0, -100.0]))
    assert r["normalized_mean"] == pytest.approx(np.mean([329.99 / 400, 330 / 400, 1.0, 0.0]))


# --- views -------------------------------------------------------------------------------------------------
def test_markdown_table_and_pngs(tmp_path, random_result, monkeypatch):
    rob_png, gen_png = tmp_path / "terrains.png", tmp_path / "radar.png"
    ev.robustness(ev.zero_policy(), n_per_class=1, max_steps=5, png=rob_png)
    monkeypatch.setattr(ev, "play_episodes", _fake_play([250.0, 0.0]))
    gen = ev.generalization(ev.zero_policy(), n=10, png=gen_png)
    assert rob_png.stat().st_size > 1000 and gen_png.stat().st_size > 1000
    assert rob_png.read_bytes()[:4] == b"\x89PNG" and gen_png.read_bytes()[:4] == b"\x89PNG"
    table = ev.markdown_table({"robustness": random_result, "generalization": gen})
    assert table == ev.markdown_table([random_result, gen])
    for c in ROBUSTNESS_CLASSES:
        assert f"| {c} | {random_result['mean_return'][c]:.1f}" in table
    for key in ("normalized_mean", "normalized_iqm"):
        assert f"**{random_result[key]:.3f}**" in table
    assert "solved rate **0.500**" in table and "full ranges [10, 10, 5, 5, 9]" in table
    assert ev.markdown_table({}) == ""


def test_workers_need_a_picklable_policy():
    with pytest.raises(TypeError, match="picklable"):
        ev.play_terrains(lambda o: np.zeros((len(o), 4)), _mixed_terrains(1), max_steps=5, workers=2)
