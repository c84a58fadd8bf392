"""The Leaper level sets, the 81-bucket DAG on the shipped data, the family protocol and the planner."""

from __future__ import annotations

import functools
import json
from collections import Counter
from itertools import product

import jax
import numpy as np
import pytest

from pathcl.dag import LevelFamily, check_family
from pathcl.envs.leaper import LeaperLevel, LeaperParams, build_level_arrays, reset
from pathcl.envs.leaper.dataset import (
    DISTRIBUTIONS,
    NUM_TEST,
    NUM_TRAIN,
    _data_path,
    bucket_of,
    make_paper_dataset,
    paper_dataset,
    sample_level_list,
    sample_levels,
)
from pathcl.envs.leaper.family import LeaperFamily
from pathcl.envs.leaper.policies import planner_action, play_episodes, random_action


@pytest.fixture(scope="module")
def family():
    return LeaperFamily()


def test_shipped_sets_are_disjoint_and_regenerate():
    ds = paper_dataset()
    assert len(ds.train) == NUM_TRAIN and len(ds.test) == NUM_TEST
    assert not {lv.seed for lv in ds.train} & {lv.seed for lv in ds.test}
    assert not set(ds.train) & set(ds.test)
    fresh = make_paper_dataset(ds.train_key, ds.test_key).to_json()
    assert fresh == json.loads(_data_path().read_text())


def test_buckets_and_thresholds():
    ds = paper_dataset()
    for levels, buckets in ((ds.train, ds.train_buckets), (ds.test, ds.test_buckets)):
        assert all(bucket_of(lv.context, ds.thresholds) == b for lv, b in zip(levels, buckets, strict=True))
    for axis in (0, 1):  # speed tiers hold a third of the training levels each
        assert Counter(b[axis] for b in ds.train_buckets) == {0: 100, 1: 100, 2: 100}
    for axis, name in ((2, "n_road"), (3, "n_water")):
        assert all(b[axis] == getattr(lv.context, name) - 1 for lv, b in zip(ds.train, ds.train_buckets, strict=True))
    t = ds.thresholds["max_car_speed"]
    assert 0.05 < t[0] < t[1] < 0.20


def test_bucket_dag_on_shipped_data(family):
    counts = Counter(paper_dataset().train_buckets)
    empty = [b for b in product(range(3), repeat=4) if counts[b] == 0]
    assert list(family.empty_buckets) == empty and (0, 0, 0, 0) not in empty
    for b in product(range(3), repeat=4):
        for succ in family.successors(b):
            diff = np.subtract(succ, b)
            assert counts[succ] > 0 and (diff >= 0).all() and np.count_nonzero(diff) == 1
            jump = int(diff.max())
            axis = int(np.argmax(diff))
            # a jump of 2 only over an empty bucket
            assert jump == 1 or counts[tuple(b[i] + (i == axis) for i in range(4))] == 0
        # every axis that can move has an edge unless both targets are empty
        for axis in range(4):
            targets = [tuple(b[i] + (i == axis) * j for i in range(4)) for j in (1, 2) if b[axis] + j <= 2]
            if any(counts[t] for t in targets):
                assert any(np.subtract(s, b)[axis] > 0 for s in family.successors(b))
    # from the source, every non-empty bucket is reachable; (2, 2, 2, 2) is the only sink
    seen, frontier = {(0, 0, 0, 0)}, [(0, 0, 0, 0)]
    while frontier:
        for s in family.successors(frontier.pop()):
            if s not in seen:
                seen.add(s)
                frontier.append(s)
    assert seen == {b for b in counts}
    assert [b for b in counts if not family.successors(b)] == [(2, 2, 2, 2)]


def test_family_protocol(family):
    assert isinstance(family, LevelFamily) and check_family(family) == []
    rng = np.random.default_rng(0)
    train = set(paper_dataset().train)
    src = family.sample_source(rng)
    assert family.bucket(src) == (0, 0, 0, 0) and src in train
    level, depth = src, 0
    while not family.is_sink(level):
        nxt = family.sample_successor(level, rng)
        assert nxt in train and sum(family.bucket(nxt)) > depth
        level, depth = nxt, sum(family.bucket(nxt))
    assert family.bucket(level) == (2, 2, 2, 2)
    with pytest.raises(ValueError, match="sink"):
        family.sample_successor(level, rng)
    assert all(family.sample_uniform(rng) in train for _ in range(50))
    assert family.decode(json.loads(json.dumps(family.encode(src)))) == src
    with pytest.raises(ValueError):
        family.decode({"context": {}, "seed": 1})
    cx = family.complexity(src)
    assert {"car_speed_tier", "log_speed_tier", "road_tier", "water_tier", "max_car_speed", "n_water"} <= set(cx)
    arrays = family.stack([src, level])
    assert arrays.n_road.shape == (2,)


