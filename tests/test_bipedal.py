"""BipedalWalker terrain env, level family (DR / PATH DAG / ACCEL), suites and rendering."""

from __future__ import annotations

import json
import math
import pickle

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")
pytest.importorskip("Box2D")

from pathcl.dag import LevelFamily, check_family  # noqa: E402
from pathcl.envs import bipedal as bw  # noqa: E402
from pathcl.envs.bipedal import terrain as tr  # noqa: E402
from pathcl.envs.bipedal.family import EASY_PARAMS, EDIT_SIZES  # noqa: E402

FLAT = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)
GROUPS = ((0,), (1, 2), (3, 4), (5, 6), (7,))  # coordinates one ACCEL edit may touch (pairs re-sort)


def _body_shapes(env) -> list[tuple]:
    """Every static terrain body's vertices (world coordinates), for comparing Box2D terrains."""
    out = []
    for body in env.unwrapped.terrain:
        for fixture in body.fixtures:
            out.append(tuple((round(v[0], 9), round(v[1], 9)) for v in fixture.shape.vertices))
    return out


def _with(**kw) -> tuple[float, ...]:
    p = list(FLAT)
    for name, value in kw.items():
        p[tr.PARAM_NAMES.index(name)] = value
    return tuple(p)


# --- terrain generator ---------------------------------------------------------------------------------
def test_geometry_matches_gymnasium():
    from gymnasium.envs.box2d import bipedal_walker as gbw

    for name in ("SCALE", "TERRAIN_STEP", "TERRAIN_LENGTH", "TERRAIN_HEIGHT", "TERRAIN_GRASS", "TERRAIN_STARTPAD"):
        assert getattr(tr, name) == getattr(gbw, name), name


@pytest.mark.parametrize("params", [FLAT, (3.0, 1.0, 6.0, 0.5, 3.0, 0.5, 3.0, 6.0), (10, 10, 10, 5, 5, 5, 5, 9)])
def test_terrain_deterministic_and_seed_dependent(params):
    a = tr.generate_terrain(params, 7)
    b = tr.generate_terrain(list(params), 7)
    assert a.same_as(b)
    assert a.x.shape == a.y.shape == (tr.TERRAIN_LENGTH,)
    c = tr.generate_terrain(params, 8)
    if params == FLAT:  # zero roughness and no obstacles: every seed gives the same flat ground
        assert c.same_as(a)
        assert np.allclose(a.y, tr.TERRAIN_HEIGHT)
    else:
        assert not c.same_as(a)


def test_terrain_is_independent_of_global_numpy_state():
    np.random.seed(1)
    a = tr.generate_terrain((2.0, 0, 3, 0, 2, 0, 2, 4), 11)
    np.random.seed(2)
    np.random.random(100)
    assert a.same_as(tr.generate_terrain((2.0, 0, 3, 0, 2, 0, 2, 4), 11))


@pytest.mark.parametrize(
    "name, high, threshold, kind, extra",
    [
        ("stump_height_high", 0.2, tr.STUMP_MIN_HIGH, "stump", {}),
        ("pit_gap_high", 0.8, tr.PIT_MIN_HIGH, "pit", {}),
        ("stair_height_high", 0.2, tr.STAIR_MIN_HIGH, "stairs", {"stair_steps": 5.0}),
    ],
)
def test_obstacles_switch_on_at_dcd_thresholds(name, high, threshold, kind, extra):
    low_name = name.replace("_high", "_low")
    below = tr.generate_terrain(_with(**{name: threshold - 0.01, **extra}), 3)
    assert below.count(kind) == 0 and kind not in below.config.obstacle_kinds
    assert not below.hardcore
    for seed in range(5):
        above = tr.generate_terrain(_with(**{low_name: high, name: high + 0.5, **extra}), seed)
        assert above.config.obstacle_kinds == (kind,)
        assert above.count(kind) > 0
        assert {o.kind for o in above.obstacles} == {kind}


