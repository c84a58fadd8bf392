"""Partial updates of every curriculum (issue 14, item 2): ``sample(overlap=True)`` and ``update(..., mask=)``.

What :class:`pathcl.curricula.base.Curriculum` documents: an all-True mask is the full update; each slot is
updated once and a batch counts as one update when its last slot is in; overlapping batches run for all seven
curricula and resume exactly from ``state_dict``; stale results (an entry that no longer holds the level drawn
there) go to the entry that holds their level now (issue 25 item 2; ignored with ``late_results = "ignore"``);
PATH:Random moves a pointer at most once, PATH:Active spawns one successor per delivered entry, ACCEL edits a
replay batch once all of it is in, Robust PLR keeps ``train`` per batch.
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from pathcl.curricula import CURRICULA, make_curriculum, paper_hparams
from pathcl.dag import ExplicitDAG
from test_curricula import layered_edges  # the same layered DAG as the curricula's own tests

ALL = list(CURRICULA)


def layered(layers=6, width=5, seed=0):
    return ExplicitDAG(layered_edges(layers, width, seed))


def make(name, family=None, b=4, seed=0, **extra):
    hp = {} if name == "dr" else {**paper_hparams("minigrid", name), "buffer_size": 16}
    if name == "accel":
        hp["generator"] = "uniform"
    if name == "path":
        hp.update(switch_after=0, switch_check_interval=5)
    hp.update(extra)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return make_curriculum(name, family or layered(), batch_size=b, seed=seed, **hp)


def results(rng, b):
    return {"returns": np.where(rng.random(b) < 0.5, 1.0, 0.0), "scores": rng.random(b),
            "episodes": np.ones(b, dtype=np.int64)}


@pytest.mark.parametrize("name", ALL)
def test_an_all_true_mask_is_the_full_update(name):
    runs = []
    for masked in (False, True):
        cur, rng, out = make(name), np.random.default_rng(1), []
        for _ in range(80):
            batch = cur.sample()
            out.append((batch.kind, batch.train, batch.slots.tolist(), [str(lv) for lv in batch.levels]))
            kw = {"mask": np.ones(len(batch.levels), dtype=bool)} if masked else {}
            cur.update(batch, **results(rng, len(batch.levels)), **kw)
        state = cur.state_dict()
        runs.append((out, json.dumps([state["state"], state["rng"], state["num_updates"]], sort_keys=True)))
    assert runs[0] == runs[1]


@pytest.mark.parametrize("name", ALL)
def test_each_slot_is_updated_once_and_the_batch_counts_when_complete(name):
    cur = make(name)
    batch = cur.sample()
    b = len(batch.levels)
    first = np.zeros(b, dtype=bool)
    first[:2] = True
    r = results(np.random.default_rng(0), b)
    nan = {**r, "scores": np.where(first, r["scores"], np.nan)}  # unmasked entries are not read
    cur.update(batch, **nan, mask=first)
    assert cur.awaiting(batch).tolist() == (~first).tolist() and cur.num_updates == 0
    with pytest.raises(ValueError, match="already updated"):
        cur.update(batch, **r, mask=first)
    with pytest.raises(ValueError, match="bool array"):
        cur.update(batch, **r, mask=np.ones(b, dtype=int))
    with pytest.raises(RuntimeError, match="overlap=True"):
        cur.sample()  # the batch still has slots running
    cur.update(batch, **r, mask=np.zeros(b, dtype=bool))  # nothing delivered: allowed, a no-op
    cur.update(batch, **r, mask=~first)
    assert not cur.awaiting(batch).any() and cur.num_updates == int(batch.train)
    with pytest.raises(RuntimeError, match="no slots awaiting"):
        cur.update(batch, **r, mask=first)
    cur.sample()  # complete: sampling goes on without overlap


@pytest.mark.parametrize("name", ALL)
def test_overlapping_batches_run_and_resume_exactly(name):
    """Up to three batches open at once, their slots delivered in random pieces: every curriculum keeps its
    buffer consistent, and a state_dict taken with open, partly delivered batches resumes draw for draw."""

    def drive(cur, rng, steps):
        trace = []
        for _ in range(steps):
            if len(cur.open_batches) < 3:
                batch = cur.sample(overlap=True)
                trace.append(("sample", batch.token, batch.kind, batch.train, [str(lv) for lv in batch.levels]))
            token = sorted(cur.open_batches)[int(rng.integers(len(cur.open_batches)))]
            batch = cur.open_batches[token]
            waiting = cur.awaiting(batch)
            mask = waiting & (rng.random(len(waiting)) < 0.5)
            cur.update(batch, **results(rng, len(waiting)), mask=mask)
            trace.append(("update", token, mask.tolist()))
        return trace

    cur = make(name, seed=2)
    drive(cur, np.random.default_rng(0), 150)
    assert cur.num_updates > 5
    if name in ("plr", "robust-plr", "accel"):  # the index of the buffer matches its levels
        assert {cur.levels[s]: s for s in np.flatnonzero(cur.valid).tolist()} == cur._index
    if name.startswith("path"):
        assert len(cur.levels) == cur.buffer_size and cur.steps == cur.num_updates
        if cur._where is not None:  # the level -> slots index of late results matches the buffer
            assert cur._where == {lv: {i for i, x in enumerate(cur.levels) if x == lv} for lv in set(cur.levels)}
    state = json.loads(json.dumps(cur.state_dict()))
    assert "open" in state and state["pending"] is None
    other = make(name, seed=9)
    other.load_state_dict(state)
    assert drive(cur, np.random.default_rng(5), 100) == drive(other, np.random.default_rng(5), 100)
    assert json.dumps(cur.state_dict(), sort_keys=True) == json.dumps(other.state_dict(), sort_keys=True)
    assert cur.stats() == other.stats()


def test_sequential_state_dict_keeps_its_format():
    cur = make("path")
    batch = cur.sample()
    assert "open" not in cur.state_dict() and cur.state_dict()["pending"]["token"] == batch.token
    cur.update(batch, **results(np.random.default_rng(0), 4))
    assert "open" not in cur.state_dict() and "stale_results" not in cur.stats()


def _plr_with_evicted_replay():
    """A PLR whose replay batch's two entries were both evicted by a later batch of new levels (score 5)."""
    cur = make("plr", b=2, buffer_size=2, replay_rate=1.0, min_fill=1.0, eviction="score")
    while not cur.can_replay():
        batch = cur.sample()
        cur.update(batch, returns=np.zeros(2), scores=np.zeros(2), episodes=np.ones(2))
    replay = cur.sample(overlap=True)
    assert replay.kind == "replay"
    cur.replay_rate = 0.0  # the next batch is new levels, which evict the lowest scores (all 0 here)
    new = cur.sample(overlap=True)
    assert new.kind == "new"
    cur.update(new, returns=np.zeros(2), scores=np.full(2, 5.0), episodes=np.ones(2))
    evicted = [s for s, lv in zip(replay.slots.tolist(), replay.levels, strict=True) if cur.levels[s] != lv]
    assert evicted
    return cur, replay, evicted


