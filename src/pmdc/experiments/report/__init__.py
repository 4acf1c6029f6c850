"""``pmdc report``: the paper's Tables I and II and Figs. 2 and 3, from a sweep's run directories.

The report reads only what runs wrote (``summary.json``, ``metrics.csv``, ``evaluation.npz``)
and the sweep's ``sweep.json``, which says what was asked for. A run without a ``summary.json``
is unfinished: it is listed, never averaged, and every cell says how many seeds it holds, so a
partial sweep gives a partial report rather than a wrong one.

Figures of merit, measured at the environment whatever a method's view rewards:

* Table II: the per-step reward ``-||x_R - x_L||`` (m) over the held-out evaluation episodes,
  mean ± std pooled over the seeds' episodes (the paper's form), and the interquartile mean of
  the seeds' means with a 95% stratified-bootstrap confidence interval (rliable); both again over
  the policy's own steps only (:data:`~pmdc.experiments.report.statistics.STATISTICS`), and
  the paper's own statistic, the reward of the final training episode, beside its published
  Table II.
* Table I: training wall time, scaled to 80k steps, and model evaluations per episode.
* Fig. 3 (a–f): ``-mean_tracking_error`` per training episode against training steps, the
  mean over seeds with a 95% confidence band (Student's t over seeds).

The package's modules: ``collect`` (the run files), ``statistics``, ``tables``, ``figures``,
``published`` (the paper's printed figures) and ``document`` (``REPORT.md``).
"""

from pmdc.experiments.report.collect import Run, collect
from pmdc.experiments.report.document import BLOCKS, REPORT_FILE, write_report
from pmdc.experiments.report.statistics import (
    STATISTICS,
    improvement_probability,
    iqm_interval,
    pooled_reward,
    rewards_by_seed,
    same_seed_wins,
)
from pmdc.experiments.report.tables import COMPARISONS, DELAY_LABELS, FAILED_EPISODE, LABELS

__all__ = [
    "BLOCKS",
    "COMPARISONS",
    "DELAY_LABELS",
    "FAILED_EPISODE",
    "LABELS",
    "REPORT_FILE",
    "STATISTICS",
    "Run",
    "collect",
    "improvement_probability",
    "iqm_interval",
    "pooled_reward",
    "rewards_by_seed",
    "same_seed_wins",
    "write_report",
]
