"""The maze training loop: run directory, exact resume, errors (pathcl.train.maze)."""

import json
import os

import jax
import numpy as np
import pytest
from flax import serialization

from pathcl.train.checkpoint import checkpoint_path, load_checkpoint
from pathcl.train.maze import PRESETS, TIMING_KEYS, TrainConfig, load_policy, train
from pathcl.train.rundir import RunDirExistsError, config_diff, read_metrics


def tiny(curriculum="path", updates=4, **overrides):
    """4 workers x 16 steps, LSTM 16, 2 epochs: compiles in seconds, trains in milliseconds."""
    hparams = {"buffer_size": 16} if curriculum != "dr" else {}
    hparams.update(overrides.pop("curriculum_hparams", {}))
    return TrainConfig.from_preset(
        "cpu",
        env="maze",  # a hand-built config names its environment (pathcl.commands.run_config does it from the registry)
        curriculum=curriculum,
        curriculum_hparams=hparams,
        updates=updates,
        log_interval=2,
        eval_interval=2,
        checkpoint_interval=2,
        ppo={"num_workers": 4, "rollout_len": 16, "epochs": 2, **overrides.pop("ppo", {})},
        network={"lstm_features": 16, **overrides.pop("network", {})},
        **overrides,
    )


def fake_eval(params):
    """A deterministic stand-in for the lead's suites: a function of the parameters."""
    leaves = jax.tree.leaves(params)
    return {"param_sum": float(sum(np.asarray(x, np.float64).sum() for x in leaves)), "nested": {"n": len(leaves)}}


def _strip(rows):
    return [{k: v for k, v in r.items() if k not in TIMING_KEYS} for r in rows]


def _params_bytes(result):
    return serialization.to_bytes(jax.device_get(result.train_state.params))


def test_fresh_run_writes_the_run_directory(tmp_path):
    out = tmp_path / "run"
    res = train(tiny(), out, evaluate_fn=fake_eval, progress=False)
    saved = json.loads((out / "config.json").read_text())
    assert saved["config"]["ppo"]["gamma"] == 0.995 and saved["config"]["network"]["lstm_features"] == 16
    # every curriculum hyperparameter is written out: the paper's preset, then the defaults
    hp = saved["config"]["curriculum_hparams"]
    assert hp["eps_es"] == 0.7 and hp["eps_p"] == 25 and hp["buffer_size"] == 16
    assert saved["pathcl_version"] and "git_commit" in saved and saved["jax_version"] == jax.__version__
    # what decides whether two runs can be compared line by line: the CPU, and the cores XLA may thread over
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    assert saved["machine"]["usable_cores"] == usable and saved["machine"]["cores"] == os.cpu_count()
    rows = read_metrics(out)
    assert [r["update"] for r in rows] == [2, 4]
    assert rows[-1]["env_steps"] == 4 * 4 * 16 and rows[-1]["exploratory_batches"] == 0
    for key in ("loss", "policy_loss", "value_loss", "entropy"):
        assert all(np.isfinite(r[key]) for r in rows), key
    for key in ("phase", "terminated_paths", "level_blocks", "level_shortest_path", "updates_per_s",
                "env_steps_per_s", "score_mean", "curriculum"):
        assert key in rows[-1], key
    assert sorted(p.name for p in (out / "eval").iterdir()) == ["update_2.json", "update_4.json"]
    ev = json.loads((out / "eval" / "update_4.json").read_text())
    assert ev["update"] == 4 and ev["param_sum"] == pytest.approx(fake_eval(res.train_state.params)["param_sum"])
    assert any((out / "tb").iterdir())
    assert checkpoint_path(out / "ckpt").exists()
    assert res.counters == {"update": 4, "env_steps": 256, "exploratory_batches": 0}
    config, network, params, counters = load_policy(out)
    assert config == tiny().resolved() and counters["update"] == 4 and network.lstm_features == 16
    assert serialization.to_bytes(params) == _params_bytes(res)


