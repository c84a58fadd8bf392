"""Invariants of the seven curricula (Algorithm 2 for the PATH family, dcd's rules for PLR/ACCEL)."""

import functools
import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pathcl.curricula import (
    COLUMNS,
    CURRICULA,
    NAMES,
    NOT_IN_BUFFER,
    PATH_FAMILY,
    hyperparameters,
    make_curriculum,
    paper_hparams,
)
from pathcl.dag import ExplicitDAG

ALL = list(CURRICULA)


def layered_edges(layers=6, width=5, seed=0):
    """Nodes (layer, j); every node has 2 children in the next layer; layer 0 = sources."""
    rng = np.random.default_rng(seed)
    edges = []
    for layer in range(layers - 1):
        for j in range(width):
            for c in rng.choice(width, size=2, replace=False):
                edges.append(((layer, j), (layer + 1, int(c))))
    return edges


def layered_dag(layers=6, width=5, seed=0, k_max=1):
    return ExplicitDAG(layered_edges(layers, width, seed), k_max=k_max)


def chain(n=50):
    return ExplicitDAG([(i, i + 1) for i in range(n)])


def small_kwargs(name, **extra):
    kw = {} if name == "dr" else {"buffer_size": 16}
    if name == "accel":
        kw["generator"] = "uniform"
    kw.update(extra)
    return kw


def feedback(rng, b, mastered_p=0.5):
    returns = np.where(rng.random(b) < mastered_p, 1.0, 0.0)
    return dict(returns=returns, scores=rng.random(b), episodes=rng.integers(0, 3, size=b))


def drive(cur, steps, seed=0, mastered_p=0.5):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(steps):
        batch = cur.sample()
        out.append((batch.kind, batch.train, batch.slots.tolist(), json.dumps(cur.family.encode(batch.levels[0]))))
        cur.update(batch, **feedback(rng, len(batch.levels), mastered_p))
    return out


# --- the interface -------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ALL)
def test_every_curriculum_runs_on_an_explicit_dag(name):
    g = layered_dag()
    cur = make_curriculum(name, g, batch_size=4, seed=0, **small_kwargs(name))
    for _ in range(60):
        batch = cur.sample()
        assert len(batch.levels) == 4 and batch.slots.shape == (4,) and batch.slots.dtype == np.int64
        assert all(lv in g.nodes for lv in batch.levels)
        cur.update(batch, **feedback(np.random.default_rng(1), 4))
    stats = cur.stats()
    # only keys that mean something for the curriculum: phases for PATH and the PLR family, paths for PATH
    assert ("phase" in stats) == (name != "dr") and stats.get("phase") in (None, "random", "active")
    assert ("terminated_paths" in stats) == name.startswith("path")
    assert ("buffer_fill" in stats) == (name != "dr")
    assert {"curriculum", "num_updates", "level_depth_mean"} <= set(stats)
    json.dumps(stats)


@pytest.mark.parametrize("name", ALL)
def test_num_updates_counts_completed_training_batches_full_or_partial(name):
    """One meaning, with or without partial updates: a batch with train True counts once, when its last slot is
    in; exploratory batches never count."""
    g = layered_dag()
    full = make_curriculum(name, g, batch_size=4, seed=0, **small_kwargs(name))
    trained = 0
    for _ in range(30):
        batch = full.sample()
        full.update(batch, **feedback(np.random.default_rng(1), 4))
        trained += batch.train
    assert full.num_updates == full.stats()["num_updates"] == trained
    assert (trained < 30) == (name in ("robust-plr", "accel"))  # their new levels and edits are exploratory
    part = make_curriculum(name, g, batch_size=4, seed=0, **small_kwargs(name))
    completed = 0
    for _ in range(30):
        batch = part.sample()
        fb = feedback(np.random.default_rng(1), 4)
        first = np.array([True, True, False, False])
        part.update(batch, **fb, mask=first)
        assert part.num_updates == completed  # half a batch is no update
        part.update(batch, **fb, mask=~first)
        completed += batch.train
        assert part.num_updates == completed


@pytest.mark.parametrize("name", ALL)
def test_state_round_trip_gives_identical_next_samples(name):
    g = layered_dag()
    a = make_curriculum(name, g, batch_size=4, seed=3, **small_kwargs(name, **({} if name == "dr" else {})))
    drive(a, 40, seed=0)
    state = json.loads(json.dumps(a.state_dict()))  # JSON-safe
    b = make_curriculum(name, g, batch_size=4, seed=99, **small_kwargs(name))
    b.load_state_dict(state)
    assert drive(a, 40, seed=5) == drive(b, 40, seed=5)
    assert a.stats() == b.stats()


@pytest.mark.parametrize("name", ALL)
def test_same_seed_same_run(name):
    g = layered_dag()
    runs = [drive(make_curriculum(name, g, batch_size=4, seed=7, **small_kwargs(name)), 50) for _ in range(2)]
    assert runs[0] == runs[1]


def test_state_dict_of_another_curriculum_rejected():
    g = layered_dag()
    plr = make_curriculum("plr", g, batch_size=4, seed=0, buffer_size=16)
    path = make_curriculum("path", g, batch_size=4, seed=0, buffer_size=16)
    with pytest.raises(ValueError, match="curriculum"):
        path.load_state_dict(plr.state_dict())
    with pytest.raises(ValueError, match="malformed"):
        path.load_state_dict({"curriculum": "path"})


