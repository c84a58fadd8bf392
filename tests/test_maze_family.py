"""Maze levels, the level family (DR, PATH DAG, ACCEL mutator), serialisation and the test suites."""

from __future__ import annotations

import json
from collections import Counter
from importlib import resources

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pathcl.dag import KStepFamily, LevelFamily, PerturbedFamily, check_family
from pathcl.envs.maze import (
    MazeFamily,
    MazeLevel,
    generalization_layouts,
    robustness_layouts,
    small_corridor_variants,
    stack_levels,
)

FAMILY = MazeFamily()
ROBUSTNESS_NAMES = [
    "NineRooms",
    "NineRoomsFewerDoors",
    "SixteenRooms",
    "SixteenRoomsFewerDoors",
    "SmallCorridor",
    "Labyrinth",
    "Labyrinth2",
    "Maze",
    "Maze2",
    "Maze3",
]


def rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)


def empty_rows() -> list[str]:
    rows = ["." * 13 for _ in range(13)]
    rows[0] = "A" + rows[0][1:]
    rows[12] = rows[12][:12] + "G"
    return rows


# --- MazeLevel ------------------------------------------------------------------------------------
def test_level_value_semantics_and_immutability():
    a = MazeLevel.from_rows(empty_rows(), agent_dir=2)
    b = MazeLevel.from_rows(empty_rows(), agent_dir=2)
    assert a == b and hash(a) == hash(b) and len({a, b}) == 1
    assert a != a.replace(agent_dir=1) and a != a.replace(max_steps=100)
    with pytest.raises(ValueError):
        a.walls[3, 3] = True  # read-only
    walls = np.zeros((13, 13), bool)
    c = MazeLevel(walls, (0, 0), 0, (1, 1))
    walls[5, 5] = True  # the level keeps its own copy
    assert c.num_blocks == 0


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(walls=np.zeros((12, 13), bool)), "shape"),
        (dict(agent_pos=(13, 0)), "outside"),
        (dict(goal_pos=(0, 0)), "differ"),
        (dict(agent_dir=4), "agent_dir"),
        (dict(agent_dir="north"), "agent_dir"),
        (dict(max_steps=0), "max_steps"),
        (dict(max_steps=2.5), "max_steps"),
        (dict(walls=np.eye(13, dtype=bool)), "on a wall"),
    ],
)
def test_level_validation(kwargs, match):
    fields = dict(walls=np.zeros((13, 13), bool), agent_pos=(0, 0), agent_dir=0, goal_pos=(5, 6))
    fields.update(kwargs)
    with pytest.raises(ValueError, match=match):
        MazeLevel(**fields)


def test_to_arrays_uses_full_grid_coordinates():
    rows = empty_rows()
    rows[4] = "..#.........."
    level = MazeLevel.from_rows(rows, agent_dir="up", max_steps=123)
    arrays = level.to_arrays()
    assert arrays.walls.shape == (15, 15) and arrays.walls.dtype == bool
    walls = np.asarray(arrays.walls)
    assert walls[0].all() and walls[-1].all() and walls[:, 0].all() and walls[:, -1].all()
    assert walls[5, 3] and walls[1:-1, 1:-1].sum() == 1
    assert tuple(np.asarray(arrays.agent_pos)) == (1, 1)
    assert tuple(np.asarray(arrays.goal_pos)) == (13, 13)
    assert int(arrays.agent_dir) == 3 and int(arrays.max_steps) == 123


def test_stack_levels_adds_a_batch_axis():
    levels = [FAMILY.sample_uniform(rng(i)) for i in range(4)]
    batch = stack_levels(levels)
    assert batch.walls.shape == (4, 15, 15) and batch.agent_pos.shape == (4, 2)
    assert batch.agent_dir.shape == (4,) and batch.max_steps.shape == (4,)
    for i, level in enumerate(levels):
        np.testing.assert_array_equal(batch.walls[i], level.full_walls())
        assert tuple(np.asarray(batch.goal_pos[i]) - 1) == level.goal_pos
    assert FAMILY.stack(levels).walls.shape == (4, 15, 15)
    with pytest.raises(ValueError, match="at least one"):
        stack_levels([])