def test_plr_ignores_a_replay_result_for_an_evicted_entry_with_late_results_ignored():
    cur, replay, evicted = _plr_with_evicted_replay()
    cur.late_results = "ignore"
    before = cur.scores.copy()
    cur.update(replay, returns=np.zeros(2), scores=np.full(2, 0.5), episodes=np.ones(2))
    for s in evicted:
        assert cur.scores[s] == before[s]  # the newcomer keeps its own score
    assert cur.stale_results == len([s for s, lv in zip(replay.slots.tolist(), replay.levels, strict=True)
                                     if cur.levels[s] != lv])
    assert cur.stats()["stale_results"] == cur.stale_results


def test_plr_offers_a_late_replay_result_to_the_buffer_with_its_score():
    """The replayed levels were evicted on their old score 0; the late episode scored 9, above the buffer's minimum
    (5), so the level is back in the buffer with its new score. A late score below the minimum is offered too and
    loses (PLR's insertion rule): used, not stale, and the buffer keeps the newcomers."""
    cur, replay, evicted = _plr_with_evicted_replay()
    level = replay.levels[replay.slots.tolist().index(evicted[0])]
    cur.update(replay, returns=np.zeros(2), scores=np.full(2, 9.0), episodes=np.ones(2))
    assert level in cur._index and cur.scores[cur._index[level]] == 9.0
    assert cur.stale_results == 0 and cur.stats()["late_results_used"] == 2
    low, replay, _ = _plr_with_evicted_replay()
    before = (list(low.levels), low.scores.copy())
    low.update(replay, returns=np.zeros(2), scores=np.full(2, 0.5), episodes=np.ones(2))
    assert low.levels == before[0] and np.array_equal(low.scores, before[1])
    assert low.stale_results == 0 and low.late_results_used == 2


