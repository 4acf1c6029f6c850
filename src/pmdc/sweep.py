"""The old name of :mod:`pmdc.experiments.sweep`, which the README once showed."""

import sys

from pmdc.experiments import sweep

sys.modules[__name__] = sweep
