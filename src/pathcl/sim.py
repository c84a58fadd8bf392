"""The simulated-student testbed: curricula on large curriculum DAGs in milliseconds (paper Section 3.4).

Section 3.4 ("From Random to Active Path Allocation") models learning on a curriculum DAG as *coverage*:
training on a node ``u`` masters an unknown set ``G(u)`` inside the graph-local ball
``B_t(u) = {v : d(u, v) <= t}`` (``d`` = shortest-path length in the undirected graph), and a node costs at
most ``m`` interactions once a predecessor is mastered (Section 2.2, "Curriculum as prerequisite
structure"). This module turns that model into a fast stand-in for an RL student, so any curriculum of
:mod:`pathcl.curricula` can be run for thousands of "PPO updates" on graphs of 10^5+ nodes in seconds.

Pieces:

- :class:`LayeredDAG`: ``layers x width`` nodes (ids ``layer * width + index``); each node has a few
  children in the next layer within a local window. Enumerated once with numpy (10^5 nodes in ~0.1 s).
- :class:`BlockGridDAG`: nodes are sets of blocks on a ``rows x cols`` grid (int bitmasks); an edge adds
  one block; sinks hold ``max_blocks`` blocks. Never enumerated (5x5, 6 blocks: 245,506 nodes).
- :class:`SimulatedStudent`: mastery, costs, generalization sets, noisy returns and regret-score proxies.
- :func:`run_coverage`: one curriculum through the public API (``make_curriculum`` / ``sample`` /
  ``update``), coverage at checkpoints of the training budget.
The benchmark over all curricula x budgets x seeds (worker processes, the table, the PNG) and the
``pathcl bench curricula`` command live in :mod:`pathcl.experiments.coverage`: this module is the numpy-only
simulation.

The student model (all numbers per *interaction* = one rollout of one worker on one level):

- mastery progress ``q(v)`` in [0, 1]; ``v`` is mastered once ``q(v) = 1``;
- cost: a rollout on an unmastered ``v`` adds ``1 / cost(v)`` to ``q(v)``. ``cost(v) = m_cheap`` (default
  4) if ``v`` is a source or has a mastered predecessor, else ``m_expensive`` (default 100). A fixed random
  ``hard_frac`` (default 10%) of the non-source nodes are *hard*: ``m_hard`` (default 50, twice the
  MiniGrid patience eps_p = 25) even with a mastered predecessor. They play the capability frontier of
  Section 3.4 ("once a node fails to reach eps_es, the successor region beyond it becomes effectively
  unreachable"): PATH's random paths end there by patience, which is what makes ``n`` grow to T_switch;
- generalization: when training masters ``u``, every node of ``G(u)`` is mastered too.
  ``G(u) = {u} + {v in B_t(u) \\ {u} : h(u, v, seed) < gen_frac}`` with ``h`` a 64-bit hash in [0, 1):
  fixed for the student's seed, unknown to the curriculum, never the whole ball for ``gen_frac < 1``.
  Nodes mastered by generalization do not generalize further (no cascades);
- returns (the early-stop signal): ``1`` if mastered else ``partial_return * q``, plus Gaussian noise of
  std ``return_noise / sqrt(episodes)``, clipped to [0, 1]. With ``partial_return = 0.5`` and the MiniGrid
  early-stop threshold ``eps_es = 0.7`` (Table 7) a node is passed when mastered, rarely before;
- scores (the regret proxy), default ``score="pvl"``: the positive value loss of a lagging per-node critic,
  ``max(R - V(v) + N(0, score_noise), 0)``, where ``V`` moves half-way to each *training* return and
  starts, for a node never trained on, at its current mean return (a critic that generalizes like the
  policy). So the score is high exactly where returns rise faster than the critic: while a node is being
  learned and just after training masters it; ~0 on hopeless nodes, on long-mastered ones and on nodes
  mastered by generalization. Alternatives: ``"progress"`` (learnability ``m_cheap / cost(v)``, 0 when
  mastered) and ``"regret"`` (the mastery gap ``1 - q``, high on hopeless nodes too);
- returns and scores describe the rollout, i.e. the student *before* this update's training (as in PPO);
- optional forgetting: after each training batch every mastered node is forgotten (``q = 0``) with
  probability ``forget_rate`` (default 0: coverage never decreases).

Coverage is the exact fraction of all graph nodes that are mastered (``num_mastered / num_nodes``): both
families know their node count, and the student stores only the nodes it touched, so nothing is
enumerated for coverage either.

Budget: ``run_coverage`` counts *training* batches (``batch.train``), the "PPO updates" of the paper's
x-axes. Exploratory batches (Robust PLR's new levels, ACCEL's edits: ``train=False``) are evaluated -
returns and scores come back to the curriculum - but the student does not learn from them and they do
not count against the budget.

This module depends on numpy only.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from itertools import combinations
from typing import Any

import numpy as np

from pathcl.curricula import NAMES, hyperparameters, make_curriculum, paper_hparams

__all__ = [
    "CURRICULA",
    "LayeredDAG",
    "BlockGridDAG",
    "make_graph",
    "SimulatedStudent",
    "CoverageCurve",
    "run_coverage",
    "DEFAULT_HPARAMS",
    "DEFAULT_GRAPH",
    "DEFAULT_STUDENT",
    "SCORES",
    "curriculum_hparams",
]

#: The seven curricula of the paper, in the order tables and plots list them (the curricula core's).
CURRICULA = NAMES

_MASK64 = (1 << 64) - 1
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)


def _splitmix_int(x: int) -> int:
    """splitmix64 on a Python int (exact 64-bit arithmetic, no numpy overflow warnings)."""
    x = (x + 0x9E3779B97F4A7C15) & _MASK64
    x = ((x ^ (x >> 30)) * 0xBF58476D1CE4E5B9) & _MASK64
    x = ((x ^ (x >> 27)) * 0x94D049BB133111EB) & _MASK64
    return x ^ (x >> 31)


def _mix_array(x: np.ndarray) -> np.ndarray:
    """The splitmix64 finalizer on a uint64 array (wrap-around multiplication is intended)."""
    x = x ^ (x >> np.uint64(30))
    x = x * _M1
    x = x ^ (x >> np.uint64(27))
    x = x * _M2
    return x ^ (x >> np.uint64(31))


def _unit_hash(seed: int, u: int, vs: np.ndarray) -> np.ndarray:
    """Deterministic uniforms in [0, 1), one per ``v`` in ``vs``, keyed by ``(seed, u, v)``."""
    key = np.uint64(_splitmix_int(_splitmix_int(seed & _MASK64) ^ (u & _MASK64)))
    h = _mix_array(np.asarray(vs, dtype=np.int64).astype(np.uint64) ^ key)
    return (h >> np.uint64(11)).astype(np.float64) * (1.0 / (1 << 53))


def _gather(indptr: np.ndarray, indices: np.ndarray, nodes: np.ndarray) -> np.ndarray:
    """Concatenated CSR rows ``indices[indptr[n]:indptr[n+1]]`` for all ``nodes``, without a Python loop."""
    starts = indptr[nodes]
    lens = indptr[nodes + 1] - starts
    total = int(lens.sum())
    if total == 0:
        return np.empty(0, dtype=np.int64)
    excl = np.cumsum(lens) - lens
    return indices[np.repeat(starts - excl, lens) + np.arange(total)]


def _csr(src: np.ndarray, dst: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    order = np.argsort(src, kind="stable")
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(src, minlength=n), out=indptr[1:])
    return indptr, dst[order].astype(np.int64)


def _check_int(name: str, value: Any, low: int, high: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low or (
        high is not None and value > high
    ):
        allowed = f">= {low}" + (f" and <= {high}" if high is not None else "")
        raise ValueError(f"{name} must be an integer {allowed}, got {value!r}")
    return int(value)


def _check_float(name: str, value: Any, low: float, high: float | None = None, *, low_open: bool = False) -> float:
    ok = isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool)
    ok = ok and math.isfinite(value) and (value > low if low_open else value >= low)
    ok = ok and (high is None or value <= high)
    if not ok:
        allowed = f"{'>' if low_open else '>='} {low}" + (f" and <= {high}" if high is not None else "")
        raise ValueError(f"{name} must be a number {allowed}, got {value!r}")
    return float(value)


def _check_mutate_mode(value: str) -> str:
    if value not in ("neighbour", "successor"):
        raise ValueError(f"mutate_mode must be 'neighbour' or 'successor', got {value!r}")
    return value


# ---------------------------------------------------------------------------------------------------
# Graph families
# ---------------------------------------------------------------------------------------------------
class LayeredDAG:
    """A layered random curriculum DAG, enumerated once with numpy; implements the level-family protocol.

    Node ``layer * width + index`` (a Python int) sits in ``layer`` 0..layers-1. Every node of a
    non-final layer has ``children`` distinct children in the next layer, drawn uniformly from the
    ``2 * window + 1`` indices around its own (wrapping around; ``window >= width // 2`` means anywhere in
    the next layer). A node of layer >= 1 that received no parent gets one extra edge from a parent in
    its window, so the sources are exactly layer 0 and the sinks exactly the last layer. Edges only go
    from layer ``l`` to ``l + 1``: acyclic by construction.

    Args:
        layers: number of layers L (default 50); the longest path has L - 1 edges.
        width: nodes per layer W (default 2000; 50 x 2000 = 10^5 nodes).
        children: out-degree of non-sink nodes before the orphan fix (default 3).
        window: children are within +-window of the parent's index (default 8). Smaller windows make
            neighbouring paths overlap more (the "saturation" regime of Section 3.4 comes sooner).
        graph_seed: seeds the edges (default 0); the same seed gives the same graph.
        mutate_mode: ACCEL's edit. ``"neighbour"`` (default): a uniform undirected neighbour (child or
            parent), like ACCEL's random add/remove edits; ``"successor"``: a uniform child (a sink mutates
            into a uniform source).

    Graph queries used by :class:`SimulatedStudent`: ``num_nodes``, ``is_source``, ``successors``,
    ``predecessors``, ``ball(u, t)``.
    """

    def __init__(
        self,
        layers: int = 50,
        width: int = 2000,
        children: int = 3,
        window: int = 8,
        *,
        graph_seed: int = 0,
        mutate_mode: str = "neighbour",
    ):
        self.layers = _check_int("layers", layers, 2)
        self.width = _check_int("width", width, 1)
        self.window = _check_int("window", window, 0)
        span = min(self.width, 2 * self.window + 1)
        self.children = _check_int("children", children, 1, span)
        self.graph_seed = _check_int("graph_seed", graph_seed, 0)
        self.mutate_mode = _check_mutate_mode(mutate_mode)
        self.num_nodes = self.layers * self.width
        rng = np.random.default_rng([self.graph_seed, 0x1A7E])
        n_par = (self.layers - 1) * self.width
        parents = np.arange(n_par, dtype=np.int64)
        # Distinct offsets in [0, span) per parent: draw r in [0, span - j) and shift it past the offsets
        # already chosen (ascending), the vectorized form of sampling without replacement.
        chosen = np.empty((n_par, 0), dtype=np.int64)
        for j in range(self.children):
            r = rng.integers(0, span - j, size=n_par)
            for col in np.sort(chosen, axis=1).T:
                r += r >= col
            chosen = np.column_stack((chosen, r))
        index = parents % self.width
        if span < self.width:
            child_index = (index[:, None] + chosen - self.window) % self.width
        else:
            child_index = chosen
        src = np.repeat(parents, self.children)
        dst = ((parents // self.width + 1) * self.width)[:, None] + child_index
        dst = dst.reshape(-1)
        indeg = np.bincount(dst, minlength=self.num_nodes)
        orphans = np.flatnonzero(indeg[self.width :] == 0) + self.width
        if orphans.size:
            o_index = orphans % self.width
            if span < self.width:
                p_index = (o_index + rng.integers(-self.window, self.window + 1, size=orphans.size)) % self.width
            else:
                p_index = rng.integers(0, self.width, size=orphans.size)
            src = np.concatenate((src, (orphans // self.width - 1) * self.width + p_index))
            dst = np.concatenate((dst, orphans))
        self.num_edges = int(src.size)
        self._fwd_ptr, self._fwd = _csr(src, dst, self.num_nodes)
        self._rev_ptr, self._rev = _csr(dst, src, self.num_nodes)

    def __repr__(self) -> str:
        return (f"LayeredDAG(layers={self.layers}, width={self.width}, children={self.children}, "
                f"window={self.window}, graph_seed={self.graph_seed})")

    # --- graph queries ---------------------------------------------------------------------------
    def _check(self, level: Any) -> int:
        v = int(level)
        if not 0 <= v < self.num_nodes:
            raise ValueError(f"node {level!r} is outside this LayeredDAG (0..{self.num_nodes - 1})")
        return v

    def layer(self, level: int) -> int:
        return int(level) // self.width

    def is_source(self, level: int) -> bool:
        return int(level) < self.width

    def successors(self, level: int) -> np.ndarray:
        v = self._check(level)
        return self._fwd[self._fwd_ptr[v] : self._fwd_ptr[v + 1]]

    def predecessors(self, level: int) -> np.ndarray:
        v = self._check(level)
        return self._rev[self._rev_ptr[v] : self._rev_ptr[v + 1]]

    def ball(self, u: int, t: int) -> np.ndarray:
        """``B_t(u)``: sorted int64 array of the nodes within ``t`` undirected edges of ``u`` (``u`` included)."""
        visited = np.array([self._check(u)], dtype=np.int64)
        frontier = visited
        for _ in range(int(t)):
            nb = np.concatenate((_gather(self._fwd_ptr, self._fwd, frontier),
                                 _gather(self._rev_ptr, self._rev, frontier)))
            frontier = np.setdiff1d(nb, visited)
            if frontier.size == 0:
                break
            visited = np.union1d(visited, frontier)
        return visited

    # --- level-family protocol -------------------------------------------------------------------
    def sample_source(self, rng: np.random.Generator) -> int:
        return int(rng.integers(self.width))

    def sample_successor(self, level: int, rng: np.random.Generator) -> int:
        kids = self.successors(level)
        if kids.size == 0:
            raise ValueError(f"node {level!r} is a sink: it has no successor")
        return int(kids[rng.integers(kids.size)])

    def is_sink(self, level: int) -> bool:
        return int(level) >= self.num_nodes - self.width

    def sample_uniform(self, rng: np.random.Generator) -> int:
        return int(rng.integers(self.num_nodes))

    def mutate(self, level: int, rng: np.random.Generator) -> int:
        v = self._check(level)
        kids = self._fwd[self._fwd_ptr[v] : self._fwd_ptr[v + 1]]
        if self.mutate_mode == "successor":
            return self.sample_source(rng) if kids.size == 0 else int(kids[rng.integers(kids.size)])
        pars = self._rev[self._rev_ptr[v] : self._rev_ptr[v + 1]]
        j = int(rng.integers(kids.size + pars.size))
        return int(kids[j]) if j < kids.size else int(pars[j - kids.size])

    def encode(self, level: int) -> int:
        return int(level)

    def decode(self, data: Any) -> int:
        if isinstance(data, bool) or not isinstance(data, int | np.integer):
            raise ValueError(f"an encoded LayeredDAG level is an int, got {data!r}")
        return self._check(data)

    def complexity(self, level: int) -> dict[str, float]:
        layer = float(int(level) // self.width)
        return {"layer": layer, "depth": layer}

    # --- batch forms (pathcl.dag, "Batch forms"): one rng.integers call, the same draws as the loops ---------
    def _overrides(self, *names: str) -> bool:
        """True if a subclass redefines one of these methods: its batch forms then run the plain loops."""
        return any(getattr(type(self), n) is not getattr(LayeredDAG, n) for n in names)

    def sample_source_batch(self, rng: np.random.Generator, k: int) -> list[int]:
        """``[self.sample_source(rng) for _ in range(k)]``, draw for draw, in one call."""
        if self._overrides("sample_source"):
            return [self.sample_source(rng) for _ in range(k)]
        return rng.integers(self.width, size=k).tolist() if k > 0 else []

    def sample_uniform_batch(self, rng: np.random.Generator, k: int) -> list[int]:
        """``[self.sample_uniform(rng) for _ in range(k)]``, draw for draw, in one call."""
        if self._overrides("sample_uniform"):
            return [self.sample_uniform(rng) for _ in range(k)]
        return rng.integers(self.num_nodes, size=k).tolist() if k > 0 else []

    def advance_batch(self, levels: Sequence[int], rng: np.random.Generator) -> tuple[list[int], np.ndarray]:
        """For each level in order: a uniform source if it is a sink, else ``sample_successor(level, rng)``.

        Returns ``(new levels, bool array: the level was a sink)``, draw for draw the loop of the one-level
        methods: every element is one bounded integer draw, made together in one ``rng.integers(0, bounds)``
        call (numpy draws an array of bounds element by element as the scalar calls do; tests/test_sim.py)."""
        if self._overrides("sample_source", "sample_successor", "is_sink"):
            sinks = np.zeros(len(levels), dtype=bool)
            out = []
            for j, level in enumerate(levels):
                sinks[j] = self.is_sink(level)
                out.append(self.sample_source(rng) if sinks[j] else self.sample_successor(level, rng))
            return out, sinks
        v = np.fromiter((int(x) for x in levels), dtype=np.int64, count=len(levels))
        sinks = v >= self.num_nodes - self.width
        if np.any(v[~sinks] < 0):  # sample_successor's range check (is_sink accepts any int)
            self._check(int(v[~sinks][v[~sinks] < 0][0]))
        if len(v) == 0:
            return [], sinks
        start = self._fwd_ptr[np.where(sinks, 0, v)]
        bounds = np.where(sinks, self.width, self._fwd_ptr[np.where(sinks, 0, v) + 1] - start)
        pick = rng.integers(0, bounds)
        out = np.where(sinks, pick, self._fwd[np.where(sinks, 0, start + pick)])
        return out.tolist(), sinks


def _popcount(a: np.ndarray) -> np.ndarray:
    if hasattr(np, "bitwise_count"):  # numpy >= 2.0
        return np.bitwise_count(a)
    table = np.array([bin(i).count("1") for i in range(256)], dtype=np.uint8)  # pragma: no cover
    return table[a.astype(np.uint64).view(np.uint8).reshape(-1, 8)].sum(axis=1)  # pragma: no cover


class BlockGridDAG:
    """The block-adding DAG of a small grid, on the fly; implements the level-family protocol.

    A level is an int bitmask over the ``rows * cols`` cells (bit ``r * cols + c`` = a block at (r, c)).
    The single source is the empty grid (0); an edge adds one block to an empty cell; the sinks hold
    ``max_blocks`` blocks. Every edge adds a block, so the graph is acyclic; the undirected distance
    between two levels is their Hamming distance, so ``B_t(u)`` is every mask within ``t`` flips of ``u``
    that holds at most ``max_blocks`` blocks. Only the geometry-free structure matters to the student;
    the grid is the maze's block-adding curriculum (Section 4.1) in miniature.

    Args:
        rows, cols: grid size (default 5 x 5; rows * cols <= 62).
        max_blocks: the block count of the sinks (default 6; 5x5 with 6 blocks has 245,506 nodes).
        mutate_mode: ``"neighbour"`` (default): toggle a uniform cell among the allowed ones (ACCEL's
            random add/remove edit); ``"successor"``: add a block (a sink mutates into the empty grid).
        easy_blocks: ``sample_easy`` (ACCEL's generator of new, easy levels) draws a uniform level with at
            most this many blocks (default 3: 2,626 distinct levels on 5x5). The single source alone would
            not do: ACCEL's buffer dedups levels and must fill half of its 1000 slots before replaying.

    ``sample_uniform`` is uniform over all nodes (block count ``k`` with probability
    ``C(n, k) / num_nodes``, then a uniform ``k``-subset), so DR sees the space as it is: mostly near-sinks.
    """

    def __init__(self, rows: int = 5, cols: int = 5, max_blocks: int = 6, *, mutate_mode: str = "neighbour",
                 easy_blocks: int = 3, graph_seed: int = 0):
        self.rows = _check_int("rows", rows, 1)
        self.cols = _check_int("cols", cols, 1)
        self.cells = self.rows * self.cols
        if self.cells > 62:
            raise ValueError(f"rows * cols must be <= 62 (levels are int64 bitmasks), got {self.cells}")
        self.max_blocks = _check_int("max_blocks", max_blocks, 1, self.cells)
        self.mutate_mode = _check_mutate_mode(mutate_mode)
        self.easy_blocks = _check_int("easy_blocks", easy_blocks, 0, self.max_blocks)
        self.graph_seed = _check_int("graph_seed", graph_seed, 0)  # the graph is fixed; kept for make_graph
        counts = [math.comb(self.cells, k) for k in range(self.max_blocks + 1)]
        self.num_nodes = int(sum(counts))
        self._count_p = np.asarray(counts, dtype=np.float64) / self.num_nodes
        easy = np.asarray(counts[: self.easy_blocks + 1], dtype=np.float64)
        self._easy_p = easy / easy.sum()
        self._patterns: dict[int, np.ndarray] = {}

    def __repr__(self) -> str:
        return f"BlockGridDAG(rows={self.rows}, cols={self.cols}, max_blocks={self.max_blocks})"

    def _check(self, level: Any) -> int:
        v = int(level)
        if v < 0 or v >> self.cells or v.bit_count() > self.max_blocks:
            raise ValueError(f"level {level!r} is not a mask of <= {self.max_blocks} blocks on {self.cells} cells")
        return v

    # --- graph queries ---------------------------------------------------------------------------
    def is_source(self, level: int) -> bool:
        return int(level) == 0

    def _cells(self, level: int, filled: bool) -> list[int]:
        v = int(level)
        return [c for c in range(self.cells) if bool(v >> c & 1) == filled]

    def successors(self, level: int) -> np.ndarray:
        v = self._check(level)
        if v.bit_count() >= self.max_blocks:
            return np.empty(0, dtype=np.int64)
        return np.array([v | (1 << c) for c in self._cells(v, False)], dtype=np.int64)

    def predecessors(self, level: int) -> np.ndarray:
        v = self._check(level)
        return np.array([v & ~(1 << c) for c in self._cells(v, True)], dtype=np.int64)

    def ball(self, u: int, t: int) -> np.ndarray:
        """``B_t(u)``: sorted int64 array of the masks within Hamming distance ``t`` with <= max_blocks blocks."""
        u = self._check(u)
        t = min(int(t), self.cells)
        pats = self._patterns.get(t)
        if pats is None:
            masks = [sum(1 << c for c in combo) for k in range(t + 1) for combo in combinations(range(self.cells), k)]
            pats = self._patterns[t] = np.array(masks, dtype=np.uint64)
        out = pats ^ np.uint64(u)
        out = out[_popcount(out) <= self.max_blocks].astype(np.int64)
        out.sort()
        return out

    # --- level-family protocol -------------------------------------------------------------------
    def sample_source(self, rng: np.random.Generator) -> int:
        return 0

    def sample_successor(self, level: int, rng: np.random.Generator) -> int:
        v = self._check(level)
        if v.bit_count() >= self.max_blocks:
            raise ValueError(f"level {level!r} is a sink ({self.max_blocks} blocks): it has no successor")
        empty = self._cells(v, False)
        return v | (1 << empty[int(rng.integers(len(empty)))])

    def is_sink(self, level: int) -> bool:
        return int(level).bit_count() >= self.max_blocks

    def _sample_with_counts(self, rng: np.random.Generator, p: np.ndarray) -> int:
        k = int(rng.choice(len(p), p=p))
        cells = rng.choice(self.cells, size=k, replace=False)
        return int(sum(1 << int(c) for c in cells))

    def sample_uniform(self, rng: np.random.Generator) -> int:
        return self._sample_with_counts(rng, self._count_p)

    def sample_easy(self, rng: np.random.Generator) -> int:
        """A uniform level with at most ``easy_blocks`` blocks (ACCEL's new levels)."""
        return self._sample_with_counts(rng, self._easy_p)

    def mutate(self, level: int, rng: np.random.Generator) -> int:
        v = self._check(level)
        k = v.bit_count()
        if self.mutate_mode == "successor":
            return 0 if k >= self.max_blocks else self.sample_successor(v, rng)
        filled = self._cells(v, True)
        empty = self._cells(v, False) if k < self.max_blocks else []
        j = int(rng.integers(len(filled) + len(empty)))
        return v & ~(1 << filled[j]) if j < len(filled) else v | (1 << empty[j - len(filled)])

    def encode(self, level: int) -> int:
        return int(level)

    def decode(self, data: Any) -> int:
        if isinstance(data, bool) or not isinstance(data, int | np.integer):
            raise ValueError(f"an encoded BlockGridDAG level is an int bitmask, got {data!r}")
        return self._check(data)

    def complexity(self, level: int) -> dict[str, float]:
        blocks = float(int(level).bit_count())
        return {"blocks": blocks, "depth": blocks}


def make_graph(graph: str = "layered", **params: Any) -> LayeredDAG | BlockGridDAG:
    """``"layered"`` -> :class:`LayeredDAG` (layers, width, children, window, graph_seed, mutate_mode);
    ``"grid"`` -> :class:`BlockGridDAG` (rows, cols, max_blocks, mutate_mode). Unused keys are rejected."""
    if graph == "layered":
        return LayeredDAG(**params)
    if graph == "grid":
        return BlockGridDAG(**params)
    raise ValueError(f"graph must be 'layered' or 'grid', got {graph!r}")


# ---------------------------------------------------------------------------------------------------
# The student
# ---------------------------------------------------------------------------------------------------
class _NodeSet:
    """A set of ints with O(1) add, remove and uniform random removal (for forgetting)."""

    def __init__(self) -> None:
        self._pos: dict[int, int] = {}
        self._items: list[int] = []

    def __contains__(self, v: int) -> bool:
        return v in self._pos

    def __len__(self) -> int:
        return len(self._items)

    def add(self, v: int) -> bool:
        if v in self._pos:
            return False
        self._pos[v] = len(self._items)
        self._items.append(v)
        return True

    def remove_at(self, i: int) -> int:
        v = self._items[i]
        last = self._items.pop()
        if i < len(self._items):
            self._items[i] = last
            self._pos[last] = i
        del self._pos[v]
        return v


SCORES = ("pvl", "progress", "regret")


class SimulatedStudent:
    """A stand-in for an RL student on a curriculum DAG (module docstring, "The student model").

    Args:
        graph: a :class:`LayeredDAG` or :class:`BlockGridDAG` (anything with ``num_nodes``, ``is_source``,
            ``predecessors`` and ``ball``).
        t: radius of the generalization ball ``B_t(u)`` in undirected edges (default 2).
        gen_frac: probability that a node of ``B_t(u) \\ {u}`` is in ``G(u)`` (default 0.5).
        m_cheap: interactions (rollouts) to master a node with a mastered predecessor, or a source
            (default 4, well below the MiniGrid sampling patience eps_p = 25 of Table 7).
        m_expensive: interactions to master a node without one (default 100 >> m_cheap).
        hard_frac: fraction of non-source nodes that are *hard*: they need ``m_hard`` interactions even with
            a mastered predecessor (default 0.1). Hard nodes are the student's capability frontier of
            Section 3.4: a path that meets one usually runs out of patience there.
        m_hard: interactions for a hard node with a mastered predecessor (default 50 = 2 x eps_p).
        return_noise: std of the per-episode return noise (default 0.1).
        score_noise: std of the score noise (default 0.05).
        partial_return: mean return of an unmastered node at progress q is ``partial_return * q``
            (default 0.5, below eps_es = 0.7 so unmastered nodes rarely pass early stop).
        episodes: episodes completed per rollout, reported to the curriculum; the return is their mean,
            so its noise is ``return_noise / sqrt(episodes)`` (default 1).
        forget_rate: per training batch, each mastered node is forgotten with this probability
            (default 0.0).
        score: the regret proxy (default ``"pvl"``): ``"pvl"`` is the positive value loss of a lagging
            per-node critic, ``max(R - V(v) + noise, 0)``; ``V`` starts at ``value_init`` and moves
            ``value_lr`` of the way to each *training* return (a critic only learns from gradient steps).
            It is high where returns rise faster than the critic: while a node is being learned, just after
            it is mastered, and on the first visits of nodes mastered by generalization; ~0 on hopeless
            and on long-mastered nodes. ``"progress"``: learnability, ``m_cheap / cost(v)`` if unmastered
            else 0. ``"regret"``: the mastery gap ``1 - q`` (high on hopeless nodes too).
        value_lr: the critic's step size for ``"pvl"`` (default 0.5).
        value_init: the critic's estimate for a node it never trained on. ``None`` (default): the node's
            current mean return - a critic that generalizes like the policy, so a node mastered by
            generalization is not a surprise; a number in [0, 1]: that fixed estimate (0.0 makes every
            first visit of a mastered node look like high regret).
        seed: fixes ``G(u)`` and the hard nodes (the unknown structure) and seeds the noise (default 0).

    The student stores only touched nodes (dicts + a set): a batch of 32 rollouts costs ~0.2 ms, plus
    ~20-100 us per node mastered by training (computing ``G(u)``).
    """

    def __init__(
        self,
        graph: Any,
        *,
        t: int = 2,
        gen_frac: float = 0.5,
        m_cheap: int = 4,
        m_expensive: int = 100,
        hard_frac: float = 0.1,
        m_hard: int = 50,
        return_noise: float = 0.1,
        score_noise: float = 0.05,
        partial_return: float = 0.5,
        episodes: int = 1,
        forget_rate: float = 0.0,
        score: str = "pvl",
        value_lr: float = 0.5,
        value_init: float | None = None,
        seed: int = 0,
    ):
        self.graph = graph
        self.t = _check_int("t", t, 0)
        self.gen_frac = _check_float("gen_frac", gen_frac, 0.0, 1.0)
        self.m_cheap = _check_int("m_cheap", m_cheap, 1)
        self.m_expensive = _check_int("m_expensive", m_expensive, self.m_cheap)
        self.hard_frac = _check_float("hard_frac", hard_frac, 0.0, 1.0)
        self.m_hard = _check_int("m_hard", m_hard, self.m_cheap)
        self.return_noise = _check_float("return_noise", return_noise, 0.0)
        self.score_noise = _check_float("score_noise", score_noise, 0.0)
        self.partial_return = _check_float("partial_return", partial_return, 0.0, 1.0)
        self.episodes = _check_int("episodes", episodes, 1)
        self.forget_rate = _check_float("forget_rate", forget_rate, 0.0, 1.0)
        if score not in SCORES:
            raise ValueError(f"score must be one of {', '.join(map(repr, SCORES))}, got {score!r}")
        self.score = score
        self.value_lr = _check_float("value_lr", value_lr, 0.0, 1.0)
        self.value_init = None if value_init is None else _check_float("value_init", value_init, 0.0, 1.0)
        self.seed = _check_int("seed", seed, 0)
        self._hard_key = _splitmix_int(_splitmix_int(self.seed) ^ 0x4A7D)
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        """Forget everything; reseed the noise with ``seed`` (default: the student's seed). ``G`` stays."""
        self._q: dict[int, float] = {}
        self._value: dict[int, float] = {}
        self._mastered = _NodeSet()
        noise_seed = self.seed if seed is None else _check_int("seed", seed, 0)
        self.rng = np.random.default_rng([noise_seed, 0x57D])
        self.interactions = 0  # training rollouts so far
        self.evaluations = 0  # rollouts of exploratory (train=False) batches

    # --- queries ---------------------------------------------------------------------------------
    @property
    def num_mastered(self) -> int:
        return len(self._mastered)

    def coverage(self) -> float:
        """Fraction of all graph nodes mastered, in [0, 1]."""
        return len(self._mastered) / self.graph.num_nodes

    def is_mastered(self, level: int) -> bool:
        return int(level) in self._mastered

    def mastery(self, level: int) -> float:
        """Progress ``q`` in [0, 1] (1 = mastered)."""
        v = int(level)
        return 1.0 if v in self._mastered else self._q.get(v, 0.0)

    def is_hard(self, level: int) -> bool:
        """Whether ``level`` is one of the hard nodes (fixed by the seed; sources never are)."""
        v = int(level)
        if self.hard_frac <= 0.0 or self.graph.is_source(v):
            return False
        return (_splitmix_int(self._hard_key ^ (v & _MASK64)) >> 11) * (1.0 / (1 << 53)) < self.hard_frac

    def has_prerequisite(self, level: int) -> bool:
        """True for a source or a node with a mastered predecessor (Section 2.2's cheap case)."""
        v = int(level)
        if self.graph.is_source(v):
            return True
        mastered = self._mastered._pos  # the dict itself: this is the hot loop of a rollout
        return any(p in mastered for p in self.graph.predecessors(v).tolist())

    def cost(self, level: int) -> int:
        """Interactions a fresh ``level`` needs from here: ``m_cheap`` (``m_hard`` for a hard node) with a
        mastered prerequisite, else ``max(that, m_expensive)``."""
        base = self.m_hard if self.is_hard(level) else self.m_cheap
        return base if self.has_prerequisite(level) else max(base, self.m_expensive)

    def ball(self, level: int) -> np.ndarray:
        return self.graph.ball(int(level), self.t)

    def generalization_set(self, level: int) -> np.ndarray:
        """``G(u)``: the nodes mastered when training masters ``u`` (sorted; a subset of ``B_t(u)``, has u)."""
        u = int(level)
        ball = self.graph.ball(u, self.t)
        keep = (ball == u) | (_unit_hash(self.seed, u, ball) < self.gen_frac)
        return ball[keep]

    def _mean_return(self, v: int) -> float:
        if v in self._mastered._pos:
            return 1.0
        return self.partial_return * self._q.get(v, 0.0)

    def value(self, level: int) -> float:
        """The critic's current estimate ``V(level)`` (used by ``score="pvl"``)."""
        v = int(level)
        if v in self._value:
            return self._value[v]
        return self._mean_return(v) if self.value_init is None else self.value_init

    # --- one PPO update --------------------------------------------------------------------------
    def observe(self, levels: Sequence[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Rollout results of the current student: ``(returns, scores, episodes)``, each of shape (B,).

        Pure observation: the student does not change (apart from its noise generator)."""
        b = len(levels)
        vs = [int(lv) for lv in levels]
        ret_mean = np.empty(b)
        base = np.empty(b)  # pvl: the critic's estimate; progress / regret: the noiseless score
        mastered = self._mastered._pos
        for i, v in enumerate(vs):
            done = v in mastered
            q = 1.0 if done else self._q.get(v, 0.0)
            ret_mean[i] = 1.0 if done else self.partial_return * q
            if self.score == "pvl":
                base[i] = self.value(v)
            elif self.score == "progress":
                base[i] = 0.0 if done else self.m_cheap / self.cost(v)
            else:
                base[i] = 1.0 - q
        noise = self.rng.standard_normal((2, b))
        returns = np.clip(ret_mean + noise[0] * (self.return_noise / math.sqrt(self.episodes)), 0.0, 1.0)
        raw = returns - base if self.score == "pvl" else base
        scores = np.maximum(raw + noise[1] * self.score_noise, 0.0)
        return returns, scores, np.full(b, self.episodes, dtype=np.int64)

    def train(self, levels: Iterable[int], returns: Iterable[float] | None = None) -> int:
        """One training rollout on each level, in order (duplicates train twice).

        ``returns`` (the observed returns of these rollouts) move the critic; without them only mastery
        changes. Returns how many nodes became mastered."""
        newly = 0
        levels = [int(lv) for lv in levels]
        if returns is not None:
            for v, r in zip(levels, returns, strict=True):
                old = self.value(v)
                self._value[v] = old + self.value_lr * (float(r) - old)
        for v in levels:
            self.interactions += 1
            if v in self._mastered:
                continue
            q = self._q.get(v, 0.0) + 1.0 / self.cost(v)
            if q < 1.0 - 1e-9:
                self._q[v] = q
                continue
            for w in self.generalization_set(v).tolist():
                if self._mastered.add(w):
                    self._q.pop(w, None)
                    newly += 1
        if self.forget_rate > 0.0 and len(self._mastered):
            k = int(self.rng.binomial(len(self._mastered), self.forget_rate))
            for _ in range(k):
                self._mastered.remove_at(int(self.rng.integers(len(self._mastered))))
        return newly

    def step(self, levels: Sequence[int], train: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Observe the rollouts (the pre-update student, as in PPO), then train on them if ``train``."""
        out = self.observe(levels)
        if train:
            self.train(levels, out[0])
        else:
            self.evaluations += len(levels)
        return out


# ---------------------------------------------------------------------------------------------------
# Driver
# ---------------------------------------------------------------------------------------------------
#: Testbed overrides of the paper's MiniGrid hyperparameters, on top of the budget rule (none: a testbed run of
#: ~10^3 updates gets the buffer, T_switch, switch check and top-k that :mod:`pathcl.curricula.budget` scales
#: to its budget, as the trainers' runs do; until the rule existed this held a fixed buffer of 1000 and a check
#: every 50 updates).
DEFAULT_HPARAMS: dict[str, Any] = {}


def curriculum_hparams(name: str, hparams: dict[str, Any] | None = None, *, batch_size: int | None = None,
                       updates: int | None = None) -> dict[str, Any]:
    """Keyword hyperparameters for curriculum ``name`` in the testbed.

    The paper's MiniGrid column for ``name`` (eps_es 0.7, eps_p 25, T_switch 200, replay rates 0.5 for
    PLR and 0.8 for PATH and ACCEL, ...) scaled to a budget of ``batch_size`` x ``updates`` by the budget rule
    (``pathcl.curricula.paper_hparams``), then :data:`DEFAULT_HPARAMS`, then ``hparams``; ``None`` values are dropped
    and only the keys the curriculum takes are kept, so one shared dict serves all seven.
    """
    allowed = hyperparameters(name)
    out = {k: v for k, v in paper_hparams("minigrid", name, batch_size=batch_size, updates=updates, warn=False).items()
           if k in allowed}
    for src in (DEFAULT_HPARAMS, hparams or {}):
        out.update({k: v for k, v in src.items() if k in allowed and v is not None})
    return out


@dataclass
class CoverageCurve:
    """One curriculum run: coverage at each checkpoint of the training budget.

    Attributes:
        curriculum: the curriculum name.
        checkpoints: int array, training batches ("PPO updates") at which coverage was measured.
        coverage: float array, fraction of graph nodes mastered at each checkpoint, in [0, 1].
        switch_update: training batch at which PATH switched to its active phase (None if it did not or
            the curriculum has no phases).
        train_batches / total_batches: training batches run / all batches (including exploratory ones).
        wall_s: seconds for the run; curriculum_s: of which in ``sample`` + ``update``.
        final_stats: ``cur.stats()`` at the end.
    """

    curriculum: str
    checkpoints: np.ndarray
    coverage: np.ndarray
    switch_update: int | None = None
    train_batches: int = 0
    total_batches: int = 0
    wall_s: float = 0.0
    curriculum_s: float = 0.0
    final_stats: dict[str, Any] = field(default_factory=dict)


def _checkpoints(budget: int, checkpoints: Iterable[int] | None) -> np.ndarray:
    if checkpoints is None:
        return np.unique(np.linspace(0, budget, 11).round().astype(np.int64))
    cps = np.unique(np.asarray(list(checkpoints), dtype=np.int64))
    if cps.size == 0 or cps[0] < 0 or cps[-1] > budget:
        raise ValueError(f"checkpoints must be integers in [0, budget={budget}], got {list(cps)}")
    return cps


def run_coverage(
    curriculum_name: str,
    family: Any,
    student: SimulatedStudent,
    budget: int,
    batch_size: int = 32,
    seed: int = 0,
    checkpoints: Iterable[int] | None = None,
    *,
    max_batches_per_update: int = 50,
    **hparams: Any,
) -> CoverageCurve:
    """Run one curriculum against the simulated student for ``budget`` training batches.

    Uses only the public curriculum API: ``cur = make_curriculum(curriculum_name, family,
    batch_size=batch_size, seed=seed, **hparams)``; then ``batch = cur.sample()``, the student observes
    the batch (and trains on it iff ``batch.train``), ``cur.update(batch, returns=, scores=, episodes=)``.

    Args:
        curriculum_name: one of :data:`CURRICULA` (any name ``make_curriculum`` knows).
        family: the level family the curriculum samples from (usually ``student.graph``, possibly wrapped,
            e.g. in :class:`pathcl.dag.PerturbedFamily`).
        student: reset first (``student.reset(seed)``), so one student object can serve several runs.
        budget: training batches ("PPO updates"); exploratory batches do not count.
        batch_size: B levels per batch (default 32, Table 7's MiniGrid worker count).
        seed: seeds the curriculum and the student's noise.
        checkpoints: training-batch counts at which to measure coverage (default: 11 evenly spaced,
            0 and ``budget`` included).
        max_batches_per_update: safety stop - raise ``RuntimeError`` if a curriculum produces more than
            this many batches per training batch on average (it would never spend the budget).
        **hparams: passed to ``make_curriculum`` as they are.

    Returns:
        a :class:`CoverageCurve`.
    """
    budget = _check_int("budget", budget, 0)
    cps = _checkpoints(budget, checkpoints)
    cur = make_curriculum(curriculum_name, family, batch_size=batch_size, seed=seed, **hparams)
    student.reset(seed)
    track_phase = curriculum_name == "path"
    coverage = np.zeros(cps.size)
    k = 0
    while k < cps.size and cps[k] == 0:
        coverage[k] = student.coverage()
        k += 1
    updates = batches = 0
    switch_update = None
    cur_s = 0.0
    max_batches = max_batches_per_update * max(budget, 1) + 1000
    t0 = time.perf_counter()
    while updates < budget:
        c0 = time.perf_counter()
        batch = cur.sample()
        cur_s += time.perf_counter() - c0
        returns, scores, episodes = student.step(batch.levels, train=batch.train)
        c0 = time.perf_counter()
        cur.update(batch, returns=returns, scores=scores, episodes=episodes)
        cur_s += time.perf_counter() - c0
        batches += 1
        if batches > max_batches:
            raise RuntimeError(f"{curriculum_name}: {batches} batches but only {updates} training batches; "
                               "the curriculum does not spend the training budget")
        if not batch.train:
            continue
        updates += 1
        if track_phase and switch_update is None and cur.stats().get("phase") == "active":
            switch_update = updates
        while k < cps.size and cps[k] == updates:
            coverage[k] = student.coverage()
            k += 1
    return CoverageCurve(
        curriculum=curriculum_name,
        checkpoints=cps,
        coverage=coverage,
        switch_update=switch_update,
        train_batches=updates,
        total_batches=batches,
        wall_s=time.perf_counter() - t0,
        curriculum_s=cur_s,
        final_stats=_json_safe(cur.stats()),
    )


def _json_safe(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


#: The testbed's default graph and student (``pathcl bench curricula``, ``benchmarks/budget_rule_sim.py``).
DEFAULT_GRAPH: dict[str, Any] = {"layers": 50, "width": 2000, "children": 3, "window": 8}
DEFAULT_STUDENT: dict[str, Any] = {"t": 2, "gen_frac": 0.5, "m_cheap": 4, "m_expensive": 100,
                                   "hard_frac": 0.1, "m_hard": 50, "return_noise": 0.1, "score_noise": 0.05,
                                   "partial_return": 0.5, "episodes": 1, "forget_rate": 0.0, "score": "pvl",
                                   "value_lr": 0.5, "value_init": None}
