"""Curriculum DAGs and the level-family protocol.

A *level family* is everything a curriculum needs to know about an environment's level space Theta
(``docs/design.md``, "The level-family protocol"):

- ``sample_source(rng)``: a source node of the curriculum DAG (PATH restarts here);
- ``sample_successor(level, rng)``: follow one uniformly chosen outgoing edge (or K of them where the
  family says so, Appendix B); ``is_sink(level)``: no outgoing edge;
- ``sample_uniform(rng)``: a draw from the whole space Theta (DR, PLR's new levels, perturbation);
- ``mutate(level, rng)``: one ACCEL edit;
- ``encode(level)`` / ``decode(data)``: JSON-safe round trip, for buffers, checkpoints and reports;
- ``complexity(level)``: a dict of the numbers the paper plots.

``rng`` is always a :class:`numpy.random.Generator`; a family never keeps random state of its own,
so a curriculum's whole state is its own data plus its generator.

Batch forms (optional, for speed): a family may also define ``sample_source_batch(rng, k)``,
``sample_uniform_batch(rng, k)`` (lists of k levels) and ``advance_batch(levels, rng)`` (for each level in order a
source if it is a sink, else a successor; returns the new levels and a bool array marking the sinks). Each must
return exactly what the loop of one-level calls returns and leave ``rng`` in the same state, so a curriculum's
batches are the same with or without them. Curricula look them up on the family's *class*
(:func:`pathcl.curricula.base.sample_sources` and friends), so the wrappers below, which forward unknown
attributes to their base, never use the base's batch forms past their own ``sample_successor``.
:class:`ExplicitDAG` defines all three (one ``rng.integers`` call per batch instead of one per level).

Level counts (optional): ``num_levels(kind)`` - how many distinct levels ``sample_uniform`` (``"uniform"``),
``sample_source`` (``"source"``) or ``sample_easy`` (``"easy"``) can return, or None where unknown. Buffered
curricula (PLR, Robust PLR, ACCEL) use it to warn at construction when their buffer can never fill.

This module depends on numpy only.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Hashable, Iterable, Sequence
from itertools import product
from typing import Any, Protocol, runtime_checkable

import numpy as np

__all__ = [
    "LevelFamily",
    "ExplicitDAG",
    "OnTheFlyDAG",
    "AxisBucketDAG",
    "KStepFamily",
    "PerturbedFamily",
    "CycleError",
    "LevelFamilyError",
    "check_family",
]


@runtime_checkable
class LevelFamily(Protocol):
    """What a curriculum needs of an environment's level space (see module docstring)."""

    def sample_source(self, rng: np.random.Generator) -> Any: ...

    def sample_successor(self, level: Any, rng: np.random.Generator) -> Any: ...

    def is_sink(self, level: Any) -> bool: ...

    def sample_uniform(self, rng: np.random.Generator) -> Any: ...

    def mutate(self, level: Any, rng: np.random.Generator) -> Any: ...

    def encode(self, level: Any) -> Any: ...

    def decode(self, data: Any) -> Any: ...

    def complexity(self, level: Any) -> dict[str, float]: ...


class CycleError(ValueError):
    """The given edges contain a directed cycle (a curriculum must be a DAG)."""


def _json_key(node: Hashable) -> Any:
    """A JSON-safe form of a node; tuples become lists (and back in decode)."""
    if isinstance(node, tuple):
        return [_json_key(x) for x in node]
    if isinstance(node, np.generic):
        return node.item()
    return node


def _from_json_key(data: Any) -> Hashable:
    if isinstance(data, list):
        return tuple(_from_json_key(x) for x in data)
    return data


