"""BipedalWalker training throughput: raw env steps/s, training steps/s and the PPO update time.

Runs :func:`pathcl.train.bipedal.benchmark` (the same figures as ``pathcl bench bipedal``) for one or more
presets, in one process:

- ``raw_env_steps_per_s``: uniform random actions, no policy, the preset's vector env and worker count;
- ``train_env_steps_per_s``: ``B * T`` steps per rollout (policy sampled in JAX) + PPO update, wall clock;
- ``update_s_32k``: one paper-sized PPO update (5 epochs x 32 minibatches on 16 x 2000 = 32,000 samples). ::

    PYTHONPATH=src python3 benchmarks/bipedal_throughput.py --preset cpu --updates 3
    PYTHONPATH=src python3 benchmarks/bipedal_throughput.py --preset paper --updates 1 --json
    PYTHONPATH=src python3 benchmarks/bipedal_throughput.py --preset cpu --vector async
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
