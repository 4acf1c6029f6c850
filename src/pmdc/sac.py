"""The old name of :mod:`pmdc.learning.sac`, which the README once showed."""

import sys

from pmdc.learning import sac

sys.modules[__name__] = sac
