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
    """Exit 2 and one error line holding every needle; warnings before it are one clean line each, none repeated."""
    assert code == 2
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    warning_lines = [ln for ln in lines if ln.startswith("pathcl: warning: ")]
    assert len(warning_lines) == len(set(warning_lines)), err
    lines = [ln for ln in lines if ln not in warning_lines]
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


def test_branch_flags_are_checked_before_anything_is_written(capsys, tmp_path):
    out = str(tmp_path / "r")
    code, _, err = run(capsys, "train", "maze", "--curriculum", "path", "--updates", "2", "--at", "4", "--out", out)
    one_line_error(code, err, "--at is the update to branch at", "--from")
    code, _, err = run(capsys, "train", "maze", "--updates", "2", "--from", str(tmp_path), "--resume", "--out", out)
    one_line_error(code, err, "--from starts a new run")
    code, _, err = run(capsys, "train", "maze", "--curriculum", "path", "--updates", "2", "--from",
                       str(tmp_path / "none"), "--at", "4", "--out", out)
    one_line_error(code, err, "init_from: run directory", "does not exist")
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
    one_line_error(code, err, "already exists", "add --resume to continue it", "another --out")
    assert "resume=True" not in err and "warning" not in err  # CLI words, and refused before any configuration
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
    code, out, _ = run(capsys, "bench", "overhead", "--json", "--repeats", "20", "--buffer-size", "200",
                       "--families", "layered")
    assert code == 0
    figures = json.loads(out)["layered"]
    assert {"path-random", "path-active", "plr", "accel"} <= set(figures)
    assert all(v["sample_update_ms"] > 0 for v in figures.values())


def test_console_script_runs():
    res = subprocess.run([sys.executable, "-m", "pathcl.cli", "--version"], capture_output=True, text=True)
    assert res.returncode == 0 and "pathcl" in res.stdout


# --- resume: the saved configuration for every flag not given; given flags are compared -----------------------
TINY_FIELDS = {"log_interval": 1, "checkpoint_interval": 1,
               "ppo": {"num_workers": 4, "rollout_len": 16, "epochs": 1}, "network": {"lstm_features": 8}}


def _fake_evaluator(env, config, **sizes):
    return lambda params: {"env": env, "fake": 1.0}


@pytest.fixture
def finished_dr_run(tmp_path, monkeypatch):
    """A finished tiny maze run (dr, seed 1, cpu preset, eval_interval 0) with a stand-in evaluator."""
    from pathcl import commands

    monkeypatch.setattr(commands, "run_evaluator", _fake_evaluator)
    out = tmp_path / "run"
    commands.train_run("maze", "dr", 2, 1, out, preset="cpu", eval_interval=0, progress=False,
                       config_fields=TINY_FIELDS)
    return out


def test_resume_of_a_finished_run_with_other_flags_is_refused(capsys, finished_dr_run):
    out = finished_dr_run
    before = {p.name: p.read_bytes() for p in (out / "done.json", out / "config.json", out / "metrics.jsonl")}
    code, _, err = run(capsys, "train", "maze", "--curriculum", "plr", "--updates", "5", "--seed", "7",
                       "--preset", "paper", "--resume", "--out", str(out))
    one_line_error(code, err, "differs from the saved one in", "curriculum (saved 'dr', now 'plr')",
                   "seed (saved 1, now 7)", "preset (saved 'cpu', now 'paper')")
    code, _, err = run(capsys, "train", "maze", "--resume", "--out", str(out), "--eval-interval", "3")
    one_line_error(code, err, "eval_interval (saved 0, now 3)")
    code, _, err = run(capsys, "train", "maze", "--resume", "--out", str(out), "--set", "replay_rate=0.5")
    one_line_error(code, err, "--set replay_rate: not a trainer field of maze nor a hyperparameter of curriculum 'dr'")
    assert {n: (out / n).read_bytes() for n in before} == before  # nothing written


