"""Partial updates of every curriculum (issue 14, item 2): ``sample(overlap=True)`` and ``update(..., mask=)``.

What :class:`pathcl.curricula.base.Curriculum` documents: an all-True mask is the full update; each slot is
updated once and a batch counts as one update when its last slot is in; overlapping batches run for all seven
curricula and resume exactly from ``state_dict``; stale results (an entry that no longer holds the level drawn
there) are ignored; PATH:Random moves a pointer at most once, PATH:Active spawns one successor per delivered
entry, ACCEL edits a replay batch once all of it is in, Robust PLR keeps ``train`` per batch.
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


def test_plr_ignores_a_replay_result_for_an_evicted_entry():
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
    before = cur.scores.copy()
    cur.update(replay, returns=np.zeros(2), scores=np.full(2, 0.5), episodes=np.ones(2))
    for s in evicted:
        assert cur.scores[s] == before[s]  # the newcomer keeps its own score
    assert cur.stale_results == len([s for s, lv in zip(replay.slots.tolist(), replay.levels, strict=True)
                                     if cur.levels[s] != lv])
    assert cur.stats()["stale_results"] == cur.stale_results


def test_path_random_moves_a_pointer_once_across_overlapping_batches():
    dag = ExplicitDAG([(i, i + 1) for i in range(10)])
    cur = make("path-random", dag, b=1, buffer_size=1, eps_es=0.5, eps_p=5)
    a = cur.sample(overlap=True)
    b = cur.sample(overlap=True)  # the same pointer, at the same level
    assert a.slots.tolist() == b.slots.tolist() == [0] and a.levels == b.levels == [0]
    cur.update(a, returns=[1.0], scores=[0.0], episodes=[1], mask=np.array([True]))  # mastered: moves to 1
    assert cur.levels[0] == 1 and cur.advances == 1
    cur.update(b, returns=[1.0], scores=[0.0], episodes=[1], mask=np.array([True]))  # about level 0: stale
    assert cur.levels[0] == 1 and cur.advances == 1 and cur.stale_results == 1
    assert cur.steps == 2 and cur.counters[0] == 0  # both batches count as updates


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


def test_path_random_results_after_the_switch_are_stale():
    cur = make("path", b=2, buffer_size=4, switch_after=0, switch_check_interval=1)
    a = cur.sample(overlap=True)
    b = cur.sample(overlap=True)
    assert a.kind == b.kind == "random"
    cur.update(a, returns=np.zeros(2), scores=np.zeros(2), episodes=np.ones(2, dtype=int), mask=np.ones(2, bool))
    assert cur.phase == "active"  # the first check switched
    counters = cur.counters.copy()
    cur.update(b, returns=np.zeros(2), scores=np.zeros(2), episodes=np.ones(2, dtype=int), mask=np.ones(2, bool))
    assert cur.stale_results == 2 and np.array_equal(cur.counters, counters) and cur.steps == 2
    assert cur.phase == "active" and cur.switched_at == 1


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