def test_resume_equals_uninterrupted_run(tmp_path):
    # 5 updates in one go == 3 (stopping inside a log interval) + resume to 5
    full = train(tiny(updates=5), tmp_path / "full", evaluate_fn=fake_eval, progress=False)
    assert [r["update"] for r in full.metrics] == [2, 4, 5]  # the last line: the partial interval
    split = train(tiny(updates=3), tmp_path / "split", evaluate_fn=fake_eval, progress=False)
    assert [r["update"] for r in split.metrics] == [2, 3]
    resumed = train(tiny(updates=5), tmp_path / "split", resume=True, evaluate_fn=fake_eval, progress=False)
    assert _params_bytes(resumed) == _params_bytes(full)
    assert _strip(resumed.metrics) == _strip(full.metrics)
    assert resumed.counters == full.counters
    for name in ("update_2.json", "update_4.json"):
        assert (tmp_path / "split" / "eval" / name).read_text() == (tmp_path / "full" / "eval" / name).read_text()
    # the optimizer state and the curriculum state too
    a = load_checkpoint(tmp_path / "full" / "ckpt", train_state_template=full.train_state)
    b = load_checkpoint(tmp_path / "split" / "ckpt", train_state_template=full.train_state)
    assert serialization.to_bytes(a.train_state) == serialization.to_bytes(b.train_state)
    assert json.dumps(a.meta["curriculum"], sort_keys=True, default=str) == json.dumps(
        b.meta["curriculum"], sort_keys=True, default=str)
    assert np.array_equal(jax.random.key_data(a.rng), jax.random.key_data(b.rng))
    assert len(json.loads((tmp_path / "split" / "config.json").read_text())["resumed"]) == 1


def test_exploratory_batches_are_not_ppo_updates_and_resume_exactly(tmp_path):
    # Robust PLR: batches of new levels take no gradient step
    cfg = dict(curriculum_hparams={"buffer_size": 8, "replay_rate": 0.5})
    full = train(tiny("robust-plr", updates=5, **cfg), tmp_path / "full", progress=False)
    assert full.counters["update"] == 5 and full.counters["exploratory_batches"] > 0
    rows = full.metrics
    assert rows[-1]["env_steps"] == (5 + rows[-1]["exploratory_batches"]) * 4 * 16
    train(tiny("robust-plr", updates=3, **cfg), tmp_path / "split", progress=False)
    resumed = train(tiny("robust-plr", updates=5, **cfg), tmp_path / "split", resume=True, progress=False)
    assert _params_bytes(resumed) == _params_bytes(full)
    assert _strip(resumed.metrics) == _strip(full.metrics)


def test_keyboard_interrupt_saves_a_checkpoint_and_resume_continues(tmp_path):
    full = train(tiny(updates=4), tmp_path / "full", progress=False)
    calls = []

    def interrupting_eval(params):
        calls.append(1)
        raise KeyboardInterrupt  # Ctrl-C during the evaluation at update 2

    with pytest.raises(KeyboardInterrupt):
        train(tiny(updates=4), tmp_path / "cut", evaluate_fn=interrupting_eval, progress=False)
    ckpt = load_checkpoint(tmp_path / "cut" / "ckpt", train_state_template=full.train_state)
    assert ckpt.meta["counters"]["update"] == 2 and calls == [1]
    resumed = train(tiny(updates=4), tmp_path / "cut", resume=True, progress=False)
    assert _params_bytes(resumed) == _params_bytes(full)
    assert _strip(resumed.metrics) == _strip(full.metrics)


def test_resume_cuts_off_what_was_written_after_the_checkpoint(tmp_path):
    full = train(tiny(updates=4), tmp_path / "full", progress=False)
    train(tiny(updates=2), tmp_path / "run", progress=False)
    # a crash after the checkpoint: a line and an evaluation the checkpoint does not know about
    with open(tmp_path / "run" / "metrics.jsonl", "a") as f:
        f.write('{"update": 3, "torn": tr')
    (tmp_path / "run" / "eval" / "update_3.json").write_text("{}")
    resumed = train(tiny(updates=4), tmp_path / "run", resume=True, progress=False)
    assert _strip(resumed.metrics) == _strip(full.metrics)
    assert not (tmp_path / "run" / "eval" / "update_3.json").exists()


def test_resume_rejects_a_different_config(tmp_path):
    train(tiny(updates=2), tmp_path / "run", progress=False)
    with pytest.raises(ValueError, match=r"seed.*lr|lr.*seed") as err:
        cfg = tiny(updates=4, seed=1)
        cfg = TrainConfig.from_dict({**cfg.to_dict(), "ppo": {**cfg.to_dict()["ppo"], "lr": 1e-3}})
        train(cfg, tmp_path / "run", resume=True, progress=False)
    assert "updates" not in str(err.value).split("differs")[1].split(";")[0]


