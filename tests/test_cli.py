"""The command line: bad input is one line on stderr and exit code 2; nothing existing is overwritten."""

import json
import subprocess
import sys

import pytest

from pathcl.cli import main


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def one_line_error(code, err, *needles):
    assert code == 2
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for needle in needles:
        assert needle in lines[0]


def test_unknown_curriculum(capsys, tmp_path):
    code, _, err = run(capsys, "train", "maze", "--curriculum", "pathx", "--updates", "2", "--out",
                       str(tmp_path / "r"))
    one_line_error(code, err, "unknown curriculum 'pathx'", "path-random")
    assert not (tmp_path / "r").exists()


def test_unknown_env_and_bad_numbers(capsys, tmp_path):
    code, _, err = run(capsys, "train", "walker3d", "--curriculum", "dr", "--updates", "2", "--out", str(tmp_path))
    one_line_error(code, err, "unknown environment")
    with pytest.raises(SystemExit) as exc:
        main(["train", "maze", "--curriculum", "dr", "--updates", "-3", "--out", str(tmp_path)])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "positive integer" in err and len(err.strip().splitlines()) == 1


def test_bad_curriculum_hyperparameter(capsys, tmp_path):
    code, _, err = run(capsys, "train", "maze", "--curriculum", "path", "--updates", "2", "--out",
                       str(tmp_path / "r"), "--set", "eps_p=-1")
    one_line_error(code, err, "eps_p")
    code, _, err = run(capsys, "train", "maze", "--curriculum", "path", "--updates", "2", "--out",
                       str(tmp_path / "r"), "--set", "patience=3")
    one_line_error(code, err, "patience", "allowed")
    assert not (tmp_path / "r").exists()


def test_missing_run_directory(capsys, tmp_path):
    code, _, err = run(capsys, "eval", str(tmp_path / "nope"))
    one_line_error(code, err, "does not exist")
    code, _, err = run(capsys, "train", "maze", "--curriculum", "dr", "--updates", "2", "--out",
                       str(tmp_path / "nope"), "--resume")
    one_line_error(code, err, "cannot resume")


def test_existing_results_are_not_overwritten(capsys, tmp_path):
    run_dir = tmp_path / "r"
    run_dir.mkdir()
    (run_dir / "precious.txt").write_text("keep")
    code, _, err = run(capsys, "train", "maze", "--curriculum", "dr", "--updates", "2", "--out", str(run_dir))
    one_line_error(code, err, "already exists")
    assert (run_dir / "precious.txt").read_text() == "keep" and len(list(run_dir.iterdir())) == 1


def test_corrupt_run_directory(capsys, tmp_path):
    run_dir = tmp_path / "r"
    (run_dir / "ckpt").mkdir(parents=True)
    (run_dir / "config.json").write_text("{not json")
    code, _, err = run(capsys, "eval", str(run_dir))
    one_line_error(code, err, "config.json")


def test_eval_reference_policy_json(capsys):
    code, out, _ = run(capsys, "eval", "--env", "maze", "--policy", "oracle", "--suite", "robustness",
                       "--episodes", "2", "--json")
    assert code == 0
    res = json.loads(out)
    assert res["robustness"]["mean_solved_rate"] == 1.0
    code, _, err = run(capsys, "eval", "--env", "maze", "--policy", "trained")
    one_line_error(code, err, "needs a run directory")


def test_bench_overhead_json(capsys):
    code, out, _ = run(capsys, "bench", "overhead", "--json", "--repeats", "20", "--buffer-size", "200")
    assert code == 0
    figures = json.loads(out)
    assert {"path-random", "path-active", "plr", "accel"} <= set(figures)
    assert all(v["sample_update_ms"] > 0 for v in figures.values())


def test_console_script_runs():
    res = subprocess.run([sys.executable, "-m", "pathcl.cli", "--version"], capture_output=True, text=True)
    assert res.returncode == 0 and "pathcl" in res.stdout