def test_update_needs_the_latest_batch_and_right_shapes():
    cur = make_curriculum("path", chain(), batch_size=4, seed=0, buffer_size=8)
    batch = cur.sample()
    with pytest.raises(RuntimeError):
        cur.sample()
    with pytest.raises(ValueError, match="shape"):
        cur.update(batch, returns=np.zeros(3), scores=np.zeros(4), episodes=np.ones(4))
    cur.update(batch, returns=np.zeros(4), scores=np.zeros(4), episodes=np.ones(4))
    with pytest.raises(RuntimeError):
        cur.update(batch, returns=np.zeros(4), scores=np.zeros(4), episodes=np.ones(4))


@pytest.mark.parametrize(
    "name,kwargs,param",
    [
        ("path", {"eps_p": -1}, "eps_p"),
        ("path", {"eps_p": 2.5}, "eps_p"),
        ("path", {"replay_rate": 1.5}, "replay_rate"),
        ("path-active", {"replay_rate": -0.1}, "replay_rate"),
        ("path", {"buffer_size": 0}, "buffer_size"),
        ("path", {"switch_after": -3}, "switch_after"),
        ("path", {"switch_check_interval": 0}, "switch_check_interval"),
        ("path", {"top_k": 0}, "top_k"),
        ("path-active", {"new_weight": -1.0}, "new_weight"),
        ("path", {"temperature": 0.0}, "temperature"),
        ("path", {"staleness": 2.0}, "staleness"),
        ("path", {"eps_es": "high"}, "eps_es"),
        ("path", {"score_transform": "softmax"}, "score_transform"),
        ("plr", {"replay_rate": 2}, "replay_rate"),
        ("plr", {"buffer_size": 0}, "buffer_size"),
        ("robust-plr", {"min_fill": 1.2}, "min_fill"),
        ("accel", {"num_edits": 0}, "num_edits"),
        ("accel", {"edit_base": "hard"}, "edit_base"),
        ("dr", {"buffer_size": 10}, "buffer_size"),
        ("plr", {"eps_es": 0.5}, "eps_es"),
    ],
)
def test_bad_hyperparameters_raise_naming_the_parameter(name, kwargs, param):
    with pytest.raises(ValueError, match=param):
        make_curriculum(name, chain(), batch_size=4, seed=0, **kwargs)


def test_the_names_are_declared_once_in_two_orders():
    # the name table's order is the command line's and the errors'; NAMES is the paper's (sim, overhead, reports)
    assert tuple(CURRICULA) == ("path", "path-random", "path-active", "dr", "plr", "robust-plr", "accel")
    assert NAMES == ("dr", "plr", "robust-plr", "accel", "path-random", "path-active", "path")
    assert PATH_FAMILY == ("path", "path-random", "path-active")
    assert all(cls.name == name for name, cls in CURRICULA.items())


def test_unknown_curriculum_name_lists_the_choices():
    with pytest.raises(ValueError, match="unknown curriculum 'pathx'.*path-random"):
        make_curriculum("pathx", chain(), batch_size=4)
    with pytest.raises(ValueError, match="batch_size"):
        make_curriculum("dr", chain(), batch_size=0)


# a 51-node chain cannot fill the paper's buffers (CurriculumWarning, tested below); only the hyperparameters matter
@pytest.mark.filterwarnings("ignore::pathcl.curricula.CurriculumWarning")
def test_columns_are_the_papers_table():
    assert paper_hparams("minigrid", "path") == COLUMNS["minigrid"]["path"]
    mg, bw = COLUMNS["minigrid"], COLUMNS["bipedal"]
    assert (mg["path"]["eps_es"], mg["path"]["eps_p"], mg["path"]["switch_after"]) == (0.7, 25, 200)
    assert (bw["path"]["eps_es"], bw["path"]["eps_p"], bw["path"]["replay_rate"]) == (150.0, 20, 0.9)
    assert (mg["accel"]["num_edits"], bw["accel"]["num_edits"]) == (5, 3)
    assert (mg["plr"]["replay_rate"], mg["plr"]["buffer_size"], bw["plr"]["buffer_size"]) == (0.5, 4000, 1000)
    assert (bw["path"]["temperature"], bw["path"]["staleness"]) == (0.1, 0.5)
    for env in ("minigrid", "bipedal"):
        for name, kw in COLUMNS[env].items():
            assert set(kw) <= set(hyperparameters(name))
            make_curriculum(name, chain(), batch_size=32, seed=0, **kw)
    with pytest.raises(ValueError, match="unknown curriculum"):
        paper_hparams("minigrid", "nope")


# --- PATH: random phase --------------------------------------------------------------------------
@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), mastered_p=st.floats(0, 1), eps_p=st.integers(1, 6))
def test_pointers_move_along_edges_or_restart_at_sources(seed, mastered_p, eps_p):
    g = layered_dag(seed=seed % 7, k_max=2)
    cur = make_curriculum("path-random", g, batch_size=6, seed=seed, buffer_size=10, eps_p=eps_p)
    rng = np.random.default_rng(seed)
    reachable = {u: _reachable_within(g, u, 2) for u in g.nodes}
    for _ in range(40):
        before = list(cur.levels)
        batch = cur.sample()
        cur.update(batch, **feedback(rng, 6, mastered_p))
        assert len(cur.levels) == 10
        for old, new in zip(before, cur.levels, strict=True):
            assert new == old or new in reachable[old] or new in g.sources
        assert np.all(cur.weights >= 0)


def _reachable_within(g, u, k):
    out, frontier = set(), {u}
    for _ in range(k):
        frontier = {v for x in frontier for v in g.successors(x)}
        out |= frontier
    return out


def test_patience_restart_at_exactly_eps_p():
    cur = make_curriculum("path-random", chain(), batch_size=1, seed=0, buffer_size=1, eps_p=5, eps_es=0.7)
    for k in range(1, 5):
        batch = cur.sample()
        assert batch.levels == [0] and batch.slots.tolist() == [0]
        cur.update(batch, returns=[0.0], scores=[0.1], episodes=[1])
        assert cur.counters[0] == k and cur.terminated_paths == 0
    cur.update(cur.sample(), returns=[0.0], scores=[0.1], episodes=[1])
    assert cur.counters[0] == 0 and cur.terminated_paths == 1 and cur.levels[0] == 0


