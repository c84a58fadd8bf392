"""The pure-JAX Leaper next to C++ Procgen's Leaper (``procgen-gym``), both in Procgen's easy mode.

Usage::

    python benchmarks/leaper_vs_procgen.py [--procgen-python /tmp/procgen-venv/bin/python] [--episodes 2000]
        [--envs 32] [--json]

The C++ half needs ``procgen-gym``, which requires Python 3.13 and stays out of pathcl's dependencies::

    PYENV_VERSION=3.13.0 python -m venv /tmp/procgen-venv && /tmp/procgen-venv/bin/pip install procgen-gym

This script runs itself in that interpreter (``--procgen-worker``, which imports only numpy and
procgen_gym) and prints both halves side by side. Without the venv it reports the JAX half only.

Settings, the same on both sides: ``distribution_mode="easy"`` (W 9, car speeds U[0.03, 0.12), log speeds
U[0.025, 0.075), ``n_road = n_water ~ U{0..3}``), i.e. pathcl's ``"procgen-easy"`` levels, and Procgen's own
Leaper timeout of 500 steps (L:38; pathcl's default is C-Procgen's 1000). Every episode is a fresh level.

Measured:

- raw environment steps/s with ``--envs`` environments and uniform random actions, observations
  included (JAX: one jitted ``lax.scan`` of vmapped ``step``; C++: ``act`` + ``observe`` of the vector env);
- for two fixed policies, uniform random and always up (action 5), the mean and median episode length
  and the success rate (reward 10), each with its standard error, over ``--episodes`` episodes. On the
  C++ side every environment contributes its first ``ceil(episodes / envs)`` episodes, so short
  episodes are not over-represented; the JAX side plays one episode on each of ``episodes`` levels.
  The standard error of the median is a bootstrap (1000 resamples).

A statistic whose two values differ by more than 3 combined standard errors is flagged ``DIFFERS``.

Measured 2026-12-15 on the 2-core CPU machine (procgen-gym 0.1.1, seed 0, 2000 JAX / 2016 C++ episodes):

=========  ==============  ===============  ===============  =====
policy     statistic       JAX              C++ Procgen      z
=========  ==============  ===============  ===============  =====
random     mean length     115.7 +- 2.2     112.9 +- 2.2      0.9
random     median length    87.0 +- 2.3      85.0 +- 2.1      0.6
random     success rate    0.248 +- 0.010   0.248 +- 0.010    0.0
up         mean length     14.64 +- 0.23    14.51 +- 0.22     0.4
up         median length    12.0 +- 0.0      12.0 +- 0.0      0.0
up         success rate    0.337 +- 0.011   0.325 +- 0.010    0.8
=========  ==============  ===============  ===============  =====

The always-up median of 12 steps on both sides is the 6-step hop (12 = 6F for the lane-less levels,
F = 2). The same statistics again on 2026-12-16 (commit da16af7, quiet machine, load average 1.2-1.5): random
mean length 115.7 +- 2.2 vs 110.8 +- 2.2 (z 1.6), median 87 vs 84 (1.0), success 0.248 vs 0.245 (0.2);
up: 14.64 vs 14.51 (0.4), 12 vs 12, 0.337 vs 0.325 (0.8) - every one within 3 s.e. The JAX column is the
same as above to the digit (same levels from the same key); the C++ random-policy column moved by about 1 s.e.
from the 2026-12-15 run with the same seed (112.9 -> 110.8 mean length), which this script does not explain.

Raw steps/s, 32 envs, observations included, median of 5 timed runs of 500 vector steps per side, quiet
2-core machine (nothing else running; load average 1.2-1.5), 2026-12-16, commit da16af7 (the picture drawn
one packed 32-bit colour per pixel, pixel-identical to the reference):

=============================  ===========  ===============  ===========  ===============  ===============
JAX side                       JAX steps/s  C++ (2 threads)  JAX / C++    JAX per CPU s    C++ per CPU s
=============================  ===========  ===============  ===========  ===============  ===============
``--devices 1`` (one device)        74,666           37,206        2.01x           37,974           20,041
``--devices 2`` (16 envs each)     175,538           36,433        4.82x           91,844           19,787
``--devices 2``, again             179,846           37,895        4.75x           92,259           20,273
=============================  ===========  ===============  ===========  ===============  ===============

``--devices 2`` is the default: the C++ vector env spreads its 32 environments over a 2-thread pool, and
XLA runs one scan of small fused loops mostly on one thread, so the JAX side gets the same two cores as two
host devices with 16 environments each. Both settings meet the 2x target on these 2 cores. History, same
machine: before the per-world-row rasteriser (05999bf) JAX / C++ was 0.50-0.79x, after it 0.91-1.04x
(single timings at load ~2-3); the packed colours took one device from ~38k to ~60k steps per CPU second
in an alternating check under load, the same pixels.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

TIMEOUT = 500  # C++ Procgen Leaper's timeout (leaper.cpp L:38)
UP = 5
NUM_ACTIONS = 15
DEFAULT_VENV_PYTHON = "/tmp/procgen-venv/bin/python"


def summarize(lengths, successes, seed: int = 0) -> dict:
    """Mean / median length and success rate with standard errors."""
    lengths = np.asarray(lengths, float)
    successes = np.asarray(successes, float)
    n = len(lengths)
    rng = np.random.default_rng(seed)
    boot = np.median(lengths[rng.integers(n, size=(1000, n))], axis=1)
    p = successes.mean()
    return {
        "episodes": n,
        "mean_length": float(lengths.mean()),
        "mean_length_se": float(lengths.std(ddof=1) / math.sqrt(n)),
        "median_length": float(np.median(lengths)),
        "median_length_se": float(boot.std(ddof=1)),
        "success_rate": float(p),
        "success_rate_se": float(math.sqrt(max(p * (1 - p), 1e-12) / n)),
    }


# --- C++ half (runs under the procgen-gym interpreter) -----------------------------------------------
def procgen_worker(episodes: int, envs: int, bench_steps: int, seed: int, part: str = "all",
                   repeats: int = 5) -> dict:
    from procgen_gym import ProcgenVecEnv

    def make():
        # 2 C++ threads: the same 2 cores the JAX side uses (XLA's CPU thread pool spans all cores)
        threads = min(2, os.cpu_count() or 1)
        return ProcgenVecEnv(
            num_envs=envs, env_name="leaper", distribution_mode="easy", rand_seed=seed, num_threads=threads
        )

    rng = np.random.default_rng(seed)
    out = {}
    if part in ("all", "throughput"):
        env = make()
        env.reset()
        actions = rng.integers(NUM_ACTIONS, size=(bench_steps, envs)).astype(np.int32)
        for a in actions[:20]:  # warm-up
            env.step(a)
        wall, cpu = [], []
        for _ in range(repeats):  # the median of repeated runs, as on the JAX side
            c0, t0 = time.process_time(), time.perf_counter()
            for a in actions:
                env.step(a)
            wall.append(bench_steps * envs / (time.perf_counter() - t0))
            cpu.append(bench_steps * envs / (time.process_time() - c0))  # all threads
        out["raw_env_steps_per_s"] = float(np.median(wall))
        out["raw_env_steps_per_cpu_s"] = float(np.median(cpu))
        env.close()
    if part == "throughput":
        return out

    per_env = -(-episodes // envs)
    for name in ("random", "up"):
        env = make()
        env.reset()
        lengths = [[] for _ in range(envs)]
        succ = [[] for _ in range(envs)]
        cur = np.zeros(envs, int)
        while min(len(x) for x in lengths) < per_env:
            a = rng.integers(NUM_ACTIONS, size=envs) if name == "random" else np.full(envs, UP)
            _, rew, term, trunc, _ = env.step(a.astype(np.int32))
            cur += 1
            for i in np.flatnonzero(term | trunc):
                if len(lengths[i]) < per_env:
                    lengths[i].append(int(cur[i]))
                    succ[i].append(bool(rew[i] > 0))
                cur[i] = 0
        env.close()
        out[name] = summarize(sum(lengths, []), sum(succ, []))
    return out


# --- JAX half --------------------------------------------------------------------------------------
def jax_half(episodes: int, envs: int, bench_steps: int, seed: int, part: str = "all", repeats: int = 5) -> dict:
    import functools

    import jax

    from pathcl.envs.leaper import LeaperParams
    from pathcl.envs.leaper.dataset import sample_levels
    from pathcl.envs.leaper.policies import always_up_action, play_episodes, random_action

    params = LeaperParams(max_episode_steps=TIMEOUT)
    key = jax.random.PRNGKey(seed)
    out = {}

    if part in ("all", "throughput"):
        out["raw_env_steps_per_s"], out["raw_env_steps_per_cpu_s"] = _jax_throughput(params, envs, bench_steps, key,
                                                                                         repeats)
    if part == "throughput":
        return out
    chunk = 500
    for name, policy in (("random", random_action), ("up", always_up_action)):
        play = jax.jit(functools.partial(play_episodes, params, policy=policy))
        lengths, succ = [], []
        for start in range(0, episodes, chunk):
            n = min(chunk, episodes - start)
            k_lv, k_play = jax.random.split(jax.random.fold_in(key, 1000 + start))
            stats = play(sample_levels(k_lv, chunk, "procgen-easy"), key=k_play)
            lengths += np.asarray(stats.length)[:n].tolist()
            succ += np.asarray(stats.success)[:n].tolist()
        out[name] = summarize(lengths, succ)
    return out


def _jax_throughput(params, envs: int, bench_steps: int, key, repeats: int = 5) -> tuple[float, float]:
    """Median steps per wall second and per process CPU second (all threads) over ``repeats`` timed runs of
    ``envs`` vmapped environments with uniform random actions, observations included.

    The environments are split evenly over ``jax.local_device_count()`` XLA host devices (``--devices``),
    one ``pmap`` shard each: XLA's CPU backend runs one scan of small fused loops on one thread, so a single
    device leaves the second core idle while the C++ vector env's thread pool uses both."""
    import jax
    import jax.numpy as jnp

    from pathcl.envs.leaper import reset, step
    from pathcl.envs.leaper.dataset import sample_levels

    devices = jax.local_device_count()
    if envs % devices:
        raise SystemExit(f"--envs ({envs}) must be a multiple of --devices ({devices})")
    per = envs // devices
    levels = sample_levels(key, envs, "procgen-easy")
    _, states = jax.vmap(reset, in_axes=(None, 0))(params, levels)
    states = jax.tree.map(lambda a: a.reshape(devices, per, *a.shape[1:]), states)
    keys = jax.random.split(key, devices)

    @jax.pmap
    def run(states, key):
        def body(carry, k):
            s = carry
            a = jax.random.randint(k, (per,), 0, NUM_ACTIONS)
            obs, s, r, d = jax.vmap(step, in_axes=(None, 0, 0))(params, s, a)
            # every pixel feeds the output, so XLA cannot drop any of the drawing as dead code
            return s, obs.sum(dtype=jnp.int32) + r.sum().astype(jnp.int32)

        return jax.lax.scan(body, states, jax.random.split(key, bench_steps))

    jax.block_until_ready(run(states, keys))  # compile
    steps = bench_steps * envs
    wall, cpu = [], []
    for i in range(repeats):
        k = jax.random.split(jax.random.fold_in(key, i + 1), devices)
        c0, t0 = time.process_time(), time.perf_counter()
        jax.block_until_ready(run(states, k))
        wall.append(steps / (time.perf_counter() - t0))
        cpu.append(steps / (time.process_time() - c0))
    return float(np.median(wall)), float(np.median(cpu))