def test_stair_steps_follow_dcd_randint():
    # dcd draws randint(stair_steps): 1 step means zero blocks per staircase; k steps at most k-1 blocks.
    one = tr.generate_terrain(_with(stair_height_low=2.0, stair_height_high=2.0, stair_steps=1.0), 0)
    assert one.config.obstacle_kinds == ("stairs",) and one.count("stairs") == 0
    many = tr.generate_terrain(_with(stair_height_low=2.0, stair_height_high=2.0, stair_steps=9.0), 0)
    assert many.count("stairs") > 0


def test_pit_blocks_have_the_drawn_width():
    t = tr.generate_terrain(_with(pit_gap_low=5.0, pit_gap_high=5.0), 4)
    walls = [o for o in t.obstacles if o.kind == "pit"]
    assert len(walls) % 2 == 0 and walls
    for left, right in zip(walls[::2], walls[1::2], strict=True):
        gap = (right.vertices[0][0] - left.vertices[0][0]) / tr.TERRAIN_STEP
        assert math.isclose(gap, 6.0)  # 1 + U(5, 5) terrain steps


def test_validate_params():
    assert tr.validate_params([0, 3, 1, 0, 0, 0, 0, 2]) == (0.0, 1.0, 3.0, 0.0, 0.0, 0.0, 0.0, 2.0)
    assert tr.validate_params(np.array(FLAT)) == FLAT
    assert tr.validate_params([10 + 1e-12, 0, 0, 0, 0, 0, 0, 1])[0] == 10.0
    bad = [
        ([0.0] * 7, "8 numbers"),
        ("abcdefgh", "sequence"),
        ([float("nan"), 0, 0, 0, 0, 0, 0, 1], "ground_roughness"),
        ([11, 0, 0, 0, 0, 0, 0, 1], "ground_roughness"),
        ([0, -1, 0, 0, 0, 0, 0, 1], "pit_gap_low"),
        ([0, 0, 0, 0, 5.5, 0, 0, 1], "stump_height_high"),
        ([0, 0, 0, 0, 0, 0, 0, 0], "stair_steps"),
        ([0, 0, 0, 0, 0, 0, 0, 2.5], "stair_steps"),
        ([True, 0, 0, 0, 0, 0, 0, 1], "ground_roughness"),
        ([0, 0, 0, 0, 0, 0, "1", 1], "stair_height_high"),
    ]
    for params, word in bad:
        with pytest.raises(ValueError, match=word):
            tr.validate_params(params)
    for seed in (-1, 1.5, True, "3", 2**63):
        with pytest.raises(ValueError, match="seed"):
            tr.validate_seed(seed)


def test_params_from_exact():
    assert tr.params_from_exact(1.0, 2.0, 3.0, 4.0, 4.6) == (1.0, 2.0, 2.0, 3.0, 3.0, 4.0, 4.0, 5.0)


# --- level family --------------------------------------------------------------------------------------
@pytest.fixture
def family():
    return bw.BipedalFamily()


def test_family_implements_protocol(family):
    assert isinstance(family, LevelFamily) and check_family(family) == []
    level = bw.WalkerLevel(FLAT, 3)
    assert hash(level) == hash(bw.WalkerLevel(list(FLAT), np.int64(3)))


def test_source_is_the_initiated_values(family):
    rng = np.random.default_rng(0)
    for _ in range(50):
        src = family.sample_source(rng)
        assert 0.0 <= src.params[0] < 0.6
        assert src.params[1:] == EASY_PARAMS[1:]
        easy = family.sample_easy(rng)
        assert easy.params[1:] == EASY_PARAMS[1:]
    seeds = {family.sample_source(rng).seed for _ in range(20)}
    assert len(seeds) > 1


