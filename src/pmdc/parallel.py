"""The old name of :mod:`pmdc.experiments.parallel`, which the README once showed."""

import sys

from pmdc.experiments import parallel

sys.modules[__name__] = parallel
