"""The old name of :mod:`pmdc.experiments.train`, which the README once showed."""

import sys

from pmdc.experiments import train

sys.modules[__name__] = train
