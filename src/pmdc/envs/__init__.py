"""The local–remote systems: FetchPush arms, their point-mass twin, operators and the PD law."""

from pmdc.envs.operators import (
    HumanLikeOperator,
    PathOperator,
    RandomReachOperator,
    ScriptedPushOperator,
    TrajectoryOperator,
)
from pmdc.envs.pd import GainBounds, pd_action
from pmdc.envs.teleop import CONTROLLERS, LocalSite

__all__ = [
    "CONTROLLERS",
    "GainBounds",
    "HumanLikeOperator",
    "LocalSite",
    "PathOperator",
    "RandomReachOperator",
    "ScriptedPushOperator",
    "TrajectoryOperator",
    "pd_action",
]
