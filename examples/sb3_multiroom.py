"""PATH against DR against plain SB3 PPO on Farama MiniGrid's MultiRoom, scored on unseen layouts of its hardest level.

Run (``pip install "pathcl[sb3]" minigrid``; CPU torch is enough)::

    python examples/sb3_multiroom.py --out runs/multiroom                 # 4 methods x 5 seeds, then the table
    python examples/sb3_multiroom.py --out runs/multiroom --methods path dr --seeds 0 1
    python examples/sb3_multiroom.py --out runs/multiroom --report        # the table of the runs in --out

**Levels.** A MultiRoom config is ``(rooms, max room size)``: a chain of ``rooms`` rooms joined by closed doors, the
goal in the last (MiniGrid's ``MultiRoomEnv``; ``rooms = 1`` is a single room). The configs are registered here as
Gymnasium ids (``pathcl-examples/MultiRoom-N{rooms}-S{size}-v0``), and a level is ``(id, layout seed)``, played by
``pathcl.integrations.KwargsLevels`` with MiniGrid's 7x7 view flattened (147 numbers). Training uses layout seeds
``0 .. --layouts - 1`` of each config; evaluation plays held-out seeds (from 100,000) that no run trains on.

**The DAG** (``multiroom_dag``): a config leads to the one with a room more and to the one with larger rooms, any
layout to any layout; the root is one room of size 4, the sink ``(4, 5)`` = MiniGrid's ``MultiRoom-N4-S5``, the
hardest level.

**Methods**, all SB3 ``PPO("MlpPolicy")`` with SB3's defaults except ``n_steps`` (128) and the seed:

- ``path``: PATH over the DAG (``paper_hparams("minigrid", "path", ...)``: the budget rule's buffer, T_switch by
  Algorithm 2's count trigger, ``switch_rule="count"``, the default for a user's own budget). The budget is given
  in curriculum updates, which per-episode switching makes about ``total_timesteps / (num_envs * mean episode
  length)`` (``pathcl.curricula.curriculum_updates(..., episode_steps=)``; ``--episode-steps``, default 10: the
  seed-0 runs' episodes had 8.7 steps on average under PATH, 14.7 under PATH:Random and DR);
- ``path-random``: PATH:Random, the random phase only (what PATH is when it never switches);
- ``dr``: uniform over every level of the DAG;
- ``sb3``: no curriculum: the hardest config with a new random layout every episode (what a plain SB3 script does
  with ``gymnasium.make("MiniGrid-MultiRoom-N4-S5-v0")``).

The curricula switch levels per episode (``CurriculumCallback(switch="episode")``). Every run writes
``<out>/<method>-s<seed>.json``: the success rate (return > 0) per config on ``--eval-layouts`` unseen layouts,
actions sampled from the policy, one episode per layout; PATH's phase, switch point and the share of episodes whose
result the curriculum discarded (``stale_results`` over episodes). A run already in ``--out`` is not run again, so
an interrupted sweep resumes at the next run. The table gives the mean over seeds and a 95% percentile-bootstrap
interval of that mean (10,000 resamples of the seeds).

The published runs and their figures: ``results/minigrid-sb3/README.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import gymnasium
import minigrid  # noqa: F401 - registers MiniGrid's envs
import numpy as np
import torch
from gymnasium.wrappers import FlattenObservation
from minigrid.wrappers import ImgObsWrapper
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import DummyVecEnv

from pathcl.curricula import curriculum_updates, make_curriculum, paper_hparams
from pathcl.dag import ExplicitDAG
from pathcl.integrations import KwargsLevels
from pathcl.integrations.sb3 import CurriculumCallback

ROOMS = (1, 2, 3, 4)
SIZES = (4, 5)
HARDEST = (4, 5)
METHODS = ("path", "path-random", "dr", "sb3")
EVAL_SEED0 = 100_000  # evaluation layouts: seeds EVAL_SEED0, EVAL_SEED0 + 1, ...; training uses 0 .. layouts - 1


def config_id(rooms: int, size: int) -> str:
    """The Gymnasium id of a MultiRoom config, registered on first use."""
    env_id = f"pathcl-examples/MultiRoom-N{rooms}-S{size}-v0"
    if env_id not in gymnasium.registry:
        gymnasium.register(env_id, entry_point="minigrid.envs:MultiRoomEnv",
                           kwargs={"minNumRooms": rooms, "maxNumRooms": rooms, "maxRoomSize": size})
    return env_id


def make_minigrid(env_id: str) -> gymnasium.Env:
    """``KwargsLevels``' factory: the MiniGrid env with its 7x7x3 view flattened (SB3's ``MlpPolicy`` needs a Box)."""
    return FlattenObservation(ImgObsWrapper(gymnasium.make(env_id)))


def multiroom_dag(layouts: int) -> ExplicitDAG:
    """(rooms, size) -> (rooms + 1, size) and (rooms, size + 1), every training layout to every training layout."""
    edges = []
    for rooms in ROOMS:
        for size in SIZES:
            nexts = [(r, s) for r, s in ((rooms + 1, size), (rooms, size + 1)) if r in ROOMS and s in SIZES]
            for nxt in nexts:
                edges += [((config_id(rooms, size), a), (config_id(*nxt), b))
                          for a in range(layouts) for b in range(layouts)]
    return ExplicitDAG(edges)


class EpisodeCounter(BaseCallback):
    """Episodes completed by the sub-envs (the denominator of the discarded share)."""

    def __init__(self):
        super().__init__()
        self.episodes = 0

    def _on_step(self) -> bool:
        self.episodes += int(np.sum(self.locals["dones"]))
        return True


def evaluate(model: PPO, layouts: int, seed: int) -> dict[str, float]:
    """Success rate per config (``"N{rooms}-S{size}"``) on ``layouts`` unseen layouts, one sampled episode each."""
    torch.manual_seed(seed)
    out = {}
    for rooms in ROOMS:
        for size in SIZES:
            env = make_minigrid(config_id(rooms, size))
            solved = 0
            for k in range(layouts):
                obs, _ = env.reset(seed=EVAL_SEED0 + k)
                done, ret = False, 0.0
                while not done:
                    action, _ = model.predict(obs, deterministic=False)
                    obs, reward, terminated, truncated, _ = env.step(int(action))
                    ret += float(reward)
                    done = terminated or truncated
                solved += ret > 0
            env.close()
            out[f"N{rooms}-S{size}"] = solved / layouts
    return out


def run(method: str, seed: int, args: argparse.Namespace) -> dict:
    """Train one method on one seed; its evaluation and curriculum figures."""
    torch.set_num_threads(1)  # an MLP this small runs fastest on one thread
    callbacks, curriculum, counter = [], None, EpisodeCounter()
    if method == "sb3":
        def sub_env():
            return make_minigrid(config_id(*HARDEST))
        env = DummyVecEnv([sub_env] * args.num_envs)
        env.seed(seed)
    else:
        updates = curriculum_updates(args.total_timesteps, args.num_envs, episode_steps=args.episode_steps)
        hparams = paper_hparams("minigrid", method, batch_size=args.num_envs, updates=updates)
        if "eps_es" in hparams:
            hparams["eps_es"] = args.eps_es
        curriculum = make_curriculum(method, multiroom_dag(args.layouts), batch_size=args.num_envs, seed=seed,
                                     **hparams)
        first = (config_id(1, 4), 0)

        def sub_env():
            return KwargsLevels(first, factory=make_minigrid)
        env = DummyVecEnv([sub_env] * args.num_envs)
        callbacks.append(CurriculumCallback(curriculum, switch="episode"))
    model = PPO("MlpPolicy", env, n_steps=args.n_steps, seed=seed, device="cpu")
    start = time.process_time()
    model.learn(args.total_timesteps, callback=callbacks + [counter])
    train_cpu_s = time.process_time() - start
    success = evaluate(model, args.eval_layouts, seed)
    env.close()
    out = {"method": method, "seed": seed, "total_timesteps": args.total_timesteps, "num_envs": args.num_envs,
           "n_steps": args.n_steps, "layouts": args.layouts, "eval_layouts": args.eval_layouts,
           "success": success, "hardest": success[f"N{HARDEST[0]}-S{HARDEST[1]}"],
           "episodes": counter.episodes, "train_cpu_s": round(train_cpu_s, 1),
           "versions": {"stable_baselines3": __import__("stable_baselines3").__version__,
                        "minigrid": minigrid.__version__, "torch": torch.__version__}}
    if curriculum is not None:
        stats = curriculum.stats()
        out["hparams"] = {k: v for k, v in hparams.items() if isinstance(v, int | float | str | bool | None)}
        out["budget"] = {"episode_steps": args.episode_steps, "updates": updates}  # what the hparams were scaled to
        out["curriculum"] = {k: stats.get(k) for k in ("phase", "switched_at", "num_updates", "advances",
                                                       "terminated_paths", "stale_results", "late_results_used",
                                                       "late_results_confirming")}
        out["discarded_share"] = stats.get("stale_results", 0) / max(counter.episodes, 1)
    return out


def bootstrap_ci(x: np.ndarray, n: int = 10_000, seed: int = 0) -> tuple[float, float]:
    """95% percentile-bootstrap interval of the mean of ``x`` (resampling seeds)."""
    rng = np.random.default_rng(seed)
    means = rng.choice(x, size=(n, len(x)), replace=True).mean(axis=1)
    return float(np.percentile(means, 2.5)), float(np.percentile(means, 97.5))


def report(out: Path) -> str:
    """A markdown table of the runs in ``out``: success on unseen layouts per method, mean [95% CI] over seeds."""
    runs = [json.loads(p.read_text()) for p in sorted(out.glob("*-s*.json"))]
    if not runs:
        raise SystemExit(f"no runs in {out}")
    configs = list(runs[0]["success"])
    lines = ["| method | seeds | " + " | ".join(configs) + " | PATH switched at (update) | discarded |",
             "|---|---|" + "---|" * len(configs) + "---|---|"]
    for method in METHODS:
        mine = [r for r in runs if r["method"] == method]
        if not mine:
            continue
        cells = []
        for c in configs:
            x = np.array([r["success"][c] for r in mine])
            lo, hi = bootstrap_ci(x)
            cells.append(f"{x.mean():.2f} [{lo:.2f}, {hi:.2f}]")
        switched = [r.get("curriculum", {}).get("switched_at") for r in mine]
        sw = ", ".join("-" if s is None else str(s) for s in switched) if method == "path" else ""
        disc = [r["discarded_share"] for r in mine if "discarded_share" in r]
        dc = f"{np.mean(disc):.1%}" if disc else ""
        lines.append(f"| {method} | {len(mine)} | " + " | ".join(cells) + f" | {sw} | {dc} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", required=True, help="folder of the per-run JSON files (created)")
    parser.add_argument("--methods", nargs="+", default=list(METHODS), choices=METHODS)
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    parser.add_argument("--total-timesteps", type=int, default=500_000, help="env steps per run (default 500k)")
    parser.add_argument("--num-envs", type=int, default=8)
    parser.add_argument("--n-steps", type=int, default=128)
    parser.add_argument("--layouts", type=int, default=32, help="training layouts per config (default 32)")
    parser.add_argument("--eval-layouts", type=int, default=100, help="unseen layouts per config (default 100)")
    parser.add_argument("--episode-steps", type=float, default=10.0,
                        help="expected mean episode length, for the curricula's budget (default 10)")
    parser.add_argument("--eps-es", type=float, default=0.5, help="PATH's mastery return (returns are in [0, 1])")
    parser.add_argument("--report", action="store_true", help="only print the table of the runs in --out")
    args = parser.parse_args(argv)
    out = Path(args.out)
    if not args.report:
        out.mkdir(parents=True, exist_ok=True)
        for seed in args.seeds:
            for method in args.methods:
                path = out / f"{method}-s{seed}.json"
                if path.exists():
                    continue
                start = time.time()
                result = run(method, seed, args)
                tmp = path.with_suffix(".tmp")
                tmp.write_text(json.dumps(result, indent=1))
                os.replace(tmp, path)  # a run's file appears whole or not at all
                print(f"{method} s{seed}: hardest {result['hardest']:.2f}, {time.time() - start:.0f} s", flush=True)
    print(report(out))


if __name__ == "__main__":
    sys.exit(main())
