"""The old name of :mod:`pmdc.learning.dynamics`, which the README once showed."""

import sys

from pmdc.learning import dynamics

sys.modules[__name__] = dynamics
