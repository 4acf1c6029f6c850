"""The report's statistics against values worked out by hand on small arrays."""

from pathlib import Path

import numpy as np
import pytest

from pmdc.experiments.report import (
    Run,
    improvement_probability,
    iqm_interval,
    pooled_reward,
    rewards_by_seed,
    same_seed_wins,
)
from pmdc.experiments.report.statistics import iqm


def _run(seed: int, mean: float, std: float) -> Run:
    summary = {"eval_reward_mean": mean, "eval_reward_std": std}
    return Run("sac", "none", seed, Path("."), "finished", summary=summary)


def test_the_pooled_mean_and_std() -> None:
    # Two runs of equally many steps: means -1 and -3, each with std 1. Pooled over all steps:
    # mean -2; variance = mean of the variances (1) + variance of the means (1) = 2.
    mean, std = pooled_reward([_run(0, -1.0, 1.0), _run(1, -3.0, 1.0)])
    assert mean == pytest.approx(-2.0) and std == pytest.approx(np.sqrt(2.0))
    # The same by brute force: steps -1 +- 1 and -3 +- 1.
    steps = np.array([-2.0, 0.0, -4.0, -2.0])
    assert (steps.mean(), steps.std()) == pytest.approx((mean, std))


def test_the_interquartile_mean_and_its_interval() -> None:
    # Four scores: the middle half is 2 and 3. Five: a quarter of 5 is 1.25, so one score is cut
    # from each end (scipy's trim_mean, which rliable uses) and the mean of 2, 3, 4 remains.
    iqm, low, high = iqm_interval([1.0, 2.0, 3.0, 4.0])
    assert iqm == pytest.approx(2.5) and 1.0 <= low <= iqm <= high <= 4.0
    iqm, low, high = iqm_interval([1.0, 2.0, 3.0, 4.0, 100.0])
    assert iqm == pytest.approx(3.0) and high <= 100.0
    assert iqm_interval([5.0, 5.0, 5.0]) == pytest.approx((5.0, 5.0, 5.0))
    assert iqm_interval([1.0, 2.0, 3.0, 4.0]) == iqm_interval([1.0, 2.0, 3.0, 4.0])  # seeded


def test_the_interquartile_mean_is_rliables_bit_for_bit() -> None:
    from rliable import metrics

    rng = np.random.default_rng(0)
    for size in (1, 2, 3, 4, 5, 7, 10, 50):
        scores = rng.normal(size=size)
        assert iqm(scores) == float(metrics.aggregate_iqm(scores))


def test_the_probability_of_improvement_and_the_exact_p_value() -> None:
    # Every run of X above every run of Y: P = 1. The exact two-sided Mann-Whitney p is the
    # chance of so extreme an ordering: 2 of the C(4, 2) = 6 orderings for 2 against 2,
    # 2 of C(10, 5) = 252 for 5 against 5.
    assert improvement_probability([3.0, 4.0], [1.0, 2.0]) == pytest.approx((1.0, 2 / 6))
    assert improvement_probability([1.0, 2.0], [3.0, 4.0]) == pytest.approx((0.0, 2 / 6))
    five = improvement_probability([6.0, 7.0, 8.0, 9.0, 10.0], [1.0, 2.0, 3.0, 4.0, 5.0])
    assert five == pytest.approx((1.0, 2 / 252))
    # Ties count half: of the four pairs of [1, 2] against [1, 2], one is won, two tie.
    assert improvement_probability([1.0, 2.0], [1.0, 2.0])[0] == pytest.approx(0.5)
    # Two of the nine pairs out of order in 3 against 3 (2 < 3, 2 < 4): U = 7.
    assert improvement_probability([2.0, 5.0, 6.0], [1.0, 3.0, 4.0])[0] == pytest.approx(7 / 9)


def test_same_seed_wins_pair_the_seeds_both_have() -> None:
    x, y = {0: 1.0, 1: 2.0, 2: 3.0}, {0: 0.0, 1: 5.0, 3: 1.0}
    assert same_seed_wins(x, y) == (1, 2)  # seeds 0 and 1: X wins seed 0 only
    assert rewards_by_seed([_run(3, -0.5, 0.1), _run(1, -0.2, 0.1)]) == {3: -0.5, 1: -0.2}
