"""Curriculum overhead: wall-clock milliseconds of one ``sample()`` + ``update()`` (numpy only).

A curriculum runs once per PPO update, between rollouts; its cost should be negligible next to a rollout
(MiniGrid: 32 workers x 256 steps). :func:`measure_overhead` times each curriculum at the paper's MiniGrid
scale (buffer N = 4000, B = 32; Table 7) with random feedback - returns uniform in [0, 1] (so about 30%
of slots meet the early-stop threshold 0.7: many mastered entries per batch, and PATH appends B successors on
nearly every update), scores uniform in [0, 1], one episode per slot. Two level families
(:data:`OVERHEAD_FAMILIES`; ``pathcl bench overhead`` prints a table for each in one run):

- ``"layered"``: :class:`pathcl.sim.LayeredDAG` (10^5 nodes, numpy-backed, successor and mutate calls ~1 us), so
  the numbers are the curricula's own cost;
- ``"explicit"``: an :class:`pathcl.dag.ExplicitDAG` of 40,000 int nodes (:func:`explicit_overhead_dag`: 20
  layers x 2000 nodes, 3 edges from each node to the next layer) - the user-facing family of the README, so the
  numbers include its per-node Python methods.

PATH is measured in both phases: ``"path-random"`` (the random phase, forever), ``"path-active"`` (the
active phase from the start) and ``"path"`` after forcing the switch (``switch_after=0``,
``switch_check_interval=1``: the active phase on a buffer left by the random phase).

Each curriculum is first warmed up until its buffer is in steady state (PLR-family buffers full,
``warmup`` batches at least), then ``repeats`` consecutive sample + update pairs are timed one by one
with ``time.perf_counter``; the median and 90th percentile are reported.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from pathcl.curricula import NAMES, hyperparameters, make_curriculum, paper_hparams

__all__ = ["OVERHEAD_CURRICULA", "OVERHEAD_FAMILIES", "explicit_overhead_dag", "overhead_family", "measure_overhead",
           "format_overhead_table", "add_bench_overhead_arguments", "bench_overhead_main"]

#: What ``pathcl bench overhead`` measures by default: every curriculum, PATH in both phases.
OVERHEAD_CURRICULA = NAMES

#: The level families ``pathcl bench overhead`` times the curricula on (module docstring): name -> description.
OVERHEAD_FAMILIES = {
    "layered": "pathcl.sim.LayeredDAG, 10^5 nodes",
    "explicit": "ExplicitDAG, 40k int nodes (20 layers x 2000, 3 edges each to the next layer)",
}


def explicit_overhead_dag(layers: int = 20, width: int = 2000, children: int = 3, seed: int = 0):
    """An :class:`~pathcl.dag.ExplicitDAG` of ``layers * width`` int nodes (``layer * width + index``).

    Every node of a non-final layer has ``children`` distinct children drawn uniformly from the next layer; a
    node of a later layer that got no parent gets one edge from a uniform node of the layer before, so the
    sources are exactly layer 0 and the sinks exactly the last layer. Defaults: 20 x 2000 = 40,000 nodes,
    about 114,000 edges; ``seed`` fixes the graph. Built with numpy, then ``ExplicitDAG(edges)`` (~0.5 s).
    """
    from pathcl.dag import ExplicitDAG

    if layers < 2 or width < children or children < 1:
        raise ValueError(f"need layers >= 2 and 1 <= children <= width, got {layers}, {width}, {children}")
    rng = np.random.default_rng([seed, 0xE7])
    n_par = (layers - 1) * width
    kids = rng.integers(0, width, size=(n_par, children))
    while True:  # redraw the rows with a repeated child until every row is distinct
        ordered = np.sort(kids, axis=1)
        dup = np.flatnonzero((ordered[:, 1:] == ordered[:, :-1]).any(axis=1))
        if dup.size == 0:
            break
        kids[dup] = rng.integers(0, width, size=(dup.size, children))
    parents = np.arange(n_par)
    src = np.repeat(parents, children)
    dst = (((parents // width + 1) * width)[:, None] + kids).reshape(-1)
    orphans = np.setdiff1d(np.arange(width, layers * width), dst)
    src = np.concatenate([src, (orphans // width - 1) * width + rng.integers(0, width, size=orphans.size)])
    dst = np.concatenate([dst, orphans])
    return ExplicitDAG(zip(src.tolist(), dst.tolist(), strict=True))


def overhead_family(name: str):
    """The level family ``name`` of :data:`OVERHEAD_FAMILIES`."""
    if name == "layered":
        from pathcl.sim import LayeredDAG

        return LayeredDAG()
    if name == "explicit":
        return explicit_overhead_dag()
    raise ValueError(f"unknown overhead family {name!r}; choose one of {', '.join(OVERHEAD_FAMILIES)}")


def _make(name: str, family: Any, buffer_size: int, batch_size: int, seed: int):
    allowed = hyperparameters(name)
    hp = {k: v for k, v in paper_hparams("minigrid", name).items() if k in allowed}
    if "buffer_size" in allowed:
        hp["buffer_size"] = buffer_size
    if name == "path":  # force the switch at the first check: measure PATH's active phase
        hp.update(switch_after=0, switch_check_interval=1)
    return make_curriculum(name, family, batch_size=batch_size, seed=seed, **hp)


def _feedback(rng: np.random.Generator, b: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return rng.random(b), rng.random(b), np.ones(b, dtype=np.int64)


def measure_overhead(
    names: Sequence[str] = OVERHEAD_CURRICULA,
    buffer_size: int = 4000,
    batch_size: int = 32,
    repeats: int = 300,
    *,
    warmup: int = 50,
    max_warmup: int = 2000,
    family: Any = None,
    seed: int = 0,
) -> dict[str, dict[str, Any]]:
    """Time one ``sample()`` + ``update()`` per curriculum.

    Args:
        names: curricula to time (default :data:`OVERHEAD_CURRICULA`; ``"path"`` is timed after its switch).
        buffer_size: N for every buffered curriculum (default 4000, Table 7 MiniGrid).
        batch_size: B (default 32, Table 7 MiniGrid).
        repeats: timed sample + update pairs per curriculum (default 300).
        warmup: untimed pairs first, at least (default 50); PLR-family curricula continue until their
            buffer is full (or ``max_warmup`` pairs, default 2000), so replay and eviction are measured.
        family: level family (default: ``pathcl.sim.LayeredDAG()``, 10^5 nodes; :func:`overhead_family` gives
            the other case).
        seed: seeds the curricula and the random feedback.

    Returns:
        ``{name: {"sample_update_ms": median, "p90_ms": 90th percentile, "mean_ms": mean,
        "repeats": repeats, "phase": phase at the end (PATH), "buffer_fill": fraction (if reported)}}``.
    """
    if int(repeats) != repeats or repeats < 1:
        raise ValueError(f"repeats must be an integer >= 1, got {repeats!r}")
    if int(warmup) != warmup or warmup < 0:
        raise ValueError(f"warmup must be an integer >= 0, got {warmup!r}")
    if family is None:
        from pathcl.sim import LayeredDAG

        family = LayeredDAG()
    out: dict[str, dict[str, Any]] = {}
    for name in names:
        cur = _make(name, family, buffer_size, batch_size, seed)
        rng = np.random.default_rng([seed, 0x0E])
        done = 0
        while done < warmup or (done < max_warmup and cur.stats().get("buffer_fill", 1.0) < 1.0):
            batch = cur.sample()
            r, s, e = _feedback(rng, len(batch.levels))
            cur.update(batch, returns=r, scores=s, episodes=e)
            done += 1
        times = np.empty(repeats)
        for i in range(repeats):
            r, s, e = _feedback(rng, batch_size)  # drawn outside the timed region
            t0 = time.perf_counter()
            batch = cur.sample()
            cur.update(batch, returns=r[: len(batch.levels)], scores=s[: len(batch.levels)],
                       episodes=e[: len(batch.levels)])
            times[i] = time.perf_counter() - t0
        stats = cur.stats()
        ms = times * 1e3
        out[name] = {
            "sample_update_ms": float(np.median(ms)),
            "p90_ms": float(np.percentile(ms, 90)),
            "mean_ms": float(ms.mean()),
            "repeats": int(repeats),
            "phase": stats.get("phase"),
        }
        if "buffer_fill" in stats:
            out[name]["buffer_fill"] = float(stats["buffer_fill"])
    return out


def format_overhead_table(results: dict[str, dict[str, Any]], buffer_size: int, batch_size: int,
                          family: str | None = None) -> str:
    """A text table of :func:`measure_overhead`'s results; ``family``: a description for the title line."""
    lines = [f"curriculum overhead: one sample() + update(), N={buffer_size}, B={batch_size}"
             + (f", {family}" if family else ""),
             f"{'curriculum':<12}{'median ms':>11}{'p90 ms':>9}{'mean ms':>9}  phase"]
    for name, row in results.items():
        lines.append(f"{name:<12}{row['sample_update_ms']:>11.3f}{row['p90_ms']:>9.3f}{row['mean_ms']:>9.3f}"
                     f"  {row.get('phase') or ''}")
    return "\n".join(lines)


