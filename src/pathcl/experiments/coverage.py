"""``pathcl bench curricula``: the simulated-student testbed (:mod:`pathcl.sim`) over all curricula x budgets x seeds.

:func:`coverage_benchmark` runs the grid (in worker processes), :func:`format_coverage_table` and
:func:`plot_coverage` show it (mean +- standard error; a PNG like the paper's conceptual figure, coverage versus
training budget), :func:`add_bench_curricula_arguments` / :func:`bench_curricula_main` are the command.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from pathcl.curricula.base import check_number
from pathcl.sim import (
    CURRICULA,
    DEFAULT_GRAPH,
    DEFAULT_STUDENT,
    SCORES,
    CoverageCurve,
    SimulatedStudent,
    curriculum_hparams,
    make_graph,
    run_coverage,
)

__all__ = ["DEFAULT_BUDGETS", "coverage_benchmark", "format_coverage_table", "plot_coverage",
           "add_bench_curricula_arguments", "bench_curricula_main"]


# ---------------------------------------------------------------------------------------------------
# Benchmark
# ---------------------------------------------------------------------------------------------------
#: Default testbed of ``pathcl bench curricula``: 7 curricula x 5 budgets x 3 seeds, small enough to run in a
#: minute or two (``benchmarks/curricula_coverage.py`` gives its time).
DEFAULT_BUDGETS = (500, 1000, 2000, 3000, 4000)


def _benchmark_task(task: tuple) -> CoverageCurve:
    """One (curriculum, seed) run in a worker process (a top-level function, so it pickles)."""
    name, seed, graph, gparams, sparams, top, batch_size, curve_x, hp = task
    family = make_graph(graph, graph_seed=seed, **gparams)
    student = SimulatedStudent(family, seed=seed, **sparams)
    return run_coverage(name, family, student, top, batch_size, seed, curve_x, **hp)


def coverage_benchmark(
    curricula: Sequence[str] = CURRICULA,
    budgets: Sequence[int] = DEFAULT_BUDGETS,
    seeds: Sequence[int] = (0, 1, 2),
    *,
    graph: str = "layered",
    graph_params: dict[str, Any] | None = None,
    student_params: dict[str, Any] | None = None,
    batch_size: int = 32,
    hparams: dict[str, Any] | None = None,
    curve_points: int = 21,
    out_png: str | None = None,
    verbose: bool = True,
    workers: int = 1,
) -> dict[str, Any]:
    """Coverage versus training budget for several curricula, mean +- standard error over seeds.

    Each seed builds its own graph (``graph_seed = seed``), student (``seed = seed``; fixes ``G``) and
    curriculum (``seed = seed``); all curricula see the same graph and ``G`` for a given seed, so the
    comparison is paired. Each (curriculum, seed) is one run to ``max(budgets)`` with coverage recorded
    at every budget (and at ``curve_points`` evenly spaced points for the plot).

    Args:
        curricula: names (default all seven).
        budgets: training batches at which the table reports coverage.
        seeds: one run per seed (default 0, 1, 2).
        graph: ``"layered"`` or ``"grid"``; graph_params: its keyword arguments (defaults:
            :data:`DEFAULT_GRAPH` for layered, the :class:`BlockGridDAG` defaults for grid).
        student_params: :class:`SimulatedStudent` keywords over :data:`DEFAULT_STUDENT`.
        batch_size: B (default 32).
        hparams: curriculum hyperparameters over the paper's MiniGrid column and :data:`DEFAULT_HPARAMS`
            (:func:`curriculum_hparams`); each curriculum gets the keys it takes, ``None`` means "default".
        out_png: write the coverage-versus-budget figure there (default: no figure).
        verbose: print one line per run to stderr.
        workers: processes for the (curriculum, seed) runs (default 1); results do not depend on it.

    Returns:
        a JSON-safe dict: ``config``, ``budgets``, ``seeds``, ``curve_x`` and per curriculum ``mean``,
        ``se`` (at ``budgets``), ``runs`` (per seed), ``curve_mean``, ``curve_se``, ``switch_update``,
        ``wall_s``, ``curriculum_ms_per_batch``; and ``wall_s`` in total.
    """
    budgets = sorted({check_number("budget", b, low=1, integer=True) for b in budgets})
    if not budgets:
        raise ValueError("budgets must name at least one budget")
    seeds = [check_number("seed", s, low=0, integer=True) for s in seeds]
    if not seeds:
        raise ValueError("seeds must name at least one seed")
    if not curricula:
        raise ValueError("curricula must name at least one curriculum")
    gparams = dict(DEFAULT_GRAPH if graph == "layered" else {}, **(graph_params or {}))
    sparams = dict(DEFAULT_STUDENT, **(student_params or {}))
    hp = {k: v for k, v in (hparams or {}).items() if v is not None}
    top = budgets[-1]
    curve_x = np.unique(np.concatenate((np.linspace(0, top, curve_points).round().astype(np.int64), budgets)))
    at_budget = np.searchsorted(curve_x, budgets)
    workers = check_number("workers", workers, low=1, integer=True)
    t0 = time.perf_counter()
    curves: dict[str, list[CoverageCurve]] = {name: [] for name in curricula}

    def report(run: CoverageCurve, seed: int) -> None:
        curves[run.curriculum].append(run)
        if verbose:
            print(f"  {run.curriculum:<12} seed {seed}: coverage {run.coverage[-1]:.3f} at {top} updates "
                  f"({run.wall_s:.1f} s)", file=sys.stderr)

    if workers == 1:
        for seed in seeds:
            family = make_graph(graph, graph_seed=seed, **gparams)
            student = SimulatedStudent(family, seed=seed, **sparams)
            for name in curricula:
                report(run_coverage(name, family, student, top, batch_size, seed, curve_x,
                                    **curriculum_hparams(name, hp, batch_size=batch_size, updates=top)), seed)
    else:
        from concurrent.futures import ProcessPoolExecutor
        from multiprocessing import get_context

        tasks = [(name, seed, graph, gparams, sparams, top, batch_size, curve_x,
                  curriculum_hparams(name, hp, batch_size=batch_size, updates=top))
                 for seed in seeds for name in curricula]
        # spawn, not fork: a caller (a trainer, a test session) may have JAX's threads running, and forking a
        # multithreaded process can deadlock the children
        with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
            # map keeps the task order, so results (and the per-seed lists) do not depend on scheduling
            for task, run in zip(tasks, pool.map(_benchmark_task, tasks), strict=True):
                report(run, task[1])
    results: dict[str, Any] = {
        "config": {"graph": graph, "graph_params": gparams, "student_params": sparams,
                   "hparams": {name: curriculum_hparams(name, hp, batch_size=batch_size, updates=top)
                               for name in curricula},
                   "batch_size": batch_size, "num_nodes": int(make_graph(graph, **gparams).num_nodes)},
        "budgets": list(budgets),
        "seeds": seeds,
        "curve_x": curve_x.tolist(),
        "curricula": {},
    }
    for name, runs in curves.items():
        cov = np.stack([r.coverage for r in runs])  # (seeds, points)
        mean = cov.mean(axis=0)
        se = cov.std(axis=0, ddof=1) / math.sqrt(len(runs)) if len(runs) > 1 else np.zeros_like(mean)
        batches = sum(r.total_batches for r in runs)
        results["curricula"][name] = {
            "mean": mean[at_budget].tolist(),
            "se": se[at_budget].tolist(),
            "runs": cov[:, at_budget].tolist(),
            "curve_mean": mean.tolist(),
            "curve_se": se.tolist(),
            "switch_update": [r.switch_update for r in runs],
            "wall_s": [round(r.wall_s, 3) for r in runs],
            "curriculum_ms_per_batch": 1e3 * sum(r.curriculum_s for r in runs) / max(batches, 1),
        }
    results["wall_s"] = time.perf_counter() - t0
    if out_png:
        plot_coverage(results, out_png)
    return results


def format_coverage_table(results: dict[str, Any]) -> str:
    """A plain-text table: one row per curriculum, coverage mean +- s.e. at each budget."""
    budgets = results["budgets"]
    cfg = results["config"]
    head = (f"coverage (fraction of {cfg['num_nodes']:,} nodes mastered) vs training batches; "
            f"mean +- s.e. over {len(results['seeds'])} seeds; graph={cfg['graph']}, B={cfg['batch_size']}")
    width = 15
    lines = [head, f"{'curriculum':<12}" + "".join(f"{b:>{width}}" for b in budgets) + "   switch@"]
    for name, row in results["curricula"].items():
        cells = "".join(f"{f'{m:.3f}+-{s:.3f}':>{width}}" for m, s in zip(row["mean"], row["se"], strict=True))
        sw = [s for s in row["switch_update"] if s is not None]
        switch = f"   {np.mean(sw):.0f}" if sw else ""
        lines.append(f"{name:<12}{cells}{switch}")
    return "\n".join(lines)


def plot_coverage(results: dict[str, Any], path: str) -> str:
    """Coverage versus training budget, one line per curriculum with +-1 s.e. bands (the paper's
    conceptual figure, Section 3.4), PATH's mean switch update dashed. Writes a PNG; returns ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = np.asarray(results["curve_x"])
    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=120)
    for name, row in results["curricula"].items():
        mean, se = np.asarray(row["curve_mean"]), np.asarray(row["curve_se"])
        (line,) = ax.plot(x, mean, label=name, lw=2.2 if name == "path" else 1.4)
        ax.fill_between(x, mean - se, mean + se, color=line.get_color(), alpha=0.2, lw=0)
        sw = [s for s in row["switch_update"] if s is not None]
        if name == "path" and sw:
            ax.axvline(float(np.mean(sw)), color=line.get_color(), ls="--", lw=1)
    cfg = results["config"]
    ax.set_xlabel("training budget (PPO updates)")
    ax.set_ylabel("coverage (fraction of nodes mastered)")
    ax.set_title(f"Simulated student, {cfg['graph']} DAG ({cfg['num_nodes']:,} nodes)", fontsize=10)
    ax.set_xlim(0, x[-1])
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


