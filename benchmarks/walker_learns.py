"""Does the walker student learn? The cpu trainer with DR over one terrain, against RL Zoo's PPO.

Run (resumable: run the same command again after Ctrl-C or a kill; it continues from the last checkpoint)::

    python benchmarks/walker_learns.py --out runs/walker-learns          # 5M env steps, seed 0
    python benchmarks/walker_learns.py --out runs/walker-learns --json   # also print the figures as JSON
    python benchmarks/walker_learns.py --out runs/wl-b --set ppo.epochs=10 --set ppo.minibatches=64

What it runs: ``pathcl.train.bipedal`` with the ``cpu`` preset (8 workers x 2000 steps = 16,000 env steps per
PPO update; the rest of Table ``tab:hyperparams``' BipedalWalker column) and ``curriculum="dr"`` with
``walker.dr_params`` set, so every level is the same terrain with a fresh seed. The default terrain is
``(1, 0, 0, 0, 0, 0, 0, 1)``: roughness 1 is Gymnasium's ``BipedalWalker-v3`` grass, no pits, stumps or stairs
- the level of this family closest to the env RL Zoo reports on (``--dr-params 0 0 0 0 0 0 0 1`` is the
flat floor, every parameter at its minimum). The run stops after ``--env-steps`` environment steps (rounded up
to whole PPO updates).

Printed: the learning curve (training episodes' mean raw return, the figure ``metrics.jsonl`` logs as
``mean_return``, every ~0.5M steps) and, every ``--eval-every`` updates and at the end, deterministic
(mean-action) returns on ``--eval-episodes`` fixed seeds of the training terrain and of Gymnasium's own
``BipedalWalker-v3`` (1600-step limit, as registered), beside RL Zoo's reference: PPO on BipedalWalker-v3,
213 +- 129 at 5M steps (rl-baselines3-zoo benchmark table, one run; its settings: 32 envs x 2048 steps,
observation and reward normalization, gamma 0.999, GAE 0.95, 10 epochs, lr 2.5e-4). Ours keep the paper's
(dcd's) settings: gamma 0.99, GAE 0.9, 5 epochs, lr 3e-4, reward normalization only.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

RL_ZOO = {"algo": "PPO", "env": "BipedalWalker-v3", "env_steps": 5_000_000, "mean": 213.0, "std": 129.0}
V3_LIKE = (1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)


def _evaluate(params, dr_params, episodes: int, hidden) -> dict:
    from pathcl.envs.bipedal import WalkerLevel
    from pathcl.envs.bipedal.suites import BASIC_ID, EvalTerrain
    from pathcl.evaluate.bipedal import mlp_mean_policy, play_episodes

    policy = mlp_mean_policy(params, hidden=hidden)
    # Seeds 10_000+ are never drawn by name elsewhere; the training draws seeds from [0, 2**31) at random.
    own = [WalkerLevel(dr_params, 10_000 + i) for i in range(episodes)]
    basic = [EvalTerrain("check", "Basic", i, BASIC_ID, 10_000 + i) for i in range(episodes)]
    res_own = play_episodes(policy, own)
    res_basic = play_episodes(policy, basic)
    return {
        "train_terrain_mean_return": float(np.mean(res_own["returns"])),
        "train_terrain_returns": [round(float(r), 2) for r in res_own["returns"]],
        "bipedalwalker_v3_mean_return": float(np.mean(res_basic["returns"])),
        "bipedalwalker_v3_returns": [round(float(r), 2) for r in res_basic["returns"]],
        # >= 230: the paper's "solved" (Appendix B.2); Gymnasium calls v3 solved at a 300 average
        "train_terrain_solved_rate": float(np.mean(res_own["returns"] >= 230.0)),
        "bipedalwalker_v3_solved_rate": float(np.mean(res_basic["returns"] >= 230.0)),
    }


def _curve(out: Path, every: int) -> list[dict]:
    rows = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines() if line.strip()]
    curve, next_mark = [], every
    for row in rows:
        if row["env_steps"] >= next_mark or row is rows[-1]:
            curve.append({"env_steps": row["env_steps"], "update": row["update"],
                          "mean_return": row["mean_return"], "solved_rate": row["solved_rate"]})
            while next_mark <= row["env_steps"]:
                next_mark += every
    return curve


def _plot(out: Path, evals: list[Path], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines() if line.strip()]
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    ax.plot([r["env_steps"] / 1e6 for r in rows], [r["mean_return"] for r in rows], label="training episodes (mean)")
    steps_per_update = rows[-1]["env_steps"] / rows[-1]["update"]
    data = [(int(p.stem.split("_")[1]), json.loads(p.read_text())) for p in evals]
    ax.plot([u * steps_per_update / 1e6 for u, _ in data], [d["bipedalwalker_v3_mean_return"] for _, d in data],
            "o-", label="deterministic, BipedalWalker-v3")
    ax.errorbar([RL_ZOO["env_steps"] / 1e6], [RL_ZOO["mean"]], yerr=[RL_ZOO["std"]], fmt="s", color="k",
                capsize=4, label="RL Zoo PPO at 5M (one run, +- std)")
    ax.axhline(230, color="grey", lw=0.8, ls="--", label="solved (230, Appendix B.2)")
    ax.set_xlabel("environment steps (M)")
    ax.set_ylabel("return")
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title("pathcl walker student (cpu preset), DR on one terrain", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", required=True, type=Path, help="run directory (resumed if it holds a run)")
    parser.add_argument("--env-steps", type=int, default=5_000_000, help="training budget, default 5M")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--dr-params", type=float, nargs=8, default=V3_LIKE, metavar="P",
                        help="the one terrain's 8 parameters (default: BipedalWalker-v3's grass, no obstacles)")
    parser.add_argument("--eval-every", type=int, default=50, help="PPO updates between evaluations, 50")
    parser.add_argument("--eval-episodes", type=int, default=16, help="episodes per evaluated env, 16")
    parser.add_argument("--set", action="append", default=[], metavar="SUB.FIELD=VALUE",
                        help="override a sub-config field of the cpu preset, e.g. --set ppo.epochs=10 (JSON values)")
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--report-only", action="store_true",
                        help="print (and plot) what --out holds, without training further")
    parser.add_argument("--plot", type=Path, default=None, help="write the learning curve to this PNG")
    args = parser.parse_args(argv)
    from pathcl.commands import parse_overrides

    overrides: dict[str, dict] = {}
    try:
        pairs = parse_overrides(args.set)  # the CLI's --set parser (JSON values)
    except ValueError as error:
        print(f"walker_learns: {error}", file=sys.stderr)
        return 2
    for key, value in pairs.items():
        head, dot, name = key.partition(".")
        if not dot or head not in ("ppo", "network"):
            print(f"walker_learns: --set expects ppo.FIELD=VALUE or network.FIELD=VALUE, got {key!r}", file=sys.stderr)
            return 2
        overrides.setdefault(head, {})[name] = value

    from pathcl.train import bipedal

    try:
        base = bipedal.TrainConfig.from_preset("cpu", **overrides)
        steps_per_update = base.ppo.num_workers * base.ppo.rollout_len
        updates = math.ceil(args.env_steps / steps_per_update)
        config = bipedal.TrainConfig.from_preset(
            "cpu", env="bipedal", curriculum="dr", seed=args.seed, updates=updates, eval_interval=args.eval_every,
            walker={"dr_params": tuple(args.dr_params)}, **overrides,
        )
    except (TypeError, ValueError) as error:
        print(f"walker_learns: {error}", file=sys.stderr)
        return 2
    hidden = tuple(config.network.hidden)
    dr_params = config.walker.dr_params

    def evaluate_fn(params):
        return _evaluate(params, dr_params, args.eval_episodes, hidden)

    resume = (args.out / "config.json").exists()
    start = time.perf_counter()
    if args.report_only:
        if not (args.out / "metrics.jsonl").exists():
            print(f"walker_learns: {args.out} holds no run (no metrics.jsonl)", file=sys.stderr)
            return 2
    else:
        try:
            bipedal.train(config, args.out, resume=resume, evaluate_fn=evaluate_fn)
        except KeyboardInterrupt:
            print("walker_learns: interrupted; run the same command again to resume", file=sys.stderr)
            return 130
    wall = time.perf_counter() - start

    curve = _curve(args.out, every=500_000)
    evals = sorted(args.out.glob("eval/update_*.json"), key=lambda p: int(p.stem.split("_")[1]))
    final = json.loads(evals[-1].read_text()) if evals else {}
    print(f"walker_learns: DR over one terrain {list(dr_params)}, cpu preset, seed {args.seed}, "
          f"{updates} updates x {steps_per_update} = {updates * steps_per_update:,} env steps "
          f"(this call {wall / 60:.1f} min)")
    print(f"{'env steps':>10} {'update':>6} {'train mean return':>18} {'solved (>=230)':>14}")
    for row in curve:
        print(f"{row['env_steps']:>10,} {row['update']:>6} {row['mean_return']:>18.1f} {row['solved_rate']:>14.2f}")
    print(f"{'update':>6} {'eval: train terrain':>20} {'eval: BipedalWalker-v3':>23}")
    for path in evals:
        data = json.loads(path.read_text())
        print(f"{int(path.stem.split('_')[1]):>6} {data['train_terrain_mean_return']:>20.1f} "
              f"{data['bipedalwalker_v3_mean_return']:>23.1f}")
    print(f"RL Zoo PPO, BipedalWalker-v3 at 5M steps: {RL_ZOO['mean']:.0f} +- {RL_ZOO['std']:.0f} (one run)")
    if args.plot is not None:
        _plot(args.out, evals, args.plot)
    if args.json:
        print(json.dumps({"dr_params": list(dr_params), "seed": args.seed, "updates": updates,
                          "env_steps": updates * steps_per_update, "curve": curve, "final_eval": final,
                          "rl_zoo": RL_ZOO}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