# --- the protocol ---------------------------------------------------------------------------------
def test_family_implements_the_protocol_and_wrappers():
    assert isinstance(FAMILY, LevelFamily)
    assert check_family(FAMILY) == [] and check_family(PerturbedFamily(FAMILY, 0.5)) == []
    g = rng(1)
    level = FAMILY.sample_source(g)
    assert KStepFamily(FAMILY, 1).sample_successor(level, g).num_blocks == 1
    perturbed = PerturbedFamily(FAMILY, 1.0)
    assert isinstance(perturbed.sample_successor(level, g), MazeLevel)
    assert perturbed.stack([level]).walls.shape == (1, 15, 15)


def test_family_randomness_comes_only_from_the_generator():
    for method in ("sample_source", "sample_uniform", "sample_easy"):
        assert getattr(FAMILY, method)(rng(5)) == getattr(FAMILY, method)(rng(5))
    level = FAMILY.sample_uniform(rng(2))
    assert FAMILY.sample_successor(level, rng(9)) == FAMILY.sample_successor(level, rng(9))
    assert FAMILY.mutate(level, rng(9)) == FAMILY.mutate(level, rng(9))


@pytest.mark.parametrize("kwargs", [dict(max_blocks=-1), dict(max_blocks=168), dict(k_max=0), dict(max_steps=0)])
def test_family_rejects_bad_settings(kwargs):
    with pytest.raises(ValueError):
        MazeFamily(**kwargs)


# --- sources and DR -------------------------------------------------------------------------------
def test_sources_are_empty_rooms_with_random_start_goal_direction():
    g = rng(0)
    sources = [FAMILY.sample_source(g) for _ in range(200)]
    assert all(s.num_blocks == 0 and s.agent_pos != s.goal_pos and s.max_steps == 250 for s in sources)
    assert {s.agent_dir for s in sources} == {0, 1, 2, 3}
    assert len({s.agent_pos for s in sources}) > 50 and len({s.goal_pos for s in sources}) > 50
    easy = FAMILY.sample_easy(g)
    assert easy.num_blocks == 0 and not FAMILY.is_sink(easy)


def test_dr_levels_are_valid_and_cover_0_to_60_blocks():
    g = rng(0)
    levels = [FAMILY.sample_uniform(g) for _ in range(2000)]
    counts = [level.num_blocks for level in levels]
    assert min(counts) == 0 and max(counts) == 60
    assert 27 < np.mean(counts) < 33  # U{0..60} has mean 30
    for level in levels:  # never overlapping (MazeLevel also checks this on construction)
        assert not level.walls[level.agent_pos] and not level.walls[level.goal_pos]
        assert level.agent_pos != level.goal_pos
    assert {level.agent_dir for level in levels} == {0, 1, 2, 3}


# --- the PATH DAG ---------------------------------------------------------------------------------
def test_successors_only_add_blocks_k_in_1_to_5():
    g = rng(0)
    increments = Counter()
    for _ in range(300):
        level = FAMILY.sample_uniform(g)
        if FAMILY.is_sink(level):
            continue
        child = FAMILY.sample_successor(level, g)
        assert (child.walls >= level.walls).all()  # blocks are only added
        assert not child.walls[level.agent_pos] and not child.walls[level.goal_pos]
        assert (child.agent_pos, child.goal_pos, child.agent_dir, child.max_steps) == (
            level.agent_pos,
            level.goal_pos,
            level.agent_dir,
            level.max_steps,
        )
        increments[child.num_blocks - level.num_blocks] += 1
    assert set(increments) == {1, 2, 3, 4, 5}


def test_paths_end_at_a_sink_with_exactly_60_blocks():
    g = rng(1)
    for _ in range(5):
        level, steps = FAMILY.sample_source(g), 0
        while not FAMILY.is_sink(level):
            level = FAMILY.sample_successor(level, g)
            assert level.num_blocks <= 60
            steps += 1
        assert level.num_blocks == 60 and steps >= 12  # at most 5 blocks per transition
        with pytest.raises(ValueError, match="sink"):
            FAMILY.sample_successor(level, g)


