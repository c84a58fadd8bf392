"""Regret scores on hand-computed trajectories (pathcl.scores)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pathcl.scores import (
    MaxMC,
    PositiveValueLoss,
    aggregate_per_slot,
    episode_returns,
    gae,
    max_mc,
    positive_value_loss,
    slot_scores,
)

G = 0.5  # gamma and lambda chosen so that every number below is a short binary fraction
L = 0.5

# Worker 0: an episode ends at t=1 (reward 1), then an unfinished episode is cut off after t=3.
#   delta_3 = 0 + 0.5*1.0 (last_value)  - 0.25 =  0.25      A_3 =  0.25
#   delta_2 = 0 + 0.5*0.25              - 0.25 = -0.125     A_2 = -0.125 + 0.25*0.25 = -0.0625
#   delta_1 = 1 + 0 (done: no bootstrap) - 0.5 =  0.5       A_1 =  0.5 (done: recursion cut)
#   delta_0 = 0 + 0.5*0.5               - 0.5  = -0.25      A_0 = -0.25 + 0.25*0.5 = -0.125
W0 = dict(
    rewards=[0.0, 1.0, 0.0, 0.0],
    dones=[0, 1, 0, 0],
    values=[0.5, 0.5, 0.25, 0.25],
    last=1.0,
    adv=[-0.125, 0.5, -0.0625, 0.25],
)
# Worker 1: no episode ends; all values 0.1, last value 0: every advantage is negative.
#   A_3 = -0.1; A_2 = (0.05 - 0.1) + 0.25*(-0.1) = -0.075; A_1 = -0.05 + 0.25*(-0.075) = -0.06875
#   A_0 = -0.05 + 0.25*(-0.06875) = -0.0671875
W1 = dict(
    rewards=[0.0] * 4,
    dones=[0] * 4,
    values=[0.1] * 4,
    last=0.0,
    adv=[-0.0671875, -0.06875, -0.075, -0.1],
)
# Worker 2: two complete episodes, [t0] (return 1) and [t1, t2] (return 0.5), then one unfinished step;
# all values 0.
#   A_3 = 0; A_2 = 0.5 (done); A_1 = 0 + 0.25*0.5 = 0.125; A_0 = 1 (done)
W2 = dict(
    rewards=[1.0, 0.0, 0.5, 0.0],
    dones=[1, 0, 1, 0],
    values=[0.0] * 4,
    last=0.0,
    adv=[1.0, 0.125, 0.5, 0.0],
)


def _stack(key):
    return np.stack([np.asarray(w[key], dtype=float) for w in (W0, W1, W2)], axis=-1)


R, V, D = _stack("rewards"), _stack("values"), _stack("dones")
LAST = np.array([W0["last"], W1["last"], W2["last"]])


def test_gae_single_worker_by_hand():
    got = gae(W0["rewards"], W0["values"], W0["dones"], W0["last"], G, L)
    np.testing.assert_allclose(got, W0["adv"], rtol=0, atol=1e-12)


def test_gae_batched_by_hand():
    np.testing.assert_allclose(gae(R, V, D, LAST, G, L), _stack("adv"), rtol=0, atol=1e-12)


def test_positive_value_loss_per_step_and_aggregates():
    pvl = positive_value_loss(R, V, D, LAST, G, L)
    np.testing.assert_allclose(pvl[:, 0], [0.0, 0.5, 0.0, 0.25])
    np.testing.assert_allclose(pvl[:, 1], 0.0)
    np.testing.assert_allclose(pvl[:, 2], [1.0, 0.125, 0.5, 0.0])
    # "steps": mean over all 4 steps, unfinished tail included.
    np.testing.assert_allclose(aggregate_per_slot(pvl, D, "steps"), [0.75 / 4, 0.0, 1.625 / 4])
    # "episodes": completed episodes only, each time-averaged, then averaged.
    #   W0: episode [0, .5] -> .25.  W1: none -> falls back to "steps" = 0.
    #   W2: [1] -> 1 and [.125, .5] -> .3125 ; mean .65625
    np.testing.assert_allclose(aggregate_per_slot(pvl, D, "episodes"), [0.25, 0.0, 0.65625])


def test_slot_scores_returns_and_episodes():
    out = slot_scores(R, V, D, LAST, gamma=G, gae_lambda=L)
    np.testing.assert_allclose(out.scores, [0.1875, 0.0, 0.40625])
    np.testing.assert_allclose(out.mean_return, [1.0, 0.0, 0.75])  # W2: (1 + 0.5) / 2
    np.testing.assert_array_equal(out.episodes, [1, 0, 2])
    assert out.episodes.dtype == np.int64
    np.testing.assert_allclose(out.max_return, [1.0, -np.inf, 1.0])


def test_positive_value_loss_class():
    out = PositiveValueLoss(gamma=G, gae_lambda=L)(R, V, D, LAST)
    np.testing.assert_allclose(out.scores, [0.1875, 0.0, 0.40625])
    out = PositiveValueLoss(gamma=G, gae_lambda=L, aggregate="episodes")(R, V, D, LAST)
    np.testing.assert_allclose(out.scores, [0.25, 0.0, 0.65625])
    assert PositiveValueLoss().gamma == 0.995 and PositiveValueLoss().gae_lambda == 0.95


def test_max_mc_by_hand():
    # W0: R_max = 1 -> [0.5, 0.5, 0.75, 0.75]; W1: no episode -> R_max = 0 -> -0.1 each;
    # W2: R_max = 1 -> 1 - 0 = 1 each.
    per_step = max_mc(R, V, D)
    np.testing.assert_allclose(per_step[:, 0], [0.5, 0.5, 0.75, 0.75])
    np.testing.assert_allclose(per_step[:, 1], -0.1)
    np.testing.assert_allclose(per_step[:, 2], 1.0)
    # A longer history raises R_max: W1's prior 2 -> 1.9 per step; NaN means none.
    per_step = max_mc(R, V, D, max_return=[np.nan, 2.0, 0.5])
    np.testing.assert_allclose(per_step[:, 1], 1.9)
    np.testing.assert_allclose(per_step[:, 2], 1.0)  # the rollout's own max (1) beats the prior 0.5
    out = MaxMC()(R, V, D)
    np.testing.assert_allclose(out.scores, [0.625, -0.1, 1.0])
    out = MaxMC(aggregate="episodes")(R, V, D)
    np.testing.assert_allclose(out.scores, [0.5, -0.1, 1.0])


def test_episode_returns_1d():
    mean, count, best = episode_returns([0.0, 1.0, 0.0, 0.3, 0.2], [0, 1, 0, 1, 0])
    assert count == 2 and mean == pytest.approx(0.65) and best == pytest.approx(1.0)


def test_paper_formula_single_episode():
    """S(theta) = 1/T sum_t max(sum_{k>=t} (gamma lambda)^{k-t} delta_k, 0), no episode boundary."""
    rng = np.random.default_rng(0)
    num_t, g, lam = 7, 0.995, 0.95
    r, v, last = rng.normal(size=num_t), rng.normal(size=num_t), rng.normal()
    v_next = np.append(v[1:], last)
    delta = r + g * v_next - v
    expected = np.mean(
        [max(sum((g * lam) ** (k - t) * delta[k] for k in range(t, num_t)), 0.0) for t in range(num_t)]
    )
    got = slot_scores(r, v, np.zeros(num_t), last, gamma=g, gae_lambda=lam).scores[0]
    assert got == pytest.approx(expected, rel=1e-12)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.floats(-1, 1), st.booleans()), min_size=1, max_size=12))
def test_steps_aggregate_is_step_weighted_mean_of_segments(steps):
    """"steps" == step-weighted mean over the episode segments (dcd's merged running mean)."""
    x = np.array([s[0] for s in steps])
    d = np.array([s[1] for s in steps])
    ends = list(np.flatnonzero(d) + 1)
    if not ends or ends[-1] != len(x):
        ends.append(len(x))
    starts = [0] + ends[:-1]
    weighted = sum(x[a:b].mean() * (b - a) for a, b in zip(starts, ends, strict=True)) / len(x)
    assert aggregate_per_slot(x, d, "steps") == pytest.approx(weighted, abs=1e-12)


def test_bad_arguments():
    with pytest.raises(ValueError, match="aggregate"):
        aggregate_per_slot(R, D, "mean")
    with pytest.raises(ValueError, match="score"):
        slot_scores(R, V, D, LAST, gamma=G, gae_lambda=L, score="gae")
    with pytest.raises(ValueError, match="shape"):
        gae(R, V[:3], D, LAST, G, L)
    with pytest.raises(ValueError, match="last_value"):
        gae(R, V, D, LAST[:2], G, L)
