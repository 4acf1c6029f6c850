"""``make_env``: the agent-side environment for a method under a delay preset."""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from pmdc.delays import DelayPreset, RandomDelay, augmented_view, get_preset

#: The learners' views: ``sac`` sees the latest observation, ``asac`` adds every action in flight.
METHODS = ("sac", "asac")


def make_env(
    env_id: str,
    *,
    delay: str | DelayPreset = "none",
    method: str = "sac",
    seed: int | None = None,
    **env_kwargs: Any,
) -> gym.Env[Any, Any]:
    """Build ``env_id`` behind the delay channel, seen through ``method``'s view.

    Args:
        env_id: a registered environment, for instance ``"pmdc/LocalRemotePush-v0"``.
        delay: a preset name (``none``, ``paper-90-130``, ``paper-170-210``, ``paper-250-290``)
            or a :class:`~pmdc.delays.DelayPreset`.
        method: ``"sac"`` (the unseen view) or ``"asac"`` (the augmented view).
        seed: seeds the first ``reset()`` (environment and channel) and the action space.
        **env_kwargs: passed to ``gymnasium.make``.

    Raises:
        ValueError: for an unknown environment, delay preset or method, before anything is built.

    Example:
        >>> import pmdc
        >>> env = pmdc.make_env("pmdc/LocalRemotePointMass-v0", delay="paper-90-130",
        ...                     method="asac", seed=0)
        >>> env.observation_space.shape  # 12 + 2 x (8 + 5) actions
        (38,)
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {list(METHODS)}, got {method!r}")
    preset = delay if isinstance(delay, DelayPreset) else get_preset(delay)
    try:
        gym.spec(env_id)
    except gym.error.Error as error:
        raise ValueError(f"env_id {env_id!r} is not a registered environment: {error}") from None
    channel = RandomDelay(
        gym.make(env_id, **env_kwargs),
        preset.action_delay,
        preset.observation_delay,
        seed=seed,
    )
    env: gym.Env[Any, Any] = channel if method == "sac" else augmented_view(channel)
    if seed is not None:
        env.action_space.seed(seed)
    return env