class ExplicitDAG:
    """A curriculum DAG given by its edges, over any hashable nodes.

    Args:
        edges: iterable of ``(u, v)`` pairs meaning "training on u prepares for v".
        nodes: extra isolated nodes (each is both a source and a sink).
        k_max: a transition follows ``K ~ U{1..k_max}`` successive edges (Appendix B); default 1 edge.
        mutate_fn: ``mutate_fn(node, rng) -> node`` for ACCEL; default: a random successor (a sink mutates
            into a uniform source, so ACCEL never gets stuck).
        complexity_fn: ``complexity_fn(node) -> dict``; default ``{"depth": longest path from a source}``.

    Raises:
        CycleError (a ``ValueError``) naming the nodes of one cycle, when the edges are not acyclic.

    The whole level-family protocol is implemented, so every curriculum runs on an ExplicitDAG:
    ``sample_uniform`` is a uniform node, ``sample_source`` a uniform source.
    """

    def __init__(
        self,
        edges: Iterable[tuple[Hashable, Hashable]],
        nodes: Iterable[Hashable] = (),
        *,
        k_max: int = 1,
        mutate_fn: Callable[[Hashable, np.random.Generator], Hashable] | None = None,
        complexity_fn: Callable[[Hashable], dict[str, float]] | None = None,
    ):
        if int(k_max) != k_max or k_max < 1:
            raise ValueError(f"k_max must be an integer >= 1, got {k_max!r}")
        self.k_max = int(k_max)
        self._mutate_fn = mutate_fn
        self._complexity_fn = complexity_fn
        succ: dict[Hashable, list[Hashable]] = {}
        indeg: dict[Hashable, int] = {}
        for n in nodes:
            succ.setdefault(n, [])
            indeg.setdefault(n, 0)
        for edge in edges:
            try:
                u, v = edge
            except (TypeError, ValueError):
                raise ValueError(f"each edge must be a (u, v) pair, got {edge!r}") from None
            if u == v:
                raise CycleError(f"the curriculum graph has a cycle: {u!r} -> {u!r} (self-loop)")
            succ.setdefault(u, [])
            succ.setdefault(v, [])
            indeg.setdefault(u, 0)
            indeg.setdefault(v, 0)
            if v not in succ[u]:
                succ[u].append(v)
                indeg[v] += 1
        if not succ:
            raise ValueError("ExplicitDAG needs at least one node or edge")
        self._succ = {u: tuple(vs) for u, vs in succ.items()}
        self._nodes: tuple[Hashable, ...] = tuple(succ)
        self._order = self._topological_order(indeg)
        self._sources = tuple(n for n in self._nodes if indeg[n] == 0)
        self._sinks = tuple(n for n in self._nodes if not self._succ[n])
        depth: dict[Hashable, int] = {n: 0 for n in self._nodes}
        for u in self._order:
            for v in self._succ[u]:
                depth[v] = max(depth[v], depth[u] + 1)
        self._depth = depth

    def _topological_order(self, indeg: dict[Hashable, int]) -> list[Hashable]:
        remaining = dict(indeg)
        frontier = [n for n in self._nodes if remaining[n] == 0]
        order: list[Hashable] = []
        while frontier:
            u = frontier.pop()
            order.append(u)
            for v in self._succ[u]:
                remaining[v] -= 1
                if remaining[v] == 0:
                    frontier.append(v)
        if len(order) < len(self._nodes):
            raise CycleError(f"the curriculum graph has a cycle: {' -> '.join(map(repr, self._find_cycle()))}")
        return order

    def _find_cycle(self) -> list[Hashable]:
        """One directed cycle, as its node list with the first node repeated at the end."""
        color: dict[Hashable, int] = {}
        for root in self._nodes:
            if color.get(root):
                continue
            stack: list[tuple[Hashable, int]] = [(root, 0)]
            path: list[Hashable] = []
            while stack:
                u, i = stack.pop()
                if i == 0:
                    color[u] = 1
                    path.append(u)
                children = self._succ[u]
                if i < len(children):
                    stack.append((u, i + 1))
                    v = children[i]
                    if color.get(v) == 1:
                        return path[path.index(v) :] + [v]
                    if not color.get(v):
                        stack.append((v, 0))
                else:
                    color[u] = 2
                    path.pop()
        raise AssertionError("no cycle found")  # pragma: no cover - only called when one exists

    # --- graph queries -------------------------------------------------------------------------
    @property
    def nodes(self) -> tuple[Hashable, ...]:
        return self._nodes

    @property
    def sources(self) -> tuple[Hashable, ...]:
        return self._sources

    @property
    def sinks(self) -> tuple[Hashable, ...]:
        return self._sinks

    def successors(self, node: Hashable) -> tuple[Hashable, ...]:
        try:
            return self._succ[node]
        except KeyError:
            raise ValueError(f"unknown node {node!r}") from None

    def depth(self, node: Hashable) -> int:
        """Length of the longest path from a source to ``node`` (sources have depth 0)."""
        return self._depth[node]

    def __len__(self) -> int:
        return len(self._nodes)

    def num_levels(self, kind: str = "uniform") -> int | None:
        """How many distinct levels ``sample_uniform`` (``kind="uniform"``: every node) or ``sample_source``
        (``"source"``: the sources) can return; None for any other kind (this family has no ``sample_easy``).

        Optional level-family method (module docstring): buffered curricula use it to warn when their buffer can
        never fill (:class:`pathcl.curricula.CurriculumWarning`)."""
        if kind == "uniform":
            return len(self._nodes)
        if kind == "source":
            return len(self._sources)
        return None

    # --- level-family protocol -----------------------------------------------------------------
    # The methods below run a few hundred times per curriculum batch (PATH's successors, ACCEL's edits), so each
    # looks its node up once in the successor table (tuples built in __init__) instead of going through
    # ``successors`` / ``is_sink`` several times; the random draws are exactly the ones the plain definitions make.
    def _children(self, node: Hashable) -> tuple[Hashable, ...]:
        try:
            return self._succ[node]
        except KeyError:
            raise ValueError(f"unknown node {node!r}") from None

    def sample_source(self, rng: np.random.Generator) -> Hashable:
        return self._sources[rng.integers(len(self._sources))]

    def _one_edge(self, node: Hashable, rng: np.random.Generator) -> Hashable:
        children = self._succ[node]
        return children[rng.integers(len(children))]

    def sample_successor(self, level: Hashable, rng: np.random.Generator) -> Hashable:
        """K ~ U{1..k_max} successive uniform edges, stopping early at a sink."""
        children = self._children(level)
        if not children:
            raise ValueError(f"node {level!r} is a sink: it has no successor")
        if self.k_max == 1:
            return children[rng.integers(len(children))]
        k = int(rng.integers(1, self.k_max + 1))
        for _ in range(k):
            if not children:
                break
            level = children[rng.integers(len(children))]
            children = self._succ[level]
        return level

    def is_sink(self, level: Hashable) -> bool:
        return not self._children(level)

    def sample_uniform(self, rng: np.random.Generator) -> Hashable:
        return self._nodes[rng.integers(len(self._nodes))]

    def mutate(self, level: Hashable, rng: np.random.Generator) -> Hashable:
        if self._mutate_fn is not None:
            return self._mutate_fn(level, rng)
        children = self._children(level)
        if not children:
            return self.sample_source(rng)
        return children[rng.integers(len(children))]

    # --- batch forms (module docstring): one rng.integers call per batch, the same draws as the loops ----------
    def _overrides(self, *names: str) -> bool:
        """True if a subclass redefines one of these methods: its batch forms then run the plain loops."""
        return any(getattr(type(self), n) is not getattr(ExplicitDAG, n) for n in names)

    def sample_source_batch(self, rng: np.random.Generator, k: int) -> list[Hashable]:
        """``[self.sample_source(rng) for _ in range(k)]``, draw for draw, in one call."""
        if self._overrides("sample_source"):
            return [self.sample_source(rng) for _ in range(k)]
        if k <= 0:
            return []
        return [self._sources[i] for i in rng.integers(len(self._sources), size=k).tolist()]

    def sample_uniform_batch(self, rng: np.random.Generator, k: int) -> list[Hashable]:
        """``[self.sample_uniform(rng) for _ in range(k)]``, draw for draw, in one call."""
        if self._overrides("sample_uniform"):
            return [self.sample_uniform(rng) for _ in range(k)]
        if k <= 0:
            return []
        return [self._nodes[i] for i in rng.integers(len(self._nodes), size=k).tolist()]

    def advance_batch(self, levels: Sequence[Hashable], rng: np.random.Generator) -> tuple[list[Hashable], np.ndarray]:
        """For each level in order: a uniform source if it is a sink, else ``sample_successor(level, rng)``.

        Returns ``(new levels, bool array: the level was a sink)``, draw for draw the loop
        ``[sample_source(rng) if is_sink(v) else sample_successor(v, rng) for v in levels]``. With one edge per
        transition (``k_max=1``) every element is one bounded integer draw, so they are made in one
        ``rng.integers(0, bounds)`` call (numpy draws an array of bounds element by element, each exactly as
        the scalar call would; ``tests/test_dag.py`` checks this against the loop)."""
        sinks = np.zeros(len(levels), dtype=bool)
        if self.k_max != 1 or self._overrides("sample_source", "sample_successor", "is_sink"):
            out = []
            for j, level in enumerate(levels):
                sinks[j] = self.is_sink(level)
                out.append(self.sample_source(rng) if sinks[j] else self.sample_successor(level, rng))
            return out, sinks
        if len(levels) == 0:
            return [], sinks
        try:
            kids = [self._succ[level] for level in levels]
        except KeyError as err:
            raise ValueError(f"unknown node {err.args[0]!r}") from None
        n_kids = np.fromiter(map(len, kids), dtype=np.int64, count=len(kids))
        sinks = n_kids == 0
        bounds = np.where(sinks, len(self._sources), n_kids)
        out = [c[i] if c else self._sources[i] for c, i in zip(kids, rng.integers(0, bounds).tolist(), strict=True)]
        return out, sinks

    def encode(self, level: Hashable) -> Any:
        return _json_key(level)

    def decode(self, data: Any) -> Hashable:
        node = _from_json_key(data)
        if node not in self._succ:
            raise ValueError(f"decoded node {node!r} is not in this DAG")
        return node

    def complexity(self, level: Hashable) -> dict[str, float]:
        if self._complexity_fn is not None:
            return dict(self._complexity_fn(level))
        return {"depth": float(self._depth[level])}