def test_plr_scores_a_late_replay_result_where_its_level_is_now():
    cur = make("plr", b=2, buffer_size=4, replay_rate=1.0, min_fill=0.5, eviction="score")
    while not cur.can_replay():
        batch = cur.sample()
        cur.update(batch, returns=np.zeros(2), scores=np.ones(2), episodes=np.ones(2))
    replay = cur.sample(overlap=True)
    level, slot = replay.levels[0], int(replay.slots[0])
    # the entry moves: its level leaves slot `slot` and is back in the buffer at another one
    other = next(s for s in np.flatnonzero(cur.valid).tolist() if s != slot)
    moved_out = cur.levels[other]
    del cur._index[level], cur._index[moved_out]
    cur.levels[slot], cur.levels[other] = moved_out, level
    cur._index[level], cur._index[moved_out] = other, slot
    cur.update(replay, returns=np.zeros(2), scores=np.array([7.0, 7.0]), episodes=np.ones(2),
               mask=np.array([True, False]))
    assert cur.scores[other] == 7.0 and cur.scores[slot] == 1.0  # the level's entry, not the slot's newcomer
    assert cur.late_results_used == 1 and cur.stale_results == 0


def _chain_pointer_drawn_twice(**extra):
    """PATH:Random with one pointer on a chain and two open batches that both drew it at the source."""
    dag = ExplicitDAG([(i, i + 1) for i in range(10)])
    cur = make("path-random", dag, b=1, buffer_size=1, eps_es=0.5, eps_p=extra.pop("eps_p", 5), **extra)
    a = cur.sample(overlap=True)
    b = cur.sample(overlap=True)  # the same pointer, at the same level
    assert a.slots.tolist() == b.slots.tolist() == [0] and a.levels == b.levels == [0]
    return cur, a, b


@pytest.mark.parametrize("late, confirms", [(1.0, True), (0.0, False)])
def test_path_random_moves_a_pointer_once_across_overlapping_batches(late, confirms):
    """A late return on the level the pointer left is about that level only: it never counts towards the
    successor's early stop. With no other pointer on level 0, a late mastery confirms the mastered move (used,
    nothing changes) and a late non-mastery contradicts it (stale)."""
    cur, a, b = _chain_pointer_drawn_twice()
    cur.update(a, returns=[1.0], scores=[0.0], episodes=[1], mask=np.array([True]))  # mastered: moves to 1
    assert cur.levels[0] == 1 and cur.advances == 1
    before = _buffer(cur), cur.counters.tolist()
    cur.update(b, returns=[late], scores=[0.0], episodes=[1], mask=np.array([True]))  # about level 0
    assert (_buffer(cur), cur.counters.tolist()) == before and cur.advances == 1
    assert cur.late_results_used == cur.late_results_confirming == int(confirms)
    assert cur.stale_results == int(not confirms)
    assert cur.stats()["late_results_confirming"] == int(confirms)
    assert cur.steps == 2 and cur.counters[0] == 0  # both batches count as updates
    assert not cur._left  # no open batch drew level 0 any more: the record is gone


@pytest.mark.parametrize("late, confirms", [(0.0, True), (1.0, False)])
def test_path_random_late_result_after_a_patience_restart(late, confirms):
    """A pointer out of patience restarts; a late non-mastery of the level it left agrees with that (confirms), a
    late mastery contradicts it (stale: the pointer is on a new source, whose early stop it does not inform)."""
    dag = ExplicitDAG([(i, 100 + i) for i in range(50)])  # 50 sources: the restart lands on another one
    for seed in range(20):
        cur = make("path-random", dag, b=1, seed=seed, buffer_size=1, eps_es=0.5, eps_p=1)
        a, b = cur.sample(overlap=True), cur.sample(overlap=True)
        source = a.levels[0]
        cur.update(a, returns=[0.0], scores=[0.0], episodes=[1], mask=np.array([True]))  # c = 1 = eps_p: restart
        if cur.levels[0] != source:
            break
    assert cur.instruments["patience_restarts"] == 1 and b.levels == [source] != cur.levels
    before = _buffer(cur), cur.counters.tolist(), cur.terminated_paths
    cur.update(b, returns=[late], scores=[0.0], episodes=[1], mask=np.array([True]))
    assert (_buffer(cur), cur.counters.tolist(), cur.terminated_paths) == before
    assert (cur.late_results_confirming, cur.stale_results) == (int(confirms), int(not confirms))


def test_path_random_left_in_flight_off_is_the_rule_before():
    """``left_in_flight = False``: a late result of a level its pointer left is stale, whatever it says."""
    cur, a, b = _chain_pointer_drawn_twice()
    cur.left_in_flight = False
    cur.update(a, returns=[1.0], scores=[0.0], episodes=[1], mask=np.array([True]))
    cur.update(b, returns=[1.0], scores=[0.0], episodes=[1], mask=np.array([True]))
    assert (cur.stale_results, cur.late_results_used, cur.late_results_confirming) == (1, 0, 0)


