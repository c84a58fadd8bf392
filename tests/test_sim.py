"""The simulated-student testbed (pathcl.sim) and the overhead benchmark (pathcl.overhead)."""

import argparse
import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pathcl.dag import LevelFamily, check_family
from pathcl.experiments.coverage import (
    add_bench_curricula_arguments,
    bench_curricula_main,
    coverage_benchmark,
    format_coverage_table,
)
from pathcl.sim import (
    CURRICULA,
    BlockGridDAG,
    LayeredDAG,
    SimulatedStudent,
    make_graph,
    run_coverage,
)


@pytest.fixture(scope="module")
def layered() -> LayeredDAG:
    return LayeredDAG()  # the default: 50 x 2000 = 10^5 nodes


@pytest.fixture(scope="module")
def grid() -> BlockGridDAG:
    return BlockGridDAG()  # 5x5, 6 blocks: 245,506 nodes


@pytest.fixture(scope="module")
def small() -> LayeredDAG:
    return LayeredDAG(layers=6, width=40, children=2, window=3)


def _undirected_distances(graph, u: int, t: int) -> dict[int, int]:
    """Reference BFS over successors + predecessors, node by node."""
    dist = {u: 0}
    frontier = [u]
    for d in range(1, t + 1):
        nxt = []
        for x in frontier:
            for y in list(graph.successors(x)) + list(graph.predecessors(x)):
                y = int(y)
                if y not in dist:
                    dist[y] = d
                    nxt.append(y)
        frontier = nxt
    return dist


# --- graph families -------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["layered", "grid"])
def test_families_satisfy_the_protocol(name, layered, grid):
    graph = layered if name == "layered" else grid
    assert isinstance(graph, LevelFamily) and check_family(graph) == []  # the protocol's behaviour
    assert graph.num_nodes >= 100_000
    rng = np.random.default_rng(0)
    for _ in range(200):
        v = graph.sample_uniform(rng)
        assert graph.decode(json.loads(json.dumps(graph.encode(v)))) == v
        assert set(graph.complexity(v)) >= {"depth"}
        m = graph.mutate(v, rng)
        assert graph.decode(graph.encode(m)) == m
        if graph.is_sink(v):
            assert graph.successors(v).size == 0
            with pytest.raises(ValueError, match="sink"):
                graph.sample_successor(v, rng)
        else:
            w = graph.sample_successor(v, rng)
            assert w in set(graph.successors(v).tolist())  # a real out-edge
            assert v in set(graph.predecessors(w).tolist())
            # acyclic by construction: every edge strictly increases the depth
            assert graph.complexity(w)["depth"] == graph.complexity(v)["depth"] + 1
    src = graph.sample_source(rng)
    assert graph.is_source(src) and graph.predecessors(src).size == 0