def test_early_stop_advances_and_sink_terminates():
    cur = make_curriculum("path-random", chain(3), batch_size=1, seed=0, buffer_size=1, eps_p=25, eps_es=0.7)
    visited = []
    for _ in range(4):
        batch = cur.sample()
        visited.append(batch.levels[0])
        cur.update(batch, returns=[0.9], scores=[0.1], episodes=[2])
    assert visited == [0, 1, 2, 3]
    assert cur.levels[0] == 0 and cur.terminated_paths == 1  # the sink ended the path
    assert cur.stats()["advances"] == 3


def test_zero_episode_slot_makes_no_early_stop_decision_but_counts_as_a_sample():
    cur = make_curriculum("path-random", chain(), batch_size=1, seed=0, buffer_size=1, eps_p=3)
    cur.update(cur.sample(), returns=[1.0], scores=[0.0], episodes=[0])
    assert cur.levels[0] == 0 and cur.counters[0] == 1
    cur.update(cur.sample(), returns=[1.0], scores=[0.0], episodes=[1])
    assert cur.levels[0] == 1


def test_mastery_at_the_patience_limit_advances():
    cur = make_curriculum("path-random", chain(), batch_size=1, seed=0, buffer_size=1, eps_p=2)
    cur.update(cur.sample(), returns=[0.0], scores=[0.0], episodes=[1])
    cur.update(cur.sample(), returns=[0.9], scores=[0.0], episodes=[1])
    assert cur.levels[0] == 1 and cur.terminated_paths == 0


def test_pointer_drawn_twice_moves_at_most_once():
    cur = make_curriculum("path-random", chain(), batch_size=8, seed=0, buffer_size=8, eps_p=25)
    batch = cur.sample()
    batch.slots = np.zeros(8, dtype=np.int64)  # pointer 0 drawn 8 times
    batch.levels = [cur.levels[0]] * 8
    cur.update(batch, returns=np.ones(8), scores=np.zeros(8), episodes=np.ones(8))
    assert cur.levels[0] == 1 and cur.counters[0] == 0 and cur.stats()["advances"] == 1
    assert cur.levels[1:] == [0] * 7


def test_no_early_stop_samples_each_node_exactly_eps_p_times():
    cur = make_curriculum("path-random", chain(4), batch_size=1, seed=0, buffer_size=1, eps_p=3, eps_es=None)
    seen = []
    for _ in range(15):
        batch = cur.sample()
        seen.append(batch.levels[0])
        cur.update(batch, returns=[1.0], scores=[0.0], episodes=[1])  # returns are ignored
    assert seen == [0, 0, 0, 1, 1, 1, 2, 2, 2, 3, 3, 3, 4, 4, 4]
    assert cur.terminated_paths == 1  # only the sink ending counts; patience advanced


def test_terminated_paths_counts_sinks_and_patience_restarts():
    g = chain(2)
    cur = make_curriculum("path-random", g, batch_size=1, seed=0, buffer_size=1, eps_p=2)
    for r in [0.9, 0.9, 0.9]:  # 0 -> 1 -> 2 -> sink restart
        cur.update(cur.sample(), returns=[r], scores=[0.0], episodes=[1])
    assert cur.terminated_paths == 1
    for r in [0.0, 0.0]:  # patience restart
        cur.update(cur.sample(), returns=[r], scores=[0.0], episodes=[1])
    assert cur.terminated_paths == 2


def test_switch_at_first_check_with_enough_terminated_paths():
    # every update terminates exactly one path (patience 1, never mastered, one pointer, batch 1)
    cur = make_curriculum("path", chain(), batch_size=1, seed=0, buffer_size=1, eps_p=1,
                          switch_after=7, switch_check_interval=5)
    phases = []
    for _ in range(12):
        cur.update(cur.sample(), returns=[0.0], scores=[0.3], episodes=[1])
        phases.append(cur.phase)
    # checks happen after updates 5 and 10; n = 5 < 7 at the first, n = 10 >= 7 at the second
    assert phases[:9] == ["random"] * 9 and phases[9:] == ["active"] * 3
    assert cur.stats()["switched_at"] == 10 and np.all(cur.weights[:] >= 0)


def test_path_random_never_switches_and_path_active_starts_active():
    cur = make_curriculum("path-random", chain(), batch_size=1, seed=0, buffer_size=1, eps_p=1,
                          switch_after=0, switch_check_interval=1)
    drive(cur, 20)
    assert cur.phase == "random"
    act = make_curriculum("path-active", chain(), batch_size=2, seed=0, buffer_size=4)
    assert act.phase == "active" and act.sample().kind in ("replay", "fresh")


# --- PATH: active phase --------------------------------------------------------------------------
@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), mastered_p=st.floats(0, 1), top_k=st.integers(1, 5),
       fresh=st.sampled_from(["append", "rollout"]), rule=st.sampled_from(["parent", "constant"]),
       pointer=st.sampled_from(["advance", "stay"]))