def test_path_random_left_in_flight_survives_a_resume():
    """The record of a level left while in flight is part of the state: a resumed curriculum confirms the late
    result as the uninterrupted one does."""
    cur, a, b = _chain_pointer_drawn_twice()
    cur.update(a, returns=[1.0], scores=[0.0], episodes=[1], mask=np.array([True]))
    state = json.loads(json.dumps(cur.state_dict()))
    assert state["state"]["left_in_flight"] == [[0, b.token, True]]  # level 0, left after b was sampled, mastered
    other, _, _ = _chain_pointer_drawn_twice()
    other.load_state_dict(state)
    (b2,) = other.open_batches.values()
    for c, batch in ((cur, b), (other, b2)):
        c.update(batch, returns=[1.0], scores=[0.0], episodes=[1], mask=np.array([True]))
    assert cur.state_dict() == other.state_dict() and other.late_results_confirming == 1


def _path_random_drawn_twice(eps_p=5):
    """PATH:Random on a chain with two pointers, both on the source 0, and two open batches that drew the same one."""
    dag = ExplicitDAG([(i, i + 1) for i in range(10)])
    for seed in range(100):
        cur = make("path-random", dag, b=1, seed=seed, buffer_size=2, eps_es=0.5, eps_p=eps_p)
        a, b = cur.sample(overlap=True), cur.sample(overlap=True)
        if a.slots[0] == b.slots[0]:
            return cur, a, b, int(a.slots[0])
    raise AssertionError("no seed draws the same pointer twice")


def test_path_random_late_return_counts_for_the_pointer_on_its_level_not_the_successor():
    cur, a, b, i = _path_random_drawn_twice()
    other = 1 - i
    cur.update(a, returns=[1.0], scores=[0.0], episodes=[1], mask=np.array([True]))  # mastered: i moves to 1
    assert cur.levels[i] == 1 and cur.levels[other] == 0
    cur.update(b, returns=[1.0], scores=[0.0], episodes=[1], mask=np.array([True]))  # level 0 mastered, late
    assert cur.levels[i] == 1 and cur.counters[i] == 0  # the successor is untouched: no early stop from level 0
    assert cur.levels[other] == 1 and cur.advances == 2  # the pointer on level 0 took the early stop
    assert cur.late_results_used == 1 and cur.stale_results == 0
    ignoring, a, b, i = _path_random_drawn_twice()
    ignoring.late_results = "ignore"
    ignoring.update(a, returns=[1.0], scores=[0.0], episodes=[1], mask=np.array([True]))
    ignoring.update(b, returns=[1.0], scores=[0.0], episodes=[1], mask=np.array([True]))
    assert ignoring.levels[1 - i] == 0 and ignoring.advances == 1 and ignoring.stale_results == 1


def test_path_random_late_failure_counts_towards_the_patience_of_the_pointer_on_its_level():
    cur, a, b, i = _path_random_drawn_twice(eps_p=2)
    cur.update(a, returns=[1.0], scores=[0.0], episodes=[1], mask=np.array([True]))
    cur.update(b, returns=[0.0], scores=[0.0], episodes=[1], mask=np.array([True]))  # not mastered: a sample of 0
    assert cur.counters[1 - i] == 1 and cur.counters[i] == 0 and cur.levels[1 - i] == 0


def test_path_active_spawns_one_successor_per_delivered_entry():
    dag = ExplicitDAG([(i, i + 1) for i in range(20)])
    cur = make("path-active", dag, b=4, buffer_size=8, eps_es=0.5, replay_rate=1.0, mastered_pointer="stay")
    batch = cur.sample()
    one = np.array([True, False, False, False])
    cur.update(batch, returns=np.ones(4), scores=np.full(4, 0.3), episodes=np.ones(4, dtype=int), mask=one)
    assert cur.instruments["evicted"] == 1 and cur.advances == 1  # L has one entry: one successor (not B)
    assert cur.steps == 0 and cur.instruments["active_updates"] == 0  # the batch is not complete
    cur.update(batch, returns=np.ones(4), scores=np.full(4, 0.3), episodes=np.ones(4, dtype=int), mask=~one)
    assert cur.steps == 1 and cur.instruments["active_updates"] == 1
    assert cur.advances <= 4  # at most B successors for the batch, as one full update