def test_layered_structure(layered):
    w = layered.width
    deg_out = np.diff(layered._fwd_ptr)
    deg_in = np.diff(layered._rev_ptr)
    assert (deg_out[: -w] >= layered.children).all() and (deg_out[-w:] == 0).all()  # sinks: last layer only
    assert (deg_in[:w] == 0).all() and (deg_in[w:] >= 1).all()  # sources: layer 0 only
    # every edge goes one layer down and stays within the window (cyclically)
    src = np.repeat(np.arange(layered.num_nodes), deg_out)
    assert (layered._fwd // w == src // w + 1).all()
    off = (layered._fwd % w - src % w) % w
    assert np.minimum(off, w - off).max() <= layered.window
    assert LayeredDAG(graph_seed=3).num_edges == LayeredDAG(graph_seed=3).num_edges


def test_layered_is_deterministic_per_seed():
    a, b, c = LayeredDAG(10, 50, graph_seed=1), LayeredDAG(10, 50, graph_seed=1), LayeredDAG(10, 50, graph_seed=2)
    assert np.array_equal(a._fwd, b._fwd) and np.array_equal(a._fwd_ptr, b._fwd_ptr)
    assert not np.array_equal(a._fwd, c._fwd)


def test_family_errors_name_the_parameter():
    with pytest.raises(ValueError, match="children"):
        LayeredDAG(layers=3, width=10, children=5, window=1)
    with pytest.raises(ValueError, match="rows \\* cols"):
        BlockGridDAG(rows=8, cols=8)
    with pytest.raises(ValueError, match="graph must be"):
        make_graph("tree")
    with pytest.raises(ValueError, match="outside"):
        LayeredDAG(3, 10, 2, 1).decode(30)
    with pytest.raises(ValueError, match="blocks"):
        BlockGridDAG(max_blocks=2).decode(0b111)


@pytest.mark.parametrize("t", [0, 1, 2, 3])
def test_ball_is_the_undirected_t_ball(small, t):
    for u in (0, 45, 130, 239):
        ref = _undirected_distances(small, u, t)
        assert small.ball(u, t).tolist() == sorted(ref)


@given(st.integers(0, 2**16 - 1), st.integers(0, 2))
@settings(max_examples=40, deadline=None)
def test_grid_ball_is_the_undirected_t_ball(mask, t):
    grid = BlockGridDAG(rows=4, cols=4, max_blocks=5)
    if mask.bit_count() > 5:
        mask = mask & 0b11111
    ball = grid.ball(mask, t)
    assert ball.tolist() == sorted(_undirected_distances(grid, mask, t))


# --- student --------------------------------------------------------------------------------------
def _student(graph, **kw):
    kw = {"hard_frac": 0.0, "return_noise": 0.0, "score_noise": 0.0, **kw}
    return SimulatedStudent(graph, **kw)


def test_cheap_after_a_mastered_predecessor_expensive_otherwise(small):
    s = _student(small, m_cheap=3, m_expensive=20, gen_frac=0.0)
    src = 0
    child = int(small.successors(src)[0])
    grandchild = int(small.successors(child)[0])
    assert s.cost(src) == 3  # sources are cheap
    assert s.cost(grandchild) == 20 and not s.has_prerequisite(grandchild)
    for _ in range(3):
        assert not s.is_mastered(src)
        s.train([src])
    assert s.is_mastered(src) and s.interactions == 3
    assert s.cost(child) == 3  # its predecessor is mastered now
    s.train([child] * 3)
    assert s.is_mastered(child)
    # an unrelated deep node without a mastered predecessor needs m_expensive rollouts
    deep = small.num_nodes - 1
    assert not s.has_prerequisite(deep)
    s.train([deep] * 19)
    assert not s.is_mastered(deep)
    s.train([deep])
    assert s.is_mastered(deep)


def test_hard_nodes_need_m_hard(small):
    s = _student(small, m_cheap=2, hard_frac=1.0, m_hard=7, m_expensive=30, gen_frac=0.0)
    assert not s.is_hard(0)  # sources never are
    s.train([0, 0])
    child = int(small.successors(0)[0])
    assert s.is_hard(child) and s.cost(child) == 7
    s.train([child] * 6)
    assert not s.is_mastered(child)
    s.train([child])
    assert s.is_mastered(child)
    frac = np.mean([SimulatedStudent(small, hard_frac=0.3).is_hard(v) for v in range(40, small.num_nodes)])
    assert 0.2 < frac < 0.4


@pytest.mark.parametrize("name", ["layered", "grid"])
def test_generalization_set_is_inside_the_t_ball(name, layered, grid):
    graph = layered if name == "layered" else grid
    rng = np.random.default_rng(1)
    sizes = []
    for t in (1, 2):
        s = SimulatedStudent(graph, t=t, gen_frac=0.4, seed=5)
        for _ in range(20):
            u = graph.sample_uniform(rng)
            g, ball = s.generalization_set(u), s.ball(u)
            assert u in g
            assert set(g.tolist()) <= set(ball.tolist())
            assert np.array_equal(g, SimulatedStudent(graph, t=t, gen_frac=0.4, seed=5).generalization_set(u))
            sizes.append((len(g) - 1) / max(len(ball) - 1, 1))
    assert 0.3 < np.mean(sizes) < 0.5  # about gen_frac of the ball, never all of it
    assert SimulatedStudent(graph, gen_frac=0.0).generalization_set(u).tolist() == [u]
    assert SimulatedStudent(graph, gen_frac=1.0).generalization_set(u).tolist() == ball.tolist()


def test_mastering_a_node_masters_its_generalization_set(small):
    s = _student(small, m_cheap=1, gen_frac=0.5, seed=2)
    g = s.generalization_set(0)
    assert s.train([0]) == len(g)
    assert all(s.is_mastered(v) for v in g.tolist())
    assert s.num_mastered == len(g) and s.coverage() == len(g) / small.num_nodes


def test_returns_and_scores(small):
    s = SimulatedStudent(small, m_cheap=4, hard_frac=0.0, seed=0)
    r, sc, ep = s.observe([0] * 64)
    assert r.shape == sc.shape == ep.shape == (64,)
    assert (r >= 0).all() and (r <= 1).all() and (sc >= 0).all() and (ep == 1).all()
    assert r.mean() < 0.2  # q = 0: below eps_es = 0.7
    for _ in range(4):
        s.train([0])
    r, _, _ = s.observe([0] * 64)
    assert r.mean() > 0.9 and (r >= 0.7).mean() > 0.95  # mastered: passes the MiniGrid early stop
    # pvl: high just after mastery through training, the critic then catches up
    q = _student(small, m_cheap=4)
    scores = []
    for _ in range(8):
        _, sc, _ = q.step([0])
        scores.append(sc[0])
    assert scores[4] == max(scores) and scores[4] > 0.5 and scores[-1] < 0.1
    # progress: learnable nodes score 1, nodes without a prerequisite m_cheap / m_expensive
    p = _student(small, score="progress", m_cheap=4, m_expensive=100)
    _, sc, _ = p.observe([0, small.num_nodes - 1])
    assert sc.tolist() == [1.0, 0.04]


def test_step_trains_only_training_batches(small):
    s = _student(small, m_cheap=1)
    s.step([0], train=False)
    assert not s.is_mastered(0) and s.evaluations == 1 and s.interactions == 0
    r, _, _ = s.step([0], train=True)
    assert r[0] == 0.0  # the rollout saw the pre-update student
    assert s.is_mastered(0)


def test_student_is_deterministic_under_a_seed(layered):
    def run(seed):
        s = SimulatedStudent(layered, seed=seed)
        rng = np.random.default_rng(0)
        out = []
        for _ in range(30):
            levels = [layered.sample_source(rng) for _ in range(16)]
            out.append(np.concatenate(s.step(levels)[:2]))
        return np.concatenate(out), s.num_mastered

    a, b, c = run(1), run(1), run(2)
    assert np.array_equal(a[0], b[0]) and a[1] == b[1]
    assert not np.array_equal(a[0], c[0])


def test_coverage_is_monotone_without_forgetting_and_not_with_it(layered):
    rng = np.random.default_rng(0)
    levels = [[layered.sample_source(rng) if rng.random() < 0.7 else layered.sample_uniform(rng)
               for _ in range(32)] for _ in range(150)]
    s = SimulatedStudent(layered, forget_rate=0.0)
    cov = []
    for batch in levels:
        s.step(batch)
        cov.append(s.coverage())
    assert np.all(np.diff(cov) >= 0) and cov[-1] > 0
    f = SimulatedStudent(layered, forget_rate=0.05)
    cov_f = []
    for batch in levels:
        f.step(batch)
        cov_f.append(f.coverage())
    assert np.any(np.diff(cov_f) < 0)


def test_student_errors_name_the_parameter(small):
    with pytest.raises(ValueError, match="gen_frac"):
        SimulatedStudent(small, gen_frac=1.5)
    with pytest.raises(ValueError, match="m_expensive"):
        SimulatedStudent(small, m_cheap=10, m_expensive=5)
    with pytest.raises(ValueError, match="score must be"):
        SimulatedStudent(small, score="td")


# --- driver and benchmark -------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["dr", "path"])
def test_tiny_coverage_run(name, small):
    s = SimulatedStudent(small)
    hp = {} if name == "dr" else {"buffer_size": 64, "switch_after": 5, "switch_check_interval": 10}
    run = run_coverage(name, small, s, budget=60, batch_size=8, seed=0, checkpoints=[0, 20, 40, 60], **hp)
    assert run.checkpoints.tolist() == [0, 20, 40, 60]
    assert np.all(np.isfinite(run.coverage)) and (run.coverage >= 0).all() and (run.coverage <= 1).all()
    assert run.coverage[0] == 0 and np.all(np.diff(run.coverage) >= 0)
    assert run.train_batches == 60 and run.total_batches >= 60
    again = run_coverage(name, small, s, budget=60, batch_size=8, seed=0, checkpoints=[0, 20, 40, 60], **hp)
    assert np.array_equal(run.coverage, again.coverage)  # reset + seeds: reproducible
    if name == "path":
        assert run.coverage[-1] > 0
        assert run.switch_update is not None and run.final_stats["phase"] == "active"


def test_exploratory_batches_do_not_count(small):
    s = SimulatedStudent(small)
    run = run_coverage("robust-plr", small, s, budget=30, batch_size=8, seed=0, buffer_size=16)
    assert run.train_batches == 30 and run.total_batches > 30
    assert s.interactions == 30 * 8 and s.evaluations == (run.total_batches - 30) * 8


def test_checkpoints_are_validated(small):
    with pytest.raises(ValueError, match="checkpoints"):
        run_coverage("dr", small, SimulatedStudent(small), budget=10, checkpoints=[5, 20])


def test_benchmark_table_json_and_png(tmp_path):
    png = tmp_path / "cov.png"
    res = coverage_benchmark(
        curricula=("dr", "path-random", "path"), budgets=(20, 40), seeds=(0, 1),
        graph_params={"layers": 6, "width": 40, "children": 2, "window": 3},
        hparams={"buffer_size": 32, "switch_after": 2, "switch_check_interval": 5}, batch_size=8,
        out_png=str(png), verbose=False, curve_points=5)
    json.dumps(res)  # JSON-safe
    assert res["budgets"] == [20, 40] and set(res["curricula"]) == {"dr", "path-random", "path"}
    for row in res["curricula"].values():
        assert len(row["mean"]) == len(row["se"]) == 2 and len(row["runs"]) == 2
        assert all(0 <= m <= 1 for m in row["mean"]) and all(se >= 0 for se in row["se"])
    assert res["config"]["hparams"]["path"]["buffer_size"] == 32 and "eps_p" not in res["config"]["hparams"]["dr"]
    par = coverage_benchmark(
        curricula=("dr", "path-random", "path"), budgets=(20, 40), seeds=(0, 1),
        graph_params={"layers": 6, "width": 40, "children": 2, "window": 3},
        hparams={"buffer_size": 32, "switch_after": 2, "switch_check_interval": 5}, batch_size=8,
        verbose=False, curve_points=5, workers=2)
    assert par["curricula"] == {k: {**v, "wall_s": par["curricula"][k]["wall_s"],
                                    "curriculum_ms_per_batch": par["curricula"][k]["curriculum_ms_per_batch"]}
                                for k, v in res["curricula"].items()}  # same numbers in parallel
    table = format_coverage_table(res)
    assert "path-random" in table and "+-" in table
    assert png.stat().st_size > 1000 and png.read_bytes()[:4] == b"\x89PNG"


def test_cli_functions(tmp_path, capsys):
    parser = add_bench_curricula_arguments(argparse.ArgumentParser())
    args = parser.parse_args(["--curricula", "dr,path-random", "--budgets", "10,20", "--seeds", "1",
                              "--layers", "5", "--width", "30", "--children", "2", "--window", "2",
                              "--batch-size", "4", "--buffer-size", "16", "--json", "--quiet",
                              "--out", str(tmp_path / "c.png"), "--gen-frac", "0.3", "--m-cheap", "2"])
    assert bench_curricula_main(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["config"]["student_params"]["gen_frac"] == 0.3 and out["budgets"] == [10, 20]
    defaults = parser.parse_args([])
    assert defaults.curricula == list(CURRICULA) and defaults.seeds >= 3 and len(defaults.budgets) >= 3


def test_overhead_measures_every_curriculum(capsys):
    from pathcl.overhead import add_bench_overhead_arguments, bench_overhead_main, measure_overhead

    res = measure_overhead(("dr", "path-random", "path"), buffer_size=64, batch_size=8, repeats=5, warmup=3,
                           family=LayeredDAG(5, 30, 2, 2))
    assert set(res) == {"dr", "path-random", "path"}
    assert res["path"]["phase"] == "active" and res["path-random"]["phase"] == "random"
    assert all(row["sample_update_ms"] > 0 and row["p90_ms"] >= row["sample_update_ms"] for row in res.values())
    args = add_bench_overhead_arguments(argparse.ArgumentParser()).parse_args(
        ["--curricula", "dr", "--repeats", "3", "--buffer-size", "64", "--json"])
    assert bench_overhead_main(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"layered", "explicit"} and all(set(rows) == {"dr"} for rows in out.values())


def test_overhead_prints_a_table_per_family_and_rejects_unknown_ones(capsys):
    from pathcl.overhead import add_bench_overhead_arguments, bench_overhead_main

    parser = add_bench_overhead_arguments(argparse.ArgumentParser())
    assert bench_overhead_main(parser.parse_args(["--curricula", "dr,path-active", "--repeats", "3",
                                                  "--buffer-size", "64"])) == 0
    out = capsys.readouterr().out
    assert "layered: pathcl.sim.LayeredDAG" in out and "explicit: ExplicitDAG, 40k" in out
    assert out.count("path-active") == 2
    with pytest.raises(ValueError, match="unknown overhead family 'maze'"):
        bench_overhead_main(parser.parse_args(["--families", "maze"]))


def test_explicit_overhead_dag_is_layered_with_sources_and_sinks_at_the_ends():
    from pathcl.overhead import explicit_overhead_dag

    dag = explicit_overhead_dag(layers=4, width=50, children=3, seed=1)
    assert len(dag) == 200
    assert set(dag.sources) == set(range(50)) and set(dag.sinks) == set(range(150, 200))
    for u in dag.nodes:
        kids = dag.successors(u)
        assert all(v // 50 == u // 50 + 1 for v in kids)
        assert len(kids) >= (3 if u < 150 else 0) and len(set(kids)) == len(kids)
    assert [dag.depth(u) for u in (0, 75, 199)] == [0, 1, 3]


@pytest.mark.parametrize("seed", range(6))
def test_layered_dag_batch_forms_draw_like_the_loops(seed):
    """advance_batch / sample_source_batch / sample_uniform_batch: same levels, same generator state."""
    g = LayeredDAG(5, 30, 2, 2)
    levels = np.random.default_rng(seed).integers(g.num_nodes, size=40).tolist() + [g.num_nodes - 1, 0]
    a, b = np.random.default_rng(seed), np.random.default_rng(seed)
    a.integers(7, size=seed), b.integers(7, size=seed)  # for odd seeds PCG64 holds half a word
    expected = [g.sample_source(b) if g.is_sink(v) else g.sample_successor(v, b) for v in levels]
    out, sinks = g.advance_batch(levels, a)
    assert out == expected and sinks.tolist() == [g.is_sink(v) for v in levels]
    assert g.sample_source_batch(a, 9) == [g.sample_source(b) for _ in range(9)]
    assert g.sample_uniform_batch(a, 9) == [g.sample_uniform(b) for _ in range(9)]
    assert g.advance_batch([], a)[0] == [] and g.sample_uniform_batch(a, 0) == []
    assert a.bit_generator.state == b.bit_generator.state
    with pytest.raises(ValueError, match="outside this LayeredDAG"):
        g.advance_batch([3, -1], a)
