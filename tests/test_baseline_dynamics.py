"""examples/baseline_dynamics.py: the side-by-side table of evaluations and training dynamics of maze runs."""

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def tool():
    spec = importlib.util.spec_from_file_location("baseline_dynamics", ROOT / "examples" / "baseline_dynamics.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _run(tmp_path, name, rows, evals):
    d = tmp_path / name
    (d / "eval").mkdir(parents=True)
    (d / "config.json").write_text(json.dumps({"config": {"curriculum_hparams": {"buffer_size": 8}},
                                               "git_commit": "abcdef123"}))
    (d / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    for u, ev in evals.items():
        (d / "eval" / f"update_{u}.json").write_text(json.dumps({"update": u, **ev}))
    return d


def test_points_average_the_window_up_to_each_update_and_skip_updates_not_reached(tmp_path, tool, capsys):
    rows = [{"update": u, "solved_rate": u / 100, "entropy": 1.0, "train_level_blocks": 2.0,
             "train_level_shortest_path": 3.0, "level_blocks": 9.0, "distinct_levels": 4.0,
             "curriculum": {"score_mean": 0.5, "score_max": 0.75}} for u in (10, 20, 30, 40)]
    ev = {"robustness": {"mean_solved_rate": 0.25, "solved_rate": {"Maze": 0.5}},
          "generalization": {"solved_rate": 0.75}}
    run = _run(tmp_path, "run-a", rows, {20: ev})
    (p20,) = tool.dynamics(run, [20, 50], window=20)  # 50 is past the run's end: left out
    assert p20["solved"] == pytest.approx(0.15)  # the lines of updates 10 and 20
    assert p20["robust"] == 0.25 and p20["gen"] == 0.75 and p20["layouts"] == {"Maze": 0.5}
    assert (p20["blocks"], p20["path"], p20["levels_of"]) == (2.0, 3.0, "train")  # the training batches' levels
    assert p20["score"] == 0.5 and p20["max"] == 0.75 and p20["distinct"] == 4.0 and p20["explore"] is None
    assert tool.main([str(tmp_path), "--at", "20", "--layouts"]) == 0
    out = capsys.readouterr().out
    assert "| run-a (N 8, abcdef1) | 20 | 0.250 | 0.750 | 0.15 |" in out and "| 0.50 |" in out


def test_no_run_directory_is_one_error_and_exit_2(tmp_path, tool, capsys):
    assert tool.main([str(tmp_path / "none")]) == 2
    assert capsys.readouterr().err.startswith("baseline_dynamics: error:")