def test_never_overwrites_a_run(tmp_path):
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "notes.txt").write_text("mine")
    with pytest.raises(RunDirExistsError, match="resume"):
        train(tiny(updates=1), tmp_path / "run", progress=False)
    assert isinstance(RunDirExistsError("x"), ValueError)
    assert (tmp_path / "run" / "notes.txt").read_text() == "mine"


def test_missing_and_corrupt_checkpoints(tmp_path):
    with pytest.raises(FileNotFoundError, match="config.json"):
        train(tiny(updates=2), tmp_path / "nothing", resume=True, progress=False)
    train(tiny(updates=2), tmp_path / "run", progress=False)
    path = checkpoint_path(tmp_path / "run" / "ckpt")
    good = path.read_bytes()
    path.write_bytes(good[: len(good) // 2])
    with pytest.raises(ValueError, match="corrupt checkpoint"):
        train(tiny(updates=4), tmp_path / "run", resume=True, progress=False)
    flipped = bytearray(good)
    flipped[len(flipped) // 3] ^= 0xFF
    path.write_bytes(bytes(flipped))
    with pytest.raises(ValueError, match="checkpoint"):
        train(tiny(updates=4), tmp_path / "run", resume=True, progress=False)
    path.unlink()
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        train(tiny(updates=4), tmp_path / "run", resume=True, progress=False)


def test_config_round_trip_and_validation():
    cfg = tiny().resolved()
    assert TrainConfig.from_dict(cfg.to_dict()) == cfg
    assert PRESETS["paper"].ppo.num_workers == 32 and PRESETS["paper"].network.lstm_features == 256
    with pytest.raises(ValueError, match="unknown curriculum"):
        TrainConfig(curriculum="nope").resolved()
    with pytest.raises(ValueError, match="unknown hyperparameter"):
        TrainConfig(curriculum="dr", curriculum_hparams={"eps_es": 1.0}).resolved()
    with pytest.raises(ValueError, match="preset"):
        TrainConfig.from_preset("gpu")
    with pytest.raises(ValueError, match="updates"):
        TrainConfig(updates=0)
    assert config_diff({"a": 1, "b": {"c": 2}, "updates": 3}, {"a": 1, "b": {"c": 5}, "updates": 9}) == ["b.c"]


def test_p_perturb_wraps_the_family_and_is_validated():
    from pathcl.dag import PerturbedFamily
    from pathcl.envs.maze import MazeFamily
    from pathcl.train.maze import make_family

    assert isinstance(make_family(tiny()), MazeFamily)
    family = make_family(tiny(p_perturb=1.0))
    assert isinstance(family, PerturbedFamily) and family.p_perturb == 1.0
    # p = 1: every successor is a uniform DR level, not one to five blocks added to the empty room
    rng = np.random.default_rng(0)
    source = family.sample_source(rng)
    blocks = [family.complexity(family.sample_successor(source, rng))["blocks"] for _ in range(50)]
    assert max(blocks) > 5
    plain = make_family(tiny())
    assert max(plain.complexity(plain.sample_successor(source, rng))["blocks"] for _ in range(50)) <= 5
    for bad in (-0.1, 1.5, True, "0.3"):
        with pytest.raises(ValueError, match="p_perturb"):
            tiny(p_perturb=bad)
    assert TrainConfig.from_dict(tiny(p_perturb=0.3).to_dict()).p_perturb == 0.3


# --- progress and logs ------------------------------------------------------------------------------------
class _Scalars:
    """A stand-in TensorBoard writer: records add_scalar calls."""

    def __init__(self):
        self.calls = []

    def add_scalar(self, tag, value, step):
        self.calls.append((tag, value, step))

    def flush(self):
        pass

    def close(self):
        pass


def test_progress_off_a_terminal_is_plain_lines_with_one_rate():
    import io

    from pathcl.train.progress import Progress, postfix

    stream = io.StringIO()
    bar = Progress(10, 0, stream=stream, tty=False)
    bar.write("compiling ...")
    for n in range(1, 11):
        bar.update(1)
        if n % 5 == 0:
            bar.set_postfix(postfix({"env_steps": 64 * n, "mean_return": 0.5, "phase": 1, "terminated_paths": 2,
                                     "updates_per_s": 3.0, "env_steps_per_s": 192.0}))
    bar.close()
    text = stream.getvalue()
    assert "\r" not in text
    lines = text.splitlines()
    assert lines[0] == "compiling ..." and len(lines) == 3
    assert lines[1].startswith("update 5/10 (50%), ") and "ETA" in lines[1] and "steps 320" in lines[1]
    assert lines[2].startswith("update 10/10 (100%), ") and "paths 2" in lines[2] and "ETA" not in lines[2]
    assert all(line.count("/s") == 1 for line in lines[1:])  # one rate, not the bar's and the postfix's
    quiet = io.StringIO()
    off = Progress(10, stream=quiet, tty=False, enabled=False)
    off.update(5)
    off.set_postfix({"return": "1"})
    off.write("interrupted")  # messages still get out when the display is off
    assert quiet.getvalue() == "interrupted\n"


def test_tensorboard_gets_evaluations_and_an_env_steps_axis():
    from pathcl.train.metrics import write_eval_tb, write_tb

    writer = _Scalars()
    write_tb(writer, {"update": 3, "env_steps": 192, "mean_return": 0.5, "loss": 1.0, "curriculum": {}})
    write_eval_tb(writer, {"robustness": {"mean_solved_rate": 0.25}}, 3, 192)
    assert ("train/mean_return", 0.5, 3) in writer.calls
    assert ("train_by_env_steps/mean_return", 0.5, 192) in writer.calls
    assert ("eval/robustness/mean_solved_rate", 0.25, 3) in writer.calls
    assert ("eval_by_env_steps/robustness/mean_solved_rate", 0.25, 192) in writer.calls


def test_a_logged_run_says_it_compiles_and_evaluates_and_never_redraws(tmp_path, capsys, monkeypatch):
    from pathcl import commands
    from pathcl.train import maze

    writers = []
    monkeypatch.setattr(commands, "run_evaluator", lambda env, config, **kw: lambda params: {"score": 1.0})
    monkeypatch.setattr("tensorboardX.SummaryWriter", lambda *a, **kw: writers.append(_Scalars()) or writers[-1])
    commands.train_run("maze", "dr", 4, 0, tmp_path / "run", preset="cpu", eval_interval=0, progress=True,
                       config_fields={"log_interval": 2, "checkpoint_interval": 2,
                                      "ppo": {"num_workers": 4, "rollout_len": 16, "epochs": 1},
                                      "network": {"lstm_features": 8}})
    err = capsys.readouterr().err  # not a terminal under pytest: plain lines
    assert "\r" not in err
    assert err.index(maze.COMPILE_NOTICE) < err.index("update 2/4") < err.index("update 4/4")
    assert err.index("update 4/4") < err.index("evaluating the final policy (update 4)")
    assert ("eval/score", 1.0, 4) in writers[-1].calls and ("eval_by_env_steps/score", 1.0, 256) in writers[-1].calls


# --- per-episode replay (replay_mode="episode", dcd's runner) and the 7-action student ----------------------
def _level(max_steps):
    from pathcl.envs.maze import MazeLevel

    # start and goal in opposite corners of an empty room: no episode of 5 steps or fewer can reach the goal
    return MazeLevel(np.zeros((13, 13), bool), (0, 0), 0, (12, 12), max_steps=max_steps)


def test_the_episode_rollout_moves_each_worker_along_its_queue_at_every_episode_end():
    from pathcl.envs.maze import stack_levels
    from pathcl.train.maze import init_train_state, make_env_params, make_episode_rollout, make_network

    config = tiny(ppo={"num_workers": 2, "rollout_len": 12})
    network = make_network(config)
    fn = make_episode_rollout(network, make_env_params(config), config.ppo)
    state = init_train_state(config, network, jax.random.key(0))
    # the levels differ only in their time limits, so each worker's episode lengths show which level it was on
    levels = stack_levels([_level(2), _level(3), _level(5), _level(4)])
    queue = np.full((13, 2), 3, np.int32)
    queue[:3, 0] = [0, 1, 2]  # worker 0: 2 + 3 + 5 steps, then 2 steps of level 3 (time limit 4)
    queue[:2, 1] = [2, 0]  # worker 1: 5 + 2 steps, then level 3: 4 steps, and 1 more step of level 3 again
    traj, stats, seg = fn(state.params, levels, jax.numpy.asarray(queue), jax.random.key(1))
    steps, score_sum, returns, completed = (np.asarray(x) for x in seg)
    assert steps[0, :4].tolist() == [2, 3, 5, 2] and completed[0, :4].tolist() == [1, 1, 1, 0]
    assert steps[1, :4].tolist() == [5, 2, 4, 1] and completed[1, :4].tolist() == [1, 1, 1, 0]
    assert steps.sum(axis=1).tolist() == [12, 12] and not steps[:, 4:].any()
    assert completed.sum(axis=1).tolist() == np.asarray(stats.episodes).tolist() == [3, 3]
    assert (returns == 0).all() and (score_sum >= 0).all() and score_sum[steps == 0].sum() == 0
    # the trajectory's dones are the episode ends, so GAE and the LSTM resets cut there as in the rollout mode
    assert np.asarray(traj.resets)[:, 0].nonzero()[0].tolist() == [0, 2, 5, 10]
    # the per-slot scores are the mean of max(A, 0) over the worker's whole stream
    adv = np.maximum(np.asarray(traj.advantages), 0)
    assert np.allclose(score_sum.sum(axis=1), adv.sum(axis=0), rtol=1e-5)
    assert np.allclose(np.asarray(stats.scores), adv.mean(axis=0), rtol=1e-5)


def _count_update_replays(monkeypatch) -> list[int]:
    """The number of results each ``update_replays`` call delivers (Robust PLR), in order."""
    from pathcl.curricula.plr import RobustPLR

    seen: list[int] = []
    orig = RobustPLR.update_replays

    def spy(self, levels, slots, scores):
        seen.append(len(slots))
        return orig(self, levels, slots, scores)

    monkeypatch.setattr(RobustPLR, "update_replays", spy)
    return seen


def test_per_episode_replay_scores_every_episode_and_resumes_exactly(tmp_path, monkeypatch):
    cfg = dict(curriculum_hparams={"buffer_size": 8, "replay_rate": 0.5}, replay_mode="episode")
    seen = _count_update_replays(monkeypatch)
    full = train(tiny("robust-plr", updates=5, **cfg), tmp_path / "full", progress=False)
    seen = list(seen)
    stats = full.metrics[-1]["curriculum"]
    # the cpu maze's episodes last up to 250 steps, but a 16-step rollout of a random student ends few: the
    # levels reached after a worker's first are the ones scored through update_replays
    assert len(seen) == stats["replay_batches"] == 5 and stats.get("episode_replays", 0) == sum(seen)
    assert full.metrics[-1]["distinct_levels"] >= 1
    train(tiny("robust-plr", updates=3, **cfg), tmp_path / "split", progress=False)
    resumed = train(tiny("robust-plr", updates=5, **cfg), tmp_path / "split", resume=True, progress=False)
    assert _params_bytes(resumed) == _params_bytes(full)
    assert _strip(resumed.metrics) == _strip(full.metrics)


def test_per_episode_replay_on_short_levels_switches_levels_inside_the_rollout(tmp_path, monkeypatch):
    # levels with a 4-step limit: every worker plays 4 episodes of its 16-step rollout, so a replay batch scores
    # 3 more levels per worker than it drew
    cfg = dict(curriculum_hparams={"buffer_size": 8, "replay_rate": 1.0}, replay_mode="episode",
               maze={"max_steps": 4})
    seen = _count_update_replays(monkeypatch)
    res = train(tiny("robust-plr", updates=2, **cfg), tmp_path / "run", progress=False)
    # B = 4 workers, each ending at least 4 episodes (more where a goal is reached early), so each reaches at least
    # 3 levels after its first; and each later level reached is scored once
    assert len(seen) == 2 and all(n >= 3 * 4 for n in seen)
    assert res.metrics[-1]["curriculum"]["episode_replays"] == sum(seen)
    assert res.metrics[-1]["episodes_per_slot"] >= 4.0


def test_replay_mode_and_num_actions_are_checked(tmp_path):
    with pytest.raises(ValueError, match="replay_mode"):
        tiny(replay_mode="step")
    with pytest.raises(ValueError, match="num_actions"):
        tiny(network={"num_actions": 5})
    with pytest.raises(ValueError, match="replay_mode='episode' is per-episode replay from a PLR buffer"):
        train(tiny("path", replay_mode="episode"), tmp_path / "run", progress=False)
    assert not (tmp_path / "run").exists()  # refused before anything is written


def test_a_seven_action_student_trains_and_loads(tmp_path):
    out = tmp_path / "run"
    res = train(tiny("dr", network={"num_actions": 7}), out, progress=False)
    config, network, params, _ = load_policy(out)
    assert network.num_actions == 7 and config.network.num_actions == 7
    logits = params["params"]
    assert any(np.asarray(x).shape[-1] == 7 for x in jax.tree.leaves(logits))
    assert all(np.isfinite(r["entropy"]) for r in res.metrics)
    assert res.metrics[0]["entropy"] > 1.5  # ~log 7 = 1.95 at the start, above log 3 = 1.10


def test_a_run_written_before_a_field_existed_resumes_when_the_field_is_at_its_default(tmp_path):
    out = tmp_path / "run"
    train(tiny("robust-plr", updates=2, curriculum_hparams={"buffer_size": 8}), out, progress=False)
    saved = json.loads((out / "config.json").read_text())
    del saved["config"]["replay_mode"], saved["config"]["network"]["num_actions"]  # as pathcl wrote it before
    (out / "config.json").write_text(json.dumps(saved))
    # the missing field means its default: another value is a different run
    with pytest.raises(ValueError, match=r"replay_mode \(saved None, now 'episode'\)"):
        train(tiny("robust-plr", updates=6, curriculum_hparams={"buffer_size": 8}, replay_mode="episode"), out,
              resume=True, progress=False)
    res = train(tiny("robust-plr", updates=4, curriculum_hparams={"buffer_size": 8}), out, resume=True,
                progress=False)
    assert res.counters["update"] == 4


# --- branching a run at a checkpoint (init_from) -------------------------------------------------------------
def _forced(updates, at, **kw):
    return tiny("path", updates=updates,
                curriculum_hparams={"buffer_size": 16, "switch_after": 0, "switch_check_interval": at}, **kw)


def test_path_branched_from_path_random_equals_path_from_scratch_line_for_line(tmp_path):
    scratch = train(_forced(6, 4), tmp_path / "scratch", evaluate_fn=fake_eval, progress=False)
    assert scratch.metrics[1]["phase"] == "active" and scratch.metrics[1]["curriculum"]["switched_at"] == 4
    parent = train(tiny("path-random", updates=6), tmp_path / "parent", evaluate_fn=fake_eval,
                   progress=False)
    assert (tmp_path / "parent" / "ckpt" / "update_4" / "latest.npz").exists()  # kept at every evaluation
    branch = train(_forced(6, 4), tmp_path / "branch", evaluate_fn=fake_eval, progress=False,
                   init_from={"run_dir": str(tmp_path / "parent"), "update": 4})
    assert _strip(read_metrics(tmp_path / "branch")) == _strip(scratch.metrics)  # the branch point's line too
    assert _params_bytes(branch) == _params_bytes(scratch) and branch.counters == scratch.counters
    for name in ("update_2.json", "update_4.json", "update_6.json"):
        assert (tmp_path / "branch" / "eval" / name).read_text() == (tmp_path / "scratch" / "eval" / name).read_text()
    assert _params_bytes(parent) != _params_bytes(scratch)  # PATH:Random went on in the random phase
    saved = json.loads((tmp_path / "branch" / "config.json").read_text())
    assert saved["branched_from"]["update"] == 4 and saved["branched_from"]["curriculum"] == "path-random"
    assert saved["branched_from"]["run_dir"] == str((tmp_path / "parent").resolve())
    # the branch resumes like any run
    again = train(_forced(8, 4), tmp_path / "branch", resume=True, progress=False)
    assert again.counters["update"] == 8


def test_a_branch_whose_state_would_not_carry_over_is_refused_before_anything_is_written(tmp_path):
    train(tiny("path-random", updates=2), tmp_path / "parent", progress=False)
    parent = {"run_dir": str(tmp_path / "parent"), "update": 2}
    with pytest.raises(ValueError, match="a robust-plr run cannot branch from a path-random run"):
        train(tiny("robust-plr", updates=4), tmp_path / "a", progress=False, init_from=parent)
    with pytest.raises(ValueError, match=r"differs from the run it branches from in ppo\.lr"):
        train(tiny("path", updates=4, ppo={"lr": 1e-3}), tmp_path / "b", progress=False, init_from=parent)
    with pytest.raises(FileNotFoundError, match="no checkpoint at update 3"):
        train(tiny("path", updates=4), tmp_path / "c", progress=False, init_from={**parent, "update": 3})
    assert not any((tmp_path / d).exists() for d in "abc")
