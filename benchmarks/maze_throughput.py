"""Maze training throughput: environment steps per second of rollout + PPO update, after compilation.

Runs :func:`pathcl.train.maze.benchmark` (the trainer's own jitted rollout and update on DR levels) for a
preset. With ``--baseline`` it also times, in the same process and interleaved round by round (so that
both see the same machine load), a reference implementation in the style of JaxUED's ``maze_dr.py``:
Flax ``OptimizedLSTMCell`` scanned with a reset per step (input projection inside the time loop, autodiff
through the scan), epochs and minibatches as nested ``lax.scan`` with a per-epoch worker permutation.
Both use the same environment, network sizes and PPO settings, so the ratio isolates the trainer's
implementation choices (hoisted LSTM input projection, custom LSTM VJP, unrolled epochs). ::

    PYTHONPATH=src python3 benchmarks/maze_throughput.py --preset paper --updates 5 --baseline
    PYTHONPATH=src python3 benchmarks/maze_throughput.py --preset cpu --json

Measured 2026-12-15 on this project's shared 2-core Xeon (Sapphire Rapids, other jobs running):

- ``--preset cpu``: 15k-18k env steps/s in the training loop, ~3.5 PPO updates/s. The same day's first
  ``pathcl train maze --preset cpu`` runs, seed 0, mean training return (completed episodes on the sampled
  levels): PATH 0.17 at update 20 -> 0.80 at update 100 (45 s) -> 0.84 at 1800 (8.3 min), the sampled levels
  growing from 0 to 19 blocks; DR 0.09 -> 0.62 at 320 -> 0.71 at 1800 (7.8 min). A uniformly random policy
  scores 0.13 on PATH's empty rooms and 0.12 on DR levels.
- Two cpu-preset runs at once, as a sweep with ``--workers 2`` runs them: 0.32 s per update for each of two
  unpinned runs, 0.17-0.19 s for each of two runs pinned one per core. Hence the sweep's local backend pins each
  run to its own cores (:mod:`pathcl.experiments.sweep.backends`): the PPO update is a sequential LSTM scan that
  XLA's thread pool barely speeds up, and unpinned runs fight over every core. The maze's ``seconds_per_update``
  for ``pathcl sweep --dry-run`` (:class:`pathcl.environments.maze.Maze`, 0.3 s) is the slow end of this range;
  ``results/maze-cpu/main/runs/*/done.json`` hold the wall seconds of a whole cpu-scale sweep's runs.
- One evaluation of a cpu-preset run (both suites at the paper's sizes) inside those sweeps: ~5 s, about as long
  as 15 updates; the sweeps' default ``EVAL_S`` (:mod:`pathcl.experiments.sweep.plan`). The later 5k sweep's
  runs took ~12 s (``results/maze-paper-5k/README.md``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from functools import partial

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
from flax.linen.initializers import orthogonal

from pathcl.agents.networks import categorical_entropy, categorical_log_prob
from pathcl.agents.ppo import create_train_state, gae, slot_stats
from pathcl.train.maze import PRESETS, TrainConfig, benchmark, make_env_params, make_family


class _BaselineNet(nn.Module):
    """JaxUED-style maze actor-critic: same layers, Flax LSTM cell stepped inside ``nn.scan``."""

    lstm: int = 256

    @nn.compact
    def __call__(self, obs, resets, carry):
        img = nn.Conv(16, (3, 3), padding="VALID")(jnp.asarray(obs.image, jnp.float32))
        img = nn.relu(img.reshape(*img.shape[:-3], -1))
        d = nn.Dense(5, kernel_init=orthogonal(np.sqrt(2)))(jax.nn.one_hot(obs.direction, 4))
        x = jnp.concatenate([img, d], axis=-1)

        class _Reset(nn.Module):
            features: int

            @nn.compact
            def __call__(self, carry, inp):
                x, reset = inp
                cell = nn.OptimizedLSTMCell(self.features)
                zeros = cell.initialize_carry(jax.random.key(0), x.shape)
                carry = jax.tree.map(lambda z, c: jnp.where(reset[:, None], z, c), zeros, carry)
                return cell(carry, x)

        scan = nn.scan(_Reset, variable_broadcast="params", split_rngs={"params": False}, in_axes=0, out_axes=0)
        carry, h = scan(self.lstm)(carry, (x, resets))
        a = nn.relu(nn.Dense(32, kernel_init=orthogonal(2))(h))
        logits = nn.Dense(3, kernel_init=orthogonal(0.01))(a)
        v = nn.relu(nn.Dense(32, kernel_init=orthogonal(2))(h))
        value = nn.Dense(1, kernel_init=orthogonal(1.0))(v)[..., 0]
        return carry, logits, value

    def initial_carry(self, b):
        z = jnp.zeros((b, self.lstm))
        return (z, z)


def _baseline_update(train_state, batch, rng, ppo):
    obs, actions, log_probs, values, resets, advantages, targets, carry0 = batch

    def loss_fn(params, mb):
        o, a, lp_old, v_old, rs, adv, tgt, c0 = mb
        _, logits, v = train_state.apply_fn(params, o, rs, c0)
        lp = categorical_log_prob(logits, a)
        ent = categorical_entropy(logits).mean()
        ratio = jnp.exp(lp - lp_old)
        adv = (adv - adv.mean()) / (adv.std() + 1e-5)
        pl = -jnp.minimum(ratio * adv, jnp.clip(ratio, 1 - ppo.clip_eps, 1 + ppo.clip_eps) * adv).mean()
        vc = v_old + jnp.clip(v - v_old, -ppo.clip_eps, ppo.clip_eps)
        vl = 0.5 * jnp.maximum((v - tgt) ** 2, (vc - tgt) ** 2).mean()
        return pl + ppo.value_coef * vl - ppo.entropy_coef * ent

    def epoch(carry, _):
        key, state = carry
        key, sub = jax.random.split(key)
        perm = jax.random.permutation(sub, ppo.num_workers)
        split = lambda x, axis: jnp.take(x, perm, axis=axis).reshape(  # noqa: E731
            *x.shape[:axis], ppo.minibatches, -1, *x.shape[axis + 1:])
        seq = jax.tree.map(lambda x: jnp.moveaxis(split(x, 1), 1, 0), (obs, actions, log_probs, values, resets,
                                                                     advantages, targets))
        c = jax.tree.map(lambda x: split(x, 0), carry0)

        def mb_step(state, mb):
            grads = jax.grad(loss_fn)(state.params, (*mb[0], mb[1]))
            return state.apply_gradients(grads=grads), None

        state, _ = jax.lax.scan(mb_step, state, (seq, c))
        return (key, state), None

    (_, train_state), _ = jax.lax.scan(epoch, (rng, train_state), None, ppo.epochs)
    return train_state


def _baseline(config: TrainConfig, seed: int = 0):
    """Build the JaxUED-style rollout and update; returns (one_round, compile_s)."""
    from pathcl.envs.maze import MazeObs, reset, step

    ppo, env_params, family = config.ppo, make_env_params(config), make_family(config)
    net = _BaselineNet(config.network.lstm_features)
    b, num_t = ppo.num_workers, ppo.rollout_len
    obs0 = MazeObs(jnp.zeros((1, b, 5, 5, 3), jnp.uint8), jnp.zeros((1, b), jnp.int32))
    params = net.init(jax.random.key(seed), obs0, jnp.ones((1, b), bool), net.initial_carry(b))
    state = create_train_state(net.apply, params, ppo)

    @jax.jit
    def rollout(params, levels, key):
        obs, env = jax.vmap(reset, (None, 0))(env_params, levels)

        def body(c, k):
            obs, env, carry, rs = c
            carry, logits, v = net.apply(params, jax.tree.map(lambda x: x[None], obs), rs[None], carry)
            a = jax.random.categorical(k, logits[0])
            nobs, env, r, d = jax.vmap(step, (None, 0, 0))(env_params, env, a)
            return (nobs, env, carry, d), (obs, a, categorical_log_prob(logits[0], a), v[0], r, d, rs)

        carry0 = net.initial_carry(b)
        (obs_t, _, carry_t, rs_t), tr = jax.lax.scan(body, (obs, env, carry0, jnp.ones(b, bool)),
                                                     jax.random.split(key, num_t))
        _, _, last = net.apply(params, jax.tree.map(lambda x: x[None], obs_t), rs_t[None], carry_t)
        o, a, lp, v, r, d, rs = tr
        adv, tgt = gae(r, v, d, last[0], ppo.gamma, ppo.gae_lambda)
        return (o, a, lp, v, rs, adv, tgt, carry0), slot_stats(r, d, adv)

    update = jax.jit(partial(_baseline_update, ppo=ppo))
    rng = np.random.default_rng(seed)
    key = jax.random.key(seed)

    def one_round(i):
        lv = family.stack([family.sample_uniform(rng) for _ in range(b)])
        nonlocal state
        t0 = time.perf_counter()
        batch, stats = rollout(state.params, lv, jax.random.fold_in(key, i))
        jax.block_until_ready(stats)
        t1 = time.perf_counter()
        state = update(state, batch, key)
        jax.block_until_ready(state.params)
        return t1 - t0, time.perf_counter() - t1

    t0 = time.perf_counter()
    one_round(10**6)  # warm-up: compiles both functions
    return one_round, time.perf_counter() - t0


def run(preset: str, updates: int, baseline: bool, rounds: int) -> dict:
    """``rounds`` alternating measurements of pathcl (and the baseline): medians over all of them."""
    config = TrainConfig.from_preset(preset, curriculum="dr")
    steps = config.ppo.num_workers * config.ppo.rollout_len
    ours = [benchmark(preset, updates)]
    base_round, base_compile = _baseline(config) if baseline else (None, None)
    base_times: list[tuple[float, float]] = []
    for r in range(rounds):
        if r:
            ours.append(benchmark(preset, updates))
        if base_round is not None:
            base_times += [base_round(r * updates + i) for i in range(updates)]
    out = dict(ours[0])
    out["rounds"] = rounds
    out["rollout_s"] = float(np.median([o["rollout_s"] for o in ours]))
    out["update_s"] = float(np.median([o["update_s"] for o in ours]))
    out["env_steps_per_s"] = float(np.median([o["env_steps_per_s"] for o in ours]))
    out["env_steps_per_s_best"] = float(np.max([o["env_steps_per_s_best"] for o in ours]))
    if base_times:
        tot = [a + u for a, u in base_times]
        out["baseline"] = {
            "style": "JaxUED maze_dr (Flax OptimizedLSTMCell in nn.scan, scanned epochs/minibatches)",
            "compile_s": base_compile,
            "rollout_s": float(np.median([a for a, _ in base_times])),
            "update_s": float(np.median([u for _, u in base_times])),
            "env_steps_per_s": steps / float(np.median(tot)),
            "env_steps_per_s_best": steps / float(np.min(tot)),
        }
        out["speedup_vs_baseline"] = out["env_steps_per_s"] / out["baseline"]["env_steps_per_s"]
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", choices=sorted(PRESETS), default="paper")
    parser.add_argument("--updates", type=int, default=5, help="timed updates per round (after compilation)")
    parser.add_argument("--rounds", type=int, default=1, help="alternating measurement rounds")
    parser.add_argument("--baseline", action="store_true", help="also time a JaxUED-style implementation")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    if args.updates < 1 or args.rounds < 1:
        print("error: --updates and --rounds must be >= 1", file=sys.stderr)
        return 2
    out = run(args.preset, args.updates, args.baseline, args.rounds)
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(f"preset {out['preset']} on {out['device']}: B={out['num_workers']} T={out['rollout_len']} "
              f"LSTM {out['lstm_features']}, {out['steps_per_update']} env steps per PPO update")
        print(f"  pathcl:   {out['env_steps_per_s']:8.0f} env steps/s (best {out['env_steps_per_s_best']:.0f}); "
              f"rollout {out['rollout_s']:.3f} s + update {out['update_s']:.3f} s; compile {out['compile_s']:.1f} s")
        if "baseline" in out:
            b = out["baseline"]
            print(f"  baseline: {b['env_steps_per_s']:8.0f} env steps/s (best {b['env_steps_per_s_best']:.0f}); "
                  f"rollout {b['rollout_s']:.3f} s + update {b['update_s']:.3f} s; compile {b['compile_s']:.1f} s")
            print(f"  speed-up: {out['speedup_vs_baseline']:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
