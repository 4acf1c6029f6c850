"""The old name of :mod:`pmdc.experiments.train`: every public name still works."""

from pmdc.experiments.train import *  # noqa: F403