def _path_switching_with_an_open_random_batch():
    cur = make("path", b=2, buffer_size=4, switch_after=0, switch_check_interval=1)
    a = cur.sample(overlap=True)
    b = cur.sample(overlap=True)
    assert a.kind == b.kind == "random"
    cur.update(a, returns=np.zeros(2), scores=np.zeros(2), episodes=np.ones(2, dtype=int), mask=np.ones(2, bool))
    assert cur.phase == "active"  # the first check switched
    return cur, b


def test_path_random_results_after_the_switch_are_stale_with_late_results_ignored():
    cur, b = _path_switching_with_an_open_random_batch()
    cur.late_results = "ignore"
    counters = cur.counters.copy()
    cur.update(b, returns=np.zeros(2), scores=np.zeros(2), episodes=np.ones(2, dtype=int), mask=np.ones(2, bool))
    assert cur.stale_results == 2 and np.array_equal(cur.counters, counters) and cur.steps == 2
    assert cur.phase == "active" and cur.switched_at == 1


def test_path_random_results_after_the_switch_score_the_entries_that_hold_their_levels():
    cur, b = _path_switching_with_an_open_random_batch()
    held = [i for i, lv in zip(b.slots.tolist(), b.levels, strict=True) if cur.levels[i] == lv]
    assert held and (cur.weights == 1.0).all()
    cur.update(b, returns=np.zeros(2), scores=np.full(2, 0.25), episodes=np.ones(2, dtype=int),
               mask=np.ones(2, bool))
    assert (cur.weights[held] == 0.25).all() and cur.scored[held].all()  # w <- S(theta), an active-phase update
    assert cur.stale_results + cur.late_results_used == 2 and cur.late_results_used >= len(held)
    assert cur.steps == 2 and cur.phase == "active"


def test_path_active_late_score_reaches_the_entry_that_holds_the_level():
    dag = ExplicitDAG([(i, i + 1) for i in range(20)])
    cur = make("path-active", dag, b=2, buffer_size=4, eps_es=0.5, replay_rate=1.0)
    batch = cur.sample(overlap=True)
    slot, level = int(batch.slots[0]), batch.levels[0]
    cur._set_level(slot, 7)  # the entry moved on (another result, an eviction) while its episode ran
    holder = next(i for i in range(4) if cur.levels[i] == level)
    cur.update(batch, returns=np.zeros(2), scores=np.full(2, 0.4), episodes=np.ones(2, dtype=int),
               mask=np.array([True, False]))
    assert cur.weights[holder] == 0.4 and cur.scored[holder]  # the level's entry got S(theta)
    assert cur.levels[slot] == 7 and cur.weights[slot] == 1.0 and not cur.scored[slot]  # the slot's new level not
    assert cur.late_results_used == 1 and cur.stale_results == 0
    cur.update(batch, returns=np.ones(2), scores=np.full(2, 0.4), episodes=np.ones(2, dtype=int),
               mask=np.array([False, True]))
    assert cur.num_updates == 1


def test_path_active_re_offers_a_level_evicted_while_in_flight_and_resumes_with_it():
    dag = ExplicitDAG([(i, 100 + i) for i in range(10)])  # sources 0..9
    cur = make("path-active", dag, b=2, buffer_size=4, eps_es=0.5, replay_rate=1.0)
    for i in range(4):
        cur._set_level(i, i)  # four distinct levels, so that no other entry holds the evicted one
    batch = cur.sample(overlap=True)
    slot, level = int(batch.slots[0]), batch.levels[0]
    cur.weights[:] = 0.1
    cur.weights[slot], cur.depth[slot] = 0.0, 3
    cur._insert_and_evict([9], np.array([2.0]), np.array([0]))  # another batch's newcomer evicts the drawn entry
    assert level not in cur.levels and level in cur._evicted
    state = json.loads(json.dumps(cur.state_dict()))
    other = make("path-active", dag, b=2, buffer_size=4, eps_es=0.5, replay_rate=1.0, seed=5)
    other.load_state_dict(state)
    assert other._evicted == cur._evicted
    mask = batch.slots == slot
    for c in (cur, other):
        c.update(batch, returns=np.zeros(2), scores=np.full(2, 0.6), episodes=np.ones(2, dtype=int), mask=mask)
        back = c.levels.index(level)  # re-offered with its fresh score, which outranks the 0.1 entries
        assert c.weights[back] == 0.6 and c.scored[back] and c.depth[back] == 3
        assert c.late_results_used == int(mask.sum()) and c.stale_results == 0 and level not in c._evicted
    assert json.dumps(cur.state_dict(), sort_keys=True) == json.dumps(other.state_dict(), sort_keys=True)


