"""BipedalWalker training throughput: raw env steps/s, training steps/s and the PPO update time.

Runs :func:`pathcl.train.bipedal.benchmark` (the same figures as ``pathcl bench bipedal``) for one or more
presets, in one process:

- ``raw_env_steps_per_s``: uniform random actions, no policy, the preset's vector env and worker count;
- ``train_env_steps_per_s``: ``B * T`` steps per rollout (policy sampled in JAX) + PPO update, wall clock;
- ``update_s_32k``: one paper-sized PPO update (5 epochs x 32 minibatches on 16 x 2000 = 32,000 samples). ::

    PYTHONPATH=src python3 benchmarks/bipedal_throughput.py --preset cpu --updates 3
    PYTHONPATH=src python3 benchmarks/bipedal_throughput.py --preset paper --updates 1 --json
    PYTHONPATH=src python3 benchmarks/bipedal_throughput.py --preset cpu --vector async

Measured 2026-12-15 on this project's 2-core machine, shared with a background job loading both cores, DR levels,
a fresh policy:

- sync against async (``benchmark`` with 256-step rollouts), raw env steps/s / training steps/s: 8 workers sync
  6.6k / 4.2k, async 3.5k / 2.8k; 16 workers sync 6.3k / 4.3k, async 2.5k / 3.1k. Hence sync is the trainer's
  default. Each Box2D step is ~0.15-0.25 ms of one core, so with 16 cores 16 async processes could step many
  times faster than one; no machine with that many cores was at hand to measure it.
- ``--preset cpu`` (8 x 2000, sync): ~3.8 s per update (rollout ~3.7 s at ~4.2k env steps/s including the
  policy, PPO update ~0.15 s); an unloaded machine should take about half. This is the walker's
  ``seconds_per_update`` for ``pathcl sweep --dry-run`` (:class:`pathcl.environments.bipedal.Bipedal`). At that
  rate the cpu-scale sweeps' 200 updates are ~13 min of training per run, and one evaluation at the paper's sizes
  (768 robustness + 2 x 1000 generalization episodes of up to 2000 steps, one process) would cost up to ~12 min
  for a policy that survives the whole horizon; the sweeps' smaller suites (at most ~600 episodes) take ~4 min of
  one core, and a walker ``main`` at cpu scale ~3-4 h on 2 cores (an estimate, not measured end to end;
  ``results/walker-cpu/README.md`` has measured 313-update runs, evaluated once at the paper's sizes: ~35-42 min
  each, ~15 min of it evaluation).
- 16 x 512, a shorter rollout the cpu preset had first: ~1.7 s per update, but a PATH run's completed episodes
  per slot fell from 3.4 to 0.02 within 60 updates (the student learns not to fall and its episodes outlast the
  rollout), so the preset keeps the paper's 2000 steps.
"""

from __future__ import annotations

import argparse
import json
import math

from pathcl.train.bipedal import PRESETS, VECTOR_MODES, benchmark


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", choices=tuple(PRESETS), action="append",
                        help="preset(s) to time (repeatable; default: cpu)")
    parser.add_argument("--updates", type=int, default=2, help="timed updates after one warm-up update")
    parser.add_argument("--vector", choices=VECTOR_MODES, default=None, help="default: the preset's (sync)")
    parser.add_argument("--json", action="store_true", help="one JSON object per preset")
    args = parser.parse_args(argv)
    if args.updates < 1:
        parser.error("--updates must be >= 1")
    overrides = {} if args.vector is None else {"vector": args.vector}
    for preset in args.preset or ["cpu"]:
        figures = benchmark(preset, args.updates, **overrides)
        if args.json:
            print(json.dumps(figures), flush=True)
            continue
        print(f"preset {preset}:")
        for k, v in figures.items():
            print(f"  {k:>22}: {v:.4g}" if isinstance(v, float) and math.isfinite(v) else f"  {k:>22}: {v}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
