"""Curriculum DAGs: ExplicitDAG, on-the-fly DAGs, axis buckets, K-step transitions, perturbation."""

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pathcl.dag import (
    AxisBucketDAG,
    CycleError,
    ExplicitDAG,
    KStepFamily,
    LevelFamily,
    OnTheFlyDAG,
    PerturbedFamily,
)


def diamond():
    return ExplicitDAG([("a", "b"), ("a", "c"), ("b", "d"), ("c", "d"), ("d", "e")], nodes=["z"])


def test_explicit_dag_structure():
    g = diamond()
    assert set(g.sources) == {"a", "z"}
    assert set(g.sinks) == {"e", "z"}
    assert g.depth("a") == 0 and g.depth("d") == 2 and g.depth("e") == 3
    assert set(g.successors("a")) == {"b", "c"}
    assert g.is_sink("e") and not g.is_sink("a")
    assert isinstance(g, LevelFamily)


def test_cycle_rejected_with_its_nodes():
    with pytest.raises(CycleError) as err:
        ExplicitDAG([(1, 2), (2, 3), (3, 1), (0, 1)])
    msg = str(err.value)
    assert "cycle" in msg and all(repr(n) in msg for n in (1, 2, 3))
    assert isinstance(err.value, ValueError)
    with pytest.raises(ValueError, match="self-loop"):
        ExplicitDAG([("x", "x")])


def test_successor_is_uniform_over_out_edges():
    g = diamond()
    rng = np.random.default_rng(0)
    draws = [g.sample_successor("a", rng) for _ in range(4000)]
    frac_b = draws.count("b") / len(draws)
    assert set(draws) == {"b", "c"} and abs(frac_b - 0.5) < 0.03
    with pytest.raises(ValueError, match="sink"):
        g.sample_successor("e", rng)


def test_k_step_transitions_follow_edges():
    chain = ExplicitDAG([(i, i + 1) for i in range(30)], k_max=5)
    rng = np.random.default_rng(1)
    steps = [chain.sample_successor(0, rng) for _ in range(2000)]
    assert set(steps) == {1, 2, 3, 4, 5}
    # stops at the sink
    assert all(chain.sample_successor(28, rng) in (29, 30) for _ in range(50))
    wrapped = KStepFamily(ExplicitDAG([(i, i + 1) for i in range(30)]), k_max=3)
    assert {wrapped.sample_successor(0, rng) for _ in range(500)} == {1, 2, 3}


def test_perturbation_returns_uniform_nodes():
    base = ExplicitDAG([(i, i + 1) for i in range(100)])
    rng = np.random.default_rng(2)
    never = PerturbedFamily(base, 0.0)
    assert all(never.sample_successor(5, rng) == 6 for _ in range(200))
    half = PerturbedFamily(base, 0.5)
    draws = np.array([half.sample_successor(5, rng) for _ in range(4000)])
    assert 0.45 < np.mean(draws != 6) < 0.55
    assert half.is_sink(100) and half.sample_source(rng) == 0  # everything else forwarded
    with pytest.raises(ValueError, match="p_perturb"):
        PerturbedFamily(base, 1.5)


def test_encode_decode_round_trip_json():
    g = ExplicitDAG([((0, 0), (0, 1)), ((0, 1), (1, 1))])
    for node in g.nodes:
        data = json.loads(json.dumps(g.encode(node)))
        assert g.decode(data) == node
    with pytest.raises(ValueError, match="not in this DAG"):
        g.decode([9, 9])


def test_mutate_defaults_to_a_successor():
    g = diamond()
    rng = np.random.default_rng(3)
    assert g.mutate("a", rng) in ("b", "c")
    assert g.mutate("e", rng) in g.sources  # a sink mutates into a fresh source
    g2 = ExplicitDAG([(0, 1)], mutate_fn=lambda n, r: 1 - n)
    assert g2.mutate(0, rng) == 1


def test_on_the_fly_dag_never_enumerates():
    # nodes are integers; an edge adds one of 3 bits; sink when 10 bits are set: 2**40 nodes
    def succ(x, rng):
        free = [i for i in range(40) if not x >> i & 1]
        return x | (1 << int(rng.choice(free)))

    g = OnTheFlyDAG(lambda rng: 0, succ, lambda x: bin(x).count("1") >= 10, k_max=3,
                    complexity=lambda x: {"bits": bin(x).count("1")})
    rng = np.random.default_rng(4)
    x = g.sample_source(rng)
    while not g.is_sink(x):
        y = g.sample_successor(x, rng)
        assert y & x == x and 1 <= bin(y).count("1") - bin(x).count("1") <= 3
        x = y
    assert g.complexity(x)["bits"] == 10


