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
    LevelFamilyError,
    OnTheFlyDAG,
    PerturbedFamily,
    check_family,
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


# --- check_family: the level-family protocol, exercised -----------------------------------------------------------


def test_check_family_passes_the_shipped_families():
    pytest.importorskip("jax")  # the env packages import the train extra
    from pathcl.envs.bipedal import BipedalFamily
    from pathcl.envs.leaper import LeaperFamily
    from pathcl.envs.maze import MazeFamily

    for family in (MazeFamily(), BipedalFamily(), LeaperFamily(), diamond(), ExplicitDAG([(0, 1), (1, 2)], k_max=3),
                   AxisBucketDAG((3, 3)), KStepFamily(diamond(), 3), PerturbedFamily(MazeFamily(), 0.5)):
        assert check_family(family) == [], type(family).__name__


class Toy:
    """A correct family over the chain 0 -> 1 -> ... -> 5 (levels are ints); the tests below break one thing each."""

    def sample_source(self, rng):
        return int(rng.integers(2))

    def sample_successor(self, level, rng):
        if self.is_sink(level):
            raise ValueError("sink")
        return level + 1

    def is_sink(self, level):
        return level >= 5

    def sample_uniform(self, rng):
        return int(rng.integers(6))

    def mutate(self, level, rng):
        return int(np.clip(level + rng.integers(-1, 2), 0, 5))

    def encode(self, level):
        return level

    def decode(self, data):
        if not (isinstance(data, int) and 0 <= data <= 5):
            raise ValueError(f"not a level: {data!r}")
        return data

    def complexity(self, level):
        return {"depth": float(level)}


def _only_problem(family, *words):
    problems = check_family(family, raise_error=False)
    assert len(problems) == 1, problems
    assert all(w in problems[0] for w in words), problems[0]
    return problems[0]


def test_the_toy_family_passes():
    assert check_family(Toy()) == []


def test_check_family_raises_one_error_listing_the_problems():
    class Broken(Toy):
        def is_sink(self, level):
            return 1 if level >= 5 else 0  # an int, not a bool

        def encode(self, level):
            return {level}  # a set: not JSON

    with pytest.raises(LevelFamilyError) as err:
        check_family(Broken())
    assert isinstance(err.value, ValueError) and len(err.value.problems) >= 1
    assert str(err.value).count("\n  - ") == len(err.value.problems)
    assert "JSON" in str(err.value)


def test_a_missing_method_is_named():
    class NoMutate(Toy):
        mutate = None

    _only_problem(NoMutate(), "missing protocol method", "mutate")


def test_a_generator_with_its_own_random_state_is_not_deterministic():
    class Global(Toy):
        def __init__(self):
            self.own = np.random.default_rng()  # its own stream: not the rng it is given

        def sample_uniform(self, rng):
            return int(self.own.integers(6))

    _only_problem(Global(), "sample_uniform(rng) is not deterministic")


def test_a_mutation_that_leaves_the_family_is_caught():
    class Escapes(Toy):
        def mutate(self, level, rng):
            return level + 10  # decode rejects it

    _only_problem(Escapes(), "mutate(level, rng)", "not a level of the family", "decode")


def test_a_successor_that_leaves_the_family_is_caught():
    class Escapes(Toy):
        def sample_successor(self, level, rng):
            if self.is_sink(level):
                raise ValueError("sink")
            return str(level + 1)  # decode rejects it

    assert any("sample_successor(level, rng)" in p and "not a level of the family" in p
               for p in check_family(Escapes(), raise_error=False))


def test_an_encode_decode_that_does_not_round_trip_is_caught():
    class Lossy(Toy):
        def decode(self, data):
            return 0  # every level comes back as 0

    assert any("decode does not invert encode" in p for p in check_family(Lossy(), raise_error=False))


def test_a_sink_with_a_successor_is_caught():
    class SinkMoves(Toy):
        def sample_successor(self, level, rng):
            return min(level + 1, 5)  # at the sink: returns it again instead of raising

    _only_problem(SinkMoves(), "sample_successor(sink, rng)", "raise ValueError")


def test_a_self_loop_is_caught():
    class Stays(Toy):
        def sample_successor(self, level, rng):
            if self.is_sink(level):
                raise ValueError("sink")
            return level if level == 0 else level + 1

    _only_problem(Stays(), "self-loop")


def test_an_endless_path_is_caught():
    class Endless(Toy):
        def is_sink(self, level):
            return False

        def sample_successor(self, level, rng):
            return level + 1 if level < 5 else 4  # 4 -> 5 -> 4: never a sink

    assert any("no sink within" in p for p in check_family(Endless(), raise_error=False, max_depth=50))


def test_complexity_of_the_wrong_kind_is_caught():
    class Words(Toy):
        def complexity(self, level):
            return {"depth": "deep"}

    assert any("complexity returned" in p for p in check_family(Words(), raise_error=False))


def test_a_batch_form_unlike_its_loop_is_caught():
    class FastButWrong(Toy):
        def sample_uniform_batch(self, rng, k):
            return [int(x) for x in rng.integers(6, size=k)][::-1]  # the loop's draws, reversed

    _only_problem(FastButWrong(), "sample_uniform_batch(rng, k) differs from its loop")


def test_a_batch_form_that_draws_differently_is_caught():
    class ExtraDraw(Toy):
        def sample_source_batch(self, rng, k):
            out = [self.sample_source(rng) for _ in range(k)]
            rng.random()  # one draw more than the loop
            return out

    _only_problem(ExtraDraw(), "sample_source_batch(rng, k) leaves the rng in another state")


def test_an_advance_batch_unlike_its_loop_is_caught():
    class NoRestart(Toy):
        def advance_batch(self, levels, rng):
            sinks = np.array([self.is_sink(lv) for lv in levels])
            return [lv if s else lv + 1 for lv, s in zip(levels, sinks, strict=True)], sinks  # a sink stays

    _only_problem(NoRestart(), "advance_batch(levels, rng) differs from its loop")


def test_a_num_levels_below_the_draws_is_caught():
    class Undercount(Toy):
        def num_levels(self, kind="uniform"):
            return 2 if kind == "uniform" else None

    _only_problem(Undercount(), "num_levels('uniform') is 2")


def test_a_method_that_raises_is_reported_not_propagated():
    class Crashes(Toy):
        def complexity(self, level):
            raise RuntimeError("boom")

    assert any("complexity raised RuntimeError: boom" in p for p in check_family(Crashes(), raise_error=False))
