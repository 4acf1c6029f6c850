"""Learning: the networks, the SAC learner and the PMDC dynamics ensemble.

Nothing here knows about delays: :mod:`pmdc.correction` builds on the ensemble, and
:mod:`pmdc.experiments` trains the learner.
"""

from pmdc.learning.dynamics import (
    DynamicsConfig,
    EnsembleDivergence,
    EnsembleDynamics,
    train_ensembles,
)
from pmdc.learning.sac import SAC, SAC_PRESETS, SACConfig, act_batch, update_batch

__all__ = [
    "SAC",
    "SAC_PRESETS",
    "DynamicsConfig",
    "EnsembleDivergence",
    "EnsembleDynamics",
    "SACConfig",
    "act_batch",
    "train_ensembles",
    "update_batch",
]
