"""What per-episode switching discards: the share of delivered episodes a curriculum ignores as stale.

Run (``pip install minigrid``)::

    python benchmarks/episode_feedback.py                    # 8 and 32 envs, PATH, PATH:Active, Robust PLR
    python benchmarks/episode_feedback.py --envs 8 --rollouts 40 --curricula path
    python benchmarks/episode_feedback.py --json

With ``switch="episode"`` (:class:`pathcl.integrations.CurriculumVectorEnv`) a sub-env takes its next level when
its episode ends, so batches overlap and an episode is delivered after other results may have moved its PATH
pointer on (early stop, patience) or evicted its buffer entry. Each curriculum runs three times on the same seeds,
one per rule (:data:`RULES`), side by side: ``ignore`` (every late result stale), ``previous`` (late results go to
the entry that holds their level, :class:`pathcl.curricula.base.Curriculum`; those of levels mastered away in
PATH's active phase, or left by a random-phase pointer, stale) and ``use`` (the default: those confirm the move
that took the level away when they agree with it, and PATH:Active re-offers a level a late non-mastery contradicts;
:mod:`pathcl.curricula.path`, late results). Per rule: stale (discarded) of delivered episodes, the late results
used and, of those, the confirmations.

Setup: ``KwargsLevels`` sub-envs over the MiniGrid ladder of ``examples/cleanrl_minigrid.py`` (Empty 5/6/8 ->
larger Empty, Empty n -> DoorKey n -> larger DoorKey, layout seeds 0-3: 24 levels, 4 sources), ``SyncVectorEnv``
with ``SAME_STEP`` autoreset, ``T = 128`` steps per rollout (SB3 PPO's ``n_steps`` of the measured runs), the
curricula's ``paper_hparams("minigrid", ..., batch_size=B, updates=rollouts)`` (the budget rule: a 32-entry PATH
buffer at B = 8, so pointers are drawn again while earlier draws are in flight, as in the SB3 runs of issue 25).
The policy is scripted, not learned: each action is drawn independently of the observation, forward with
probability 0.5, turns 0.2 each, pickup/toggle 0.05 each. It reaches the goal of the Empty rooms within their time
limit most of the time and rarely opens a DoorKey room, so with PATH's ``eps_es`` lowered to 0.1 (``--eps-es``;
MiniGrid's return is ``1 - 0.9 * steps / max_steps`` at the goal, else 0) the pointers on Empty rooms advance and
the DoorKey ones run into patience: the timing of episode ends against pointer moves, which is what the share
depends on, without a trainer. Values are zero (the score is the positive part of the discounted rewards' GAE).

Measured (seed 0, T = 128, 60 rollouts; a 2-core AMD EPYC VM whose cores were both busy with training runs, this
benchmark niced; discarded = ``stale_results`` / delivered episodes, rules ``ignore`` -> ``previous`` -> ``use``):

- B = 8 (budget rule: 32-entry buffers): PATH:Random 21.3% -> 12.2% -> **2.4%** (6 of 245; 55 late results used,
  24 of them confirmations); PATH (switches to its active phase) 35.5% -> 9.6% -> **1.6%** (5 of 313; 153 used, 33
  confirming); PATH:Active 57.1% -> 8.2% -> **0.0%** (0 of 297; 162 used, 37 confirming); Robust PLR 0% under every
  rule (24 levels in a 32-entry buffer: nothing is evicted, so no result is late).
- B = 32 (128-entry buffers): PATH:Random 18.8% -> 7.7% -> **1.4%** (13 of 935; 206 used, 59 confirming); PATH
  30.1% -> 7.2% -> **1.0%** (10 of 959; 320 used, 60 confirming).

With a learning student (SB3 PPO on MiniGrid MultiRoom, ``examples/sb3_multiroom.py``, ``results/minigrid-sb3``)
the default rule discards 0.01% (PATH) to 0.07% (PATH:Random) of the episodes at 8 envs.

What stays discarded under the default rule is what Algorithm 2 keeps no state about: PATH:Random results that
contradict the move that took their pointer off their level, with no other pointer on it (:mod:`pathcl.curricula.path`,
late results). The figures move with the seed by a few points.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
import time
import warnings
from pathlib import Path

import gymnasium
import minigrid  # noqa: F401 - registers the MiniGrid ids
import numpy as np
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from gymnasium.wrappers import FlattenObservation
from minigrid.wrappers import ImgObsWrapper

from pathcl.curricula import make_curriculum, paper_hparams
from pathcl.integrations import CurriculumVectorEnv, KwargsLevels

#: the rules compared: every late result stale; late results used except those of levels mastered away (active
#: phase) or left (random phase) while in flight; all of them used (the default)
RULES = ("ignore", "previous", "use")

#: action probabilities of the scripted policy: left, right, forward, pickup, drop, toggle, done
ACTION_P = np.array([0.2, 0.2, 0.5, 0.05, 0.0, 0.05, 0.0])


def _example(name: str):
    """``examples/<name>.py`` as a module (the examples are scripts, not a package)."""
    path = Path(__file__).resolve().parents[1] / "examples" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


# the ladder of examples/cleanrl_minigrid.py: Empty n -> Empty n' and DoorKey n; DoorKey n -> DoorKey n'
_LADDER = _example("cleanrl_minigrid")
SIZES, SEEDS, minigrid_id, minigrid_dag = _LADDER.SIZES, _LADDER.SEEDS, _LADDER.minigrid_id, _LADDER.minigrid_dag


def make_minigrid(env_id: str) -> gymnasium.Env:
    return FlattenObservation(ImgObsWrapper(gymnasium.make(env_id)))


def make_sub_env() -> gymnasium.Env:
    return KwargsLevels((minigrid_id("Empty", 5), 0), factory=make_minigrid)


def run(name: str, num_envs: int, rollouts: int, rule: str, *, seed: int = 0, steps: int = 128,
        eps_es: float = 0.1, buffer_size: int | None = None) -> dict:
    """One run: ``rollouts`` rollouts of ``steps`` steps on ``num_envs`` sub-envs; the curriculum's counters.

    ``buffer_size``: None (default) keeps the budget rule's; ``eps_es``: PATH's early-stop return (default 0.1)."""
    hparams = paper_hparams("minigrid", name, batch_size=num_envs, updates=rollouts)
    if "eps_es" in hparams:
        hparams["eps_es"] = eps_es
    if buffer_size is not None:
        hparams["buffer_size"] = buffer_size
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a budget-scaled buffer's fill warnings are not what is measured here
        curriculum = make_curriculum(name, minigrid_dag(), batch_size=num_envs, seed=seed, **hparams)
    curriculum.late_results = "ignore" if rule == "ignore" else "use"
    if rule == "previous":  # late results used, but those of levels mastered away or left in flight stale
        curriculum.mastered_in_flight = curriculum.left_in_flight = False
    vec = SyncVectorEnv([make_sub_env for _ in range(num_envs)], autoreset_mode=AutoresetMode.SAME_STEP)
    envs = CurriculumVectorEnv(vec, curriculum, switch="episode")
    rng = np.random.default_rng(seed)
    cdf = ACTION_P.cumsum()
    delivered, start = 0, time.process_time()
    values, last_value = np.zeros((steps, num_envs)), np.zeros(num_envs)
    for it in range(rollouts):
        envs.start_rollout(seed=seed * 100_003 + it)
        for _ in range(steps):
            envs.step(np.minimum((rng.random((num_envs, 1)) > cdf).sum(axis=1), len(cdf) - 1))
        delivered += len(envs.end_rollout(values=values, last_value=last_value))
    stats = curriculum.stats()
    envs.close()
    stale, used = int(stats.get("stale_results", 0)), int(stats.get("late_results_used", 0))
    return {"curriculum": name, "envs": num_envs, "rule": rule, "rollouts": rollouts, "delivered": delivered,
            "late_used": used, "confirming": int(stats.get("late_results_confirming", 0)), "stale": stale,
            "discarded_share": stale / delivered if delivered else 0.0,
            "advances": stats.get("advances"), "phase": stats.get("phase"), "num_updates": stats["num_updates"],
            "cpu_s": time.process_time() - start}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, nargs="+", default=[8, 32])
    parser.add_argument("--rollouts", type=int, default=60, help="rollouts per run (default 60)")
    parser.add_argument("--curricula", nargs="+", default=["path-random", "path", "path-active", "robust-plr"])
    parser.add_argument("--eps-es", type=float, default=0.1, help="PATH's early-stop return (default 0.1)")
    parser.add_argument("--buffer-size", type=int, default=None,
                        help="every curriculum's buffer (default: the budget rule's, 32 at B=8 and 60 rollouts)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    rows = []
    for num_envs in args.envs:
        for name in args.curricula:
            trio = [run(name, num_envs, args.rollouts, rule, seed=args.seed, eps_es=args.eps_es,
                        buffer_size=args.buffer_size) for rule in RULES]
            rows.extend(trio)
            if not args.json:
                cells = "   ".join(f"{r['rule']:>8s} {r['stale']:5d}/{r['delivered']:5d} ({r['discarded_share']:6.1%}) "
                                   f"used {r['late_used']:5d} (confirming {r['confirming']:5d})" for r in trio)
                print(f"{name:12s} B={num_envs:<3d} discarded: {cells}", flush=True)
    if args.json:
        print(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