def test_dag_paths_increase_respect_maxima_and_keep_seed(family):
    calls = []
    original = family.one_edge

    def counting(level, rng):
        calls.append(1)
        return original(level, rng)

    family.one_edge = counting
    rng = np.random.default_rng(1)
    ks = set()
    for _ in range(3):
        level = family.sample_source(rng)
        transitions = 0
        while not family.is_sink(level):
            calls.clear()
            nxt = family.sample_successor(level, rng)
            ks.add(len(calls))
            assert 1 <= len(calls) <= 3
            assert nxt.seed == level.seed
            assert all(b >= a for a, b in zip(level.params, nxt.params, strict=True))
            assert all(b <= m for b, m in zip(nxt.params, tr.PARAM_MAX, strict=True))
            assert nxt != level  # every edge moves a coordinate that is not at its maximum
            level = nxt
            transitions += 1
            assert transitions < 500
        assert level.params == tr.PARAM_MAX
    assert ks == {1, 2, 3}
    with pytest.raises(ValueError, match="sink"):
        family.sample_successor(level, rng)


def test_dag_edge_sizes(family):
    rng = np.random.default_rng(2)
    level = bw.WalkerLevel((0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0), 5)
    for _ in range(200):
        nxt = family.one_edge(level, rng)
        diff = np.subtract(nxt.params, level.params)
        (changed,) = np.nonzero(diff)
        assert len(changed) == 1
        j = int(changed[0])
        if j == 0:
            assert 0.0 < diff[0] <= 0.6
        else:
            # From all-zero pairs an edit of either end lands on the high end after sorting.
            assert math.isclose(diff[j], EDIT_SIZES[j])
    # Capping at the maximum.
    near = bw.WalkerLevel((9.9, 9.8, 9.8, 4.9, 4.9, 4.9, 4.9, 9.0), 5)
    for _ in range(50):
        nxt = family.one_edge(near, rng)
        assert all(v <= m for v, m in zip(nxt.params, tr.PARAM_MAX, strict=True))


def test_k_max_one(family):
    single = bw.BipedalFamily(k_max=1)
    rng = np.random.default_rng(3)
    level = single.sample_source(rng)
    nxt = single.sample_successor(level, rng)
    assert sum(a != b for a, b in zip(level.params, nxt.params, strict=True)) <= 2
    with pytest.raises(ValueError, match="k_max"):
        bw.BipedalFamily(k_max=0)


def test_dr_params_fix_the_dr_terrain():
    """``dr_params`` turns DR into one terrain with fresh seeds (the student check); other samplers keep
    their laws; a bad vector is refused by the family and by the walker's config."""
    v3_like = (1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)
    fixed = bw.BipedalFamily(dr_params=list(v3_like))
    rng = np.random.default_rng(0)
    levels = [fixed.sample_uniform(rng) for _ in range(50)]
    assert {lv.params for lv in levels} == {v3_like}
    assert len({lv.seed for lv in levels}) == 50
    a, b = np.random.default_rng(1), np.random.default_rng(1)
    assert fixed.sample_source(a) == bw.BipedalFamily().sample_source(b)
    with pytest.raises(ValueError, match="stair_steps"):
        bw.BipedalFamily(dr_params=(0, 0, 0, 0, 0, 0, 0, 12))

    from pathcl.train import bipedal as trainer

    config = trainer.TrainConfig.from_preset("cpu", curriculum="dr", walker={"dr_params": list(v3_like)})
    assert config.walker.dr_params == v3_like
    assert trainer.make_family(config).dr_params == v3_like
    assert trainer.TrainConfig.from_dict(config.to_dict()).walker.dr_params == v3_like
    with pytest.raises(ValueError, match="WalkerEnvConfig.dr_params"):
        trainer.TrainConfig.from_preset("cpu", walker={"dr_params": [1, 2]})


def test_dr_inside_full_ranges(family):
    rng = np.random.default_rng(4)
    levels = [family.sample_uniform(rng) for _ in range(2000)]
    p = np.array([lv.params for lv in levels])
    assert np.all(p >= np.array(tr.PARAM_MIN)) and np.all(p <= np.array(tr.PARAM_MAX))
    for lo, hi in ((1, 2), (3, 4), (5, 6)):
        assert np.all(p[:, lo] <= p[:, hi])
    assert np.all(p[:, 7] == np.rint(p[:, 7]))
    assert set(p[:, 7].astype(int)) == set(range(1, 10))
    # uses the whole range, not just the easy corner
    assert p[:, 0].max() > 9.0 and p[:, 2].max() > 9.0 and p[:, 4].max() > 4.5
    assert len({lv.seed for lv in levels}) > 1990


