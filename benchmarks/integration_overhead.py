"""What ``CurriculumVectorEnv`` costs a trainer: steps per CPU-second of the same loop without and with it.

Run::

    python benchmarks/integration_overhead.py            # MiniGrid (if installed) and a trivial env, B=8, T=128
    python benchmarks/integration_overhead.py --quick    # fewer repeats
    python benchmarks/integration_overhead.py --json

The raw loop is a trainer's own: ``reset()``, T ``step(actions)`` with a (B,) value per step stacked to (T, B).
The wrapped loop is the same with ``start_rollout()`` / ``end_rollout(values=, last_value=)`` (positive value
loss, ``curriculum.update``). Both use the same sub-envs (each already level-aware), a domain-randomization
curriculum (its sample/update cost is nil: the curricula's own cost is ``pathcl bench overhead``), constant
actions and values, and ``time.process_time`` (CPU seconds of this process, less sensitive than wall time to
other jobs on the machine). Raw and wrapped rollouts alternate one by one, and each figure is the median
of the repeats.

Printed: the ratio wrapped / raw of steps per CPU-second (1.0: free) for MiniGrid's ``EmptyEnv`` and for a
trivial env (a few microseconds a step, so the wrapper's per-step cost shows), with ``switch="rollout"`` and
``switch="episode"``; how it scales with B and T on the trivial env; and the time of one ``end_rollout``'s
scoring, vectorised (``pathcl.scores.masked_slot_scores``) against the per-slot loop it replaced.

Measured (one full run; a 2-core machine whose cores were both busy with a training sweep, load average 5.4-5.9,
this benchmark niced; ratios are of CPU-seconds, so the load shifts them less than the absolute figures):

- MiniGrid EmptyEnv-8x8, B=8, T=128: wrapped/raw 1.006 (``switch="rollout"``), 0.968 (``"episode"``); ~11,300
  steps per CPU-s either way, MiniGrid's own step dominating.
- Trivial env (~2.7 us per sub-env step), B=8, T=128: 0.768 (rollout), 0.651 (episode); T=512: 0.803; B=32:
  0.79-0.88; B=1: 0.61-0.74. What is left is about 2 us per vector step (recording, ``info["level"]``) and about
  0.7 ms per rollout (sampling, assigning and reading back the levels, ``curriculum.update``, the best-return
  history), of which the score itself is 0.09 ms.
- Scoring one rollout: B=8, T=128: 7.6 ms per-slot vs 0.09 ms vectorised; B=32, T=128: 31 vs 0.19; B=8, T=512:
  35 vs 0.25; B=64, T=256: 125 vs 0.77.

Re-measured after issue 14's at-once per-episode switching (same machine, load average 5.6-6.3, niced):

- ``switch="rollout"`` records three rows per step and makes the rollout's dones and ``NEXT_STEP`` reset steps
  once, in ``end_rollout``: trivial env, B=8, T=128, 0.773 in the full run (interleaved A/B runs of the rollout
  row alone: 0.74-0.75 before, 0.76-0.80 after); T=512: 0.838; B=32: 0.78-0.87; B=1: 0.64-0.79. MiniGrid: 0.991.
- ``switch="episode"`` now deals each sub-env a new level at every episode end and delivers each episode to its
  own slot (a ``curriculum.update(..., mask=)`` per batch with an ended episode): on the trivial env, whose
  episodes last 5-14 steps (~0.8 episode ends per vector step at B=8), 0.536; on MiniGrid 1.000. The cost is per
  episode, so it shrinks with the long episodes this mode is for.
- Inside the loop ``end_rollout``'s scoring takes 0.3-0.6 ms instead of the 0.09-0.1 ms it takes in isolation
  (the env's steps leave numpy's code and data cold, and the other jobs share the caches): the per-rollout part of
  the overhead is mostly that.

Quiet (2026-12-18, every other job on the machine stopped with SIGSTOP, not niced; the full run):

- MiniGrid, B=8, T=128: 0.999 (rollout), 0.993 (episode), ~7,500 raw steps per CPU-s.
- Trivial env, B=8, T=128: 0.763 (rollout), 0.512 (episode); T=512: 0.839; B=32, T=128: 0.854; B=32, T=512:
  0.894; B=1: 0.58-0.79. The 0.8 target is met from B=32 or T=512 on, not at B=8, T=128.
- Where the 1.2 ms per rollout goes at B=8, T=128 (process time, quiet): 1.7 us per vector step of recording
  and ``info["level"]`` (0.2 ms), ``start_rollout`` 0.16 ms against the raw ``reset``'s 0.03, ``end_rollout``
  0.55 ms, of which the score is 0.36 ms in the loop and 0.12 ms called alone on the same arrays (cold caches
  after the env's steps), the curriculum's sample + update 0.1 ms. Against a 3.6 ms raw rollout of a 3.5 us
  vector step, that is the 0.76.

Quiet again (2026-12-18, a later session, same code, every other job stopped; the full run, 22 s):

- MiniGrid, B=8, T=128: 0.987 (rollout), 0.985 (episode), ~12,600 raw steps per CPU-s.
- Trivial env, B=8, T=128: 0.847 (rollout; 0.827-0.841 in three more runs of that row alone), 0.574 (episode);
  B=1: 0.68 / 0.80 / 0.84 at T = 32 / 128 / 512; B=8: 0.76 / 0.85 / 0.87; B=32: 0.84 / 0.89 / 0.90.
- The same code gave 0.763 in the session before: the machine was slower per core then (the per-slot scoring
  loop took 12.8 ms where it takes 7.0 ms now), and the wrapper's per-rollout part, numpy work on caches the env's
  steps have left cold, slows more on a contended host than the env's own Python steps. The figure to expect is
  therefore 0.76-0.85 at B=8, T=128 and above 0.8 from T=512 or B=32 on; the overhead is ~2 us per vector step
  (three row copies, ``info["level"]``) and ~0.2-0.5 ms per rollout (scoring, sampling, the level check).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from pathcl.curricula import make_curriculum
from pathcl.dag import ExplicitDAG
from pathcl.integrations import CurriculumVectorEnv
from pathcl.scores import masked_slot_scores, slot_scores


class Trivial(gymnasium.Env):
    """The cheapest level env: episodes of ``level`` steps, reward 1 at the end; sticky ``level`` attribute."""

    observation_space = spaces.Box(0.0, 1.0, (4,), np.float32)
    action_space = spaces.Discrete(2)

    def __init__(self):
        self.level, self.t = 10, 0
        self._obs = np.zeros(4, np.float32)

    def reset(self, *, seed=None, options=None):
        if options and "level" in options:
            self.level = options["level"]
        self.t = 0
        return self._obs, {}

    def step(self, action):
        self.t += 1
        done = self.t >= self.level
        return self._obs, float(done), done, False, {}


def make_minigrid():
    from minigrid.envs import EmptyEnv

    class MiniGridLevel(gymnasium.Env):
        """EmptyEnv of a fixed size whose level is the layout seed (sticky ``level``)."""

        observation_space = spaces.Box(0, 255, (147,), np.uint8)
        action_space = spaces.Discrete(7)

        def __init__(self):
            self.level = 0
            self.env = EmptyEnv(size=8)

        def reset(self, *, seed=None, options=None):
            if options and "level" in options:
                self.level = options["level"]
            obs, info = self.env.reset(seed=int(self.level))
            return obs["image"].reshape(-1), info

        def step(self, action):
            obs, r, term, trunc, info = self.env.step(int(action))
            return obs["image"].reshape(-1), r, term, trunc, info

    return MiniGridLevel


def _vec(factory, b):
    return SyncVectorEnv([factory for _ in range(b)], autoreset_mode=AutoresetMode.SAME_STEP)


def _raw(envs, b, t_len, it):
    """One rollout of the trainer's own loop; its CPU seconds."""
    actions, value = np.zeros(b, dtype=np.int64), np.zeros(b)
    start = time.process_time()
    envs.reset(seed=it)
    values = []
    for _ in range(t_len):
        values.append(value)
        envs.step(actions)
    np.stack(values)
    return time.process_time() - start