class OnTheFlyDAG:
    """A curriculum DAG given by functions, never enumerated (for huge spaces like the maze's).

    Args:
        source: ``source(rng) -> level``, a uniform source.
        successor: ``successor(level, rng) -> level``, one uniformly chosen outgoing edge.
        is_sink: ``is_sink(level) -> bool``.
        uniform: ``uniform(rng) -> level`` over Theta; default: ``source``.
        mutate: ``mutate(level, rng) -> level`` for ACCEL; default: one successor edge (a sink mutates
            into a fresh source).
        encode / decode: JSON round trip; default: identity (levels must already be JSON-safe).
        complexity: ``complexity(level) -> dict``; default ``{}``.
        k_max: a transition is ``K ~ U{1..k_max}`` successive edges (Appendix B).

    Acyclicity is the user's promise: successors must strictly increase some measure (e.g. block count).
    """

    def __init__(
        self,
        source: Callable[[np.random.Generator], Any],
        successor: Callable[[Any, np.random.Generator], Any],
        is_sink: Callable[[Any], bool],
        *,
        uniform: Callable[[np.random.Generator], Any] | None = None,
        mutate: Callable[[Any, np.random.Generator], Any] | None = None,
        encode: Callable[[Any], Any] | None = None,
        decode: Callable[[Any], Any] | None = None,
        complexity: Callable[[Any], dict[str, float]] | None = None,
        k_max: int = 1,
    ):
        if int(k_max) != k_max or k_max < 1:
            raise ValueError(f"k_max must be an integer >= 1, got {k_max!r}")
        self._source = source
        self._successor = successor
        self._is_sink = is_sink
        self._uniform = uniform or source
        self._mutate = mutate
        self._encode = encode or (lambda x: x)
        self._decode = decode or (lambda x: x)
        self._complexity = complexity or (lambda x: {})
        self.k_max = int(k_max)

    def sample_source(self, rng: np.random.Generator) -> Any:
        return self._source(rng)

    def sample_successor(self, level: Any, rng: np.random.Generator) -> Any:
        if self._is_sink(level):
            raise ValueError("this level is a sink: it has no successor")
        k = 1 if self.k_max == 1 else int(rng.integers(1, self.k_max + 1))
        for _ in range(k):
            if self._is_sink(level):
                break
            level = self._successor(level, rng)
        return level

    def is_sink(self, level: Any) -> bool:
        return bool(self._is_sink(level))

    def sample_uniform(self, rng: np.random.Generator) -> Any:
        return self._uniform(rng)

    def mutate(self, level: Any, rng: np.random.Generator) -> Any:
        if self._mutate is not None:
            return self._mutate(level, rng)
        if self._is_sink(level):
            return self._source(rng)
        return self._successor(level, rng)

    def encode(self, level: Any) -> Any:
        return self._encode(level)

    def decode(self, data: Any) -> Any:
        return self._decode(data)

    def complexity(self, level: Any) -> dict[str, float]:
        return dict(self._complexity(level))