def _path_active_one_favourite(**extra):
    """PATH:Active on sources 0..9 (successor of i: 100 + i, then 200 + i), buffer [0, 1, 2, 3] with entry 2 (depth 3)
    so far ahead in rank that every draw of three overlapping batches A, B, C (B = 2 each) is entry 2."""
    dag = ExplicitDAG([(i, 100 + i) for i in range(10)] + [(100 + i, 200 + i) for i in range(10)])
    cur = make("path-active", dag, b=2, buffer_size=4, eps_es=0.5, replay_rate=1.0, temperature=0.01, staleness=0.0,
               **extra)
    for i in range(4):
        cur._set_level(i, i)
    cur.weights[:] = 0.1
    cur.weights[2], cur.depth[2] = 0.9, 3
    batches = [cur.sample(overlap=True) for _ in range(3)]
    assert all(b.slots.tolist() == [2, 2] for b in batches)
    return cur, batches


def _deliver(cur, batch, slot, ret, score):
    mask = np.zeros(2, dtype=bool)
    mask[slot] = True
    cur.update(batch, returns=np.full(2, ret), scores=np.full(2, score), episodes=np.ones(2, dtype=int), mask=mask)


def _buffer(cur):
    return (list(cur.levels), cur.weights.tolist(), cur.depth.tolist(), cur.scored.tolist(), cur.advances,
            json.dumps(cur.rng.bit_generator.state))


def test_path_active_late_mastery_of_a_level_mastered_away_confirms_it_and_changes_nothing():
    cur, (a, b, c) = _path_active_one_favourite()
    _deliver(cur, a, 0, 1.0, 0.3)  # mastered: entry 2 advances to 102, one successor 102 (L: one delivered entry)
    assert 2 not in cur.levels and cur.advances == 2 and 2 in cur._mastered_away
    before = _buffer(cur)
    _deliver(cur, a, 1, 1.0, 0.8)  # the same batch's other draw of level 2: a mastery too
    _deliver(cur, b, 0, 0.9, 0.8)  # and another batch's
    assert _buffer(cur) == before  # no second set of successors, no weight changed, no draw made
    assert cur.late_results_used == 2 and cur.stats()["late_results_confirming"] == 2 and cur.stale_results == 0
    previous, (a, b, c) = _path_active_one_favourite()
    previous.mastered_in_flight = False  # the rule before: stale
    _deliver(previous, a, 0, 1.0, 0.3)
    _deliver(previous, a, 1, 1.0, 0.8)
    assert previous.stale_results == 1 and previous.late_results_used == 0 and not previous._mastered_away
    assert previous.stats()["late_results_confirming"] == 0
    reused, (a, b, c) = _path_active_one_favourite()
    _deliver(reused, a, 0, 1.0, 0.3)
    reused._set_level(2, 2)  # level 2 back in the drawn slot (a re-offer may reuse it): the group still confirms
    before = _buffer(reused)
    _deliver(reused, b, 0, 1.0, 0.8)
    assert _buffer(reused) == before and reused.late_results_confirming == 1


def test_path_active_late_failures_of_a_level_mastered_away_re_offer_it_once():
    cur, (a, b, c) = _path_active_one_favourite()
    _deliver(cur, a, 0, 1.0, 0.3)
    advances = cur.advances
    cur.update(b, returns=np.array([0.2, 0.0]), scores=np.array([0.6, 0.4]), episodes=np.ones(2, dtype=int),
               mask=np.ones(2, dtype=bool))  # two failures in one delivery: one entry, at its depth, with their score
    assert cur.levels.count(2) == 1 and cur.advances == advances  # not mastered: no successors
    back = cur.levels.index(2)
    assert cur.weights[back] == pytest.approx(0.5) and cur.scored[back] and cur.depth[back] == 3
    assert cur.late_results_used == 2 and cur.stale_results == 0 and cur._mastered_away[2][3]  # re-offered
    _deliver(cur, c, 0, 0.0, 0.2)  # a later failure of the group: the entry that holds level 2 now
    assert cur.levels.count(2) == 1 and cur.weights[cur.levels.index(2)] == 0.2
    before = _buffer(cur)
    _deliver(cur, c, 1, 1.0, 0.7)  # a later mastery of the group: still a confirmation, no second set
    _deliver(cur, a, 1, 1.0, 0.7)
    assert _buffer(cur) == before and cur.late_results_confirming == 2 and cur.stale_results == 0
    assert cur.num_updates == 3 and not cur._mastered_away  # no open batch drew level 2 any more: cut