def test_mutate_is_one_clipped_edit_with_a_new_seed(family):
    rng = np.random.default_rng(5)
    top = bw.WalkerLevel(tr.PARAM_MAX, 1)
    bottom = bw.WalkerLevel(tr.PARAM_MIN, 1)
    level = family.sample_easy(rng)
    for _ in range(300):
        for start in (top, bottom, level):
            m = family.mutate(start, rng)
            assert all(lo <= v <= hi for v, lo, hi in zip(m.params, tr.PARAM_MIN, tr.PARAM_MAX, strict=True))
            changed = {j for j in range(8) if m.params[j] != start.params[j]}
            assert any(changed <= set(g) for g in GROUPS)
        level = family.mutate(level, rng, num_edits=3)
    seeds = {family.mutate(level, rng).seed for _ in range(20)}
    assert len(seeds) > 15


def test_mutate_moves_by_edit_size(family):
    rng = np.random.default_rng(6)
    mid = bw.WalkerLevel((5.0, 4.0, 6.0, 2.0, 3.0, 2.0, 3.0, 5.0), 0)
    seen = set()
    for _ in range(400):
        m = family.mutate(mid, rng)
        diff = np.subtract(m.params, mid.params)
        (changed,) = np.nonzero(np.abs(diff) > 1e-12)
        if len(changed) == 0:
            continue
        (j,) = changed
        if j == 0:
            assert abs(diff[0]) <= 0.6
        else:
            assert math.isclose(abs(diff[j]), EDIT_SIZES[j])
            seen.add((int(j), int(np.sign(diff[j]))))
    assert {(j, s) for j in range(1, 8) for s in (-1, 1)} <= seen


def test_encode_decode_round_trip(family):
    rng = np.random.default_rng(7)
    for level in [family.sample_uniform(rng), family.sample_source(rng), bw.DEFAULT_LEVEL]:
        data = json.loads(json.dumps(family.encode(level)))
        assert set(data) == {"params", "seed"}
        assert family.decode(data) == level
    assert family.complexity(bw.WalkerLevel(FLAT, 0)) == dict(zip(tr.PARAM_NAMES, FLAT, strict=True))
    stacked = family.stack([bw.DEFAULT_LEVEL, bw.WalkerLevel(_with(ground_roughness=2.0), 9)])
    assert stacked[1] == {"params": list(_with(ground_roughness=2.0)), "seed": 9}


@pytest.mark.parametrize(
    "data, word",
    [
        ([0] * 8, "dict"),
        ({"params": FLAT}, "missing"),
        ({"params": FLAT, "seed": 1, "extra": 0}, "unknown"),
        ({"params": FLAT[:5], "seed": 1}, "8 numbers"),
        ({"params": _with(stump_height_high=6.0), "seed": 1}, "stump_height_high"),
        ({"params": FLAT, "seed": -3}, "seed"),
        ({"params": FLAT, "seed": 2.0}, "seed"),
    ],
)
def test_decode_rejects_bad_levels(family, data, word):
    with pytest.raises(ValueError, match=word):
        family.decode(data)


# --- environment ---------------------------------------------------------------------------------------
@pytest.fixture
def env():
    e = gym.make(bw.ENV_ID)
    yield e
    e.close()


