"""PPO, GAE and the JAX positive value loss (pathcl.agents), against the numpy reference pathcl.scores."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pathcl import scores as ref
from pathcl.agents.networks import (
    GridLSTMActorCritic,
    LSTMState,
    MLPGaussianActorCritic,
    _scan_forward,
    gaussian_entropy,
    gaussian_log_prob,
    lstm_scan,
)
from pathcl.agents.ppo import (
    create_train_state,
    episode_stats,
    gae,
    positive_value_loss_per_slot,
    ppo_loss,
    slot_stats,
    update,
)
from pathcl.train.maze import MazePPOConfig


def _random_rollout(seed=0, num_t=40, num_b=6, p_done=0.15):
    rng = np.random.default_rng(seed)
    rewards = (rng.random((num_t, num_b)) * (rng.random((num_t, num_b)) < 0.3)).astype(np.float32)
    values = rng.normal(0.2, 0.3, (num_t, num_b)).astype(np.float32)
    dones = rng.random((num_t, num_b)) < p_done
    dones[:, 0] = False  # a worker with no completed episode
    last = rng.normal(size=num_b).astype(np.float32)
    return rewards, values, dones, last


def test_ppo_config_defaults_are_the_paper_table():
    c = MazePPOConfig()
    assert (c.gamma, c.gae_lambda, c.num_workers, c.rollout_len, c.epochs, c.minibatches) == (
        0.995, 0.95, 32, 256, 5, 1)
    assert (c.clip_eps, c.lr, c.adam_eps, c.max_grad_norm, c.clip_value, c.value_coef, c.entropy_coef) == (
        0.2, 1e-4, 1e-5, 0.5, True, 0.5, 0.0)


@pytest.mark.parametrize(
    "kwargs, match",
    [({"num_workers": 0}, "num_workers"), ({"minibatches": 3}, "divide"), ({"gamma": 1.5}, "gamma"),
     ({"lr": 0.0}, "lr"), ({"score_aggregate": "max"}, "score_aggregate"), ({"epochs": 2.0}, "epochs")],
)
def test_ppo_config_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        MazePPOConfig(**kwargs)


def test_gae_matches_numpy_reference():
    r, v, d, last = _random_rollout()
    adv, targets = gae(jnp.asarray(r), jnp.asarray(v), jnp.asarray(d), jnp.asarray(last), 0.995, 0.95)
    expected = ref.gae(r, v, d, last, 0.995, 0.95)
    np.testing.assert_allclose(np.asarray(adv), expected, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(np.asarray(targets), expected + v, rtol=1e-5, atol=1e-5)


def test_gae_bootstraps_at_time_limits_like_dcds_bad_masks():
    # one worker, an episode that runs out of time at step 2 (no reward), then one that reaches the goal at step 4
    r = np.array([[0.0], [0.0], [0.0], [0.0], [0.8]], np.float32)
    v = np.array([[0.5], [0.6], [0.7], [0.2], [0.4]], np.float32)
    d = np.array([[0], [0], [1], [0], [1]], bool)
    trunc = d & (r <= 0)
    gamma, lam = 0.9, 0.5
    adv, targets = (np.asarray(x) for x in gae(jnp.asarray(r), jnp.asarray(v), jnp.asarray(d), jnp.zeros(1),
                                               gamma, lam, jnp.asarray(trunc)))
    terminal, _ = gae(jnp.asarray(r), jnp.asarray(v), jnp.asarray(d), jnp.zeros(1), gamma, lam)
    # the time-out step learns nothing: advantage 0, its value target its own value (terminal: target 0)
    assert adv[2, 0] == 0.0 and targets[2, 0] == pytest.approx(0.7) and float(terminal[2, 0]) == pytest.approx(-0.7)
    # the step before it bootstraps from the last observation's value, and the recursion carries it back
    assert adv[1, 0] == pytest.approx(gamma * 0.7 - 0.6)
    assert adv[0, 0] == pytest.approx((gamma * 0.6 - 0.5) + gamma * lam * adv[1, 0])
    # a goal ends the episode as before; without truncated steps the two forms agree
    np.testing.assert_allclose(adv[3:], np.asarray(terminal)[3:], rtol=1e-6)
    r2, v2, d2, last2 = _random_rollout()
    plain = gae(jnp.asarray(r2), jnp.asarray(v2), jnp.asarray(d2), jnp.asarray(last2), 0.995, 0.95)
    none = gae(jnp.asarray(r2), jnp.asarray(v2), jnp.asarray(d2), jnp.asarray(last2), 0.995, 0.95,
               jnp.zeros(d2.shape, bool))
    np.testing.assert_allclose(np.asarray(plain[0]), np.asarray(none[0]), rtol=1e-6)


@pytest.mark.parametrize("aggregate", ["steps", "episodes"])
def test_positive_value_loss_matches_numpy_reference(aggregate):
    r, v, d, last = _random_rollout(seed=1)
    adv, _ = gae(jnp.asarray(r), jnp.asarray(v), jnp.asarray(d), jnp.asarray(last), 0.995, 0.95)
    got = slot_stats(jnp.asarray(r), jnp.asarray(d), adv, aggregate)
    expected = ref.slot_scores(r, v, d, last, gamma=0.995, gae_lambda=0.95, aggregate=aggregate)
    np.testing.assert_allclose(np.asarray(got.scores), expected.scores, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(np.asarray(got.mean_return), expected.mean_return, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(np.asarray(got.episodes), expected.episodes)
    assert int(got.episodes[0]) == 0 and float(got.mean_return[0]) == 0.0


def test_hand_computed_case():
    # the worker W0 of tests/test_scores.py, gamma = lambda = 0.5: A = [-0.125, 0.5, -0.0625, 0.25]
    r = jnp.array([[0.0], [1.0], [0.0], [0.0]])
    v = jnp.array([[0.5], [0.5], [0.25], [0.25]])
    d = jnp.array([[False], [True], [False], [False]])
    adv, _ = gae(r, v, d, jnp.array([1.0]), 0.5, 0.5)
    np.testing.assert_allclose(np.asarray(adv[:, 0]), [-0.125, 0.5, -0.0625, 0.25], atol=1e-7)
    assert float(positive_value_loss_per_slot(adv, d, "steps")[0]) == pytest.approx(0.1875)
    assert float(positive_value_loss_per_slot(adv, d, "episodes")[0]) == pytest.approx(0.25)
    mean, count = episode_stats(r, d)
    assert float(mean[0]) == 1.0 and int(count[0]) == 1


def test_lstm_custom_vjp_matches_autodiff():
    num_t, num_b, hidden = 7, 3, 5
    k = jax.random.split(jax.random.key(0), 6)
    gx = jax.random.normal(k[0], (num_t, num_b, 4 * hidden))
    keep = (jax.random.uniform(k[1], (num_t, num_b)) > 0.3).astype(jnp.float32)
    c0, h0 = jax.random.normal(k[2], (num_b, hidden)), jax.random.normal(k[3], (num_b, hidden))
    w_h = 0.5 * jax.random.normal(k[4], (hidden, 4 * hidden))

    def loss(fn):
        def f(gx, c0, h0, w_h):
            out = fn(gx, keep, c0, h0, w_h)
            (c, h), hs = out[0], out[1]
            return jnp.sum(hs**2) + jnp.sum(jnp.sin(c)) + 3 * jnp.sum(h)
        return f

    g_custom = jax.grad(loss(lstm_scan), argnums=(0, 1, 2, 3))(gx, c0, h0, w_h)
    g_auto = jax.grad(loss(_scan_forward), argnums=(0, 1, 2, 3))(gx, c0, h0, w_h)
    for a, b in zip(g_custom, g_auto, strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-5)


def _obs(num_t, num_b, seed=0):
    from pathcl.envs.maze import MazeObs

    rng = np.random.default_rng(seed)
    return MazeObs(
        image=jnp.asarray(rng.integers(0, 10, (num_t, num_b, 5, 5, 3)), jnp.uint8),
        direction=jnp.asarray(rng.integers(0, 4, (num_t, num_b)), jnp.int32),
    )


def test_maze_network_stepwise_equals_sequence():
    """Acting one step at a time (rollout) and re-running the sequence (update) give the same outputs."""
    num_t, num_b = 6, 3
    net = GridLSTMActorCritic(lstm_features=8)
    obs = _obs(num_t, num_b)
    resets = jnp.array(np.random.default_rng(1).random((num_t, num_b)) < 0.3).at[0].set(True)
    params = net.init(jax.random.key(0), obs, resets, net.initial_carry(num_b))
    apply = jax.jit(net.apply)
    _, logits_seq, values_seq = apply(params, obs, resets, net.initial_carry(num_b))
    assert logits_seq.shape == (num_t, num_b, 3) and values_seq.shape == (num_t, num_b)
    carry = net.initial_carry(num_b)
    for t in range(num_t):
        obs_t = jax.tree.map(lambda x, t=t: x[t : t + 1], obs)
        carry, logits, value = apply(params, obs_t, resets[t : t + 1], carry)
        np.testing.assert_allclose(np.asarray(logits[0]), np.asarray(logits_seq[t]), rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(np.asarray(value[0]), np.asarray(values_seq[t]), rtol=1e-5, atol=1e-6)
    assert isinstance(carry, LSTMState) and carry.h.shape == (num_b, 8)


SMALL = MazePPOConfig(num_workers=4, rollout_len=16, epochs=2, lr=1e-3)


@pytest.fixture(scope="module")
def rollout():
    """One rollout of 4 workers x 16 steps on DR levels with a small network (shared: compiles once)."""
    from pathcl.envs.maze import MazeFamily, MazeParams
    from pathcl.train.maze import make_rollout

    net = GridLSTMActorCritic(lstm_features=8)
    family = MazeFamily()
    rng = np.random.default_rng(0)
    levels = family.stack([family.sample_uniform(rng) for _ in range(SMALL.num_workers)])
    obs = _obs(1, SMALL.num_workers)
    params = net.init(jax.random.key(0), obs, jnp.ones((1, SMALL.num_workers), bool),
                      net.initial_carry(SMALL.num_workers))
    batch, stats = make_rollout(net, MazeParams(), SMALL)(params, levels, jax.random.key(1))
    return net, params, batch, stats


_loss = jax.jit(ppo_loss, static_argnums=(1, 3))


def test_rollout_log_probs_are_reproduced_by_the_update_pass(rollout):
    net, params, batch, stats = rollout
    _, aux = _loss(params, net.apply, batch, SMALL)
    assert float(aux["approx_kl"]) < 1e-6 and float(aux["clip_frac"]) == 0.0
    assert stats.scores.shape == (4,) and np.all(np.asarray(stats.scores) >= 0)
    assert batch.obs.image.shape == (16, 4, 5, 5, 3) and bool(batch.resets[0].all())


@pytest.mark.parametrize("minibatches", [1, 2])
def test_update_gives_finite_losses_and_changes_params(rollout, minibatches):
    net, params, batch, _ = rollout
    ppo = dataclasses.replace(SMALL, minibatches=minibatches)
    state = create_train_state(net.apply, params, ppo)
    before = jax.tree.map(np.asarray, state.params)
    state, losses = update(state, batch, jax.random.key(3))
    assert set(losses) == {"loss", "policy_loss", "value_loss", "entropy", "approx_kl", "clip_frac", "grad_norm"}
    assert all(np.isfinite(float(v)) for v in losses.values())
    assert int(state.step) == ppo.epochs * minibatches
    diffs = jax.tree.leaves(jax.tree.map(lambda a, b: float(np.abs(np.asarray(b) - a).max()), before, state.params))
    assert max(diffs) > 0


def test_value_clipping_switch(rollout):
    net, params, batch, _ = rollout
    # targets far from the old values: the clipped branch must dominate the value loss
    far = batch._replace(targets=batch.values + 5.0)
    _, aux_clip = _loss(params, net.apply, far, SMALL)
    _, aux_plain = _loss(params, net.apply, far, dataclasses.replace(SMALL, clip_value=False))
    assert float(aux_clip["value_loss"]) >= float(aux_plain["value_loss"]) - 1e-6
    np.testing.assert_allclose(float(aux_plain["value_loss"]), 12.5, rtol=1e-3)  # 0.5 * 5^2 at V == V_old


def test_mlp_gaussian_actor_critic():
    net = MLPGaussianActorCritic(action_dim=4)
    x = jnp.ones((7, 24))
    params = net.init(jax.random.key(0), x)
    mean, log_std, value = net.apply(params, x)
    assert mean.shape == (7, 4) and log_std.shape == (4,) and value.shape == (7,)
    assert params["params"]["actor0"]["kernel"].shape == (24, 64)
    # standard normal in 4-D at the mean: log density -2 log(2 pi), entropy 2 log(2 pi e)
    lp = gaussian_log_prob(jnp.zeros(4), jnp.zeros(4), jnp.zeros(4))
    np.testing.assert_allclose(float(lp), -2 * np.log(2 * np.pi), rtol=1e-6)
    np.testing.assert_allclose(float(gaussian_entropy(jnp.zeros(4))), 2 * np.log(2 * np.pi * np.e), rtol=1e-6)
