"""PATH on Farama MiniGrid with Stable-Baselines3's PPO, through ``pathcl.integrations.sb3.CurriculumCallback``.

Run (``pip install "pathcl[sb3]" minigrid``)::

    python examples/sb3_minigrid.py                               # 8 envs x 128 steps, 40,960 steps
    python examples/sb3_minigrid.py --switch episode              # per-episode level switching
    python examples/sb3_minigrid.py --total-timesteps 2048 --save-dir /tmp/ckpt   # with checkpoints

The levels, the DAG and the sub-envs are ``examples/cleanrl_minigrid.py``'s: a level is a MiniGrid id and a layout
seed, ``("MiniGrid-DoorKey-6x6-v0", 2)``, played by ``pathcl.integrations.KwargsLevels``. What pathcl adds to an
ordinary SB3 script is the curriculum (``paper_hparams(..., batch_size=, updates=)`` scales the paper's hyperparameters
to this budget) and the callback; the callback logs ``curriculum/phase``, ``curriculum/mean_return`` and
``curriculum/mean_score`` with SB3's other numbers, and with ``--save-dir`` writes the curriculum's state beside
each of ``CheckpointCallback``'s model files (``CurriculumCallback(...).load(path)`` resumes it).

Measured (one run each at the defaults, 40,960 steps, seed 0, torch 2.13 CPU on one thread, SB3 2.9; a 2-core
machine whose cores were both busy with a training sweep, load average ~6):

- ``--switch rollout``: 14.9 CPU-s (22 s wall); 40 curriculum updates, PATH advances 138 and its switch to the
  active phase, mean return of the last update 0.95;
- ``--switch episode`` (re-measured after issue 14's at-once switching, same machine and load): 13.8 CPU-s (21 s
  wall); 33 batches complete (each sub-env takes its next level the moment its episode ends, and every episode
  reaches its own slot), advances 94, mean return of the last rollout's episodes 0.60. (The earlier rule, where a
  batch waited for its slowest slot, gave 13 updates and 55 advances, with 102 episodes dropped.)

With two torch threads on that loaded machine the same run took 141 CPU-s: keep ``--torch-threads 1`` for an MLP
this small.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import CheckpointCallback
from stable_baselines3.common.vec_env import DummyVecEnv

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cleanrl_minigrid import make_sub_env, minigrid_dag  # noqa: E402

from pathcl.curricula import make_curriculum, paper_hparams  # noqa: E402
from pathcl.integrations.sb3 import CurriculumCallback  # noqa: E402


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--total-timesteps", type=int, default=40_960)
    parser.add_argument("--num-envs", type=int, default=8)
    parser.add_argument("--n-steps", type=int, default=128)
    parser.add_argument("--batch-size", type=int, default=256, help="PPO minibatch size")
    parser.add_argument("--switch", default="rollout", choices=("rollout", "episode"))
    parser.add_argument("--curriculum", default="path")
    parser.add_argument("--eps-es", type=float, default=0.5, help="PATH's mastery threshold (returns are in [0, 1])")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--save-dir", default=None, help="write model and curriculum checkpoints here")
    parser.add_argument("--torch-threads", type=int, default=1, help="torch CPU threads (1: best for this small MLP)")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.torch_threads)

    updates = max(1, args.total_timesteps // (args.num_envs * args.n_steps))  # PPO updates of this run
    hparams = paper_hparams("minigrid", args.curriculum, batch_size=args.num_envs, updates=updates)
    if "eps_es" in hparams:
        hparams["eps_es"] = args.eps_es
    curriculum = make_curriculum(args.curriculum, minigrid_dag(), batch_size=args.num_envs, seed=args.seed, **hparams)
    env = DummyVecEnv([make_sub_env for _ in range(args.num_envs)])  # KwargsLevels keeps its level: no StickyLevel

    every = args.n_steps * 4  # checkpoints: the same save_freq / save_path / name_prefix pair the files by step
    save = {"save_freq": every, "save_path": args.save_dir, "name_prefix": "ppo"} if args.save_dir else {}
    callback = CurriculumCallback(curriculum, switch=args.switch, **save)
    callbacks = [callback] + ([CheckpointCallback(every, args.save_dir, name_prefix="ppo")] if args.save_dir else [])
    model = PPO("MlpPolicy", env, n_steps=args.n_steps, batch_size=args.batch_size, seed=args.seed, device="cpu")
    start, wall = time.process_time(), time.time()
    model.learn(args.total_timesteps, callback=callbacks)
    feedback = callback.feedback
    stats = curriculum.stats()
    last = feedback.last
    out = {"env_steps": model.num_timesteps, "cpu_s": round(time.process_time() - start, 1),
           "wall_s": round(time.time() - wall, 1), "curriculum_updates": curriculum.num_updates,
           "advances": stats.get("advances"), "phase": stats.get("phase"),
           "restarted_episodes": feedback.restarted_episodes,
           "last_mean_return": None if last is None or not last.episodes.sum()
           else round(float((last.returns * last.episodes).sum() / last.episodes.sum()), 3)}
    print(out)
    return out


if __name__ == "__main__":
    main()