def test_path_active_levels_mastered_away_resume_exactly_mid_flight():
    cur, (a, b, c) = _path_active_one_favourite()
    _deliver(cur, a, 0, 1.0, 0.3)
    _deliver(cur, b, 0, 0.0, 0.6)  # re-offered
    state = json.loads(json.dumps(cur.state_dict()))
    assert state["state"]["mastered_in_flight"] == [[2, 3, 3, True]]
    other = make("path-active", cur.family, b=2, buffer_size=4, eps_es=0.5, replay_rate=1.0, temperature=0.01,
                 staleness=0.0, seed=7)
    other.load_state_dict(state)
    assert other._mastered_away == cur._mastered_away
    for x in (cur, other):
        _deliver(x, a, 1, 1.0, 0.9)
        _deliver(x, b, 1, 0.0, 0.1)
        _deliver(x, c, 0, 1.0, 0.9)
        _deliver(x, x.sample(overlap=True), 0, 1.0, 0.5)
    assert json.dumps(cur.state_dict(), sort_keys=True) == json.dumps(other.state_dict(), sort_keys=True)
    assert cur.stats() == other.stats() and cur.late_results_confirming == 2


def test_path_active_ignores_levels_mastered_away_with_late_results_ignored():
    cur, (a, b, c) = _path_active_one_favourite()
    cur.late_results = "ignore"
    _deliver(cur, a, 0, 1.0, 0.3)
    before = _buffer(cur)
    _deliver(cur, a, 1, 1.0, 0.8)
    _deliver(cur, b, 0, 0.0, 0.6)
    assert _buffer(cur) == before and cur.stale_results == 2 and cur.late_results_used == 0
    assert not cur._mastered_away and "mastered_in_flight" not in cur.state_dict()["state"]


@pytest.mark.parametrize("name", ["path", "path-active"])
def test_path_batches_delivered_whole_are_the_full_update_under_every_late_rule(name):
    """Rollout mode (every slot of a batch at once, one batch at a time): the late-result rules never act, so the
    full update, an all-True mask under each rule and ``mastered_in_flight`` off end in one state; masteries happen
    (returns 1 on about half the slots), so the mastered-away record is made and cut at each batch."""
    states = []
    for masked, rule, keep in ((False, "use", True), (True, "use", True), (True, "use", False), (True, "ignore", True)):
        cur, rng = make(name, layered(layers=8, width=3), b=4, buffer_size=16, eps_es=0.5), np.random.default_rng(3)
        cur.late_results, cur.mastered_in_flight = rule, keep
        for _ in range(60):
            batch = cur.sample(overlap=masked)
            kw = {"mask": np.ones(4, dtype=bool)} if masked else {}
            cur.update(batch, **results(rng, 4), **kw)
        assert cur.phase == "active" and cur.advances > 20 and not cur._mastered_away
        state = cur.state_dict()
        states.append(json.dumps([state["state"], state["rng"], state["num_updates"]], sort_keys=True))
        assert state.get("late_results_used", 0) == 0  # (PATH:Random's repeated draws of a pointer that moved are
        # stale here as in a full update: Algorithm 2's rule for one batch, module docstring of path.py)
    assert len(set(states)) == 1


def _episode_dealing(cur, b, episodes, rollout, seed):
    """The dealing and delivery of ``switch="episode"`` (:mod:`pathcl.integrations.feedback`) without an env:
    each of ``b`` workers plays one dealt level per episode (length 1..3 rollouts' worth of steps, at random) and
    the episodes that ended are delivered, oldest batch first, every ``rollout`` steps. Returns: 1 on levels
    below depth 2 (so PATH's pointers advance), else 0. Returns the share of delivered results that are stale."""
    rng = np.random.default_rng(seed)
    queue: list[tuple] = []  # (batch, slot) still to deal

    def deal():
        if not queue:
            batch = cur.sample(overlap=True)
            queue.extend((batch, j) for j in range(len(batch.levels)))
        return queue.pop(0)

    playing = [deal() for _ in range(b)]
    left = rng.integers(1, 3 * rollout, size=b)
    delivered, ended = 0, []
    for t in range(10**6):
        left -= 1
        for w in np.flatnonzero(left == 0).tolist():
            ended.append(playing[w])
            playing[w], left[w] = deal(), rng.integers(1, 3 * rollout)
        if (t + 1) % rollout == 0:
            by_batch: dict = {}
            for batch, j in ended:
                by_batch.setdefault(batch.token, (batch, []))[1].append(j)
            for token in sorted(by_batch):
                batch, slots = by_batch[token]
                mask = np.zeros(len(batch.levels), dtype=bool)
                mask[slots] = True
                ret = np.array([1.0 if cur.family.depth(lv) < 2 else 0.0 for lv in batch.levels])
                cur.update(batch, returns=ret, scores=rng.random(len(ret)), episodes=np.ones(len(ret), int),
                           mask=mask)
            delivered += len(ended)
            ended = []
            if delivered >= episodes:
                return cur.stale_results / delivered