def test_active_phase_buffer_size_and_weights(seed, mastered_p, top_k, fresh, rule, pointer):
    g = layered_dag(seed=seed % 5)
    cur = make_curriculum("path-active", g, batch_size=4, seed=seed, buffer_size=12, top_k=top_k,
                          replay_rate=0.7, fresh_branch=fresh, new_weight_rule=rule, mastered_pointer=pointer)
    rng = np.random.default_rng(seed)
    for _ in range(30):
        batch = cur.sample()
        assert batch.train  # the fresh branch also gives a training batch
        if fresh == "append":
            assert batch.kind == "replay"  # Algorithm 2: sources are appended, never rolled out
        if batch.kind == "replay":
            assert np.all((0 <= batch.slots) & (batch.slots < 12))
        else:
            assert batch.kind == "fresh" and np.all(batch.slots == NOT_IN_BUFFER)
            assert all(lv in g.sources for lv in batch.levels)
        cur.update(batch, **feedback(rng, 4, mastered_p))
        assert len(cur.levels) == 12 and cur.weights.shape == (12,)
        assert np.all(cur.weights >= 0)
        assert np.all(cur.depth >= 0) and cur.scored.shape == (12,)


def test_active_replay_sets_weights_and_appends_top_k_successors():
    g = chain(100)
    cur = make_curriculum("path-active", g, batch_size=4, seed=0, buffer_size=8, replay_rate=1.0, top_k=1,
                          score_transform="proportional", staleness=0.0, new_weight_rule="constant",
                          fresh_branch="rollout", mastered_pointer="stay")
    cur.levels = [10, 20, 30, 40, 50, 60, 70, 80]
    cur.weights = np.array([0.5, 0.1, 0.2, 0.3, 0.4, 0.05, 0.06, 0.07])
    batch = cur.sample()
    assert batch.kind == "replay"
    # make the batch deterministic for the test: slots 0, 1, 2, 3
    batch.slots = np.array([0, 1, 2, 3])
    batch.levels = [cur.levels[i] for i in batch.slots]
    cur.update(batch, returns=np.array([0.9, 0.9, 0.0, 0.0]), scores=np.array([0.6, 0.8, 0.9, 0.01]),
               episodes=np.ones(4, dtype=int))
    # weights of rolled-out entries are their scores; E = {slot 0 (0.6), slot 1 (0.8)}; top-1 = slot 1
    # (level 20) -> 4 successors (level 21) with weight 1 replace the 4 lowest-weight entries
    # (levels 40, 60, 70, 80 with weights 0.01, 0.05, 0.06, 0.07)
    assert sorted(cur.levels) == [10, 20, 21, 21, 21, 21, 30, 50]
    assert cur.weights[cur.levels.index(10)] == 0.6 and cur.weights[cur.levels.index(30)] == 0.9
    assert sorted(cur.weights.tolist())[-5:] == [0.9, 1.0, 1.0, 1.0, 1.0]


def test_parent_weights_keep_scored_entries_and_mastered_pointers_advance():
    """``new_weight_rule="parent"``: successors inherit the parent's score, mastered pointers advance in place,
    and the eviction removes the lowest-regret entries instead of the ones just scored (Algorithm 2 with
    weight-1 newcomers evicts exactly those: the test above)."""
    g = chain(100)
    cur = make_curriculum("path-active", g, batch_size=4, seed=0, buffer_size=8, replay_rate=1.0, top_k=1,
                          score_transform="proportional", staleness=0.0, new_weight_rule="parent")
    default = make_curriculum("path-active", g, batch_size=4, seed=0, buffer_size=8)
    # the defaults, chosen by measurement (pathcl.curricula.path docstring)
    assert (default.new_weight_rule, default.fresh_branch, default.mastered_pointer) == ("constant", "append",
                                                                                        "advance")
    cur.levels = [10, 20, 30, 40, 50, 60, 70, 80]
    cur.weights = np.array([0.5, 0.1, 0.2, 0.3, 0.4, 0.05, 0.06, 0.07])
    batch = cur.sample()
    batch.slots = np.array([0, 1, 2, 3])
    batch.levels = [cur.levels[i] for i in batch.slots]
    cur.update(batch, returns=np.array([0.9, 0.9, 0.0, 0.0]), scores=np.array([0.6, 0.8, 0.9, 0.01]),
               episodes=np.ones(4, dtype=int))
    # slots 0 and 1 are mastered: they advance in place (10 -> 11, 20 -> 21) keeping their scores 0.6 / 0.8;
    # the top-1 anchor (level 20, score 0.8) spawns 4 successors "21" at weight 0.8; the 4 lowest weights
    # (0.01 of level 40 just scored, 0.05, 0.06, 0.07) are evicted; the high-regret level 30 (0.9) stays
    assert sorted(cur.levels) == [11, 21, 21, 21, 21, 21, 30, 50]
    assert cur.weights[cur.levels.index(30)] == 0.9 and cur.scored[cur.levels.index(30)]
    assert sorted(cur.weights.tolist()) == [0.4, 0.6, 0.8, 0.8, 0.8, 0.8, 0.8, 0.9]
    assert cur.depth[cur.levels.index(11)] == 1 and not cur.scored[cur.levels.index(11)]
    stats = cur.stats()
    assert stats["anchors_per_batch"] == 1.0 and stats["evicted_scored_share"] == 0.25
    assert stats["replay_to_unscored"] == 1.0  # every entry was unscored when drawn


def test_default_mastered_pointer_advances_in_place_with_weight_one():
    cur = make_curriculum("path-active", chain(100), batch_size=2, seed=0, buffer_size=4, replay_rate=1.0, top_k=1,
                          score_transform="proportional", staleness=0.0)
    cur.levels = [10, 20, 30, 40]
    cur.weights = np.array([0.5, 0.4, 0.3, 0.2])
    batch = cur.sample()
    batch.slots = np.array([0, 1])
    batch.levels = [10, 20]
    cur.update(batch, returns=np.array([0.9, 0.1]), scores=np.array([0.05, 0.07]), episodes=np.ones(2, dtype=int))
    # slot 0 (mastered) moves to level 11 with weight 1; slot 1 (not mastered) keeps level 20 with its score;
    # the top-1 anchor (level 10) spawns 2 successors "11" (weight 1) that evict the two lowest weights
    # (0.07 of level 20 just scored, 0.2 of level 40)
    assert sorted(cur.levels) == [11, 11, 11, 30]
    assert sorted(cur.weights.tolist()) == [0.3, 1.0, 1.0, 1.0]
    assert cur.stats()["evicted_scored_share"] == 0.5


