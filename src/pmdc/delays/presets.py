"""The paper's delay presets, defined in steps as its experiments were.

The names follow the paper's labels, which assume 10 ms per step; at the environment's real
control period (40 ms by default) the same steps last four times longer.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, kw_only=True)
class DelayPreset:
    """A constant action delay plus a uniform observation delay, in steps.

    Attributes:
        name: the preset's name.
        action_delay: constant action delay (steps).
        observation_delay: inclusive range of the observation delay (steps).
    """

    name: str
    action_delay: int
    observation_delay: tuple[int, int]

    @property
    def total_steps(self) -> tuple[int, int]:
        """Smallest and largest round trip in steps."""
        low, high = self.observation_delay
        return self.action_delay + low, self.action_delay + high

    def describe(self, control_period_ms: float) -> str:
        """The preset in steps, in real milliseconds and with the paper's 10 ms label."""
        low, high = self.total_steps
        obs_low, obs_high = self.observation_delay
        return (
            f"{self.name}: action {self.action_delay} + observation {obs_low}-{obs_high} steps "
            f"= {low * control_period_ms:g}-{high * control_period_ms:g} ms at "
            f"{control_period_ms:g} ms/step (paper label {low * 10}-{high * 10} ms at 10 ms/step)"
        )


PRESETS: dict[str, DelayPreset] = {
    preset.name: preset
    for preset in (
        DelayPreset(name="none", action_delay=0, observation_delay=(0, 0)),
        DelayPreset(name="paper-90-130", action_delay=8, observation_delay=(1, 5)),
        DelayPreset(name="paper-170-210", action_delay=16, observation_delay=(1, 5)),
        DelayPreset(name="paper-250-290", action_delay=24, observation_delay=(1, 5)),
    )
}


def get_preset(name: str) -> DelayPreset:
    """The preset called ``name``.

    Raises:
        ValueError: for an unknown name.
    """
    if name not in PRESETS:
        raise ValueError(f"delay must be one of {list(PRESETS)}, got {name!r}")
    return PRESETS[name]
