"""Where the cpu-preset maze trainer spends its time, and what XLA's CPU flags change, per CPU-second.

Issue 15 asked for a change that raises training env steps per CPU-second by >= 1.3x before the long sweep. This
script is the evidence for the answer (none was found): it runs, each in a fresh process pinned to one core (as the
sweep pins its runs) with the given XLA_FLAGS,

- the trainer's rollout and PPO update (median ms of each, steps per CPU-second of both together);
- one epoch's loss gradient, whole and with the LSTM recurrence replaced by a pointwise stand-in, which splits the
  update into the sequential LSTM scan and everything else (conv, input projection, heads, loss);

for the default flags and each variant, side by side. ::

    PYTHONPATH=src python benchmarks/maze_trainer_profile.py [--workers 32] [--updates 8] [--cpu 0]

Measured 2026-12-18 on this project's 2-core Xeon (AVX-512, jax/jaxlib 0.10.2), workers 32 (the sweep's), before the
sweep started: rollout ~21 ms and update ~340-370 ms; ~21k steps per CPU-second; the loss gradient ~78 ms per epoch,
~38 ms of it outside the LSTM. Flag variants ``--xla_cpu_experimental_ynn_fusion_type=`` (YNNPACK fusions off) and
``--xla_cpu_multi_thread_eigen=false`` gave +2-8% on one core (+20% wall on two unpinned threads), within the
run-to-run spread of the alternating runs. Not tried here but measured by hand the same day: scan unrolling (4: no
change, 16: 1.7x slower), the 3x3 convolution as one patch GEMM (no change), packing the LSTM's saved activations
into one array (backward 1.4x slower).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

VARIANTS = {
    "default": "",
    "ynn-off": "--xla_cpu_experimental_ynn_fusion_type=",
    "ynn-off+eigen-1t": "--xla_cpu_experimental_ynn_fusion_type= --xla_cpu_multi_thread_eigen=false",
    "fast-math": "--xla_cpu_enable_fast_math=true",
}

_CHILD = r"""
import json, os, sys, time
import jax, jax.numpy as jnp, numpy as np
import pathcl.agents.networks as networks
from pathcl.agents.ppo import ppo_loss, update as ppo_update
from pathcl.train import maze

workers, updates = int(sys.argv[1]), int(sys.argv[2])
config = maze.TrainConfig.from_preset("cpu", curriculum="dr", seed=0, ppo={"num_workers": workers})
family, network = maze.make_family(config), maze.make_network(config)
rng, key = np.random.default_rng(0), jax.random.key(0)
state = maze.init_train_state(config, network, key)
rollout = maze.make_rollout(network, maze.make_env_params(config), config.ppo)
levels = [family.stack([family.sample_uniform(rng) for _ in range(workers)]) for _ in range(4)]
for _ in range(2):
    traj, stats = rollout(state.params, levels[0], key)
    state, losses = ppo_update(state, traj, key)
jax.block_until_ready(losses)
rt, ut = [], []
c0 = time.process_time()
for i in range(updates):
    t0 = time.perf_counter()
    traj, stats = rollout(state.params, levels[i % 4], key)
    jax.block_until_ready(stats)
    t1 = time.perf_counter()
    state, losses = ppo_update(state, traj, key)
    jax.block_until_ready(losses)
    rt.append(t1 - t0)
    ut.append(time.perf_counter() - t1)
cpu = time.process_time() - c0

def timed(fn, *args, n=5):
    jax.block_until_ready(fn(*args))
    t = time.perf_counter()
    for _ in range(n):
        jax.block_until_ready(fn(*args))
    return (time.perf_counter() - t) / n

grad = jax.jit(jax.value_and_grad(lambda p, mb: ppo_loss(p, state.apply_fn, mb, config.ppo), has_aux=True))
whole = timed(grad, state.params, traj)

def pointwise(gx, keep, c0, h0, w_h):  # same shapes, no recurrence: what the rest of the loss costs
    hs = jnp.tanh(gx[..., : h0.shape[-1]])
    return (c0, hs[-1]), hs

networks.lstm_scan = pointwise
grad_rest = jax.jit(jax.value_and_grad(lambda p, mb: ppo_loss(p, state.apply_fn, mb, config.ppo), has_aux=True))
rest = timed(grad_rest, state.params, traj)
print(json.dumps({"rollout_ms": 1e3 * float(np.median(rt)), "update_ms": 1e3 * float(np.median(ut)),
                  "steps_per_cpu_s": updates * workers * config.ppo.rollout_len / cpu,
                  "grad_epoch_ms": 1e3 * whole, "grad_epoch_without_lstm_ms": 1e3 * rest}))
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--workers", type=int, default=32)
    parser.add_argument("--updates", type=int, default=8)
    parser.add_argument("--cpu", type=int, default=0, help="the core each measurement is pinned to")
    args = parser.parse_args()
    rows = {}
    for name, flags in VARIANTS.items():
        env = {**os.environ, "XLA_FLAGS": flags}
        cmd = [sys.executable, "-c", _CHILD, str(args.workers), str(args.updates)]
        if hasattr(os, "sched_setaffinity"):
            cmd = ["taskset", "-c", str(args.cpu), *cmd]
        out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True).stdout
        rows[name] = json.loads(out.strip().splitlines()[-1])
    base = rows["default"]["steps_per_cpu_s"]
    print(f"maze cpu preset, {args.workers} workers x 256 steps, one core (taskset -c {args.cpu}), load "
          f"{os.getloadavg()[0]:.1f}")
    print(f"{'variant':18s} {'rollout ms':>10s} {'update ms':>10s} {'steps/CPU-s':>12s} {'x default':>9s} "
          f"{'grad/epoch ms':>13s} {'of it outside the LSTM':>22s}")
    for name, r in rows.items():
        print(f"{name:18s} {r['rollout_ms']:10.1f} {r['update_ms']:10.1f} {r['steps_per_cpu_s']:12.0f} "
              f"{r['steps_per_cpu_s'] / base:9.2f} {r['grad_epoch_ms']:13.1f} {r['grad_epoch_without_lstm_ms']:22.1f}")


if __name__ == "__main__":
    main()
