"""The delay presets: the paper's, defined in steps as its experiments were, and teleoperation's.

The names follow the paper's labels, which assume 10 ms per step; at the environment's real
control period (40 ms by default) the same steps last four times longer.

The ``teleop-*`` presets put the operator's command on the link (:mod:`pmdc.envs.teleop`). Their
forward link is the paper's action delay of 8, 16 or 24 steps plus a random 0-4 (a real network's
jitter lies on the link the command crosses; the paper's constant action delay would make a
playout buffer pointless) and their feedback link the paper's 1-5 steps. ``teleop-wifi`` puts the
measured Wi-Fi latencies (20-120 ms) on both links.
"""

from __future__ import annotations

from pmdc.delays.spec import DelaySpec

PRESETS: dict[str, DelaySpec] = {
    spec.name: spec
    for spec in (
        DelaySpec(name="none", action="0", observation="0"),
        DelaySpec(name="paper-90-130", action="8", observation="1-5"),
        DelaySpec(name="paper-170-210", action="16", observation="1-5"),
        DelaySpec(name="paper-250-290", action="24", observation="1-5"),
        DelaySpec(name="teleop-90-130", action="8-12", observation="1-5", layout="teleop"),
        DelaySpec(name="teleop-170-210", action="16-20", observation="1-5", layout="teleop"),
        DelaySpec(name="teleop-250-290", action="24-28", observation="1-5", layout="teleop"),
        DelaySpec(name="teleop-wifi", action="wifi", observation="wifi", layout="teleop"),
    )
    if spec.name is not None
}


def get_preset(name: str) -> DelaySpec:
    """The preset called ``name``.

    Raises:
        ValueError: for an unknown name.
    """
    if name not in PRESETS:
        raise ValueError(f"delay must be one of {list(PRESETS)}, got {name!r}")
    return PRESETS[name]


def describe_preset(spec: DelaySpec, control_period_ms: float) -> str:
    """A preset in steps, in real milliseconds and with the paper's 10 ms label."""
    action, observation = spec.distributions(control_period_ms)
    low = action.min_steps + observation.min_steps
    high = action.max_steps + observation.max_steps
    if spec.layout == "teleop":
        return f"{spec.name}: {spec.describe(control_period_ms)} (teleoperation layout)"
    return (
        f"{spec.name}: action {spec.action} + observation {spec.observation} steps "
        f"= {low * control_period_ms:g}-{high * control_period_ms:g} ms at "
        f"{control_period_ms:g} ms/step (paper label {low * 10}-{high * 10} ms at 10 ms/step)"
    )