def test_resume_takes_the_saved_configuration_for_flags_not_given(capsys, finished_dr_run):
    out = finished_dr_run
    saved = json.loads((out / "config.json").read_text())["config"]
    code, _, err = run(capsys, "train", "maze", "--resume", "--out", str(out))  # same budget: nothing to do
    assert code == 0, err
    code, _, err = run(capsys, "train", "maze", "--resume", "--out", str(out), "--updates", "3", "--seed", "1")
    assert code == 0, err
    now = json.loads((out / "config.json").read_text())["config"]
    assert now == {**saved, "updates": 3}  # eval_interval 0, the tiny PPO and network sizes kept
    assert json.loads((out / "done.json").read_text())["updates"] == 3
    assert [r["update"] for r in map(json.loads, (out / "metrics.jsonl").read_text().splitlines())] == [1, 2, 3]


def test_a_fresh_run_needs_curriculum_and_updates(capsys, tmp_path):
    code, _, err = run(capsys, "train", "maze", "--out", str(tmp_path / "r"))
    one_line_error(code, err, "--curriculum and --updates are required")
    assert not (tmp_path / "r").exists()


def test_eval_keeps_every_result_and_names_its_checkpoint(capsys, finished_dr_run):
    from pathcl.experiments.report import read_evals

    out = finished_dr_run
    for layouts in ("1", "2"):
        code, stdout, err = run(capsys, "eval", str(out), "--suite", "generalization", "--layouts", layouts, "--json")
        assert code == 0, err
        res = json.loads(stdout)
        assert res["update"] == 2 and res["checkpoint"] == "ckpt/latest.npz"
        assert res["settings"]["layouts"] == int(layouts)
        assert str(out / "eval" / f"final_update_2_generalization_lay{layouts}.json") in err  # says where it went
    kept = sorted(p.name for p in (out / "eval").glob("final_*.json"))
    assert kept == ["final_update_2_generalization_lay1.json", "final_update_2_generalization_lay2.json"]
    saved = json.loads((out / "eval" / kept[0]).read_text())
    assert saved["update"] == 2 and saved["generalization"]["layouts"] == 1 and "files" not in saved
    assert (out / "eval" / "final_update_2_generalization_lay1.md").exists()
    assert sorted(read_evals(out)) == [2]  # reports read only the training-time evaluations
    # the latest checkpoint by its update; another update names what there is
    code, _, err = run(capsys, "eval", str(out), "--suite", "generalization", "--layouts", "1", "--checkpoint", "2")
    assert code == 0, err
    code, _, err = run(capsys, "eval", str(out), "--checkpoint", "5")
    one_line_error(code, err, "no checkpoint at update 5", "available: 2")


def test_set_reaches_trainer_fields(capsys, tmp_path):
    from pathcl.commands import split_overrides

    hparams, fields = split_overrides("maze", {"eps_es": 0.5, "ppo.num_workers": 4, "network.lstm_features": 8,
                                               "log_interval": 5})
    assert hparams == {"eps_es": 0.5}
    assert fields == {"ppo": {"num_workers": 4}, "network": {"lstm_features": 8}, "log_interval": 5}
    for item, needle in (("seed=3", "give it with --seed"), ("ppo=4", "--set ppo.FIELD=VALUE"),
                         ("optim.lr=1", "'optim' is not a sub-configuration"),
                         ("ppo.num_wrkers=4", "num_wrkers")):
        code, _, err = run(capsys, "train", "maze", "--curriculum", "dr", "--updates", "2", "--out",
                           str(tmp_path / "r"), "--set", item)
        one_line_error(code, err, needle)
    assert not (tmp_path / "r").exists()


def test_resume_compares_trainer_fields_given_with_set(capsys, finished_dr_run):
    code, _, err = run(capsys, "train", "maze", "--resume", "--out", str(finished_dr_run), "--set", "ppo.num_workers=8")
    one_line_error(code, err, "ppo.num_workers (saved 4, now 8)")
    code, _, err = run(capsys, "train", "maze", "--resume", "--out", str(finished_dr_run), "--set", "ppo.num_workers=4",
                       "--set", "log_interval=1")
    assert code == 0, err


