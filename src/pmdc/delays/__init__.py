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
from pmdc.delays.presets import PRESETS, DelayPreset, get_preset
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
    "DelayPreset",
    "EmpiricalDelay",
    "RandomDelay",
    "TraceDelay",
    "UniformDelay",
    "augmented_view",
    "augmented_view_without_ages",
    "get_preset",
    "stochastic_view",
]