def test_successor_stops_early_at_the_sink():
    g = rng(2)
    level = FAMILY.sample_source(g)
    while level.num_blocks < 58:
        level = FAMILY.add_block(level, g)
    children = {FAMILY.sample_successor(level, g).num_blocks for _ in range(50)}
    assert children == {59, 60}


def test_no_free_cell_is_a_sink():
    family = MazeFamily(max_blocks=167)
    walls = np.ones((13, 13), bool)
    walls[0, 0] = walls[12, 12] = False
    level = MazeLevel(walls, (0, 0), 0, (12, 12))
    assert level.num_blocks == 167 and family.is_sink(level)
    level = level.replace(walls=walls & ~np.eye(13, dtype=bool))
    assert not family.is_sink(level)
    three = MazeLevel.from_rows(["A##" + "#" + "." * 9] + ["." * 13] * 11 + ["." * 12 + "G"])
    assert MazeFamily(max_blocks=3).is_sink(three) and not MazeFamily(max_blocks=4).is_sink(three)


# --- ACCEL ----------------------------------------------------------------------------------------
def test_mutate_is_one_dcd_edit():
    g = rng(0)
    kinds = Counter()
    level = FAMILY.sample_easy(g)
    for _ in range(3000):
        child = FAMILY.mutate(level, g)
        changed = int((child.walls != level.walls).sum())
        assert changed <= 1
        assert (child.agent_pos, child.agent_dir, child.max_steps) == (
            level.agent_pos,
            level.agent_dir,
            level.max_steps,
        )
        assert child.num_blocks <= 60
        if child.goal_pos != level.goal_pos:
            kinds["goal"] += 1
            assert (child.walls <= level.walls).all()  # a goal edit may clear its cell, never adds blocks
        elif child.num_blocks > level.num_blocks:
            kinds["wall"] += 1
        elif child.num_blocks < level.num_blocks:
            kinds["clear"] += 1
        else:
            kinds["no-op"] += 1
        level = child
    assert set(kinds) == {"goal", "wall", "clear", "no-op"}


def test_mutate_respects_the_block_cap():
    family = MazeFamily(max_blocks=5)
    g = rng(3)
    level = family.sample_easy(g)
    for _ in range(500):
        level = family.mutate(level, g)
        assert level.num_blocks <= 5


# --- complexity -----------------------------------------------------------------------------------
def test_complexity_of_known_layouts():
    # BFS lengths recorded in the suite file's notes (from dcd's layouts).
    expected = {"NineRooms": 20, "NineRoomsFewerDoors": 34, "SixteenRooms": 20, "SixteenRoomsFewerDoors": 22}
    expected |= {"Labyrinth": 96, "Labyrinth2": 96, "Maze": 40, "Maze2": 56, "Maze3": 39}
    layouts = robustness_layouts()
    for name, length in expected.items():
        c = FAMILY.complexity(layouts[name])
        assert c == {"blocks": float(layouts[name].num_blocks), "shortest_path": float(length), "solvable": 1.0}
    walled = MazeLevel.from_rows(["A#" + "." * 11] + ["##" + "." * 11] + ["." * 12 + "G"] + ["." * 13] * 10)
    assert FAMILY.complexity(walled) == {"blocks": 3.0, "shortest_path": -1.0, "solvable": 0.0}


# --- encode / decode ------------------------------------------------------------------------------
def test_encode_decode_round_trip_through_json():
    g = rng(0)
    levels = [FAMILY.sample_uniform(g) for _ in range(50)] + list(robustness_layouts().values())
    for level in levels:
        data = json.loads(json.dumps(FAMILY.encode(level)))
        assert set(data) == {"rows", "agent_dir", "max_steps"} and len(data["rows"]) == 13
        assert FAMILY.decode(data) == level


def bad(**changes):
    data = {"rows": empty_rows(), "agent_dir": 0, "max_steps": 250}
    data.update(changes)
    return data


