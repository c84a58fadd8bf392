"""The Leaper trainer: a few-update run, exact resume, config errors (pathcl.train.leaper, pathcl.agents.impala)."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import serialization

from pathcl.agents.impala import ImpalaActorCritic
from pathcl.agents.reward_norm import init_reward_norm, normalize_rewards
from pathcl.train.checkpoint import checkpoint_path, load_checkpoint
from pathcl.train.leaper import (
    PRESETS,
    TIMING_KEYS,
    LeaperEnvConfig,
    LeaperPPOConfig,
    TrainConfig,
    load_policy,
    make_env_params,
    make_network,
    train,
)
from pathcl.train.rundir import read_metrics

# the tiny runs sit far below the paper's budget: the curriculum columns' values clamp and say so (a smoke test, known)
pytestmark = pytest.mark.filterwarnings("ignore::pathcl.curricula.budget.BudgetWarning")


def tiny(curriculum="path", updates=4, **overrides):
    """4 workers x 16 steps, a one-stage 4-channel net on the frog window of an 18-pixel picture: compiles in
    seconds."""
    hparams = {"buffer_size": 8} if curriculum != "dr" else {}
    return TrainConfig.from_preset(
        "cpu",
        env="leaper",  # a hand-built config names its environment (commands.run_config does it from the registry)
        curriculum=curriculum,
        curriculum_hparams=hparams,
        updates=updates,
        log_interval=2,
        eval_interval=2,
        checkpoint_interval=2,
        ppo={"num_workers": 4, "rollout_len": 16, "epochs": 2, "minibatches": 2},
        network={"channels": (4,), "hidden": 16, "blocks": 1, "downsample": 1},
        leaper={"obs_size": 18},
        **overrides,
    )


def fake_eval(params):
    """A deterministic stand-in for the suites: a function of the parameters."""
    return {"param_sum": float(sum(np.asarray(x, np.float64).sum() for x in jax.tree.leaves(params)))}


def _strip(rows):
    return [{k: v for k, v in r.items() if k not in TIMING_KEYS} for r in rows]


def _params_bytes(result):
    return serialization.to_bytes(jax.device_get(result.train_state.params))


def test_presets_are_the_papers_settings():
    paper = PRESETS["paper"]
    assert (paper.ppo.num_workers, paper.ppo.rollout_len, paper.updates) == (32, 256, 1000)
    assert (paper.ppo.epochs, paper.ppo.minibatches, paper.ppo.gamma, paper.ppo.lr) == (3, 8, 0.999, 5e-4)
    assert paper.network.channels == (16, 32, 32) and paper.network.hidden == 256 and paper.leaper.obs_size == 64
    cpu = PRESETS["cpu"]
    # the cpu preset changes the student only: the same workers, rollout, PPO settings and budget
    assert cpu.ppo == paper.ppo and cpu.updates == paper.updates
    assert cpu.leaper.max_episode_steps == paper.leaper.max_episode_steps
    hp = paper.resolved().curriculum_hparams
    assert (hp["buffer_size"], hp["eps_es"], hp["eps_p"], hp["switch_check_interval"]) == (30, 10.0, 20, 500)


def test_network_shapes_and_heads():
    # shapes only (jax.eval_shape traces without compiling): the full net costs seconds to compile on a CPU
    net = ImpalaActorCritic()
    params = jax.eval_shape(net.init, jax.random.key(0), jnp.zeros((1, 64, 64, 3), jnp.uint8))
    assert params["params"]["fc"]["kernel"].shape == (2048, 256)  # 8 x 8 x 32 after three stride-2 pools
    logits, value = jax.eval_shape(net.apply, params, jnp.zeros((2, 3, 64, 64, 3), jnp.uint8))
    assert logits.shape == (2, 3, 15) and value.shape == (2, 3)
    small = ImpalaActorCritic(channels=(8,), hidden=32, blocks=1, downsample=2)
    p = jax.eval_shape(small.init, jax.random.key(0), jnp.zeros((1, 64, 64, 3), jnp.uint8))
    assert p["params"]["fc"]["kernel"].shape == (16 * 16 * 8, 32)
    # the cpu preset's student: no convolution, the frog's 10x18 window of the 18x18 picture into the Dense layer
    cpu = TrainConfig.from_preset("cpu", curriculum="dr")
    assert cpu.network.channels == () and cpu.leaper.obs_size == 18 and cpu.ppo == LeaperPPOConfig()
    assert cpu.leaper.view == "frog" and make_env_params(cpu).obs_shape == (10, 18, 3)
    mlp = make_network(cpu)
    p = jax.eval_shape(mlp.init, jax.random.key(0), jnp.zeros((1, 10, 18, 3), jnp.uint8))
    assert set(p["params"]) == {"fc", "actor", "critic"} and p["params"]["fc"]["kernel"].shape == (10 * 18 * 3, 256)
    assert TrainConfig.from_preset("paper").leaper.view == "world"
    with pytest.raises(ValueError, match="LeaperEnvConfig: view 'frog' needs obs_size a multiple of 9"):
        LeaperEnvConfig(obs_size=64, view="frog")


def test_reward_normalization_matches_the_walkers_host_normalizer():
    from pathcl.train.bipedal import ReturnNormalizer

    rng = np.random.default_rng(0)
    rewards = rng.choice([0.0, 10.0], p=[0.9, 0.1], size=(40, 4)).astype(np.float32)
    dones = rewards > 0
    host = ReturnNormalizer(4, 0.99, 10.0)
    norm, ret = init_reward_norm(), jnp.zeros(4)
    for r, d in zip(rewards, dones, strict=True):
        expected = host.scale(r, d)
        norm, ret, scaled = normalize_rewards(norm, ret, jnp.asarray(r), jnp.asarray(d), 0.99, 10.0)
        np.testing.assert_allclose(np.asarray(scaled), expected, rtol=1e-4, atol=1e-6)
    assert float(norm.var) == pytest.approx(host.var, rel=1e-4)


@pytest.mark.slow  # ~140 s on a loaded 2-core CPU (pytest --durations): pytest -m slow runs it
def test_fresh_run_writes_the_run_directory(tmp_path):
    out = tmp_path / "run"
    res = train(tiny(), out, evaluate_fn=fake_eval, progress=False)
    saved = json.loads((out / "config.json").read_text())["config"]
    assert saved["env"] == "leaper" and saved["ppo"]["gamma"] == 0.999 and saved["network"]["channels"] == [4]
    assert saved["curriculum_hparams"]["eps_es"] == 10.0 and saved["curriculum_hparams"]["buffer_size"] == 8
    rows = read_metrics(out)
    assert [r["update"] for r in rows] == [2, 4] and rows[-1]["env_steps"] == 4 * 4 * 16
    for key in ("loss", "policy_loss", "value_loss", "entropy", "grad_norm", "return_norm_std"):
        assert all(np.isfinite(r[key]) for r in rows), key
    for key in ("level_depth", "level_max_car_speed", "score_mean", "solved_rate", "phase", "curriculum"):
        assert key in rows[-1], key
    assert sorted(p.name for p in (out / "eval").iterdir()) == ["update_2.json", "update_4.json"]
    assert any((out / "tb").iterdir()) and checkpoint_path(out / "ckpt").exists()
    config, network, params, counters = load_policy(out)
    assert config == tiny().resolved() and counters["update"] == 4 and network.channels == (4,)
    assert serialization.to_bytes(params) == _params_bytes(res)


def test_resume_equals_uninterrupted_run(tmp_path):
    # 5 updates in one go == 3 (stopping inside a log interval) + resume to 5; Robust PLR mixes in exploratory batches
    full = train(tiny("robust-plr", updates=5), tmp_path / "full", evaluate_fn=fake_eval, progress=False)
    train(tiny("robust-plr", updates=3), tmp_path / "split", evaluate_fn=fake_eval, progress=False)
    resumed = train(tiny("robust-plr", updates=5), tmp_path / "split", resume=True, evaluate_fn=fake_eval,
                    progress=False)
    assert _params_bytes(resumed) == _params_bytes(full)
    assert _strip(resumed.metrics) == _strip(full.metrics) and resumed.counters == full.counters
    a = load_checkpoint(tmp_path / "full" / "ckpt", train_state_template=full.train_state)
    b = load_checkpoint(tmp_path / "split" / "ckpt", train_state_template=full.train_state)
    assert serialization.to_bytes(a.train_state) == serialization.to_bytes(b.train_state)
    for k in ("mean", "var", "count"):  # the reward statistics came back bit for bit
        assert np.asarray(a.meta["reward_norm"][k]).tobytes() == np.asarray(b.meta["reward_norm"][k]).tobytes()
    assert float(np.asarray(a.meta["reward_norm"]["count"])) >= 5 * 4 * 16  # 4 returns per step, every step


@pytest.mark.parametrize(
    ("overrides", "field"),
    [
        ({"ppo": {"minibatches": 3}}, "minibatches"),
        ({"ppo": {"reward_norm_gamma": 1.5}}, "reward_norm_gamma"),
        ({"network": {"channels": (8, 0)}}, "channels"),
        ({"network": {"hidden": 0}}, "hidden"),
        ({"network": {"downsample": 4}}, "downsample"),  # 4 does not divide the cpu preset's 18 pixels
        ({"leaper": {"obs_size": 0}}, "obs_size"),
        ({"leaper": {"mutation": "swap"}}, "mutation"),
        ({"updates": 0}, "updates"),
        ({"env": ""}, "env"),
    ],
)
def test_bad_config_values_name_the_field(overrides, field):
    with pytest.raises(ValueError, match=field):
        TrainConfig.from_preset("cpu", **overrides)


def test_config_round_trip_and_unknown_fields():
    cfg = tiny().resolved()
    assert TrainConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ValueError, match="unknown LeaperNetworkConfig field"):
        TrainConfig.from_preset("cpu", network={"width": 3})
    with pytest.raises(ValueError, match="unknown LeaperPPOConfig field"):
        LeaperPPOConfig.from_dict({"lr": 1e-3, "momentum": 0.9})