def _wrapped(envs, b, t_len, it):
    """The same rollout through the wrapper; its CPU seconds."""
    actions, value = np.zeros(b, dtype=np.int64), np.zeros(b)
    start = time.process_time()
    envs.start_rollout(seed=it)
    values = []
    for _ in range(t_len):
        values.append(value)
        envs.step(actions)
    envs.end_rollout(values=np.stack(values), last_value=value)
    return time.process_time() - start


def compare(factory, levels, b, t_len, rollouts, repeats, switch="rollout"):
    """(raw steps/CPU-s, wrapped steps/CPU-s, ratio): raw and wrapped rollouts alternate one by one, so that a
    change of the machine's load hits both; medians over ``repeats`` groups of ``rollouts`` rollouts each."""
    raw_env = _vec(factory, b)
    cur = make_curriculum("dr", ExplicitDAG([], nodes=levels), batch_size=b, seed=0)
    wrapped = CurriculumVectorEnv(_vec(factory, b), cur, switch=switch)
    _raw(raw_env, b, t_len, 0), _wrapped(wrapped, b, t_len, 0)  # warm-up
    raws, wraps = [], []
    for _ in range(repeats):
        raw_s = wrap_s = 0.0
        for it in range(rollouts):
            raw_s += _raw(raw_env, b, t_len, it)
            wrap_s += _wrapped(wrapped, b, t_len, it)
        raws.append(b * t_len * rollouts / raw_s)
        wraps.append(b * t_len * rollouts / wrap_s)
    raw, wrap = statistics.median(raws), statistics.median(wraps)
    ratio = statistics.median([w / r for r, w in zip(raws, wraps, strict=True)])
    return raw, wrap, ratio