def compare(a: dict, b: dict) -> list[dict]:
    rows = []
    for policy in ("random", "up"):
        for stat in ("mean_length", "median_length", "success_rate"):
            va, vb = a[policy][stat], b[policy][stat]
            se = math.hypot(a[policy][stat + "_se"], b[policy][stat + "_se"])
            z = (va - vb) / se if se > 0 else 0.0
            rows.append({"policy": policy, "stat": stat, "jax": va, "procgen": vb, "z": z, "agree": abs(z) <= 3})
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "--procgen-python",
        default=DEFAULT_VENV_PYTHON,
        help=f"Python 3.13 with procgen-gym (default {DEFAULT_VENV_PYTHON})",
    )
    parser.add_argument("--episodes", type=int, default=2000, help="episodes per policy and side (default 2000)")
    parser.add_argument("--envs", type=int, default=32, help="parallel environments (default 32)")
    parser.add_argument("--bench-steps", type=int, default=500, help="vector steps timed for steps/s (default 500)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeats", type=int, default=5,
                        help="timed runs per side; the median is reported (default 5)")
    parser.add_argument(
        "--devices",
        type=int,
        default=min(2, os.cpu_count() or 1),
        help="XLA host devices the JAX side splits its environments over, one thread each (default: 2, the C++ "
        "side's threads; 1 = a single device)",
    )
    parser.add_argument(
        "--part",
        choices=("all", "throughput", "stats"),
        default="all",
        help="measure steps/s, the policy statistics, or both (default)",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--procgen-worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)

    if args.devices < 1 or args.repeats < 1:
        parser.error("--devices and --repeats must be >= 1")
    if args.procgen_worker:
        print(json.dumps(procgen_worker(args.episodes, args.envs, args.bench_steps, args.seed, args.part,
                                        args.repeats)))
        return 0

    # before JAX starts (jax_half imports it): the host platform's device count is fixed at start-up
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") +
                               f" --xla_force_host_platform_device_count={args.devices}").strip()
    result = {"settings": vars(args) | {"timeout": TIMEOUT, "distribution": "procgen-easy"}}
    result["jax"] = jax_half(args.episodes, args.envs, args.bench_steps, args.seed, args.part, args.repeats)
    if Path(args.procgen_python).exists():
        cmd = [args.procgen_python, os.path.abspath(__file__), "--procgen-worker", "--part", args.part]
        cmd += ["--episodes", str(args.episodes), "--envs", str(args.envs), "--bench-steps", str(args.bench_steps)]
        cmd += ["--seed", str(args.seed), "--repeats", str(args.repeats)]
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False, env={**os.environ, "PYTHONPATH": ""})
        if proc.returncode != 0:
            print(proc.stderr, file=sys.stderr)
            return 1
        result["procgen"] = json.loads(proc.stdout.strip().splitlines()[-1])
        if args.part != "throughput":
            result["comparison"] = compare(result["jax"], result["procgen"])
        if args.part != "stats":
            result["speedup"] = result["jax"]["raw_env_steps_per_s"] / result["procgen"]["raw_env_steps_per_s"]
    else:
        result["procgen"] = None
        print(
            f"no procgen-gym interpreter at {args.procgen_python}; create it with: PYENV_VERSION=3.13.0 "
            "python -m venv /tmp/procgen-venv && /tmp/procgen-venv/bin/pip install procgen-gym",
            file=sys.stderr,
        )

    if args.json:
        print(json.dumps(result, indent=1))
        return 0
    jax_r, cpp = result["jax"], result["procgen"]
    if args.part != "stats":
        line = f"raw env steps/s ({args.envs} envs, observations included): JAX {jax_r['raw_env_steps_per_s']:.0f}"
        if cpp:
            line += f", C++ Procgen {cpp['raw_env_steps_per_s']:.0f} (JAX / C++ = {result['speedup']:.2f}x)"
        line += f"; per CPU second: JAX {jax_r['raw_env_steps_per_cpu_s']:.0f}"
        if cpp:
            line += f", C++ Procgen {cpp['raw_env_steps_per_cpu_s']:.0f}"
        print(line)
    if args.part != "throughput":
        print(f"{'policy':8s} {'statistic':14s} {'JAX':>18s} {'C++ Procgen':>18s} {'z':>6s}")
        for policy in ("random", "up"):
            for stat in ("mean_length", "median_length", "success_rate"):
                j = jax_r[policy]
                row = f"{policy:8s} {stat:14s} {j[stat]:11.3f} +- {j[stat + '_se']:.3f}"
                if cpp:
                    p = cpp[policy]
                    z = next(r["z"] for r in result["comparison"] if r["policy"] == policy and r["stat"] == stat)
                    row += f" {p[stat]:11.3f} +- {p[stat + '_se']:.3f} {z:6.1f}{'' if abs(z) <= 3 else '  DIFFERS'}"
                print(row)
    return 0


if __name__ == "__main__":
    sys.exit(main())