class AxisBucketDAG:
    """A DAG over buckets of a product of ordinal difficulty axes (Appendix "Leaper": 4 axes x 3 levels).

    A node (level) is ``(bucket, item)`` where ``bucket`` is a tuple of axis indices and ``item`` is
    drawn uniformly from ``items(bucket)`` (for example seeds or contexts that fall into that bucket).
    An edge increments exactly one axis that is not yet at its maximum; the sources are the buckets with
    every axis at 0; the sink is the all-maximum bucket.

    Args:
        axis_sizes: number of ordinal levels per axis, e.g. ``(3, 3, 3, 3)`` for 81 buckets.
        items: ``items(bucket) -> Sequence`` of the concrete levels in a bucket; default: the bucket has
            one item, ``0``.
        k_max: a transition is ``K ~ U{1..k_max}`` successive increments.
        axis_names: names used in ``complexity``; default ``axis0, axis1, ...``.
    """

    def __init__(
        self,
        axis_sizes: Sequence[int],
        items: Callable[[tuple[int, ...]], Sequence[Any]] | None = None,
        *,
        k_max: int = 1,
        axis_names: Sequence[str] | None = None,
    ):
        sizes = tuple(int(s) for s in axis_sizes)
        if not sizes or any(s < 1 for s in sizes):
            raise ValueError(f"axis_sizes must be a non-empty sequence of integers >= 1, got {axis_sizes!r}")
        if int(k_max) != k_max or k_max < 1:
            raise ValueError(f"k_max must be an integer >= 1, got {k_max!r}")
        if axis_names is not None and len(axis_names) != len(sizes):
            raise ValueError(f"axis_names must have {len(sizes)} names, got {len(axis_names)}")
        self.axis_sizes = sizes
        self.axis_names = tuple(axis_names) if axis_names else tuple(f"axis{i}" for i in range(len(sizes)))
        self.k_max = int(k_max)
        self._items = items or (lambda bucket: (0,))
        self.buckets = tuple(product(*(range(s) for s in sizes)))

    def _draw_item(self, bucket: tuple[int, ...], rng: np.random.Generator) -> tuple[tuple[int, ...], Any]:
        pool = self._items(bucket)
        if len(pool) == 0:
            raise ValueError(f"bucket {bucket} has no items")
        return (bucket, pool[int(rng.integers(len(pool)))])

    def sample_source(self, rng: np.random.Generator) -> tuple[tuple[int, ...], Any]:
        return self._draw_item(tuple(0 for _ in self.axis_sizes), rng)

    def is_sink(self, level: tuple[tuple[int, ...], Any]) -> bool:
        bucket = level[0]
        return all(b == s - 1 for b, s in zip(bucket, self.axis_sizes, strict=True))

    def _increment(self, bucket: tuple[int, ...], rng: np.random.Generator) -> tuple[int, ...]:
        open_axes = [i for i, (b, s) in enumerate(zip(bucket, self.axis_sizes, strict=True)) if b < s - 1]
        j = open_axes[int(rng.integers(len(open_axes)))]
        return bucket[:j] + (bucket[j] + 1,) + bucket[j + 1 :]

    def sample_successor(self, level: tuple[tuple[int, ...], Any], rng: np.random.Generator):
        if self.is_sink(level):
            raise ValueError(f"bucket {level[0]} is the sink: it has no successor")
        bucket = level[0]
        k = 1 if self.k_max == 1 else int(rng.integers(1, self.k_max + 1))
        for _ in range(k):
            if all(b == s - 1 for b, s in zip(bucket, self.axis_sizes, strict=True)):
                break
            bucket = self._increment(bucket, rng)
        return self._draw_item(bucket, rng)

    def sample_uniform(self, rng: np.random.Generator):
        return self._draw_item(self.buckets[int(rng.integers(len(self.buckets)))], rng)

    def mutate(self, level, rng: np.random.Generator):
        """ACCEL edit: move one axis by -1, 0 or +1 (clipped), then redraw the item."""
        bucket = list(level[0])
        j = int(rng.integers(len(bucket)))
        bucket[j] = int(np.clip(bucket[j] + int(rng.integers(-1, 2)), 0, self.axis_sizes[j] - 1))
        return self._draw_item(tuple(bucket), rng)

    def encode(self, level) -> Any:
        return {"bucket": list(level[0]), "item": _json_key(level[1])}

    def decode(self, data: Any):
        try:
            bucket = tuple(int(b) for b in data["bucket"])
            item = _from_json_key(data["item"])
        except (TypeError, KeyError, ValueError):
            raise ValueError(f"not an encoded AxisBucketDAG level: {json.dumps(data)[:80]}") from None
        if len(bucket) != len(self.axis_sizes) or any(
            not 0 <= b < s for b, s in zip(bucket, self.axis_sizes, strict=True)
        ):
            raise ValueError(f"bucket {bucket} is outside axis sizes {self.axis_sizes}")
        return (bucket, item)

    def complexity(self, level) -> dict[str, float]:
        out = {name: float(b) for name, b in zip(self.axis_names, level[0], strict=True)}
        out["depth"] = float(sum(level[0]))
        return out


