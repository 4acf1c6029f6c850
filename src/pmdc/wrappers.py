"""The old name of :mod:`pmdc.correction.wrappers`: every public name still works."""

from pmdc.correction.wrappers import *  # noqa: F403
