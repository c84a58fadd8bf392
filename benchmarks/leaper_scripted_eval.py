"""The scripted Leaper evaluation (``pathcl eval --env leaper --policy scripted``), old path against new, in one run.

Usage::

    PYTHONPATH=src python benchmarks/leaper_scripted_eval.py [--levels 8] [--all] [--new-only] [--json]

Both paths play one episode of the scripted planner (depth 4: 256 candidates of 24 steps) on each level of a
subset of the evaluation's 400 levels (300 training + 100 test, ``run_suites``' order; ``--levels N`` evenly
spaced ones, default 8; ``--all``: all 400), at the default time limit of 1000 steps, and must give identical
per-level success, return and length (checked; the script exits 1 otherwise):

- **old**: :func:`pathcl.evaluate.leaper.play`'s per-step pool with
  :func:`~pathcl.envs.leaper.policies.planner_action_reference` (``scripted_policy(reference=True)``): one slot
  per level, and every pool step runs the planner in every slot, mid-hop and finished slots included, each
  candidate simulated on its own with its own spawn draws (6,144 transitions and draws per call);
- **new**: :func:`pathcl.evaluate.leaper.play_planner_levels` (``scripted_policy()``): the planner only when the
  frog is at rest, on the candidates' prefix tree (3,876 transitions), the 24 steps' spawn draws made once, and
  the levels played in turn by one slot (no slot runs the planner for a finished episode).

For each path: compile seconds (the first call of its jitted chunk, run for zero steps), run seconds (the whole
``play``, compiled), run seconds per level, and the projected total of the 400-level evaluation, all as wall
and CPU (user + system of this process) seconds. Projections: the old pool holds all 400 levels at once, so it
runs as many pool steps as the longest of the 400 episodes (:data:`SUITE_LONGEST`), each costing 400 planner
calls: compile + (run / (levels x longest of the subset)) x 400 x :data:`SUITE_LONGEST`; the new path's cost
follows the planner calls, which follow the episodes' steps: compile + (run / steps of the subset) x
:data:`SUITE_STEPS`. With ``--all`` the run is the whole evaluation and "projected" is the measurement.

Measured 2026-12-25 (commit 11c1283) on the 2-core AMD EPYC VM, both cores taken by two training runs, this
script at ``nice -n 19``; default subset, levels [0, 57, 114, 171, 228, 285, 342, 399] of the 400 (640 steps,
longest 192, all solved, per-level results identical). Load average ~2.2 (the two runs only)::

    path  clock  compile s      run s  run s/level  400 levels s
    new   wall        26.6        3.6         0.45           173
    new   cpu         13.1        1.7         0.22            84
    old   wall        20.0       25.0         3.13          3678
    old   cpu          9.9       12.5         1.56          1829
    old / new, projected total, wall: 21.3x
    old / new, projected total, cpu: 21.8x

The whole evaluation, ``nice -n 19 pathcl eval --env leaper --policy scripted --json`` at the same load: 172.8 s
wall, 82.9 s CPU (80.9 user + 1.9 system), its first line at 4.0 s, the first progress line (compiled) at 46 s;
solved rate 0.99 on both parts, 26,207 steps in all, per-level results identical to the old path's where both
ran. The old path's 8.5 CPU ms per slot-step (12.5 s / (8 x 192)) times the 400 x 561 slot-steps of the whole
pool make its ~1,830 CPU s (an hour of wall time). An earlier run of the default subset with other jobs on the
machine as well (load average 8-11) took 17.3 + 2.2 CPU s (new) and 13.2 + 13.0 CPU s (old), projected 106 and
1,919 CPU s, but 2,748 and 43,652 s of wall time: at that load a niced process gets 4-7% of the CPU.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from pathcl.envs.leaper import LeaperParams, paper_dataset
from pathcl.evaluate import leaper as L

SUITE_LEVELS = 400
#: the longest and the total steps of the 400 episodes (success 0.99), measured with both paths' results
SUITE_LONGEST = 561
SUITE_STEPS = 26207


def _suite_levels() -> list:
    data = paper_dataset()
    return list(data.train[:300]) + list(data.test[:100])


class _Clock:
    def __enter__(self):
        self.wall, self.cpu = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc):
        self.wall, self.cpu = time.perf_counter() - self.wall, time.process_time() - self.cpu


def _measure(name: str, levels: list, env_params: LeaperParams) -> dict:
    """Compile, then the whole ``play`` (one episode per level), of path ``name`` (``old`` or ``new``)."""
    n = len(levels)
    arrays = L._stacked(tuple(levels))
    idx = jnp.arange(n, dtype=jnp.int32)
    zero = jnp.asarray(0, jnp.int32)
    if name == "old":
        policy = L.scripted_policy(env_params, reference=True)
        carry = L._play_start(arrays, idx, jax.random.PRNGKey(0), min(L.DEFAULT_SLOTS, n))
        with _Clock() as compile_clock:
            jax.block_until_ready(L._play_chunk(policy.act, policy.params, arrays, idx, jnp.ones(n, bool), carry,
                                                env_params, False, zero))
    else:
        policy = L.scripted_policy(env_params)
        carry = L._play_start(arrays, idx, jax.random.PRNGKey(0), min(L.PLANNER_SLOTS, n))
        with _Clock() as compile_clock:
            jax.block_until_ready(L._planner_chunk(arrays, carry, env_params, 4, zero))
    with _Clock() as run_clock:
        res = L.play(policy, levels, 1)
    lengths = res["lengths"][:, 0]
    out = {"path": name, "levels": n, "steps": int(lengths.sum()), "longest": int(lengths.max()),
           "success": res["success"][:, 0].tolist(), "returns": res["returns"][:, 0].tolist(),
           "lengths": lengths.tolist()}
    for unit in ("wall", "cpu"):
        comp, run = getattr(compile_clock, unit), getattr(run_clock, unit)
        if n == SUITE_LEVELS:
            total = comp + run
        elif name == "old":
            total = comp + run / (n * out["longest"]) * SUITE_LEVELS * SUITE_LONGEST
        else:
            total = comp + run / out["steps"] * SUITE_STEPS
        out[unit] = {"compile_s": comp, "run_s": run, "run_s_per_level": run / n, "projected_total_s": total}
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--levels", type=int, default=8, help="evenly spaced levels of the 400 (default 8)")
    parser.add_argument("--all", action="store_true", help="all 400 levels (the old path takes hours)")
    parser.add_argument("--new-only", action="store_true", help="time the new path only")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    suite = _suite_levels()
    n = SUITE_LEVELS if args.all else max(1, min(args.levels, SUITE_LEVELS))
    pick = np.linspace(0, SUITE_LEVELS - 1, n).round().astype(int)
    levels = [suite[i] for i in pick]
    env_params = LeaperParams()
    print(f"scripted Leaper evaluation, {n} of the {SUITE_LEVELS} levels, 1 episode each, time limit "
          f"{env_params.max_episode_steps} steps", file=sys.stderr, flush=True)
    results = [_measure(name, levels, env_params) for name in (("new",) if args.new_only else ("new", "old"))]
    same = all(r[k] == results[0][k] for r in results for k in ("success", "returns", "lengths"))
    if args.json:
        print(json.dumps({"levels": pick.tolist(), "identical": same, "results": results}, indent=1))
    else:
        print(f"levels (of the 400): {pick.tolist()}; steps {results[0]['steps']}, longest {results[0]['longest']}, "
              f"solved {np.mean(results[0]['success']):.3f}; per-level results identical: {same}")
        print(f"{'path':<5} {'clock':<5} {'compile s':>10} {'run s':>10} {'run s/level':>12} "
              f"{'400 levels s':>13}")
        for r in results:
            for unit in ("wall", "cpu"):
                m = r[unit]
                print(f"{r['path']:<5} {unit:<5} {m['compile_s']:>10.1f} {m['run_s']:>10.1f} "
                      f"{m['run_s_per_level']:>12.2f} {m['projected_total_s']:>13.0f}")
        if len(results) == 2:
            for unit in ("wall", "cpu"):
                print(f"old / new, projected total, {unit}: "
                      f"{results[1][unit]['projected_total_s'] / results[0][unit]['projected_total_s']:.1f}x")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
