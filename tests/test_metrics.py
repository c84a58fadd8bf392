"""rliable-convention statistics against hand computations."""

import numpy as np
import pytest

from pathcl.evaluate.metrics import (
    iqm,
    mean_and_se,
    normalized_return,
    probability_of_improvement,
    solved_rate,
    stratified_bootstrap_ci,
)


def test_iqm_is_the_middle_half_mean():
    # 8 values: the 2 lowest and 2 highest are trimmed
    assert iqm(np.array([100, 1, 2, 3, 4, 5, 6, -50])) == pytest.approx((2 + 3 + 4 + 5) / 4)
    assert iqm(np.arange(4.0)) == pytest.approx(1.5)
    with pytest.raises(ValueError):
        iqm(np.array([]))


def test_mean_and_standard_error():
    mean, se = mean_and_se(np.array([1.0, 2.0, 3.0, 6.0]))
    assert mean == 3.0
    assert se == pytest.approx(np.sqrt(((4 + 1 + 0 + 9) / 3) / 4))
    assert mean_and_se(np.array([5.0])) == (5.0, 0.0)


def test_bootstrap_ci_brackets_the_estimate_and_is_deterministic():
    rng = np.random.default_rng(0)
    scores = rng.normal(0.5, 0.1, size=(10, 6))
    lo, hi = stratified_bootstrap_ci(scores, iqm, reps=500, seed=1)
    assert lo < iqm(scores) < hi and hi - lo < 0.2
    assert (lo, hi) == stratified_bootstrap_ci(scores, iqm, reps=500, seed=1)
    const = np.ones((5, 3))
    assert stratified_bootstrap_ci(const, np.mean, reps=50) == (1.0, 1.0)


def test_probability_of_improvement():
    x = np.array([[3.0], [4.0]])
    y = np.array([[1.0], [2.0], [3.5]])
    # pairs (x > y) + 0.5 (x == y): 3>1,3>2,4>1,4>2,4>3.5 = 5 of 6
    assert probability_of_improvement(x, y) == pytest.approx(5 / 6)
    assert probability_of_improvement(y, x) == pytest.approx(1 / 6)


def test_normalized_return_and_solved_rate():
    np.testing.assert_allclose(normalized_return([-100, 100, 300, 500, -200]), [0, 0.5, 1, 1, 0])
    assert solved_rate([0.0, 0.1, 0.5, 0.0]) == 0.5
    assert solved_rate([229.0, 230.0, 300.0], threshold=230, strict=False) == pytest.approx(2 / 3)
