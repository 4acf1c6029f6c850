"""The old name of :mod:`pmdc.experiments.sweep`: every public name still works."""

from pmdc.experiments.sweep import *  # noqa: F403
