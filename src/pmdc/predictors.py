"""The old name of :mod:`pmdc.correction.predictors`, which the README once showed."""

import sys

from pmdc.correction import predictors

sys.modules[__name__] = predictors
