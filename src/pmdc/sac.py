"""The old name of :mod:`pmdc.learning.sac`: every public name still works."""

from pmdc.learning.sac import *  # noqa: F403