class _Wrapper:
    """Forwards the level-family protocol to ``base`` (and any extra attribute, e.g. ``stack``)."""

    def __init__(self, base: LevelFamily):
        self.base = base

    def __getattr__(self, name: str) -> Any:
        return getattr(self.base, name)

    def sample_source(self, rng):
        return self.base.sample_source(rng)

    def sample_successor(self, level, rng):
        return self.base.sample_successor(level, rng)

    def is_sink(self, level):
        return self.base.is_sink(level)

    def sample_uniform(self, rng):
        return self.base.sample_uniform(rng)

    def mutate(self, level, rng):
        return self.base.mutate(level, rng)

    def encode(self, level):
        return self.base.encode(level)

    def decode(self, data):
        return self.base.decode(data)

    def complexity(self, level):
        return self.base.complexity(level)


class KStepFamily(_Wrapper):
    """A transition is ``K ~ U{1..k_max}`` successive one-edge transitions of ``base`` (Appendix B).

    Stops early at a sink. ``base.sample_successor`` must follow exactly one edge.

    Raises:
        ValueError: ``sample_successor`` of a sink (no successor, as for any family).
    """

    def __init__(self, base: LevelFamily, k_max: int):
        if int(k_max) != k_max or k_max < 1:
            raise ValueError(f"k_max must be an integer >= 1, got {k_max!r}")
        super().__init__(base)
        self.k_max = int(k_max)

    def sample_successor(self, level, rng):
        if self.base.is_sink(level):  # the protocol's contract (check_family): a sink has no successor
            raise ValueError(f"{level!r:.60} is a sink: it has no successor")
        k = int(rng.integers(1, self.k_max + 1))
        for _ in range(k):
            if self.base.is_sink(level):
                break
            level = self.base.sample_successor(level, rng)
        return level