def add_bench_overhead_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Options of ``pathcl bench overhead``."""
    parser.add_argument("--curricula", type=lambda t: [x for x in t.replace(",", " ").split() if x],
                        default=list(OVERHEAD_CURRICULA),
                        help=f"comma-separated curricula (default: {','.join(OVERHEAD_CURRICULA)})")
    parser.add_argument("--families", type=lambda t: [x for x in t.replace(",", " ").split() if x],
                        default=list(OVERHEAD_FAMILIES),
                        help="comma-separated level families, one table each: layered (pathcl.sim.LayeredDAG, "
                             "10^5 nodes), explicit (ExplicitDAG, 40k nodes) (default: %(default)s)")
    parser.add_argument("--buffer-size", type=int, default=4000, help="buffer size N (default: %(default)s)")
    parser.add_argument("--batch-size", type=int, default=32, help="levels per batch B (default: %(default)s)")
    parser.add_argument("--repeats", type=int, default=300, help="timed pairs per curriculum (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=0, help="seed (default: %(default)s)")
    parser.add_argument("--json", action="store_true",
                        help="print {family: {curriculum: {sample_update_ms: median, ...}}} as JSON instead of tables")
    return parser


def bench_overhead_main(args: argparse.Namespace) -> int:
    """Run :func:`measure_overhead` from parsed arguments, once per family of ``args.families``.

    Prints one table per family, or JSON ``family -> curriculum -> {"sample_update_ms": median, ...}``.
    """
    unknown = [f for f in args.families if f not in OVERHEAD_FAMILIES]
    if unknown or not args.families:
        raise ValueError(f"unknown overhead family {', '.join(map(repr, unknown)) or '(none given)'}; "
                         f"choose from {', '.join(OVERHEAD_FAMILIES)}")
    results = {}
    for fam in args.families:
        results[fam] = measure_overhead(args.curricula, buffer_size=args.buffer_size, batch_size=args.batch_size,
                                        repeats=args.repeats, seed=args.seed, family=overhead_family(fam))
    if args.json:
        print(json.dumps(results))
    else:
        print("\n\n".join(format_overhead_table(results[fam], args.buffer_size, args.batch_size,
                                                 f"{fam}: {OVERHEAD_FAMILIES[fam]}") for fam in args.families))
    return 0