@pytest.mark.parametrize(
    "data, match",
    [
        ("not a dict", "dict"),
        ({"agent_dir": 0}, "rows"),
        (bad(rows="A" * 13), "list"),
        (bad(rows=empty_rows()[:12]), "13 rows"),
        (bad(rows=empty_rows() + ["." * 13]), "13 rows"),
        (bad(rows=[empty_rows()[0] + "."] + empty_rows()[1:]), "row 0"),
        (bad(rows=empty_rows()[:5] + ["..x.........."] + empty_rows()[6:]), "unknown character"),
        (bad(rows=["." * 13] + empty_rows()[1:]), "exactly one 'A'"),
        (bad(rows=empty_rows()[:5] + ["A" + "." * 12] + empty_rows()[6:]), "exactly one 'A'"),
        (bad(rows=empty_rows()[:12] + ["." * 13]), "exactly one 'G'"),
        (bad(rows=empty_rows()[:5] + ["G" + "." * 12] + empty_rows()[6:]), "exactly one 'G'"),
        (bad(rows=empty_rows()[:5] + [None] + empty_rows()[6:]), "row 5"),
        (bad(agent_dir=4), "agent_dir"),
        (bad(agent_dir="north"), "agent_dir"),
        (bad(agent_dir=[1]), "agent_dir"),
        (bad(max_steps=0), "max_steps"),
        (bad(max_steps="250"), "max_steps"),
        (bad(extra=1), "unknown keys"),
    ],
)
def test_decode_rejects_malformed_input(data, match):
    with pytest.raises(ValueError, match=match):
        FAMILY.decode(data)


@settings(max_examples=150, deadline=None)
@given(
    rows=st.lists(st.text(alphabet="#.AGx", min_size=12, max_size=14), min_size=12, max_size=14),
    agent_dir=st.one_of(st.integers(-1, 5), st.sampled_from(["right", "up", "?"]), st.none()),
)
def test_decode_either_round_trips_or_raises_value_error(rows, agent_dir):
    data = {"rows": rows, "agent_dir": agent_dir, "max_steps": 250}
    try:
        level = FAMILY.decode(data)
    except ValueError:
        return
    assert FAMILY.decode(FAMILY.encode(level)) == level
    assert level.to_rows() == rows


# --- suites ---------------------------------------------------------------------------------------
def test_robustness_layouts_keep_start_goal_direction_max_steps():
    layouts = robustness_layouts()
    assert list(layouts) == ROBUSTNESS_NAMES
    suite_file = resources.files("pathcl.envs.maze") / "data" / "maze_robustness_suite.json"
    spec = json.loads(suite_file.read_text())["layouts"]
    for name, level in layouts.items():
        assert level.agent_pos == tuple(spec[name]["agent_start"])
        assert level.agent_dir == 0 and level.max_steps == 450
        if spec[name]["goal"] is not None:
            assert level.goal_pos == tuple(spec[name]["goal"])
            assert level.to_rows() == spec[name]["rows"]
        assert MazeLevel.from_rows(level.to_rows(), level.agent_dir, level.max_steps) == level
    assert layouts["SmallCorridor"].goal_pos == (5, 2)
    assert robustness_layouts(small_corridor_goal=9)["SmallCorridor"].goal_pos == (7, 10)
    with pytest.raises(ValueError, match="small_corridor_goal"):
        robustness_layouts(small_corridor_goal=10)


def test_small_corridor_variants():
    variants = small_corridor_variants()
    assert len(variants) == 10 and len({v.goal_pos for v in variants}) == 10
    assert all(FAMILY.complexity(v)["solvable"] == 1.0 for v in variants)
    assert len({v.walls.tobytes() for v in variants}) == 1


def test_generalization_layouts_are_fixed_dr_draws():
    levels = generalization_layouts(n=30, seed=0)
    g = rng(0)
    assert levels == [FAMILY.sample_uniform(g) for _ in range(30)]
    assert generalization_layouts(n=30, seed=0) == levels
    assert generalization_layouts(n=30, seed=1) != levels
    assert len(generalization_layouts()) == 1000
