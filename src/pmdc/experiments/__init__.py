"""Experiments: runs, sweeps of them, their configuration and their report.

One run (:mod:`~pmdc.experiments.train`, configured by :mod:`~pmdc.experiments.settings` and
loaded back by :mod:`~pmdc.experiments.runs`) writes a run directory
(:mod:`~pmdc.experiments.rundir`), evaluated by :mod:`~pmdc.experiments.evaluation`; a grid
(:mod:`~pmdc.experiments.grids`) is many runs, run by :mod:`~pmdc.experiments.sweep`; the
report (:mod:`~pmdc.experiments.report`) reads run directories only. The fixed-gain PD
reference row is :mod:`~pmdc.experiments.baseline`.
"""