@pytest.mark.parametrize("mutation", ["context", "bucket"])
def test_mutate_stays_in_the_paper_space(mutation):
    fam = LeaperFamily(mutation=mutation)
    rng = np.random.default_rng(1)
    level = fam.sample_source(rng)
    changed = 0
    for _ in range(200):
        new = fam.mutate(level, rng)
        c = new.context
        assert 1 <= c.n_road <= 3 and 1 <= c.n_water <= 3
        assert 0.05 - 1e-6 <= c.max_car_speed <= 0.20 + 1e-6 and 0.04 - 1e-6 <= c.max_log_speed <= 0.10 + 1e-6
        if mutation == "bucket":
            assert new in set(paper_dataset().train)
            assert np.abs(np.subtract(fam.bucket(new), fam.bucket(level))).sum() <= 1
        changed += new != level
        level = new
    assert changed > 100


def test_sample_levels_distributions():
    key = jax.random.PRNGKey(0)
    for dist in DISTRIBUTIONS:
        arrays = sample_levels(key, 4, dist)
        assert arrays.n_road.shape == (4,)
        obs, _ = jax.vmap(reset, in_axes=(None, 0))(LeaperParams(), arrays)
        assert obs.shape == (4, 64, 64, 3)
    easy = sample_level_list(key, 200, "procgen-easy")
    assert all(lv.context.n_road == lv.context.n_water for lv in easy)
    assert {lv.context.n_road for lv in easy} == {0, 1, 2, 3}
    assert all(lv.context.max_car_speed == pytest.approx(0.12) for lv in easy)
    full = sample_level_list(key, NUM_TEST, "paper-test")
    assert set(full) == set(paper_dataset().test)
    assert sample_level_list(key, 5, "paper") == sample_level_list(key, 5, "paper")
    with pytest.raises(ValueError, match="distribution"):
        sample_levels(key, 2, "hard")
    with pytest.raises(ValueError, match="without replacement"):
        sample_levels(key, NUM_TEST + 1, "paper-test")


def test_level_validation():
    from pathcl.envs.leaper import LeaperContext

    with pytest.raises(ValueError, match="n_road"):
        LeaperContext(4, 1, 0.03, 0.1, 0.025, 0.07)
    with pytest.raises(ValueError, match="min_car_speed"):
        LeaperContext(1, 1, 0.2, 0.1, 0.025, 0.07)
    with pytest.raises(ValueError, match="seed"):
        LeaperLevel(LeaperContext(1, 1, 0.03, 0.1, 0.025, 0.07), -1)


# --- reference policies ----------------------------------------------------------------------------
PARAMS = LeaperParams(max_episode_steps=300)  # the planner solves in ~50 steps; a short limit bounds the test


@functools.cache
def _player(name):
    policies = {
        "planner": lambda k, s: planner_action(PARAMS, s),
        "random": random_action,
    }
    return jax.jit(functools.partial(play_episodes, PARAMS, policy=policies[name]))


def test_planner_solves_most_easy_levels(family):
    # the source bucket's levels plus the other single-lane training levels ([0|1|2, 0|1|2, 0, 0])
    source = list(family.pools[(0, 0, 0, 0)])
    one_lane = [lv for lv in paper_dataset().train if lv.context.n_road == lv.context.n_water == 1]
    levels = source + [lv for lv in one_lane if lv not in source][: 6 - len(source)]
    stats = _player("planner")(build_level_arrays(levels), key=jax.random.PRNGKey(0))
    assert float(stats.success.mean()) >= 0.75
    min_steps = 6 * np.array([lv.context.finish_row for lv in levels])  # a hop takes 6 steps, F hops
    assert np.all(np.asarray(stats.length)[np.asarray(stats.success)] >= min_steps[np.asarray(stats.success)])


def test_random_policy_is_a_floor():
    levels = build_level_arrays(list(paper_dataset().test[:16]))
    stats = _player("random")(levels, key=jax.random.PRNGKey(0))
    assert float(stats.success.mean()) <= 0.25
    assert np.all(np.asarray(stats.ret) == np.where(np.asarray(stats.success), 10.0, 0.0))