def test_axis_bucket_dag_leaper_shape():
    g = AxisBucketDAG((3, 3, 3, 3), items=lambda b: [f"{b}-{i}" for i in range(4)])
    assert len(g.buckets) == 81
    rng = np.random.default_rng(5)
    lv = g.sample_source(rng)
    assert lv[0] == (0, 0, 0, 0) and lv[1].startswith("(0, 0, 0, 0)")
    path = [lv]
    while not g.is_sink(path[-1]):
        nxt = g.sample_successor(path[-1], rng)
        diff = np.subtract(nxt[0], path[-1][0])
        assert diff.sum() == 1 and diff.min() == 0  # one axis incremented
        path.append(nxt)
    assert len(path) == 9 and path[-1][0] == (2, 2, 2, 2)
    assert g.decode(json.loads(json.dumps(g.encode(lv)))) == lv
    with pytest.raises(ValueError):
        g.decode({"bucket": [5, 0, 0, 0], "item": 0})


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 12), st.integers(0, 12)), min_size=1, max_size=40))
def test_random_graphs_are_accepted_iff_acyclic(edges):
    forward = [(u, v) for u, v in edges if u < v]
    g = ExplicitDAG(forward or [(0, 1)])
    for u, v in forward:
        assert g.depth(v) > g.depth(u)
    backward = [(u, v) for u, v in edges if u != v]
    has_cycle = any(u > v for u, v in backward) and any(u < v for u, v in backward)
    try:
        ExplicitDAG(backward or [(0, 1)])
    except CycleError:
        assert has_cycle


# --- batch forms (issue 16): one rng.integers call, the same draws as the one-level loops ------------------
def _same_rngs(seed=0, burn=0):
    a, b = np.random.default_rng(seed), np.random.default_rng(seed)
    for r in (a, b):
        r.integers(7, size=burn)  # leaves PCG64 holding half a 64-bit word for some seeds
    return a, b


@pytest.mark.parametrize("seed", range(8))
def test_explicit_dag_batch_forms_draw_like_the_loops(seed):
    rng = np.random.default_rng(seed)
    g = ExplicitDAG([(i, j) for i in range(30) for j in range(i + 1, 30) if rng.random() < 0.1], nodes=[99])
    levels = [g.nodes[i] for i in rng.integers(len(g), size=40)]  # sinks (incl. isolated 99) and inner nodes
    a, b = _same_rngs(seed, burn=seed)
    expected = [g.sample_source(b) if g.is_sink(v) else g.sample_successor(v, b) for v in levels]
    out, sinks = g.advance_batch(levels, a)
    assert out == expected and sinks.tolist() == [g.is_sink(v) for v in levels]
    assert a.bit_generator.state == b.bit_generator.state
    assert g.sample_source_batch(a, 17) == [g.sample_source(b) for _ in range(17)]
    assert g.sample_uniform_batch(a, 17) == [g.sample_uniform(b) for _ in range(17)]
    assert g.sample_source_batch(a, 0) == [] and g.advance_batch([], a)[0] == []
    assert a.bit_generator.state == b.bit_generator.state


def test_batch_forms_fall_back_to_the_loops_where_they_must():
    one_source = ExplicitDAG([("s", "a"), ("a", "b")])  # bounds of 1: no draw at all, in both forms
    a, b = _same_rngs()
    assert one_source.advance_batch(["s", "b", "a"], a)[0] == ["a", "s", "b"]
    assert a.bit_generator.state == b.bit_generator.state
    k2 = ExplicitDAG([(i, i + 1) for i in range(20)], k_max=2)  # K ~ U{1, 2}: the loop
    a, b = _same_rngs(3)
    assert k2.advance_batch([0, 5, 20], a)[0] == [k2.sample_successor(0, b), k2.sample_successor(5, b),
                                                  k2.sample_source(b)]

    class Shifted(ExplicitDAG):
        def sample_source(self, rng):
            return "s" if rng.random() < 2 else None

    g = Shifted([("s", "a")])
    assert g.sample_source_batch(np.random.default_rng(0), 2) == ["s", "s"]  # its own method, not the table
    assert g.advance_batch(["a"], np.random.default_rng(0))[0] == ["s"]
    with pytest.raises(ValueError, match="unknown node"):
        one_source.advance_batch(["nope"], np.random.default_rng(0))


def test_curricula_do_not_use_a_wrapped_familys_batch_forms():
    from pathcl.curricula.base import advance_levels, sample_sources

    base = ExplicitDAG([(i, i + 1) for i in range(50)])
    wrapped = PerturbedFamily(base, 1.0)  # every successor is a uniform node
    assert hasattr(wrapped, "advance_batch")  # forwarded by __getattr__ - which is why curricula look at the class
    a, b = _same_rngs()
    out, _ = advance_levels(wrapped, [0, 10, 20], a)
    assert out == [wrapped.sample_successor(v, b) for v in (0, 10, 20)]
    assert sample_sources(wrapped, a, 3) == [wrapped.sample_source(b) for _ in range(3)]


def test_num_levels_counts_nodes_and_sources():
    g = diamond()
    assert g.num_levels("uniform") == 6 and g.num_levels() == 6 and g.num_levels("source") == 2
    assert g.num_levels("easy") is None
    assert KStepFamily(g, 2).num_levels("source") == 2  # wrappers forward it: their new levels are the base's