def scoring_time(b, t_len, repeats=20):
    """Seconds of one rollout's scoring: vectorised vs the per-slot loop of pathcl <= issue 14."""
    rng = np.random.default_rng(0)
    r, v, last = rng.random((t_len, b)), rng.random((t_len, b)), rng.random(b)
    d = rng.random((t_len, b)) < 0.05
    skip = np.zeros_like(d)

    def per_slot():
        for i in range(b):
            k = ~skip[:, i]
            slot_scores(r[k, i], v[k, i], d[k, i], last[i], gamma=0.99, gae_lambda=0.95)

    def vectorised():
        masked_slot_scores(r, v, d, last, gamma=0.99, gae_lambda=0.95, skip=skip)

    out = []
    for fn in (per_slot, vectorised):
        fn()
        start = time.process_time()
        for _ in range(repeats):
            fn()
        out.append((time.process_time() - start) / repeats)
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    repeats = 3 if args.quick else 5
    rows = []
    try:
        minigrid = make_minigrid()
    except ImportError:
        minigrid = None
        print("minigrid is not installed: pip install minigrid (the MiniGrid rows are skipped)")
    cases = [("trivial", Trivial, list(range(5, 15)))]
    if minigrid is not None:
        cases.insert(0, ("minigrid", minigrid, list(range(10))))
    for name, factory, levels in cases:
        rollouts = 4 if name == "minigrid" else 20
        for switch in ("rollout", "episode"):
            raw, wrap, ratio = compare(factory, levels, 8, 128, rollouts, repeats, switch)
            rows.append({"env": name, "switch": switch, "B": 8, "T": 128, "raw_sps": raw, "wrapped_sps": wrap,
                         "ratio": ratio})
    for b in (1, 8, 32):
        for t_len in (32, 128, 512):
            if (b, t_len) == (8, 128):
                continue
            rollouts = max(2, 20_000 // (b * t_len))
            raw, wrap, ratio = compare(Trivial, list(range(5, 15)), b, t_len, rollouts, repeats)
            rows.append({"env": "trivial", "switch": "rollout", "B": b, "T": t_len, "raw_sps": raw,
                         "wrapped_sps": wrap, "ratio": ratio})
    scoring = []
    for b, t_len in ((8, 128), (32, 128), (8, 512), (64, 256)):
        old, new = scoring_time(b, t_len)
        scoring.append({"B": b, "T": t_len, "per_slot_ms": old * 1e3, "vectorised_ms": new * 1e3})
    if args.json:
        print(json.dumps({"rows": rows, "scoring": scoring}, indent=1))
        return
    print(f"{'env':9} {'switch':8} {'B':>3} {'T':>4} {'raw steps/CPU-s':>16} {'wrapped':>10} {'wrapped/raw':>12}")
    for row in rows:
        print(f"{row['env']:9} {row['switch']:8} {row['B']:3d} {row['T']:4d} {row['raw_sps']:16,.0f} "
              f"{row['wrapped_sps']:10,.0f} {row['ratio']:12.3f}")
    print("\nscoring one rollout (end_rollout's score computation), CPU ms:")
    print(f"{'B':>3} {'T':>4} {'per-slot loop':>14} {'vectorised':>11}")
    for s in scoring:
        print(f"{s['B']:3d} {s['T']:4d} {s['per_slot_ms']:14.3f} {s['vectorised_ms']:11.3f}")


if __name__ == "__main__":
    main()
