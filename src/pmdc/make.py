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
from pmdc.delays.channel import constant_delay_steps
from pmdc.delays.hindsight import HindsightTransitions
from pmdc.envs.base import DEFAULT_CONTROL_PERIOD_MS
from pmdc.envs.teleop import CONTROLLERS, HISTORIES, LocalSite
from pmdc.validation import check_choice

#: The learners' views: ``sac`` sees the latest observation, ``asac`` adds every action in flight
#: and the delays (``asac-no-age``: the actions only), ``pmdc`` and ``pmdc-absp`` see the predicted
#: state and the actions of the stochastic range; ``bpql`` acts on A-SAC's view with a critic on
#: the true state, learnt in hindsight, and ``conservative-bpql`` does so behind a channel that
#: holds both directions at their largest delay (:mod:`pmdc.delays.hindsight`);
#: ``forecast-residual`` sees the local site's view with a forecast PD's packet as its zero action
#: (:mod:`pmdc.correction.residual`), its critic on that view or, as BPQL's, on the true state.
METHODS = (
    "sac",
    "asac",
    "asac-no-age",
    "pmdc",
    "pmdc-absp",
    "bpql",
    "conservative-bpql",
    "forecast-residual",
)
#: The methods whose predictor or critic needs the action delay constant (the forecast PD's
#: horizon is tuned behind the playout buffer, where a packet lands a fixed alpha steps later).
CONSTANT_DELAY_METHODS = ("pmdc", "pmdc-absp", "bpql", "forecast-residual")
#: The methods whose view holds the actions in flight over the whole round trip (A-SAC's).
HISTORY_METHODS = ("asac", "asac-no-age", "bpql", "conservative-bpql")


def check_method_delay(
    method: str, spec: DelaySpec, control_period_ms: float, controller: str = "hold"
) -> None:
    """Refuse a method under an action delay it cannot align its steps with.

    PMDC predicts a fixed ``alpha`` steps ahead and BPQL's critic pairs each action with the
    state ``alpha`` steps on, so their action delay must be constant and lossless; in the teleop
    layout a playout buffer (a ``buffer`` controller) makes a random forward delay constant at
    its largest value. The conservative agent holds both directions so itself, but cannot
    replace a lost command or observation: an older one held in its place would leave actions
    in flight that its view does not cover.

    Raises:
        ValueError: naming the method, the delay and what would do.
    """
    if method not in (*CONSTANT_DELAY_METHODS, "conservative-bpql"):
        return
    if method == "conservative-bpql":
        for direction, loss, packet in (
            ("action", spec.action_loss, "command"),
            ("observation", spec.observation_loss, "observation"),
        ):
            if loss > 0:
                raise ValueError(
                    f"method {method!r} needs a lossless {direction} delay (a lost {packet} "
                    f"cannot be held to the largest delay), got delay {spec.text!r}"
                )
        return
    action, _ = spec.distributions(control_period_ms)
    buffered = (
        spec.layout == "teleop" and controller in CONTROLLERS and CONTROLLERS[controller].buffers
    )
    if constant_delay_steps(action, spec.action_loss, playout=buffered) is None:
        advice = (
            "; a playout buffer makes the forward link's delay constant: controller='buffer'"
            if spec.layout == "teleop" and spec.action_loss == 0
            else ""
        )
        raise ValueError(
            f"method {method!r} needs a constant, lossless action delay (it looks a fixed alpha "
            f"steps ahead), got delay {spec.text!r}{advice}"
        )


def check_action_history(action_history: str, method: str, spec: DelaySpec) -> None:
    """Refuse an ``action_history`` the method's view or the delay's layout does not have.

    Raises:
        ValueError: naming the setting, its value and what is allowed.
    """
    check_choice("action_history", action_history, HISTORIES)
    if action_history == "packets" and (method not in HISTORY_METHODS or spec.layout != "teleop"):
        raise ValueError(
            f"action_history 'packets' is for methods {list(HISTORY_METHODS)} in the teleop "
            f"layout (their view holds the round trip's commands), got method {method!r} and "
            f"delay {spec.text!r}"
        )


