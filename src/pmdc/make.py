"""``make_env``: the agent-side environment for a method under a delay preset."""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from pmdc.delays import (
    DelaySpec,
    RandomDelay,
    augmented_view,
    augmented_view_without_ages,
    parse_delay,
)
from pmdc.envs.base import DEFAULT_CONTROL_PERIOD_MS
from pmdc.envs.teleop import LocalSite

#: The learners' views: ``sac`` sees the latest observation, ``asac`` adds every action in flight
#: and the delays (``asac-no-age``: the actions only), ``pmdc`` and ``pmdc-absp`` see the predicted
#: state and the actions of the stochastic range.
METHODS = ("sac", "asac", "asac-no-age", "pmdc", "pmdc-absp")


def make_env(
    env_id: str,
    *,
    delay: str | DelaySpec = "none",
    method: str = "sac",
    seed: int | None = None,
    pmdc_kwargs: dict[str, Any] | None = None,
    **env_kwargs: Any,
) -> gym.Env[Any, Any]:
    """Build ``env_id`` behind the delay channel, seen through ``method``'s view.

    Args:
        env_id: a registered environment, for instance ``"pmdc/LocalRemotePush-v0"``.
        delay: a delay specification (:mod:`pmdc.delays.spec`: a preset name such as
            ``paper-250-290``, or settings such as ``"action=320ms observation=40ms-200ms
            observation_loss=0.05"``) or a :class:`~pmdc.delays.DelaySpec`.
        method: ``"sac"`` (the unseen view), ``"asac"`` (the augmented view with the delays),
            ``"asac-no-age"`` (the augmented view without them), ``"pmdc"`` (SBSP prediction) or
            ``"pmdc-absp"`` (ABSP prediction).
        seed: seeds the first ``reset()`` (environment and channel), the action space and the
            dynamics ensemble of the PMDC methods.
        pmdc_kwargs: passed to :class:`~pmdc.correction.wrappers.PredictiveDelayCorrection`
            (PMDC methods).
        **env_kwargs: passed to ``gymnasium.make``; the delay's ``layout`` is passed as well.
            In the teleop layout, the system's ``controller`` sets the channel's playout buffer
            and the agent acts through :class:`~pmdc.envs.teleop.LocalSite`.

    Raises:
        ValueError: for an unknown environment, delay preset or method, before anything is built;
            for the PMDC methods under the teleop layout, whose predictor does not model the
            setpoint yet.

    Example:
        >>> import pmdc
        >>> env = pmdc.make_env("pmdc/LocalRemotePointMass-v0", delay="paper-90-130",
        ...                     method="asac", seed=0)
        >>> env.observation_space.shape  # 12 + 2 x (8 + 5) actions + the observation's age
        (39,)
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {list(METHODS)}, got {method!r}")
    spec = parse_delay(delay)
    if spec.layout == "teleop" and method.startswith("pmdc"):
        raise ValueError(
            f"method {method!r} under the teleop layout ({spec.text}): its predictor does not "
            "model the command packets yet; use sac, asac or asac-no-age"
        )
    try:
        gym.spec(env_id)
    except gym.error.Error as error:
        raise ValueError(f"env_id {env_id!r} is not a registered environment: {error}") from None
    if env_kwargs.get("layout", spec.layout) != spec.layout:
        raise ValueError(
            f"layout {env_kwargs['layout']!r} differs from the delay's ({spec.text}: "
            f"{spec.layout!r}); the delay specification sets the layout"
        )
    if spec.layout != "paper":
        env_kwargs = {**env_kwargs, "layout": spec.layout}
    system = gym.make(env_id, **env_kwargs)
    period = getattr(system.unwrapped, "control_period_ms", DEFAULT_CONTROL_PERIOD_MS)
    controller = getattr(system.unwrapped, "controller", None)
    try:
        arguments = spec.channel_arguments(period)
        channel: gym.Env[Any, Any] = RandomDelay(
            system,
            **arguments,
            playout=bool(controller and controller.buffers),
            seed=seed,
        )
    except (ValueError, OSError):
        system.close()
        raise
    if spec.layout == "teleop":
        channel = LocalSite(channel)
    env: gym.Env[Any, Any]
    if method == "sac":
        env = channel
    elif method == "asac":
        env = augmented_view(channel)
    elif method == "asac-no-age":
        env = augmented_view_without_ages(channel)
    else:
        # Imported here so that `import pmdc` (and the point-mass twin) does not load PyTorch.
        from pmdc.correction.wrappers import PredictiveDelayCorrection

        assert isinstance(channel, RandomDelay)
        predictor = "sbsp" if method == "pmdc" else "absp"
        kwargs = {"seed": seed or 0, **(pmdc_kwargs or {})}
        env = PredictiveDelayCorrection(channel, predictor, **kwargs)
    if seed is not None:
        env.action_space.seed(seed)
    return env
