"""The local–remote systems: FetchPush arms, their point-mass twin, operators and the PD law."""

from pmdc.envs.operators import PathOperator, ScriptedPushOperator, TrajectoryOperator
from pmdc.envs.pd import GainBounds, pd_action

__all__ = [
    "GainBounds",
    "PathOperator",
    "ScriptedPushOperator",
    "TrajectoryOperator",
    "pd_action",
]