def make_env(
    env_id: str,
    *,
    delay: str | DelaySpec = "none",
    method: str = "sac",
    seed: int | None = None,
    pmdc_kwargs: dict[str, Any] | None = None,
    residual_kwargs: dict[str, Any] | None = None,
    action_history: str = "actions",
    **env_kwargs: Any,
) -> gym.Env[Any, Any]:
    """Build ``env_id`` behind the delay channel, seen through ``method``'s view.

    Args:
        env_id: a registered environment, for instance ``"pmdc/LocalRemotePush-v0"``.
        delay: a delay specification (:mod:`pmdc.delays.spec`: a preset name such as
            ``paper-250-290``, or settings such as ``"action=320ms observation=40ms-200ms
            observation_loss=0.05"``) or a :class:`~pmdc.delays.DelaySpec`.
        method: ``"sac"`` (the unseen view), ``"asac"`` (the augmented view with the delays),
            ``"asac-no-age"`` (the augmented view without them), ``"pmdc"`` (SBSP prediction),
            ``"pmdc-absp"`` (ABSP prediction), ``"bpql"`` (the augmented view, with the true
            transitions in ``info["hindsight"]``) or ``"conservative-bpql"`` (the same behind a
            channel holding both directions at their largest delay) or ``"forecast-residual"``
            (the local site's view around a forecast PD, the teleop layout only).
        seed: seeds the first ``reset()`` (environment and channel), the action space and the
            dynamics ensemble of the PMDC methods.
        pmdc_kwargs: passed to :class:`~pmdc.correction.wrappers.PredictiveDelayCorrection`
            (PMDC methods).
        residual_kwargs: the forecast PD under ``forecast-residual``: its ``forecaster``,
            ``kp``, ``kd`` and ``horizon`` (:class:`~pmdc.correction.forecast.ForecastPD`), and
            optionally ``residual_scale`` and ``packets``
            (:class:`~pmdc.correction.residual.ForecastResidual`) and ``critic``
            (:data:`~pmdc.correction.residual.RESIDUAL_CRITICS`: ``"hindsight"`` learns BPQL's
            critic on the true state, with the true transitions in ``info["hindsight"]``);
            :mod:`pmdc.experiments.residual` fits and tunes them.
        action_history: what the view of A-SAC, BPQL and the conservative agent holds of the
            round trip's commands: ``"actions"`` (the agent's) or, in the teleop layout,
            ``"packets"`` (the packets sent, their setpoints relative to the hand now:
            :class:`~pmdc.envs.teleop.PacketHistoryObservation`, a Markov state where the
            actions alone are not).
        **env_kwargs: passed to ``gymnasium.make``; the delay's ``layout`` is passed as well.
            In the teleop layout, the system's ``controller`` sets the channel's playout buffer
            and the agent acts through :class:`~pmdc.envs.teleop.LocalSite`.

    Raises:
        ValueError: for an unknown environment, delay preset or method, before anything is built;
            for the PMDC methods under a random action delay, which in the teleop layout a
            playout buffer (``controller="buffer"``) makes constant.

    Example:
        >>> import pmdc
        >>> env = pmdc.make_env("pmdc/LocalRemotePointMass-v0", delay="paper-90-130",
        ...                     method="asac", seed=0)
        >>> env.observation_space.shape  # 12 + 2 x (8 + 5) actions + the observation's age
        (39,)
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {list(METHODS)}, got {method!r}")
    if (method == "forecast-residual") != (residual_kwargs is not None):
        raise ValueError(
            "residual_kwargs (a forecast PD's forecaster, kp, kd and horizon) go with method "
            f"'forecast-residual' and only with it, got method {method!r} and residual_kwargs "
            f"{'given' if residual_kwargs is not None else 'missing'}"
        )
    spec = parse_delay(delay)
    check_action_history(action_history, method, spec)
    if method == "forecast-residual" and spec.layout != "teleop":
        raise ValueError(
            f"method 'forecast-residual' needs a teleop delay (the forecast PD sends setpoints), "
            f"got delay {spec.text!r}"
        )
    period = env_kwargs.get("control_period_ms", DEFAULT_CONTROL_PERIOD_MS)
    check_method_delay(method, spec, period, env_kwargs.get("controller", "hold"))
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
    conservative = method == "conservative-bpql"
    try:
        arguments = spec.channel_arguments(period)
        channel: gym.Env[Any, Any] = RandomDelay(
            system,
            **arguments,
            playout=bool(controller and controller.buffers) or conservative,
            observation_playout=conservative,
            seed=seed,
        )
    except (ValueError, OSError):
        system.close()
        raise
    if spec.layout == "teleop":
        channel = LocalSite(channel)
    packets = action_history == "packets"
    env: gym.Env[Any, Any]
    if method == "sac":
        env = channel
    elif method == "forecast-residual":
        from pmdc.correction.forecast import ForecastPD
        from pmdc.correction.residual import RESIDUAL_CRITICS, ForecastResidual

        assert residual_kwargs is not None
        view = {
            k: residual_kwargs[k] for k in ("residual_scale", "packets") if k in residual_kwargs
        }
        critic = residual_kwargs.get("critic", "view")
        base_kwargs = {k: v for k, v in residual_kwargs.items() if k not in view and k != "critic"}
        try:
            check_choice("critic", critic, RESIDUAL_CRITICS)
            residual = ForecastResidual(channel, ForecastPD(channel, **base_kwargs), **view)
        except ValueError:
            channel.close()
            raise
        env = residual
        if critic == "hindsight":
            # The base packet has one entry per action: the residual moves each of them.
            size = residual.action_space.shape[0]  # type: ignore[index]
            env = HindsightTransitions(residual, base_action_size=size)
    elif method == "asac":
        env = augmented_view(channel, packets)
    elif method == "asac-no-age":
        env = augmented_view_without_ages(channel, packets)
    elif method in ("bpql", "conservative-bpql"):
        env = HindsightTransitions(augmented_view(channel, packets))
    else:
        # Imported here so that `import pmdc` (and the point-mass twin) does not load PyTorch.
        from pmdc.correction.wrappers import PredictiveDelayCorrection

        assert isinstance(channel, (RandomDelay, LocalSite))
        predictor = "sbsp" if method == "pmdc" else "absp"
        kwargs = {"seed": seed or 0, **(pmdc_kwargs or {})}
        env = PredictiveDelayCorrection(channel, predictor, **kwargs)
    if seed is not None:
        env.action_space.seed(seed)
    return env
