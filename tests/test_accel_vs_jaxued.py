"""The pure-python parts of benchmarks/accel_vs_jaxued.py: level conversion, suite export, patches, bookkeeping."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from pathcl.envs.maze import MazeFamily, MazeLevel, robustness_layouts, small_corridor_variants

_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "accel_vs_jaxued.py"


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("accel_vs_jaxued", _PATH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _level() -> MazeLevel:
    walls = np.zeros((13, 13), bool)
    walls[1, 3] = True  # row 1, col 3
    return MazeLevel(walls=walls, agent_pos=(2, 5), agent_dir=1, goal_pos=(12, 0), max_steps=450)


def test_positions_become_x_y_and_walls_keep_row_col(bench):
    a = bench.levels_to_jaxued([_level()])
    assert a["agent_pos"].tolist() == [[5, 2]]  # JaxUED: (x, y) = (col, row)
    assert a["goal_pos"].tolist() == [[0, 12]]
    assert a["wall_map"].shape == (1, 13, 13) and a["wall_map"][0, 1, 3] and a["wall_map"].sum() == 1
    assert a["agent_dir"].tolist() == [1] and a["max_steps"].tolist() == [450]
    assert a["agent_pos"].dtype == np.uint32 and a["agent_dir"].dtype == np.uint8


def test_conversion_round_trips(bench):
    rng = np.random.default_rng(0)
    family = MazeFamily()
    levels = list(robustness_layouts().values()) + small_corridor_variants()
    levels = [lv.replace(max_steps=250) for lv in levels] + [family.sample_uniform(rng) for _ in range(50)]
    a = bench.levels_to_jaxued(levels)
    back = bench.jaxued_to_levels(a["wall_map"], a["agent_pos"], a["goal_pos"], a["agent_dir"], 250)
    assert back == levels


def test_robustness_episodes_follow_pathcls_suite(bench):
    names, levels, layout = bench.robustness_episode_levels(20)
    assert names == list(robustness_layouts())
    assert len(levels) == 20 * len(names) and layout.tolist() == np.repeat(np.arange(len(names)), 20).tolist()
    corridor = [lv for lv, j in zip(levels, layout, strict=True) if names[j] == "SmallCorridor"]
    assert corridor == [small_corridor_variants()[i % 10] for i in range(20)]
    assert {lv.max_steps for lv in levels} == {450}


def test_export_is_pickle_free(bench, tmp_path):
    bench.export_suites(tmp_path / "levels.npz", episodes=3, layouts=7, paired_seed=1, num_actions=7)
    with np.load(tmp_path / "levels.npz", allow_pickle=False) as f:
        assert f["rob_wall_map"].shape == (30, 13, 13) and f["gen_wall_map"].shape == (7, 13, 13)
        assert f["rob_actions"].shape == (30, 450) and f["gen_actions"].max() <= 6
        assert [str(n) for n in f["rob_names"]] == list(robustness_layouts())
        assert set(f["gen_max_steps"].tolist()) == {250}


def _fake_script(bench, losses: int = 3) -> str:
    parts = ["import jax\n", "x = nn.OptimizedLSTMCell(features=256)\n" * 2,
             "optax.adam(learning_rate=linear_schedule, eps=1e-5),\n",
             "network = ActorCritic(env.action_space(env_params).n)\n",
             "env = Maze(normalize_obs=True)\n", ('metrics = {' + bench._LOSSES + '}\n') * losses,
             "def main():\n", bench._DRIVER_START, "    rng = 0\n", bench._DRIVER_END, "main()\n"]
    return "".join(parts)


def test_patches_apply_and_fail_loudly(bench):
    text, applied = bench.patch_reference(_fake_script(bench), {"patch_actions": True, "raw_obs": False})
    assert applied == ["lstm width", "constant lr", "3 actions", "batch bookkeeping", "driver"]
    assert "linear_schedule" not in text and "features=256" not in text and "normalize_obs=True" in text
    assert text.count("_accel_bench.batch_stats(rewards, dones)") == 3
    assert "return _accel_bench.reference_driver(locals(), globals())" in text and "rng = 0" not in text
    _, applied = bench.patch_reference(_fake_script(bench), {"patch_actions": False, "raw_obs": True})
    assert "3 actions" not in applied and "raw observations" in applied
    with pytest.raises(ValueError, match="batch bookkeeping"):
        bench.patch_reference(_fake_script(bench, losses=2), {})


def test_report_points(bench):
    assert bench.report_points(2000, 500) == [500, 1000, 1500, 2000]
    assert bench.report_points(25, 10) == [10, 20, 25]
    with pytest.raises(SystemExit):
        bench.report_points(30, 15)


def test_interval_bookkeeping_and_checkpoint_round_trip(bench):
    iv = bench._Interval()
    iv.add(0, {"episodes": np.array([1, 2]), "return_sum": np.array([0.0, 0.5]), "solved": np.array([0, 1])},
           1.0, 0.1, 0.1)
    iv.add(1, {"episodes": np.array([0, 4]), "return_sum": np.array([0.0, 2.0]), "solved": np.array([0, 1])},
           0.8, 0.2, 0.2, levels=None)
    s = iv.summary()
    assert s["replay_batches"] == 1 and s["replay_solved_rate"] == 1.0 and s["replay_mean_return"] == 0.5
    assert s["new_solved_rate"] == 0.5 and s["explore_solved_rate"] == 0.5 and s["entropy"] == 0.8
    again = bench._Interval(iv.arrays())
    assert again.summary() == s


def test_distinct_levels_per_batch(bench):
    a = bench.levels_to_jaxued([_level(), _level(), _level().replace(agent_dir=0)])
    batch = {k: v[None] for k, v in a.items()}
    assert bench._distinct(batch["wall_map"], batch["agent_pos"], batch["goal_pos"], batch["agent_dir"]) == 2.0
