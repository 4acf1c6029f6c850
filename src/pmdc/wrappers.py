"""The old name of :mod:`pmdc.correction.wrappers`, which the README once showed."""

import sys

from pmdc.correction import wrappers

sys.modules[__name__] = wrappers
