"""The delay channel: delay distributions, the RandomDelay wrapper, its views, the presets."""

from pmdc.delays.channel import RandomDelay
from pmdc.delays.distributions import (
    WIFI_LATENCIES_MS,
    WIFI_PROBABILITIES,
    ConstantDelay,
    DelayDistribution,
    EmpiricalDelay,
    TraceDelay,
    UniformDelay,
)
from pmdc.delays.presets import PRESETS, describe_preset, get_preset
from pmdc.delays.spec import DelaySpec, parse_delay
from pmdc.delays.views import (
    ActionHistoryObservation,
    DelayAgeObservation,
    augmented_view,
    augmented_view_without_ages,
    stochastic_view,
)

__all__ = [
    "PRESETS",
    "WIFI_LATENCIES_MS",
    "WIFI_PROBABILITIES",
    "ActionHistoryObservation",
    "ConstantDelay",
    "DelayAgeObservation",
    "DelayDistribution",
    "DelaySpec",
    "EmpiricalDelay",
    "RandomDelay",
    "TraceDelay",
    "UniformDelay",
    "augmented_view",
    "augmented_view_without_ages",
    "describe_preset",
    "get_preset",
    "parse_delay",
    "stochastic_view",
]