def test_registered_env_steps(env):
    assert env.spec.max_episode_steps == 2000
    level = {"params": [1.0, 0.0, 4.0, 0.0, 1.0, 0.0, 1.0, 4.0], "seed": 42}
    obs, info = env.reset(seed=0, options={"level": level})
    assert obs.shape == (24,) and obs.dtype == np.float32
    assert env.action_space.shape == (4,)
    assert env.unwrapped.level == bw.WalkerLevel(level["params"], 42)
    env.action_space.seed(0)
    for _ in range(50):
        obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        assert obs.shape == (24,) and np.isfinite(reward)
        if terminated or truncated:
            env.reset()


def test_env_terrain_matches_generator_and_is_deterministic(env):
    level = {"params": [2.0, 1.0, 5.0, 0.5, 2.0, 0.5, 2.0, 6.0], "seed": 123}
    env.reset(seed=0, options={"level": level})
    first = _body_shapes(env)
    data = env.unwrapped.terrain_data
    assert data.same_as(tr.generate_terrain(level["params"], 123))
    assert len(first) == len(data.obstacles) + tr.TERRAIN_LENGTH - 1
    env.reset(seed=99, options={"level": level})  # another reset seed: same terrain
    assert _body_shapes(env) == first
    env.reset(seed=0, options={"level": {**level, "seed": 124}})
    assert _body_shapes(env) != first


def test_default_and_sticky_level(env):
    env.reset(seed=0)
    assert env.unwrapped.level == bw.DEFAULT_LEVEL
    assert not env.unwrapped.terrain_data.obstacles
    level = {"params": _with(stump_height_low=1.0, stump_height_high=1.0), "seed": 5}
    env.reset(options={"level": level})
    env.reset()  # no options: same level again
    assert env.unwrapped.level.params == tuple(level["params"])
    env.reset(options={"level": None})
    assert env.unwrapped.level == bw.DEFAULT_LEVEL


def test_reset_rejects_bad_level(env):
    with pytest.raises(ValueError, match="8 numbers"):
        env.reset(options={"level": {"params": [0.0] * 3, "seed": 1}})
    with pytest.raises(ValueError, match="pit_gap_high"):
        env.reset(options={"level": {"params": _with(pit_gap_high=12.0), "seed": 1}})


def test_rgb_array_render():
    e = gym.make(bw.ENV_ID, render_mode="rgb_array")
    e.reset(seed=0, options={"level": {"params": list(bw.suites.ROBUSTNESS_PARAMS["Stairs"]), "seed": 1}})
    frame = e.render()
    assert frame.shape == (400, 600, 3) and frame.dtype == np.uint8
    e.close()


def test_env_pickles_with_its_level():
    base = bw.BipedalWalkerTerrain(level={"params": _with(ground_roughness=3.0), "seed": 8})
    clone = pickle.loads(pickle.dumps(base))
    assert clone.level == base.level


def test_vector_env_per_worker_levels():
    family = bw.BipedalFamily()
    levels = [family.sample_uniform(np.random.default_rng(i)) for i in range(2)]
    envs = gym.vector.SyncVectorEnv([lambda: gym.make(bw.ENV_ID)] * 2)
    envs.set_attr("level", family.stack(levels))
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (2, 24)
    assert list(envs.get_attr("level")) == levels
    envs.step(np.zeros((2, 4), dtype=np.float32))
    envs.close()


# --- suites, metrics, rendering ------------------------------------------------------------------------
def test_robustness_suite_classes_run():
    suite = bw.robustness_suite()
    assert list(suite) == ["Basic", "Hardcore", "Stairs", "PitGap", "Stump", "Roughness"]
    assert bw.robustness_suite()["Stump"][5] == suite["Stump"][5]  # fixed
    expected = {
        "Stairs": _with(stair_height_low=2.0, stair_height_high=2.0, stair_steps=5.0),
        "PitGap": _with(pit_gap_low=5.0, pit_gap_high=5.0),
        "Stump": _with(stump_height_low=2.0, stump_height_high=2.0),
        "Roughness": _with(ground_roughness=5.0),
    }
    for name, cls in suite.items():
        assert len(cls) == 128 and len({t.seed for t in cls}) == 128
        if name in expected:
            assert all(t.params == expected[name] for t in cls)
        env = cls.make_env()
        obs, _ = cls[0].reset(env)
        assert obs.shape == (24,)
        for _ in range(3):
            obs, reward, *_ = env.step(env.action_space.sample())
            assert np.isfinite(reward)
        env.close()