# --- friction: warnings once, typos of --set keys, a finished demo ---------------------------------------------
def test_a_users_small_budget_gets_no_budget_warning_a_paper_sweep_that_cannot_hold_it_does(capsys, tmp_path):
    # pathcl train at a budget of the user's choosing: their experiment, no warning (the resolved values are in
    # config.json); the error is the one line
    code, _, err = run(capsys, "train", "maze", "--curriculum", "path", "--updates", "2", "--preset", "cpu", "--out",
                       str(tmp_path / "r"), "--set", "eps_es=abc")
    one_line_error(code, err, "eps_es must be a number")
    assert "warning" not in err and not (tmp_path / "r").exists()
    # a paper sweep at the cpu scale whose budget clamps the buffers says once that it is not a reproduction
    code, _, err = run(capsys, "sweep", "--preset", "main", "--env", "bipedal", "--scale", "cpu", "--dry-run")
    lines = [ln for ln in err.splitlines() if "warning" in ln]
    assert code == 0 and len(lines) == 1 and lines[0].startswith("pathcl sweep: warning: bipedal: the budget 8 "), err
    assert "not a reproduction" in lines[0] and "BudgetWarning" not in err and ".py:" not in err
    code, _, err = run(capsys, "sweep", "--preset", "main", "--scale", "cpu", "--dry-run")
    assert code == 0 and "warning" not in err


def test_unknown_set_key_lists_trainer_fields_and_hyperparameters(capsys, tmp_path):
    code, _, err = run(capsys, "train", "maze", "--curriculum", "path", "--updates", "2", "--out",
                       str(tmp_path / "r"), "--set", "log_intervall=5")
    one_line_error(code, err, "--set log_intervall", "did you mean log_interval?", "allowed trainer fields:",
                   "checkpoint_interval", "ppo.FIELD", "allowed curriculum hyperparameters:", "eps_es")
    code, _, err = run(capsys, "train", "maze", "--curriculum", "path", "--updates", "2", "--out",
                       str(tmp_path / "r"), "--set", "ppo.num_wrkers=4")
    one_line_error(code, err, "did you mean ppo.num_workers?", "rollout_len")
    code, _, err = run(capsys, "train", "maze", "--curriculum", "path", "--updates", "2", "--out",
                       str(tmp_path / "r"), "--set", "eps_ess=0.5")
    one_line_error(code, err, "did you mean eps_es?")
    assert not (tmp_path / "r").exists()


def _fake_finished_demo(out, updates=2000, seed=0, report=True):
    out.mkdir()
    (out / "config.json").write_text(json.dumps({"config": {"env": "maze", "curriculum": "path", "seed": seed,
                                                            "updates": updates, "preset": "cpu"}}))
    (out / "done.json").write_text(json.dumps({"updates": updates, "counters": {"update": updates}, "wall_s": 1.0}))
    if report:
        (out / "report.md").write_text("# report")
    return {p.name: p.read_bytes() for p in out.iterdir()}


def test_demo_on_a_finished_demo_says_so_and_changes_nothing(capsys, tmp_path, monkeypatch):
    from pathcl import commands

    def no_training(*args, **kwargs):
        raise AssertionError("a finished demo must not train or evaluate again")

    monkeypatch.setattr(commands, "train_run", no_training)
    monkeypatch.setattr(commands, "evaluate_policy", no_training)
    out = tmp_path / "demo"
    before = _fake_finished_demo(out)
    for argv in (["demo", "--out", str(out)], ["demo", "--out", str(out), "--updates", "2000"]):
        code, stdout, err = run(capsys, *argv)
        assert code == 0, err
        assert "already a finished demo (2000 PPO updates, seed 0)" in stdout and str(out / "report.md") in stdout
        assert "training PATH" not in stdout
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_demo_on_a_finished_demo_without_report_writes_the_report_only(capsys, tmp_path, monkeypatch):
    from pathcl import commands
    from pathcl.experiments import demo

    def no_training(*args, **kwargs):
        raise AssertionError("a finished demo must not train again")

    calls = []

    def fake_eval(env, policy, run_dir, suite, **kwargs):
        calls.append(policy)
        return {"robustness": {"mean_solved_rate": 0.5}, "generalization": {"solved_rate": 0.25}}

    monkeypatch.setattr(commands, "train_run", no_training)
    monkeypatch.setattr(commands, "evaluate_policy", fake_eval)
    monkeypatch.setattr(demo, "write_report", lambda run, trained, refs: run / "report.md")
    out = tmp_path / "demo"
    _fake_finished_demo(out, updates=3, report=False)
    code, stdout, err = run(capsys, "demo", "--out", str(out))
    assert code == 0, err
    assert "without a report; writing the report only" in stdout and calls == ["trained", "random", "oracle"]
