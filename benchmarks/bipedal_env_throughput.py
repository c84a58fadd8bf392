"""Raw environment steps per second of ``pathcl/BipedalWalkerTerrain-v0`` with random actions.

Measures one process (a plain loop), then Gymnasium's ``SyncVectorEnv`` and ``AsyncVectorEnv`` over
``--workers`` copies (default 2: one per core of the dev machine). Each worker gets its own DR level via
``set_attr("level", ...)``; episodes that end are auto-reset onto the same level, as in training. No policy
runs, so these are upper bounds for a trainer's environment side.

    PYTHONPATH=src python3 benchmarks/bipedal_env_throughput.py --steps 20000 --workers 2
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

from pathcl.envs.bipedal import ENV_ID, BipedalFamily


def single(steps: int, seed: int) -> tuple[float, int]:
    """Steps/s and episodes of one env in this process."""
    family = BipedalFamily()
    rng = np.random.default_rng(seed)
    env = gym.make(ENV_ID)
    env.action_space.seed(seed)
    env.reset(seed=seed, options={"level": family.sample_uniform(rng).to_dict()})
    episodes = 0
    start = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            episodes += 1
            env.reset(options={"level": family.sample_uniform(rng).to_dict()})
    elapsed = time.perf_counter() - start
    env.close()
    return steps / elapsed, episodes


def vector(kind: str, workers: int, steps: int, seed: int) -> tuple[float, int]:
    """Total env steps/s of a ``kind`` ("sync" / "async") vector env; ``steps`` counts all workers."""
    family = BipedalFamily()
    rng = np.random.default_rng(seed)
    make = [lambda: gym.make(ENV_ID) for _ in range(workers)]
    envs = gym.vector.SyncVectorEnv(make) if kind == "sync" else gym.vector.AsyncVectorEnv(make)
    envs.set_attr("level", family.stack([family.sample_uniform(rng) for _ in range(workers)]))
    envs.reset(seed=seed)
    envs.action_space.seed(seed)
    episodes = 0
    n_calls = max(1, steps // workers)
    start = time.perf_counter()
    for _ in range(n_calls):
        _, _, terminated, truncated, _ = envs.step(envs.action_space.sample())
        episodes += int(np.sum(terminated | truncated))
    elapsed = time.perf_counter() - start
    envs.close()
    return n_calls * workers / elapsed, episodes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000, help="env steps per measurement (default 20000)")
    parser.add_argument("--workers", type=int, default=2, help="vector env workers (default 2)")
    parser.add_argument("--repeat", type=int, default=3, help="runs per setting; the best is shown (default 3)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    if args.steps < 1 or args.workers < 1 or args.repeat < 1:
        parser.error("--steps, --workers and --repeat must be >= 1")

    # Best of --repeat: on a shared machine other processes only ever slow a run down.
    settings = [("single process", lambda: single(args.steps, args.seed))]
    for kind in ("sync", "async"):
        settings.append(
            (f"{kind} vector x{args.workers}", lambda kind=kind: vector(kind, args.workers, args.steps, args.seed))
        )
    for label, run in settings:
        runs = [run() for _ in range(args.repeat)]
        rates = [r[0] for r in runs]
        print(
            f"{label:18s}: best {max(rates):7.0f} steps/s, median {float(np.median(rates)):7.0f} "
            f"({args.repeat} runs of {args.steps} steps, {runs[0][1]} episodes ended per run)"
        )


if __name__ == "__main__":
    main()
