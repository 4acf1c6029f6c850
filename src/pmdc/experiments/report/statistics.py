"""The report's statistics, each tested against values worked out by hand.

Pooled mean ± std, the interquartile mean with its bootstrap interval, the probability of
improvement with the exact Mann-Whitney p-value, and same-seed wins.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import numpy as np

from pmdc.experiments.report.collect import Run

#: What a run is scored by: every evaluation step (the paper's form), the policy's own evaluation
#: steps (after the first alpha, see ``Run.policy_rewards``), or the final training episode (the
#: paper's own statistic).
STATISTICS = ("evaluation", "policy", "final-episode")


def pooled_reward(runs: Sequence[Run], statistic: str = "evaluation") -> tuple[float, float]:
    """Mean and std of the per-step reward pooled over the runs' evaluation steps.

    Every run evaluates the same number of steps, so the pooled variance is the mean of the
    runs' variances plus the variance of their means. For ``final-episode``, one figure per run:
    their mean and std over the runs, as the paper's Table II gives them.
    """
    if statistic == "final-episode":
        finals = np.array([run.final_episode_reward for run in runs])
        return float(finals.mean()), float(finals.std())
    if statistic == "policy":
        steps = np.concatenate([run.policy_rewards for run in runs])
        return float(steps.mean()), float(steps.std())
    means = np.array([run.summary["eval_reward_mean"] for run in runs])
    stds = np.array([run.summary["eval_reward_std"] for run in runs])
    return float(means.mean()), float(np.sqrt(np.mean(stds**2) + means.var()))


def iqm(scores: Sequence[float] | np.ndarray) -> float:
    """Interquartile mean: the mean of the middle half of ``scores`` (rliable's aggregate_iqm).

    The same arithmetic as the ``scipy.stats.trim_mean(scores, 0.25, axis=None)`` rliable calls
    (a partition, then the mean of the middle), without its argument handling, which costs about
    a millisecond a call: the bootstrap calls it 2,000 times per interval.
    """
    values = np.asarray(scores, dtype=np.float64).ravel()
    if np.isnan(values).any():
        return float("nan")  # as scipy's: a diverged run is not trimmed away
    low = int(0.25 * values.size)
    high = values.size - low
    return float(np.mean(np.partition(values, (low, high - 1))[low:high]))


def iqm_interval(scores: Sequence[float], seed: int = 0) -> tuple[float, float, float]:
    """Interquartile mean of ``scores`` (one per seed) and its 95% bootstrap interval."""
    from rliable import library

    # rliable's stratified bootstrap draws from NumPy's global generator, whatever random_state
    # says: seed it here, and put it back, so a report is the same every time it is written.
    state = np.random.get_state()  # noqa: NPY002 (rliable's own generator)
    np.random.seed(seed)  # noqa: NPY002
    with warnings.catch_warnings():  # arch warns that RandomState is deprecated
        warnings.simplefilter("ignore", FutureWarning)
        point, interval = library.get_interval_estimates(
            {"scores": np.asarray(scores, dtype=np.float64)[:, None]},
            lambda x: np.array([iqm(x)]),
            reps=2_000,
            random_state=np.random.RandomState(seed),
        )
    np.random.set_state(state)  # noqa: NPY002
    return (
        float(point["scores"][0]),
        float(interval["scores"][0, 0]),
        float(interval["scores"][1, 0]),
    )


def improvement_probability(x: Sequence[float], y: Sequence[float]) -> tuple[float, float]:
    """P(X > Y) from one score per run of each method, and the exact Mann-Whitney p-value.

    P(X > Y) is the chance that a run of X scores higher than a run of Y, ties counting half:
    the U statistic over ``len(x) * len(y)``, rliable's "probability of improvement". The
    p-value is the exact two-sided test that both come from one distribution. It is used in
    place of a bootstrap interval, which for runs that do not overlap is [1, 1] whatever their
    number; the test's smallest p-value shows what few seeds can show (0.33 for 2 against 2,
    0.1 for 3 against 3, 0.008 for 5 against 5).
    """
    from scipy import stats

    test = stats.mannwhitneyu(x, y, alternative="two-sided", method="exact")
    return float(test.statistic) / (len(x) * len(y)), float(test.pvalue)


def rewards_by_seed(runs: Sequence[Run], statistic: str = "evaluation") -> dict[int, float]:
    """Each finished run's mean reward by ``statistic``, by seed: for the IQM and comparisons."""
    if statistic == "policy":
        return {run.seed: float(run.policy_rewards.mean()) for run in runs}
    if statistic == "final-episode":
        return {run.seed: run.final_episode_reward for run in runs}
    return {run.seed: run.summary["eval_reward_mean"] for run in runs}


def same_seed_wins(x: dict[int, float], y: dict[int, float]) -> tuple[int, int]:
    """In how many of the seeds both have, X scored higher than Y, and how many that is.

    Every run of a seed is evaluated on the same held-out episodes, so this is a paired count.
    """
    common = set(x) & set(y)
    return sum(x[seed] > y[seed] for seed in common), len(common)