class PerturbedFamily(_Wrapper):
    """DAG misspecification (Appendix "Robustness to DAG Misspecification").

    With probability ``p_perturb`` a successor draw returns ``base.sample_uniform(rng)`` - a uniform node
    of Theta - instead of a curriculum successor. Everything else is ``base``'s.
    """

    def __init__(self, base: LevelFamily, p_perturb: float):
        if not 0.0 <= float(p_perturb) <= 1.0:
            raise ValueError(f"p_perturb must be in [0, 1], got {p_perturb!r}")
        super().__init__(base)
        self.p_perturb = float(p_perturb)

    def sample_successor(self, level, rng):
        if self.base.is_sink(level):  # a perturbation must not give a sink a successor (check_family)
            raise ValueError(f"{level!r:.60} is a sink: it has no successor")
        if rng.random() < self.p_perturb:
            return self.base.sample_uniform(rng)
        return self.base.sample_successor(level, rng)


# --- checking a family ---------------------------------------------------------------------------------------------
#: The methods every level family has (:class:`LevelFamily`); :func:`check_family` calls each.
PROTOCOL_METHODS = ("sample_source", "sample_successor", "is_sink", "sample_uniform", "mutate", "encode", "decode",
                    "complexity")
#: The optional generators :func:`check_family` also exercises where a family has them.
OPTIONAL_GENERATORS = ("sample_easy",)


class LevelFamilyError(ValueError):
    """:func:`check_family` found problems; ``problems`` lists them, one line each (also the message's lines)."""

    def __init__(self, family: Any, problems: Sequence[str]):
        self.problems = list(problems)
        name = type(family).__name__
        super().__init__(f"{name} breaks the level-family protocol ({len(self.problems)} problem(s)):\n"
                         + "\n".join(f"  - {p}" for p in self.problems))


def check_family(family: Any, *, seed: int = 0, num_levels: int = 8, max_depth: int = 1000,
                 raise_error: bool = True) -> list[str]:
    """Exercise a level family's behaviour (Gymnasium's ``check_env``, for :class:`LevelFamily`).

    What it checks, each on ``num_levels`` levels drawn with ``numpy.random.default_rng(seed)``:

    - every protocol method (:data:`PROTOCOL_METHODS`) is there and callable;
    - seeded determinism: ``sample_source``, ``sample_uniform`` (and ``sample_easy`` where present),
      ``sample_successor`` and ``mutate`` give the same levels for generators of the same seed (a family keeps no
      random state of its own, module docstring);
    - every level they return is a level of the family: ``encode`` gives JSON-safe data that ``decode`` reads back
      to the same encoding, ``is_sink`` answers a bool, ``complexity`` a dict of finite numbers with the same keys
      for every level;
    - ``sample_successor`` never returns its own level (a self-loop: the DAG must be acyclic);
    - a walk of successors from a source reaches a sink within ``max_depth`` steps, and ``sample_successor`` of
      that sink raises instead of returning a level (a sink has no successor);
    - the batch forms the family's class defines (``sample_source_batch``, ``sample_uniform_batch``,
      ``advance_batch``) return what the loops of one-level calls return and leave the generator in the same
      state (module docstring, "Batch forms");
    - ``num_levels(kind)``, where defined, is None or an int >= 0 and no smaller than the distinct levels drawn.

    Numpy only, like this module; a few hundred protocol calls (a fraction of a second to a second for pathcl's
    families). Where it runs: on the first family a plug-in environment's trainer makes in a process
    (:func:`pathcl.train.generic.checked_family`, before ``pathcl train`` or ``pathcl bench`` writes anything).

    Args:
        family: the level-family instance to check.
        seed: seed of the generators it draws with; default 0.
        num_levels: levels drawn per generator (and per successor / mutation check); default 8.
        max_depth: longest successor walk it takes to find a sink; default 1000.
        raise_error: True (default): raise :class:`LevelFamilyError` listing every problem, if there is one.
            False: return the problems instead.

    Returns:
        The problems found, one line each saying what is wrong and which method to fix; empty when none.

    Raises:
        LevelFamilyError: with ``raise_error``, when a problem is found.
    """
    problems = _FamilyChecker(family, seed, int(num_levels), int(max_depth)).run()
    if problems and raise_error:
        raise LevelFamilyError(family, problems)
    return problems