@pytest.mark.parametrize("name", ["path", "path-random", "path-active", "robust-plr"])
def test_per_episode_dealing_discards_a_smaller_share(name):
    shares = {}
    for rule in ("ignore", "use"):
        cur = make(name, layered(layers=8, width=3), b=8, buffer_size=32, eps_es=0.5) if name.startswith("path") \
            else make(name, b=8, buffer_size=32)
        cur.late_results = rule
        shares[rule] = _episode_dealing(cur, 8, 1500, rollout=16, seed=0)
    assert shares["use"] < shares["ignore"] or shares["ignore"] == 0.0
    assert shares["use"] < 0.10, shares


@pytest.mark.parametrize("edit_base", ["batch", "easy", "lowest-score"])
def test_accel_edits_a_replay_batch_once_all_of_it_is_in(edit_base):
    cur = make("accel", b=4, buffer_size=4, replay_rate=1.0, min_fill=1.0, edit_base=edit_base)
    rng = np.random.default_rng(0)
    while not cur.can_replay():
        batch = cur.sample()
        cur.update(batch, **results(rng, 4))
    replay = cur.sample()
    assert replay.kind == "replay" and replay.train
    half = np.array([True, True, False, False])
    cur.update(replay, **results(rng, 4), mask=half)
    assert cur._to_edit == []  # edit_base needs every slot's result
    other = cur.sample(overlap=True)  # overlapping: not yet the edits
    assert other.kind == "replay"
    cur.update(replay, **results(rng, 4), mask=~half)
    assert len(cur._to_edit) == 4
    edits = cur.sample(overlap=True)
    assert edits.kind == "edit" and not edits.train and len(edits.levels) == 4 and cur._to_edit == []


def test_robust_plr_keeps_train_per_batch_with_overlap():
    cur = make("robust-plr", b=4, buffer_size=4)
    rng = np.random.default_rng(0)
    seen = set()
    for _ in range(60):
        batch = cur.sample(overlap=True)
        assert batch.train == (batch.kind == "replay")
        seen.add(batch.kind)
        cur.update(batch, **results(rng, 4), mask=np.ones(4, dtype=bool))
    assert seen == {"new", "replay"}
    assert cur.num_updates == cur.replays  # only replay batches count as training updates


def test_a_curriculum_with_only_a_full_update_takes_partial_updates_at_completion():
    """A plug-in curriculum that implements ``_update`` only: the delivered slots are held and its full update runs
    once, with every slot's result in slot order, when the batch's last slot arrives."""
    from pathcl.curricula.base import NOT_IN_BUFFER, Batch, Curriculum

    class FullOnly(Curriculum):
        name = "full-only"

        def __init__(self, family, batch_size, seed):
            super().__init__(family, batch_size, seed)
            self.seen = []

        def _sample(self):
            levels = [self.family.sample_uniform(self.rng) for _ in range(self.batch_size)]
            return Batch(levels, np.full(self.batch_size, NOT_IN_BUFFER), train=True, kind="new")

        def _update(self, batch, returns, scores, episodes):
            self.seen.append((batch.token, returns.tolist(), scores.tolist(), episodes.tolist()))

        def _state(self):
            return {}

        def _load_state(self, state):
            return None

    cur = FullOnly(layered(), batch_size=3, seed=0)
    batch = cur.sample()
    cur.update(batch, returns=np.array([1.0, np.nan, 3.0]), scores=np.array([0.1, np.nan, 0.3]),
               episodes=np.array([1, 0, 1]), mask=np.array([True, False, True]))
    assert cur.seen == [] and cur.num_updates == 0 and cur.awaiting(batch).tolist() == [False, True, False]
    cur.update(batch, returns=np.array([0.0, 2.0, 0.0]), scores=np.array([0.0, 0.2, 0.0]),
               episodes=np.array([0, 1, 0]), mask=np.array([False, True, False]))
    assert cur.seen == [(batch.token, [1.0, 2.0, 3.0], [0.1, 0.2, 0.3], [1, 1, 1])]
    assert cur.num_updates == 1 and not cur.open_batches
