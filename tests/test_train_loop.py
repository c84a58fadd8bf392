"""The shared training loop on a fake environment (pathcl.train.loop): what it does with each hook, counting,
exact resume, kept checkpoints and ``init_dir``. No network to compile: each run takes well under a second."""

import dataclasses
import json
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pathcl.agents.ppo import SlotStats
from pathcl.curricula.base import Batch
from pathcl.train.checkpoint import load_checkpoint
from pathcl.train.loop import Hooks, adopt_curriculum, train_loop
from pathcl.train.metrics import TIMING_KEYS
from pathcl.train.rundir import RunDir

B, T = 4, 8


@dataclasses.dataclass(frozen=True)
class FakePPO:
    num_workers: int = B
    rollout_len: int = T


@dataclasses.dataclass(frozen=True)
class FakeConfig:
    updates: int = 5
    log_interval: int = 2
    eval_interval: int = 2
    checkpoint_interval: int = 2
    ppo: FakePPO = FakePPO()

    def to_dict(self):
        return dataclasses.asdict(self)


class FakeState(NamedTuple):
    params: jax.Array
    step: jax.Array


class FakeFamily:
    def stack(self, levels):
        return jnp.asarray(levels, jnp.float32)

    def complexity(self, level):
        return {"size": float(level)}


class FakeCurriculum:
    """Levels 0..9 from a seeded Generator; every third batch exploratory; ``phase`` "a" before 3 PPO updates."""

    name = "fake"

    def __init__(self, seed=0):
        self.rng, self.batches, self.updates = np.random.default_rng(seed), 0, 0

    def sample(self):
        levels = [int(x) for x in self.rng.integers(0, 10, B)]
        self.batches += 1
        return Batch(levels=levels, slots=np.full(B, -1), train=self.batches % 3 != 0)

    def update(self, batch, *, returns, scores, episodes):
        assert isinstance(returns, np.ndarray) and returns.shape == (B,)  # host arrays, as curricula need
        self.updates += int(batch.train)

    def stats(self):
        return {"phase": "a" if self.updates < 3 else "b", "batches": self.batches}

    def state_dict(self):
        return {"curriculum": self.name, "rng": self.rng.bit_generator.state, "batches": self.batches,
                "updates": self.updates}

    def load_state_dict(self, state):
        self.rng.bit_generator.state = state["rng"]
        self.batches, self.updates = state["batches"], state["updates"]


def rollout(params, rollouts, levels, key):
    noise = jax.random.uniform(key, levels.shape)
    stats = SlotStats(scores=noise, mean_return=levels * params - 1.0, episodes=(levels > 0).astype(jnp.int32))
    return levels + noise, stats, rollouts + 1  # the rollout state: how many rollouts so far


def update(state, traj, key):
    new = FakeState(state.params + 0.01 * traj.mean() + 0.001 * jax.random.normal(key), state.step + 1)
    return new, {"loss": traj.mean()}


HOOKS = Hooks(rollout=rollout, update=update, rollout_state=0, state_key="rollouts",
              state_to_meta=lambda n: {"n": np.int64(n)}, state_from_meta=lambda _, saved: int(saved["n"]),
              metrics=lambda n: {"rollouts": n})


def fake_eval(params):
    return {"params": float(params)}


def run(path, updates=5, *, hooks=HOOKS, resume=False, init_dir=None):
    config = FakeConfig(updates=updates)
    return train_loop(config, RunDir.open(path, config.to_dict(), resume=resume), family=FakeFamily(),
                      curriculum=FakeCurriculum(), train_state=FakeState(jnp.float32(1.0), jnp.int32(0)),
                      loop_key=jax.random.key(0), hooks=hooks, resume=resume, init_dir=init_dir,
                      evaluate_fn=fake_eval, progress=False)


def _bytes(state):
    # leaf by leaf: a restored scalar comes back as a numpy scalar, which msgpack encodes unlike a 0-d array
    return [np.asarray(x).tobytes() for x in jax.tree.leaves(state)]


def _strip(rows):
    return [{k: v for k, v in r.items() if k not in TIMING_KEYS} for r in rows]


def test_the_loop_counts_carries_the_rollout_state_and_records_the_hooks_numbers(tmp_path):
    res = run(tmp_path / "run")
    # batches 3 and 6 are exploratory: 5 PPO updates take 7 batches, each B x T env steps
    assert res.counters == {"update": 5, "env_steps": 7 * B * T, "exploratory_batches": 2}
    assert int(res.train_state.step) == 5
    rows = res.metrics
    assert [r["update"] for r in rows] == [2, 4, 5] and [r["exploratory_batches"] for r in rows] == [0, 1, 2]
    # the rollout state went through every rollout; the hook's metrics sit just before the timing keys
    assert [r["rollouts"] for r in rows] == [2, 5, 7]
    assert all(list(r)[-4:] == ["rollouts", *TIMING_KEYS] for r in rows)
    assert rows[0]["explore_mean_return"] is None and rows[1]["explore_mean_return"] is not None
    assert all(0 <= r["level_size"] <= 9 and r["phase"] in "ab" for r in rows)
    ckpt = load_checkpoint(tmp_path / "run" / "ckpt", train_state_template=res.train_state)
    assert int(ckpt.meta["rollouts"]["n"]) == 7 and ckpt.meta["counters"] == res.counters
    ev = json.loads((tmp_path / "run" / "eval" / "update_4.json").read_text())
    assert ev["update"] == 4 and ev["env_steps"] == 5 * B * T and sorted(ev) == ["env_steps", "params", "update"]
    assert not list((tmp_path / "run" / "ckpt").glob("update_*"))  # kept checkpoints only when asked