class _FamilyChecker:
    """The checks of :func:`check_family`; each problem is one line in ``problems`` (first occurrence only)."""

    def __init__(self, family: Any, seed: int, n: int, max_depth: int):
        self.family, self.seed, self.n, self.max_depth = family, seed, max(1, n), max_depth
        self.problems: list[str] = []
        self._keys: tuple[str, ...] | None = None  # complexity keys of the first level checked
        self._bad_levels: set[str] = set()  # methods already reported for returning a non-level

    def problem(self, text: str) -> None:
        if text not in self.problems:
            self.problems.append(text)

    def rng(self, offset: int = 0) -> np.random.Generator:
        return np.random.default_rng(self.seed + offset)

    def call(self, what: str, fn: Callable[..., Any], *args: Any) -> tuple[bool, Any]:
        """``fn(*args)``; an exception is a problem (``what`` names the call), returned as ``(False, None)``."""
        try:
            return True, fn(*args)
        except Exception as err:  # noqa: BLE001 - any exception of a family method is a finding to report
            self.problem(f"{what} raised {type(err).__name__}: {err}")
            return False, None

    def key(self, level: Any) -> str:
        """A level's identity for comparisons: its canonical JSON encoding, else its repr."""
        try:
            return json.dumps(self.family.encode(level), sort_keys=True)
        except Exception:  # noqa: BLE001 - reported by the level check; compare by repr meanwhile
            return f"repr:{level!r}"

    def run(self) -> list[str]:
        fam = self.family
        missing = [m for m in PROTOCOL_METHODS if not callable(getattr(fam, m, None))]
        if missing:
            self.problem(f"missing protocol method(s) {', '.join(missing)}: a level family defines all of "
                         f"{', '.join(PROTOCOL_METHODS)} (pathcl.dag.LevelFamily)")
            return self.problems
        generators = [g for g in ("sample_source", "sample_uniform", *OPTIONAL_GENERATORS)
                      if callable(getattr(fam, g, None))]
        drawn: dict[str, list[Any]] = {}
        for g in generators:
            drawn[g] = self.generator(g)
        sources = drawn.get("sample_source") or []
        self.successors_and_mutations(sources + (drawn.get("sample_uniform") or []))
        sink = self.sink(sources[0]) if sources else None
        self.batch_forms(sources, sink)
        self.num_levels(drawn)
        return self.problems

    # --- the checks ---------------------------------------------------------------------------------------------
    def generator(self, name: str) -> list[Any]:
        """``num_levels`` draws of ``family.<name>(rng)``, twice with the same seed: the same levels, each a level."""
        method = getattr(self.family, name)
        runs = []
        for _ in range(2):
            rng, levels = self.rng(), []
            for _ in range(self.n):
                ok, level = self.call(f"{name}(rng)", method, rng)
                if not ok:
                    return []
                levels.append(level)
            runs.append(levels)
        if [self.key(a) for a in runs[0]] != [self.key(b) for b in runs[1]]:
            self.problem(f"{name}(rng) is not deterministic: two generators of seed {self.seed} gave different "
                         "levels; draw only from the rng argument (no global or stored random state)")
        for level in runs[0]:
            self.level(f"{name}(rng)", level)
        return runs[0]

    def level(self, origin: str, level: Any) -> bool:
        """Whether ``level`` (returned by ``origin``) is a level of the family; reports why not, once per origin."""
        fam = self.family

        def bad(why: str) -> bool:
            if origin not in self._bad_levels:
                self._bad_levels.add(origin)
                self.problem(f"{origin} returned {level!r:.60}, which is not a level of the family: {why}")
            return False

        try:
            data = fam.encode(level)
        except Exception as err:  # noqa: BLE001
            return bad(f"encode raised {type(err).__name__}: {err}")
        try:
            text = json.dumps(data, sort_keys=True)
        except (TypeError, ValueError) as err:
            return bad(f"encode gave data that is not JSON-safe ({err}); return lists, dicts, str, numbers")
        try:
            back = fam.decode(json.loads(text))
        except Exception as err:  # noqa: BLE001
            return bad(f"decode(encode(level)) raised {type(err).__name__}: {err}")
        try:
            again = json.dumps(fam.encode(back), sort_keys=True)
        except Exception as err:  # noqa: BLE001
            return bad(f"encode(decode(encode(level))) raised {type(err).__name__}: {err}")
        if again != text:
            return bad(f"decode does not invert encode: {text:.60} came back as {again:.60}")
        try:
            sink = fam.is_sink(level)
        except Exception as err:  # noqa: BLE001
            return bad(f"is_sink raised {type(err).__name__}: {err}")
        if not isinstance(sink, bool | np.bool_):
            return bad(f"is_sink returned {type(sink).__name__} {sink!r}, not a bool")
        try:
            cx = fam.complexity(level)
        except Exception as err:  # noqa: BLE001
            return bad(f"complexity raised {type(err).__name__}: {err}")
        if not isinstance(cx, dict) or not all(
                isinstance(v, int | float | np.integer | np.floating) and not isinstance(v, bool) and np.isfinite(v)
                for v in cx.values()):
            return bad(f"complexity returned {cx!r:.60}, not a dict of finite numbers")
        keys = tuple(sorted(cx))
        if self._keys is None:
            self._keys = keys
        elif keys != self._keys:
            self.problem(f"complexity gives keys {list(keys)} for some levels and {list(self._keys)} for others; "
                         "give every level the same keys (curricula average them per key)")
        return True

    def successors_and_mutations(self, levels: list[Any]) -> None:
        fam = self.family
        for name in ("sample_successor", "mutate"):
            method = getattr(fam, name)
            for j, level in enumerate(levels):
                try:
                    if name == "sample_successor" and fam.is_sink(level):
                        continue
                except Exception:  # noqa: BLE001 - reported by the level check
                    continue
                outs = []
                for _ in range(2):
                    ok, out = self.call(f"{name}(level, rng)", method, level, self.rng(1 + j))
                    if not ok:
                        break
                    outs.append(out)
                if len(outs) < 2:
                    break
                if self.key(outs[0]) != self.key(outs[1]):
                    self.problem(f"{name}(level, rng) is not deterministic: two generators of the same seed gave "
                                 "different levels; draw only from the rng argument")
                if not self.level(f"{name}(level, rng)", outs[0]):
                    break
                if name == "sample_successor" and self.key(outs[0]) == self.key(level):
                    self.problem("sample_successor(level, rng) returned the level itself (a self-loop): every edge "
                                 "of the curriculum DAG must lead to another level")

    def sink(self, source: Any) -> Any:
        """A sink reached by successors from ``source`` (None if none is reached); its successor must raise."""
        fam, rng, level = self.family, self.rng(2), source
        for _ in range(self.max_depth + 1):
            ok, is_sink = self.call("is_sink(level)", fam.is_sink, level)
            if not ok:
                return None
            if is_sink:
                break
            ok, level = self.call("sample_successor(level, rng)", fam.sample_successor, level, rng)
            if not ok or not self.level("sample_successor(level, rng)", level):
                return None
        else:
            self.problem(f"no sink within {self.max_depth} successor steps of a source: the DAG has an endless path "
                         "(a cycle?), or its paths are longer (pass max_depth=)")
            return None
        try:
            out = fam.sample_successor(level, rng)
        except Exception:  # noqa: BLE001 - a sink has no successor: raising is the contract
            return level
        self.problem(f"sample_successor(sink, rng) returned {out!r:.60}: a level with is_sink True has no "
                     "successor; raise ValueError there")
        return level

    def batch_forms(self, sources: list[Any], sink: Any) -> None:
        """The optional batch forms, where the family's class defines them, against the one-level loops."""
        fam, cls, n = self.family, type(self.family), self.n

        def compare(name: str, fast: Callable[[np.random.Generator], Any],
                    slow: Callable[[np.random.Generator], Any]) -> None:
            r_fast, r_slow = self.rng(3), self.rng(3)
            ok, got = self.call(name, fast, r_fast)
            ok2, want = self.call(f"the loop {name} stands for", slow, r_slow)
            if not (ok and ok2):
                return
            if _batch_key(self, got) != _batch_key(self, want):
                self.problem(f"{name} differs from its loop of one-level calls; it must return exactly what the "
                             "loop returns, draw for draw")
            elif r_fast.bit_generator.state != r_slow.bit_generator.state:
                self.problem(f"{name} leaves the rng in another state than its loop of one-level calls; make the "
                             "same draws")

        for single in ("sample_source", "sample_uniform"):
            if getattr(cls, f"{single}_batch", None) is not None:
                method = getattr(fam, single)
                compare(f"{single}_batch(rng, k)", lambda r, s=single: getattr(fam, f"{s}_batch")(r, n),
                        lambda r, m=method: [m(r) for _ in range(n)])
        if getattr(cls, "advance_batch", None) is not None and sources:
            levels = list(sources) + ([sink] if sink is not None else [])

            def loop(r: np.random.Generator) -> tuple[list[Any], np.ndarray]:
                out, sinks = [], np.zeros(len(levels), dtype=bool)
                for j, lv in enumerate(levels):
                    sinks[j] = fam.is_sink(lv)
                    out.append(fam.sample_source(r) if sinks[j] else fam.sample_successor(lv, r))
                return out, sinks

            compare("advance_batch(levels, rng)", lambda r: fam.advance_batch(levels, r), loop)

    def num_levels(self, drawn: dict[str, list[Any]]) -> None:
        count = getattr(self.family, "num_levels", None)
        if not callable(count):
            return
        for kind, name in (("uniform", "sample_uniform"), ("source", "sample_source"), ("easy", "sample_easy")):
            ok, got = self.call(f"num_levels({kind!r})", count, kind)
            if not ok or got is None:
                continue
            if isinstance(got, bool) or not isinstance(got, int | np.integer) or got < 0:
                self.problem(f"num_levels({kind!r}) returned {got!r}; return an int >= 0, or None where unknown")
                continue
            distinct = len({self.key(lv) for lv in drawn.get(name) or []})
            if distinct > got:
                self.problem(f"num_levels({kind!r}) is {got} but {name} gave {distinct} distinct levels in "
                             f"{self.n} draws; count every level it can return")


def _batch_key(checker: _FamilyChecker, result: Any) -> Any:
    """A comparable form of a batch form's result: level keys (and, for ``advance_batch``, the sink flags)."""
    if isinstance(result, tuple) and len(result) == 2:
        levels, sinks = result
        return [checker.key(lv) for lv in levels], np.asarray(sinks, dtype=bool).tolist()
    return [checker.key(lv) for lv in result]