# ---------------------------------------------------------------------------------------------------
# CLI (the lead's cli.py registers ``pathcl bench curricula`` with these two functions)
# ---------------------------------------------------------------------------------------------------
def _int_list(text: str) -> list[int]:
    try:
        return [int(x) for x in text.replace(",", " ").split()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None


def _name_list(text: str) -> list[str]:
    return [x for x in text.replace(",", " ").split() if x]


def add_bench_curricula_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add every testbed parameter of :func:`coverage_benchmark` to ``parser`` (defaults as documented)."""
    g = parser.add_argument_group("run")
    g.add_argument("--curricula", type=_name_list, default=list(CURRICULA),
                   help=f"comma-separated curricula (default: {','.join(CURRICULA)})")
    g.add_argument("--budgets", type=_int_list, default=list(DEFAULT_BUDGETS),
                   help="comma-separated training budgets in PPO updates (default: %(default)s)")
    g.add_argument("--seeds", type=int, default=3, help="number of seeds, 0..N-1 (default: %(default)s)")
    g.add_argument("--seed-offset", type=int, default=0, help="first seed (default: %(default)s)")
    g.add_argument("--batch-size", type=int, default=32, help="levels per batch B (default: %(default)s)")
    g.add_argument("--out", default="runs/bench/curricula_coverage.png",
                   help="PNG of coverage vs budget; '' for none (default: %(default)s)")
    g.add_argument("--json", action="store_true", help="print the results as JSON instead of a table")
    g.add_argument("--quiet", action="store_true", help="no per-run progress lines on stderr")
    g.add_argument("--workers", type=int, default=1,
                   help="processes running (curriculum, seed) pairs in parallel; same results (default: %(default)s)")
    g = parser.add_argument_group("graph")
    g.add_argument("--graph", choices=("layered", "grid"), default="layered", help="graph family (default: layered)")
    g.add_argument("--layers", type=int, default=DEFAULT_GRAPH["layers"], help="layered: layers (default: %(default)s)")
    g.add_argument("--width", type=int, default=DEFAULT_GRAPH["width"],
                   help="layered: nodes per layer (default: %(default)s)")
    g.add_argument("--children", type=int, default=DEFAULT_GRAPH["children"],
                   help="layered: out-degree (default: %(default)s)")
    g.add_argument("--window", type=int, default=DEFAULT_GRAPH["window"],
                   help="layered: children within +-window (default: %(default)s)")
    g.add_argument("--rows", type=int, default=5, help="grid: rows (default: %(default)s)")
    g.add_argument("--cols", type=int, default=5, help="grid: columns (default: %(default)s)")
    g.add_argument("--max-blocks", type=int, default=6, help="grid: blocks of a sink (default: %(default)s)")
    g.add_argument("--easy-blocks", type=int, default=3,
                   help="grid: ACCEL's new levels hold at most this many blocks (default: %(default)s)")
    g.add_argument("--mutate-mode", choices=("neighbour", "successor"), default="neighbour",
                   help="ACCEL edit: undirected neighbour or successor (default: %(default)s)")
    g = parser.add_argument_group("student")
    s = DEFAULT_STUDENT
    g.add_argument("--t", type=int, default=s["t"], help="generalization ball radius (default: %(default)s)")
    g.add_argument("--gen-frac", type=float, default=s["gen_frac"],
                   help="fraction of the t-ball in G(u) (default: %(default)s)")
    g.add_argument("--m-cheap", type=int, default=s["m_cheap"],
                   help="rollouts to master a node with a mastered predecessor (default: %(default)s)")
    g.add_argument("--m-expensive", type=int, default=s["m_expensive"],
                   help="rollouts to master a node without one (default: %(default)s)")
    g.add_argument("--hard-frac", type=float, default=s["hard_frac"],
                   help="fraction of hard nodes (default: %(default)s)")
    g.add_argument("--m-hard", type=int, default=s["m_hard"],
                   help="rollouts to master a hard node with a mastered predecessor (default: %(default)s)")
    g.add_argument("--return-noise", type=float, default=s["return_noise"],
                   help="std of episode return noise (default: %(default)s)")
    g.add_argument("--score-noise", type=float, default=s["score_noise"],
                   help="std of score noise (default: %(default)s)")
    g.add_argument("--partial-return", type=float, default=s["partial_return"],
                   help="return of an unmastered node at progress q is this * q (default: %(default)s)")
    g.add_argument("--episodes", type=int, default=s["episodes"], help="episodes per rollout (default: %(default)s)")
    g.add_argument("--forget-rate", type=float, default=s["forget_rate"],
                   help="per-update forgetting probability of a mastered node (default: %(default)s)")
    g.add_argument("--score", choices=SCORES, default=s["score"], help="regret-score proxy (default: %(default)s)")
    g.add_argument("--value-lr", type=float, default=s["value_lr"],
                   help="pvl: critic step size (default: %(default)s)")
    g.add_argument("--value-init", type=float, default=s["value_init"],
                   help="pvl: critic estimate of unseen nodes (default: their mean return)")
    g = parser.add_argument_group("curricula")
    g.add_argument("--buffer-size", type=int, default=None,
                   help="buffer size N for PLR, ACCEL and PATH (default: the budget rule's for the largest budget)")
    g.add_argument("--eps-es", type=float, default=None, help="PATH early-stop return (default: MiniGrid column, 0.7)")
    g.add_argument("--eps-p", type=int, default=None, help="PATH sampling patience (default: MiniGrid column, 25)")
    g.add_argument("--switch-after", type=int, default=None,
                   help="PATH: terminated paths before the switch, T_switch (default: MiniGrid column, 200)")
    g.add_argument("--switch-check-interval", type=int, default=None,
                   help="PATH: updates between switch checks (default: the budget rule's)")
    g.add_argument("--replay-rate", type=float, default=None,
                   help="replay rate p (default: MiniGrid column, 0.5 PLR, 0.8 PATH and ACCEL)")
    g.add_argument("--temperature", type=float, default=None, help="rank temperature (default: MiniGrid column, 0.3)")
    g.add_argument("--staleness", type=float, default=None,
                   help="staleness coefficient (default: MiniGrid column, 0.3)")
    g.add_argument("--top-k", type=int, default=None, help="PATH:Active top-k (default: MiniGrid column, 8)")
    g.add_argument("--num-edits", type=int, default=None, help="ACCEL edits per child (default: MiniGrid column, 5)")
    g.add_argument("--new-weight", type=float, default=None,
                   help="PATH:Active weight of a new successor entry (default: Algorithm 2's 1)")
    return parser


def bench_curricula_main(args: argparse.Namespace) -> int:
    """Run :func:`coverage_benchmark` from parsed arguments; print a table (or JSON with ``--json``)."""
    if args.seeds < 1:
        raise ValueError(f"--seeds must be >= 1, got {args.seeds}")
    if args.graph == "layered":
        gparams = {"layers": args.layers, "width": args.width, "children": args.children, "window": args.window,
                   "mutate_mode": args.mutate_mode}
    else:
        gparams = {"rows": args.rows, "cols": args.cols, "max_blocks": args.max_blocks,
                   "easy_blocks": args.easy_blocks, "mutate_mode": args.mutate_mode}
    sparams = {"t": args.t, "gen_frac": args.gen_frac, "m_cheap": args.m_cheap, "m_expensive": args.m_expensive,
               "return_noise": args.return_noise, "score_noise": args.score_noise,
               "partial_return": args.partial_return, "episodes": args.episodes,
               "forget_rate": args.forget_rate, "score": args.score, "hard_frac": args.hard_frac,
               "m_hard": args.m_hard, "value_lr": args.value_lr, "value_init": args.value_init}
    hparams = {"buffer_size": args.buffer_size, "eps_es": args.eps_es, "eps_p": args.eps_p,
               "switch_after": args.switch_after, "switch_check_interval": args.switch_check_interval,
               "replay_rate": args.replay_rate, "temperature": args.temperature, "staleness": args.staleness,
               "top_k": args.top_k, "num_edits": args.num_edits, "new_weight": args.new_weight}
    results = coverage_benchmark(
        curricula=args.curricula,
        budgets=args.budgets,
        seeds=range(args.seed_offset, args.seed_offset + args.seeds),
        graph=args.graph,
        graph_params=gparams,
        student_params=sparams,
        batch_size=args.batch_size,
        hparams=hparams,
        out_png=args.out or None,
        verbose=not args.quiet,
        workers=args.workers,
    )
    if args.json:
        print(json.dumps(results))
    else:
        print(format_coverage_table(results))
        print(f"({results['wall_s']:.1f} s)")
    if args.out:
        print(f"wrote {args.out}", file=sys.stderr)
    return 0