class RepeatingCurriculum(FakeCurriculum):
    """Training batches replay one level in every slot but the last (a PLR replay batch with a dominant entry);
    exploratory batches hold B distinct levels."""

    def sample(self):
        batch = super().sample()
        if batch.train:
            return Batch(levels=[7] * (B - 1) + [2], slots=batch.slots, train=True)
        return Batch(levels=[0, 1, 3, 9], slots=batch.slots, train=False)


def test_distinct_levels_and_the_training_batches_complexity_count_training_batches_only(tmp_path):
    config = FakeConfig(updates=4, log_interval=4)
    res = train_loop(config, RunDir.open(tmp_path / "run", config.to_dict(), resume=False),
                     family=FakeFamily(), curriculum=RepeatingCurriculum(),
                     train_state=FakeState(jnp.float32(1.0), jnp.int32(0)), loop_key=jax.random.key(0), hooks=HOOKS,
                     progress=False)
    (row,) = res.metrics
    assert row["distinct_levels"] == 2.0  # {7, 2} in each training batch, whatever the exploratory ones hold
    # over training batches: 3 x 7 + 2 per batch; over all batches the exploratory levels 0, 1, 3, 9 count too
    assert row["train_level_size"] == pytest.approx((3 * 7 + 2) / 4)
    assert row["level_size"] == pytest.approx((4 * (3 * 7 + 2) + 13) / 20)
    # the one exploratory batch (the 3rd): slots with a completed episode are levels 1, 3, 9 (level 0 has none,
    # and its return -1 would count as unsolved), returns level * params - 1 > 0 with params ~1.1 by then
    assert row["explore_solved_rate"] == 1.0 and row["exploratory_batches"] == 1


def test_is_solved_decides_the_solved_rate(tmp_path):
    everything = dataclasses.replace(HOOKS, is_solved=lambda r: np.ones_like(r, bool))
    nothing = dataclasses.replace(HOOKS, is_solved=lambda r: np.zeros_like(r, bool))
    assert {r["solved_rate"] for r in run(tmp_path / "all", hooks=everything).metrics} == {1.0}
    assert {r["solved_rate"] for r in run(tmp_path / "none", hooks=nothing).metrics} == {0.0}


def test_resume_inside_a_log_interval_equals_the_uninterrupted_run(tmp_path):
    full = run(tmp_path / "full", 5)
    run(tmp_path / "split", 3)
    resumed = run(tmp_path / "split", 5, resume=True)
    assert _strip(resumed.metrics) == _strip(full.metrics) and resumed.counters == full.counters
    assert _bytes(resumed.train_state) == _bytes(full.train_state)
    for name in ("update_2.json", "update_4.json"):
        assert (tmp_path / "split" / "eval" / name).read_text() == (tmp_path / "full" / "eval" / name).read_text()


def test_kept_checkpoints_at_evaluations_and_phase_changes_start_another_run(tmp_path):
    keep = dataclasses.replace(HOOKS, keep_checkpoints=True)
    parent = run(tmp_path / "parent", 5, hooks=keep)
    ckpt = tmp_path / "parent" / "ckpt"
    # evaluations at 2 and 4, the phase changes from "a" to "b" at the third PPO update
    assert sorted(p.name for p in ckpt.glob("update_*")) == ["update_2", "update_3", "update_4"]
    child = run(tmp_path / "child", 5, hooks=keep, init_dir=ckpt / "update_3")
    assert [r["update"] for r in child.metrics] == [4, 5]  # it continues the parent's counters ...
    # ... from the parent's state at update 3, so it repeats the parent's updates 4 and 5
    assert _bytes(child.train_state) == _bytes(parent.train_state)
    assert child.counters == parent.counters and child.metrics[-1]["rollouts"] == parent.metrics[-1]["rollouts"]


def test_adopt_curriculum_renames_within_the_path_family_only():
    class Cur:
        def __init__(self, name):
            self.name = name

    path = {"curriculum": "path", "state": {"phase": "es", "buffer": [1]}}
    assert adopt_curriculum(path, Cur("path")) is path
    random = adopt_curriculum(path, Cur("path-random"))
    assert random == {"curriculum": "path-random", "state": {"phase": "random", "buffer": [1]}}
    assert adopt_curriculum(path, Cur("path-active"))["state"]["phase"] == "active"
    assert path["state"]["phase"] == "es"  # the parent's state is not modified
    assert adopt_curriculum(path, Cur("dr")) is None


@pytest.mark.parametrize("bad", [[], "x"])
def test_an_evaluation_must_return_a_dict(tmp_path, bad):
    config = FakeConfig(updates=2)
    with pytest.raises(ValueError, match="evaluate_fn must return a dict"):
        train_loop(config, RunDir.open(tmp_path / "run", config.to_dict(), resume=False), family=FakeFamily(),
                   curriculum=FakeCurriculum(), train_state=FakeState(jnp.float32(1.0), jnp.int32(0)),
                   loop_key=jax.random.key(0), hooks=HOOKS, evaluate_fn=lambda params: bad, progress=False)
