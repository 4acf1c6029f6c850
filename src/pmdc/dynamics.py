"""The old name of :mod:`pmdc.learning.dynamics`: every public name still works."""

from pmdc.learning.dynamics import *  # noqa: F403