def test_append_fresh_branch_adds_sources_without_a_rollout():
    g = ExplicitDAG([("s", "a"), ("a", "b")])
    cur = make_curriculum("path-active", g, batch_size=2, seed=0, buffer_size=4, replay_rate=0.5, top_k=2)
    cur.levels = ["b", "b", "b", "b"]
    cur.weights = np.array([0.1, 0.2, 0.3, 0.4])
    for _ in range(20):
        batch = cur.sample()
        assert batch.kind == "replay"  # the trainer only ever sees replay batches
        cur.update(batch, returns=np.zeros(2), scores=np.full(2, 0.25), episodes=np.ones(2, dtype=int))
    assert cur.instruments["appended_sources"] > 0 and "s" in cur.levels


def test_eviction_ties_remove_the_oldest_entry():
    cur = make_curriculum("path-active", chain(100), batch_size=2, seed=0, buffer_size=4, replay_rate=1.0,
                          top_k=1)
    cur.levels = [1, 2, 3, 4]
    cur.weights = np.array([1.0, 1.0, 1.0, 1.0])
    cur.born = np.array([0, 5, 3, 4])
    cur.clock = 6
    cur._insert_and_evict([50, 60], np.array([1.0, 1.0]))
    assert cur.levels == [50, 2, 60, 4]


def test_fresh_batch_is_trained_scored_and_mastered_sources_advance():
    g = ExplicitDAG([("s", "a"), ("a", "b")])
    cur = make_curriculum("path-active", g, batch_size=2, seed=0, buffer_size=4, replay_rate=0.0, top_k=2,
                          new_weight_rule="constant", fresh_branch="rollout", mastered_pointer="stay")
    cur.weights[:] = 0.1
    batch = cur.sample()
    assert batch.kind == "fresh" and batch.train and batch.levels == ["s", "s"]
    cur.update(batch, returns=np.array([1.0, 0.0]), scores=np.array([0.4, 0.2]), episodes=np.array([1, 1]))
    # both fresh sources (weights 0.4, 0.2) and two successors "a" of the mastered one (weight 1) enter;
    # the four old entries (weight 0.1) are evicted
    assert sorted(cur.levels) == ["a", "a", "s", "s"]
    assert sorted(cur.weights.tolist()) == [0.2, 0.4, 1.0, 1.0]


# --- PLR / Robust PLR / ACCEL ----------------------------------------------------------------------
def test_plr_replacement_rule():
    g = chain(1000)
    cur = make_curriculum("plr", g, batch_size=1, seed=0, buffer_size=3, replay_rate=0.0)
    for level, score in [(5, 0.5), (6, 0.2), (7, 0.9)]:
        cur._insert(level, score)
    assert cur.fill == 3
    assert cur._insert(8, 0.1) == NOT_IN_BUFFER  # below the lowest score (0.2): rejected
    slot = cur._insert(9, 0.2)  # equal to the lowest: replaces it
    assert cur.levels[slot] == 9 and 6 not in cur.levels
    cur._insert(5, 0.05)  # already in the buffer: score updated, no duplicate
    assert cur.levels.count(5) == 1 and cur.scores[cur.levels.index(5)] == 0.05


def test_plr_replays_only_after_min_fill_and_trains_on_new_levels():
    g = chain(1000)
    cur = make_curriculum("plr", g, batch_size=2, seed=0, buffer_size=10, replay_rate=1.0, min_fill=0.5)
    kinds = []
    for _ in range(6):
        batch = cur.sample()
        kinds.append(batch.kind)
        assert batch.train
        cur.update(batch, returns=np.zeros(2), scores=np.ones(2), episodes=np.ones(2, dtype=int))
    assert kinds[:3] == ["new"] * 3 and kinds[3:] == ["replay"] * 3


def test_robust_plr_only_trains_on_replay():
    cur = make_curriculum("robust-plr", chain(1000), batch_size=2, seed=0, buffer_size=10, replay_rate=0.5)
    for _ in range(40):
        batch = cur.sample()
        assert batch.train == (batch.kind == "replay")
        cur.update(batch, returns=np.zeros(2), scores=np.random.rand(2), episodes=np.ones(2, dtype=int))
    assert cur.stats()["replay_batches"] > 0 and cur.num_updates == cur.stats()["replay_batches"]


def test_replay_distribution_rank_and_staleness():
    from pathcl.curricula.priority import replay_distribution

    scores = np.array([0.1, 0.5, 0.3, 0.0])
    valid = np.array([True, True, True, False])
    p = replay_distribution(scores, np.zeros(4, dtype=int), 10, valid, "rank", 1.0, 0.0)
    np.testing.assert_allclose(p, np.array([1 / 3, 1, 1 / 2, 0]) / (1 / 3 + 1 + 1 / 2))
    p = replay_distribution(scores, np.array([0, 5, 10, 0]), 10, valid, "power", 0.5, 1.0)
    np.testing.assert_allclose(p, [10 / 15, 5 / 15, 0, 0])
    p = replay_distribution(np.zeros(4), np.zeros(4, dtype=int), 0, valid, "proportional", 1.0, 0.0)
    np.testing.assert_allclose(p, [1 / 3, 1 / 3, 1 / 3, 0])
    # ties share the best rank: equal scores, equal probability (ranks 1, 1, 3)
    p = replay_distribution(np.array([1.0, 0.2, 1.0, 0.0]), np.zeros(4, dtype=int), 0, valid, "rank", 1.0, 0.0)
    np.testing.assert_allclose(p, np.array([1, 1 / 3, 1, 0]) / (7 / 3))