def test_generalization_suites():
    gen = bw.generalization_suite()
    assert len(gen) == 1000
    assert [t.level for t in gen][:5] == [t.level for t in bw.generalization_suite()][:5]
    p = np.array([t.params for t in gen])
    assert np.all(p[:, 1] == p[:, 2]) and np.all(p[:, 3] == p[:, 4]) and np.all(p[:, 5] == p[:, 6])
    assert p[:, 0].max() > 9.5 and p[:, 4].max() > 4.9 and p[:, 7].max() == 9
    crop = bw.solvable_subspace_suite()
    q = np.array([t.params for t in crop])
    assert np.all(q[:, [0, 2, 4, 6, 7]] <= np.array([6, 6, 3, 3, 6]))
    assert q[:, 0].max() > 5.9 and q[:, 7].max() == 6
    assert json.loads(json.dumps(gen[0].to_dict()))["level"]["seed"] == gen[0].seed
    with pytest.raises(ValueError, match="upper"):
        bw.generalization_suite(n=3, upper=(11, 6, 3, 3, 6))
    with pytest.raises(ValueError, match="n must"):
        bw.generalization_suite(n=0)


def test_metrics():
    assert bw.normalize_return(-100.0) == 0.0 and bw.normalize_return(300.0) == 1.0
    assert bw.normalize_return(100.0) == 0.5
    assert bw.normalize_return(320.0) == 1.0 and bw.normalize_return(320.0, clip=False) == pytest.approx(1.05)
    assert list(bw.solved([229.9, 230.0, 300.0])) == [False, True, True]
    assert bw.solved_rate([0.0, 231.0, 250.0, -100.0]) == 0.5


def test_render_helpers(tmp_path):
    from pathcl.envs.bipedal import render

    out = render.save_terrain_examples(tmp_path / "examples.png")
    assert out.stat().st_size > 1000
    levels = [t.level for t in bw.generalization_suite(n=30)]
    fig = render.radar_plot([(lv, i % 2 == 0) for i, lv in enumerate(levels)], path=tmp_path / "radar.png")
    assert (tmp_path / "radar.png").stat().st_size > 1000
    assert len(fig.axes[0].lines) == 15
    with pytest.raises(ValueError, match="radar_plot"):
        render.radar_plot([([1.0, 2.0], True)])


def test_reset_is_reproducible_in_a_reused_env():
    # Gymnasium's BipedalWalker rebuilds its bodies in the same Box2D world on reset; that world's history
    # (e.g. an episode on another level in between) used to change a later episode with the same level and
    # seed. Each reset now builds a fresh world.
    import gymnasium

    levels = [
        {"params": [2.0, 0, 1.0, 0, 0.5, 0, 0.5, 2], "seed": 5},
        {"params": [5.0, 2, 3.0, 1, 2.5, 1, 2.5, 5], "seed": 9},
        {"params": [0.0, 0, 0, 0, 0, 0, 0, 1], "seed": 1},
    ]

    def episode(env, level, steps=2000):
        obs, _ = env.reset(seed=3, options={"level": level})
        trace = [obs]
        for _ in range(steps):
            obs, reward, term, trunc, _ = env.step(np.zeros(4, np.float32))
            trace.append(np.append(obs, reward))
            if term or trunc:
                break
        return np.concatenate(trace)

    fresh = gymnasium.make(bw.ENV_ID)
    reference = episode(fresh, levels[2])
    fresh.close()
    env = gymnasium.make(bw.ENV_ID)
    for other in levels:  # with a reused world, this history changed the flat level's episode (3 more steps)
        episode(env, other, steps=200)
    again = episode(env, levels[2])
    env.close()
    assert again.shape == reference.shape
    np.testing.assert_array_equal(again, reference)
