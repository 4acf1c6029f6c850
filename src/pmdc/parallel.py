"""The old name of :mod:`pmdc.experiments.parallel`: every public name still works."""

from pmdc.experiments.parallel import *  # noqa: F403
