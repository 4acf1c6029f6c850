"""The old name of :mod:`pmdc.correction.predictors`: every public name still works."""

from pmdc.correction.predictors import *  # noqa: F403