def test_accel_edits_replayed_levels_and_scores_children_without_gradients():
    g = chain(1000)
    cur = make_curriculum("accel", g, batch_size=2, seed=0, buffer_size=4, replay_rate=1.0, min_fill=0.5,
                          num_edits=3, generator="uniform")
    seq, parents = [], []
    for _ in range(8):
        batch = cur.sample()
        seq.append(batch.kind)
        if batch.kind == "edit":
            assert not batch.train
            assert all(c - p == 3 for c, p in zip(batch.levels, parents, strict=True))  # 3 chain edits
        if batch.kind == "replay":
            parents = list(batch.levels)
        cur.update(batch, returns=np.zeros(2), scores=np.full(2, 5.0), episodes=np.ones(2, dtype=int))
    assert seq[0] == "new" and "replay" in seq
    for i, kind in enumerate(seq[:-1]):
        if kind == "replay":
            assert seq[i + 1] == "edit"


def test_accel_new_levels_are_easy_sources():
    g = layered_dag()
    cur = make_curriculum("accel", g, batch_size=4, seed=0, buffer_size=8)
    batch = cur.sample()
    assert batch.kind == "new" and not batch.train and all(lv in g.sources for lv in batch.levels)


# --- the hot path (issue 16): each fast piece against the straightforward rule it replaced ------------------
@pytest.mark.parametrize("seed", range(30))
def test_eviction_set_is_minimum_weight_then_oldest(seed):
    """The O(N) eviction set equals main's lexsort rule: (weight, insertion time, new after old, batch order)."""
    rng = np.random.default_rng(seed)
    n, m = int(rng.integers(1, 40)), int(rng.integers(1, 20))
    cur = make_curriculum("path-active", chain(10), batch_size=2, seed=0, buffer_size=n)
    cur.weights = np.round(rng.random(n), 1) if seed % 2 else np.ones(n)  # heavy ties, or all tied
    cur.born = rng.integers(0, 5, size=n)
    cur.clock = int(rng.integers(4, 6))  # new entries may share the clock with old ones
    weights = np.where(rng.random(m) < 0.5, 1.0, np.round(rng.random(m), 1))
    all_w = np.concatenate([cur.weights, weights])
    all_born = np.concatenate([cur.born, np.full(m, cur.clock)])
    all_order = np.concatenate([np.zeros(n, dtype=np.int64), np.arange(1, m + 1)])
    reference = np.lexsort((all_order, all_born, all_w))[:m]
    assert sorted(cur._eviction_set(weights).tolist()) == sorted(reference.tolist())


@pytest.mark.parametrize("seed", range(20))
def test_support_queue_gives_the_repeated_argmin_order(seed):
    from pathcl.curricula.plr import _SupportQueue

    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 50))
    support = np.round(rng.random(n), 1)  # ties
    reference, ref = [], support.copy()
    queue = _SupportQueue(lambda: support.copy(), k=int(rng.integers(1, 60)))
    for _ in range(n + 3):  # past k, and past N (all +inf: argmin 0, as before)
        slot = int(np.argmin(ref))
        ref[slot] = np.inf
        reference.append(slot)
        assert queue.peek() == slot
        queue.take(slot)
    assert len(reference) == n + 3


