"""The walker trainer (pathcl.train.bipedal), its Gaussian PPO (pathcl.agents.ppo_mlp) and its CLI."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import serialization

pytest.importorskip("Box2D")

from pathcl.agents.ppo_mlp import MLPBatch, gaussian_ppo_loss, update_mlp  # noqa: E402
from pathcl.cli import main  # noqa: E402
from pathcl.commands import train_run  # noqa: E402
from pathcl.train.bipedal import (  # noqa: E402
    PRESETS,
    TIMING_KEYS,
    ReturnNormalizer,
    TrainConfig,
    WalkerPPOConfig,
    load_policy,
    train,
)
from pathcl.train.checkpoint import load_checkpoint  # noqa: E402
from pathcl.train.rundir import read_metrics  # noqa: E402

TINY_PPO = {"num_workers": 2, "rollout_len": 64, "minibatches": 2, "epochs": 2}


def tiny(curriculum="path", updates=4, **overrides):
    """2 workers x 64 steps, 2 epochs x 2 minibatches, the sync vector env: a few seconds per run."""
    # the count trigger: its scaled check interval is the same at 3 and 5 updates, so a run can be extended
    hparams = {"buffer_size": 8, "switch_rule": "count"} if curriculum.startswith("path") else {}
    hparams.update(overrides.pop("curriculum_hparams", {}))
    fields = dict(updates=updates, log_interval=2, eval_interval=0, checkpoint_interval=2, vector="sync",
                  ppo=dict(TINY_PPO))
    fields.update(overrides)
    # a hand-built config names its environment (pathcl.commands.run_config does it from the registry)
    return TrainConfig.from_preset("cpu", env="bipedal", curriculum=curriculum, curriculum_hparams=hparams, **fields)


def _strip(rows):
    return [{k: v for k, v in r.items() if k not in TIMING_KEYS} for r in rows]


def _bytes(tree):
    return serialization.to_bytes(jax.device_get(tree))


def test_defaults_are_the_paper_table():
    ppo = PRESETS["paper"].ppo
    assert (ppo.gamma, ppo.gae_lambda, ppo.num_workers, ppo.rollout_len, ppo.epochs, ppo.minibatches) == (
        0.99, 0.9, 16, 2000, 5, 32)
    assert (ppo.clip_eps, ppo.lr, ppo.adam_eps, ppo.max_grad_norm, ppo.clip_value) == (0.2, 3e-4, 1e-5, 0.5, False)
    assert (ppo.value_coef, ppo.entropy_coef, ppo.normalize_returns, ppo.samples) == (0.5, 1e-3, True, 32_000)
    assert PRESETS["paper"].network.hidden == (64, 64) and PRESETS["paper"].walker.max_episode_steps == 2000
    config = tiny().resolved()
    assert TrainConfig.from_dict(json.loads(json.dumps(config.to_dict()))) == config
    assert config.curriculum_hparams["eps_es"] == 150.0  # the bipedal preset, in raw return units
    with pytest.raises(ValueError, match="must divide"):
        WalkerPPOConfig(num_workers=2, rollout_len=3, minibatches=4)
    with pytest.raises(ValueError, match="vector"):
        tiny(vector="threads")
    with pytest.raises(ValueError, match="unknown WalkerPPOConfig"):
        tiny(ppo={"lstm": 3})


def test_gaussian_loss_matches_a_hand_computation():
    rng = np.random.default_rng(0)
    n, d = 6, 2
    mean = rng.normal(size=(n, d)).astype(np.float32)
    log_std = np.array([-0.3, 0.2], np.float32)
    values = rng.normal(size=n).astype(np.float32)
    actions = rng.normal(size=(n, d)).astype(np.float32)
    old_logp = rng.normal(size=n).astype(np.float32) - 2.0
    adv = rng.normal(size=n).astype(np.float32)
    targets = rng.normal(size=n).astype(np.float32)
    ppo = WalkerPPOConfig(num_workers=2, rollout_len=3, minibatches=1)

    def apply_fn(params, obs):  # a "network" that returns the arrays above
        return params["mean"], params["log_std"], params["v"]

    params = {"mean": jnp.asarray(mean), "log_std": jnp.asarray(log_std), "v": jnp.asarray(values)}
    mb = MLPBatch(jnp.zeros((n, 3)), jnp.asarray(actions), jnp.asarray(old_logp), jnp.zeros(n), jnp.asarray(adv),
                  jnp.asarray(targets))
    loss, aux = gaussian_ppo_loss(params, apply_fn, mb, ppo)

    m, ls, a = mean.astype(np.float64), log_std.astype(np.float64), actions.astype(np.float64)
    logp = (-0.5 * ((a - m) / np.exp(ls)) ** 2 - ls - 0.5 * np.log(2 * np.pi)).sum(-1)
    ratio = np.exp(logp - old_logp)
    nadv = (adv - adv.mean()) / (adv.std() + 1e-5)
    policy = -np.minimum(ratio * nadv, np.clip(ratio, 0.8, 1.2) * nadv).mean()
    value = 0.5 * ((values - targets) ** 2).mean()
    entropy = (ls + 0.5 * np.log(2 * np.pi * np.e)).sum()
    assert float(aux["policy_loss"]) == pytest.approx(policy, rel=1e-5)
    assert float(aux["value_loss"]) == pytest.approx(value, rel=1e-5)
    assert float(aux["entropy"]) == pytest.approx(entropy, rel=1e-5)
    assert float(loss) == pytest.approx(policy + 0.5 * value - 1e-3 * entropy, rel=1e-5)
    assert float(aux["clip_frac"]) == pytest.approx(np.mean(np.abs(ratio - 1) > 0.2))


def test_update_mlp_uses_flat_minibatches():
    from pathcl.agents.networks import MLPGaussianActorCritic
    from pathcl.agents.ppo_mlp import create_mlp_train_state

    net = MLPGaussianActorCritic(action_dim=4, hidden=(8, 8))
    params = net.init(jax.random.key(0), jnp.zeros((1, 24)))
    ppo = WalkerPPOConfig(num_workers=3, rollout_len=4, minibatches=6, epochs=2)  # 12 samples: mb of 2
    state = create_mlp_train_state(net.apply, params, ppo)
    r = np.random.default_rng(1)
    batch = MLPBatch(*(jnp.asarray(r.normal(size=s), jnp.float32) for s in
                       ((4, 3, 24), (4, 3, 4), (4, 3), (4, 3), (4, 3), (4, 3))))
    new, losses = update_mlp(state, batch, jax.random.key(2))
    assert int(new.step) == 12  # epochs x minibatches gradient steps
    assert all(np.isfinite(float(v)) for v in losses.values())


def test_return_normalizer():
    norm = ReturnNormalizer(2, gamma=0.5, clip=10.0)
    rewards = [np.array([1.0, 2.0]), np.array([3.0, -1.0]), np.array([0.5, 0.5])]
    dones = [np.array([False, False]), np.array([True, False]), np.array([False, False])]
    ret, seen, out = np.zeros(2), [], []
    for r, d in zip(rewards, dones, strict=True):
        ret = 0.5 * ret + r
        seen.extend(ret.tolist())
        x = np.array(seen)  # the running statistics after this step, with baselines' prior count 1e-4
        var = (x.var() * x.size + 1.0 * 1e-4 + x.mean() ** 2 * 1e-4 * x.size / (x.size + 1e-4)) / (x.size + 1e-4)
        out.append(norm.scale(r, d))
        np.testing.assert_allclose(out[-1], np.clip(r / np.sqrt(var + 1e-8), -10, 10), rtol=1e-9)
        ret[d] = 0.0
    assert norm.count == pytest.approx(6 + 1e-4)
    clipped = ReturnNormalizer(1, gamma=0.9, clip=0.5).scale(np.array([100.0]), np.array([False]))
    assert clipped[0] == 0.5  # clipped to [-clip, clip]
    fresh = ReturnNormalizer(2, gamma=0.5)
    fresh.load_state_dict(norm.state_dict())
    assert (fresh.mean, fresh.var, fresh.count) == (norm.mean, norm.var, norm.count)
    off = ReturnNormalizer(2, 0.5, enabled=False)
    np.testing.assert_array_equal(off.scale(np.array([3.0, 4.0]), np.array([False, True])), [3.0, 4.0])


def test_fresh_run_and_exact_resume(tmp_path):
    full = train(tiny(updates=5), tmp_path / "full", progress=False)
    rows = full.metrics
    assert [r["update"] for r in rows] == [2, 4, 5]
    for key in ("loss", "policy_loss", "value_loss", "entropy", "approx_kl", "grad_norm", "return_norm_std"):
        assert all(np.isfinite(r[key]) for r in rows), key
    for key in ("mean_return", "solved_rate", "score_mean", "phase", "level_pit_gap_high", "curriculum",
                "env_steps_per_s"):
        assert key in rows[-1], key
    assert rows[-1]["env_steps"] == 5 * 2 * 64 and rows[-1]["return_norm_std"] != 1.0
    # the normalizer's statistics are checkpointed: count = prior + one value per worker and step
    config, network, params, counters = load_policy(tmp_path / "full")
    assert counters["update"] == 5 and config == tiny(updates=5).resolved()
    ckpt = load_checkpoint(tmp_path / "full" / "ckpt", train_state_template=full.train_state)
    assert float(ckpt.meta["return_normalizer"]["count"]) == pytest.approx(1e-4 + 5 * 2 * 64)
    assert _bytes(params) == _bytes(full.train_state.params)

    # 5 updates in one go == 3 (inside a log interval) + resume to 5: same params, same metrics
    train(tiny(updates=3), tmp_path / "split", progress=False)
    split = train(tiny(updates=5), tmp_path / "split", progress=False, resume=True)
    assert _strip(split.metrics) == _strip(full.metrics)
    assert _bytes(split.train_state) == _bytes(full.train_state)


def test_init_from_continues_another_runs_kept_checkpoint(tmp_path):
    parent = train(tiny("path", updates=2, eval_interval=2), tmp_path / "parent", progress=False,
                   evaluate_fn=lambda params: {"ok": 1.0})
    assert (tmp_path / "parent" / "ckpt" / "update_2" / "latest.npz").exists()
    child = train(tiny("path-random", updates=3), tmp_path / "child", progress=False,
                  init_from={"run_dir": str(tmp_path / "parent"), "update": 2})
    assert [r["update"] for r in child.metrics] == [3] and child.counters["update"] == 3
    assert child.metrics[0]["phase"] == "random" and child.metrics[0]["curriculum"]["curriculum"] == "path-random"
    assert _bytes(child.train_state.params) != _bytes(parent.train_state.params)  # one more update on top
    with pytest.raises(FileNotFoundError, match="no checkpoint at update 7"):
        train(tiny("path-random", updates=3), tmp_path / "other", progress=False,
              init_from={"run_dir": str(tmp_path / "parent"), "update": 7})


def one_line_error(capsys, code, *needles):
    err = capsys.readouterr().err
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert code == 2 and len(lines) == 1 and "Traceback" not in err, err
    for needle in needles:
        assert needle in lines[0], lines[0]


def test_train_run_and_cli_eval(tmp_path, capsys):
    out = train_run("bipedal", "dr", 2, 0, tmp_path / "run", preset="cpu", progress=False, eval_interval=0,
                    eval_episodes=1, eval_layouts=2, eval_max_steps=20,
                    config_fields={"ppo": dict(TINY_PPO), "log_interval": 1, "checkpoint_interval": 1})
    done = json.loads((out / "done.json").read_text())
    assert done["updates"] == 2 and done["counters"]["update"] == 2
    final = json.loads((out / "eval" / "update_2.json").read_text())
    assert final["env"] == "bipedal" and final["robustness"]["terrains_per_class"] == 1
    assert final["generalization"]["terrains"] == 2 and len(read_metrics(out)) == 2
    # a finished run asked again is left as it is
    assert train_run("bipedal", "dr", 2, 0, out, preset="cpu", resume=True, progress=False, eval_interval=0,
                     config_fields={"ppo": dict(TINY_PPO), "log_interval": 1, "checkpoint_interval": 1}) == out

    code = main(["eval", str(out), "--suite", "robustness", "--episodes", "1", "--max-steps", "20", "--json"])
    res = json.loads(capsys.readouterr().out)
    assert code == 0 and res["policy"] == "trained" and len(res["robustness"]["classes"]) == 6
    assert res["update"] == 2 and res["checkpoint"] == "ckpt/latest.npz"
    assert (out / "eval" / "final_update_2_robustness_ep1_steps20.json").exists()

    code = main(["eval", "--env", "bipedal", "--policy", "random", "--suite", "robustness", "--episodes", "1",
                 "--max-steps", "30", "--json"])
    res = json.loads(capsys.readouterr().out)
    assert code == 0 and res["env"] == "bipedal" and res["robustness"]["policy"] == "random"
    assert all(-200 < v < 100 for v in res["robustness"]["mean_return"].values())


def test_cli_bad_input_exits_2(tmp_path, capsys):
    one_line_error(capsys, main(["train", "bipedal", "--curriculum", "nope", "--updates", "2", "--out",
                                 str(tmp_path / "r")]), "unknown curriculum")
    one_line_error(capsys, main(["eval", "--env", "bipedal", "--policy", "oracle"]), "oracle")
    one_line_error(capsys, main(["eval", "--env", "maze", "--policy", "zero"]), "zero")
    one_line_error(capsys, main(["eval", "--env", "walker3d"]), "unknown environment")
    one_line_error(capsys, main(["eval", str(tmp_path / "missing")]), "does not exist")
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "config.json").write_text(json.dumps({"config": tiny().to_dict()}))
    one_line_error(capsys, main(["eval", str(broken), "--episodes", "1"]), "no checkpoint")
    (broken / "config.json").write_text(json.dumps({"config": {**tiny().to_dict(), "vector": 3}}))
    one_line_error(capsys, main(["eval", str(broken)]), "vector")
    with pytest.raises(SystemExit) as exc:
        main(["bench", "bipedal", "--updates", "0"])
    assert exc.value.code == 2


def test_async_vector_env_gives_the_sync_result(tmp_path):
    # A 30-step time limit truncates episodes inside the rollout (the bootstrap path); the spawned workers
    # must produce exactly the in-process result.
    def config(vector):
        return tiny("dr", updates=2, vector=vector, walker={"max_episode_steps": 30})

    sync = train(config("sync"), tmp_path / "sync", progress=False)
    assert all(r["episodes_per_slot"] >= 2 for r in sync.metrics)
    asyn = train(config("async"), tmp_path / "async", progress=False)
    assert _strip(asyn.metrics) == _strip(sync.metrics)
    assert _bytes(asyn.train_state.params) == _bytes(sync.train_state.params)