@pytest.mark.parametrize("seed", range(20))
def test_rank_transform_matches_searchsorted_ranks(seed):
    from pathcl.curricula.priority import score_distribution

    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 300))
    scores = np.round(rng.random(n), int(rng.integers(0, 3)))  # from all tied to mostly distinct
    valid = rng.random(n) < 0.8 if seed % 2 else np.ones(n, dtype=bool)
    if not valid.any():
        valid[0] = True
    s = scores[valid]
    order = np.argsort(s)
    ranks = np.empty(len(s))
    ranks[order] = len(s) - np.searchsorted(s[order], s[order], side="right") + 1  # main's rule
    h = ranks ** (-1.0 / 0.3)
    expected = np.zeros(n)
    expected[valid] = h / h.sum()
    assert np.array_equal(score_distribution(scores, valid, "rank", 0.3), expected)  # bit for bit
    # with a sort-order hint kept between calls (as the curricula do), after few and after many changes
    hint: dict = {}
    for changed in (0, 3, n // 2, n):
        scores[rng.choice(n, size=changed, replace=False)] = np.round(rng.random(changed), 2)
        s = scores[valid]
        ranks = np.array([1 + np.sum(s > x) for x in s], dtype=np.float64)  # the definition, O(N^2)
        h = ranks ** (-1.0 / 0.3)
        expected = np.zeros(n)
        expected[valid] = h / h.sum()
        assert np.array_equal(score_distribution(scores, valid, "rank", 0.3, hint), expected)
        assert np.all(np.diff(s[hint["order"]]) >= 0)  # the hint is an order that sorts the scores


def test_draw_is_rng_choice_draw_for_draw():
    from pathcl.curricula.priority import draw

    for seed in range(10):
        p = np.random.default_rng(seed).random(500)
        p /= p.sum()
        a, b = np.random.default_rng(seed), np.random.default_rng(seed)
        assert np.array_equal(draw(a, p, 32), b.choice(500, size=32, p=p))
        assert a.bit_generator.state == b.bit_generator.state


# --- misuse: a buffer that can never fill (issue 14) -------------------------------------------------------
README_EDGES = [("easy", "medium"), ("medium", "hard"), ("easy", "tricky")]


def run_batches(cur, n, seed=0):
    rng = np.random.default_rng(seed)
    trained = 0
    for _ in range(n):
        batch = cur.sample()
        trained += batch.train
        b = len(batch.levels)
        cur.update(batch, returns=rng.random(b), scores=rng.random(b), episodes=np.ones(b, dtype=int))
    return trained


def curriculum_warnings(record):
    from pathcl.curricula import CurriculumWarning

    return [str(w.message) for w in record if issubclass(w.category, CurriculumWarning)]


@pytest.mark.parametrize("name, fixes", [
    ("robust-plr", [{"buffer_size": 8}, {"min_fill": 0.25}]),
    ("accel", [{"buffer_size": 1}, {"generator": "uniform", "buffer_size": 8}]),
    ("plr", [{"buffer_size": 8}]),
])
def test_readme_buffer_that_cannot_fill_warns_once_with_the_fix(name, fixes):
    import warnings

    from pathcl.curricula import CurriculumWarning

    assert issubclass(CurriculumWarning, UserWarning)
    hp = {**paper_hparams("minigrid", name), "buffer_size": 16}
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        cur = make_curriculum(name, ExplicitDAG(README_EDGES), batch_size=4, seed=0, **hp)
        trained = run_batches(cur, 300)
    [message] = curriculum_warnings(record)  # once, though 300 batches went by
    assert "buffer_size=16" in message and "min_fill=0.5" in message and "8 distinct levels" in message
    if name == "plr":
        assert trained == 300 and "PLR reduces to DR" in message
    else:
        assert trained == 0 and "never takes a gradient step" in message
    if name == "accel":  # one easy level (the source) until a first replay that never comes
        assert "only 1 distinct level" in message and "generator='uniform' with buffer_size <= 8" in message
    else:
        assert "only 4 distinct levels" in message and "buffer_size <= 8" in message and "min_fill <= 0.25" in message
    for fix in fixes:  # following the advice: no warning, and it replays (and trains)
        with warnings.catch_warnings(record=True) as record:
            warnings.simplefilter("always")
            cur = make_curriculum(name, ExplicitDAG(README_EDGES), batch_size=4, seed=0, **{**hp, **fix})
            run_batches(cur, 100)
        assert curriculum_warnings(record) == [] and cur.replays > 0, fix


def test_stalled_training_warns_once_after_stall_batches():
    """A family that does not say how many levels it has (no num_levels): the running check catches it."""
    import warnings

    from pathcl.dag import OnTheFlyDAG

    four = OnTheFlyDAG(lambda rng: 0, lambda lv, rng: lv + 1, lambda lv: lv == 3,
                       uniform=lambda rng: int(rng.integers(4)))
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        cur = make_curriculum("robust-plr", four, batch_size=4, seed=0, buffer_size=16)
        assert cur.stall_batches == 100  # max(100, 10 x (8 / 4 batches to fill + 1 / 0.5))
        run_batches(cur, 99)
        assert curriculum_warnings(record) == []
        run_batches(cur, 300)
    [message] = curriculum_warnings(record)
    assert "no batch has trained (train=True) in the last 100 batches" in message
    assert "holds 4 distinct levels and replays from 8" in message
    assert "buffer_size <= 8" in message and "min_fill <= 0.25" in message


def test_rare_replays_warn_about_the_replay_rate():
    import warnings

    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        cur = make_curriculum("robust-plr", chain(1000), batch_size=4, seed=0, buffer_size=8, replay_rate=1e-6)
        assert cur.stall_batches > 10**6
        cur.stall_batches = 20  # (the documented attribute) so that the test sees the rare-replay branch
        run_batches(cur, 40)
        [message] = curriculum_warnings(record)
    assert "although the buffer can replay: replay_rate=1e-06 is too low" in message
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        make_curriculum("robust-plr", chain(1000), batch_size=4, seed=0, buffer_size=8, replay_rate=0.0)
        make_curriculum("plr", chain(1000), batch_size=4, seed=0, buffer_size=8, replay_rate=0.0)  # = DR: allowed
    [message] = curriculum_warnings(record)
    assert message.startswith("robust-plr: replay_rate=0") and "set replay_rate > 0" in message


@functools.lru_cache(maxsize=1)
def _large_family():
    from pathcl.overhead import explicit_overhead_dag

    return explicit_overhead_dag()  # 40k nodes, ~0.5 s to build: once for the module


@pytest.mark.parametrize("name, batches", [("plr", 200), ("robust-plr", 200), ("accel", 700)])
def test_paper_settings_on_a_large_family_do_not_warn(name, batches):
    """N = 4000, B = 32 (Table 7) on 40k nodes; ACCEL's easy levels are the 2000 sources, which fill exactly
    the 2000 levels its buffer needs (a coupon collector: ~510 batches) - slow, but no misuse."""
    import warnings

    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        cur = make_curriculum(name, _large_family(), batch_size=32, seed=0, **paper_hparams("minigrid", name))
        trained = run_batches(cur, batches)
    assert curriculum_warnings(record) == []
    assert cur.replays > 0 and trained > 0
    assert cur.stall_batches is None if name == "plr" else cur.stall_batches >= 650


def _reference_plr_new_batch_update(cur, levels, scores):
    """main's PLR update for a batch of new levels: the support computed before the batch (or when the buffer
    fills inside it), one np.argmin per insertion, +inf for each inserted slot."""
    from pathcl.curricula.base import level_key
    from pathcl.curricula.priority import replay_distribution

    def probabilities():
        return replay_distribution(cur.scores, cur.last_sampled, cur.clock, cur.valid, cur.score_transform,
                                   cur.temperature, cur.staleness)

    support = probabilities() if cur.valid.all() else None
    for level, score in zip(levels, scores, strict=True):
        if support is None and cur.valid.all():
            support = probabilities()
        key = level_key(cur.family, level)
        if key in cur._index:
            cur.scores[cur._index[key]] = score
            continue
        if not cur.valid.all():
            slot = int(np.flatnonzero(~cur.valid)[0])
        else:
            slot = int(np.argmin(support))
            if score < cur.scores[slot]:
                continue
            del cur._index[level_key(cur.family, cur.levels[slot])]
        cur.levels[slot], cur.scores[slot], cur.last_sampled[slot], cur.valid[slot] = level, score, cur.clock, True
        cur._index[key] = slot
        if support is not None:
            support[slot] = np.inf


@pytest.mark.parametrize("name", ["plr", "robust-plr", "accel"])
def test_new_level_insertions_match_the_per_level_argmin_reference(name):
    """Many duplicate new levels (a 60-node family, buffer 24): dup score updates come before the evictions that
    the once-per-batch distribution decides, which must still be the distribution from before those updates."""
    import copy

    g = layered_dag(layers=6, width=10)
    cur = make_curriculum(name, g, batch_size=8, seed=0, buffer_size=24, replay_rate=0.5,
                          **({"generator": "uniform"} if name == "accel" else {}))
    rng = np.random.default_rng(0)
    checked = 0
    for _ in range(150):
        batch = cur.sample()
        fb = feedback(rng, len(batch.levels))
        if batch.kind in ("new", "edit"):
            ref = copy.deepcopy(cur)
            _reference_plr_new_batch_update(ref, batch.levels, np.asarray(fb["scores"], dtype=float).tolist())
            cur.update(batch, **fb)
            assert cur.levels == ref.levels and np.array_equal(cur.scores, ref.scores)
            assert np.array_equal(cur.last_sampled, ref.last_sampled) and np.array_equal(cur.valid, ref.valid)
            checked += 1
        else:
            cur.update(batch, **fb)
    assert checked > 30 and cur.evictions > 0


# --- per-episode replay (dcd's runner): draw_replays / update_replays ---------------------------------------
def _full_replaying(name="robust-plr", **kw):
    """A PLR-family curriculum on a 1000-level chain, its buffer full, and a replay batch just sampled."""
    cur = make_curriculum(name, chain(1000), batch_size=4, seed=0, buffer_size=8, replay_rate=1.0,
                          **({"generator": "uniform"} if name == "accel" else {}), **kw)
    while True:
        batch = cur.sample()
        if batch.kind == "replay":
            return cur, batch
        cur.update(batch, returns=np.zeros(4), scores=np.arange(4, dtype=float), episodes=np.ones(4, int))


@pytest.mark.parametrize("name", ["plr", "robust-plr", "accel"])
def test_draw_replays_draws_from_the_replay_distribution_and_moves_only_the_generator(name):
    cur, batch = _full_replaying(name)
    before = json.dumps(cur.state_dict()["state"], sort_keys=True)
    probs = cur.replay_probabilities()
    levels, slots = cur.draw_replays(4000)
    assert json.dumps(cur.state_dict()["state"], sort_keys=True) == before  # buffer, scores, staleness untouched
    assert len(levels) == len(slots) == 4000 and all(cur.levels[s] == lv for s, lv in zip(slots, levels, strict=True))
    freq = np.bincount(slots, minlength=cur.buffer_size) / 4000
    assert np.abs(freq - probs).max() < 0.03  # the distribution as it stands
    cur.update(batch, returns=np.zeros(4), scores=np.ones(4), episodes=np.ones(4, int))  # the batch goes on as usual


def test_update_replays_overwrites_scores_in_order_marks_staleness_and_ignores_stale_results():
    cur, batch = _full_replaying()
    cur.update(batch, returns=np.zeros(4), scores=np.full(4, 0.5), episodes=np.ones(4, int))
    assert "episode_replays" not in cur.stats()  # a key only where per-episode replay is in use
    levels, slots = cur.draw_replays(3)
    s = int(slots[0])
    other = next(i for i in range(cur.buffer_size) if i != s)
    lv = [cur.levels[s], cur.levels[s], cur.levels[other], cur.levels[other]]
    cur.update_replays(lv, [s, s, other, other], [0.2, 0.9, 0.4, 0.1])
    assert cur.scores[s] == 0.9 and cur.scores[other] == 0.1  # dcd: each episode overwrites, the last one stays
    assert cur.last_sampled[s] == cur.last_sampled[other] == cur.clock and cur.stats()["episode_replays"] == 4
    # a result for an entry that holds another level now is stale
    cur.update_replays([cur.levels[other]], [s], [7.0])
    assert cur.scores[s] == 0.9 and cur.stale_results == 1 and cur.stats()["episode_replays"] == 4
    # the count survives a state_dict round trip
    again = make_curriculum("robust-plr", chain(1000), batch_size=4, seed=0, buffer_size=8, replay_rate=1.0)
    again.load_state_dict(json.loads(json.dumps(cur.state_dict())))
    assert again.episode_replays == 4 and np.array_equal(again.scores, cur.scores)
    with pytest.raises(ValueError, match="one level, slot and score each"):
        cur.update_replays([cur.levels[s]], [s, s], [0.1, 0.2])
    with pytest.raises(ValueError, match="buffer slots"):
        cur.update_replays([cur.levels[s]], [99], [0.1])
    with pytest.raises(ValueError, match="finite"):
        cur.update_replays([cur.levels[s]], [s], [np.nan])


def test_draw_replays_needs_a_buffer_that_replays():
    cur = make_curriculum("robust-plr", chain(1000), batch_size=4, seed=0, buffer_size=8)
    with pytest.raises(RuntimeError, match="buffer that can replay"):
        cur.draw_replays(4)
