"""The residual agent's view: the forecast PD's packet is its zero action."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import pmdc
from pmdc.correction import ForecastPD, ForecastResidual, OperatorForecaster, record_operator
from pmdc.delays.views import channel_of

POINT_MASS = "pmdc/LocalRemotePointMass-v0"
TELEOP = {"command": "gains+setpoint", "observation": "scene", "controller": "buffer"}


def view():
    return pmdc.make_env(POINT_MASS, delay="teleop-90-130", seed=0, operator="human", **TELEOP)


@pytest.fixture(scope="module")
def forecaster() -> OperatorForecaster:
    env = view()
    episodes = record_operator(env.unwrapped, range(8))
    env.close()
    model = OperatorForecaster(episodes.shape[2], 6, hidden=(32,), seed=0)
    model.fit(episodes, gradient_steps=100)
    return model


def residual_kwargs(forecaster: OperatorForecaster, **changes: object) -> dict[str, object]:
    return {"forecaster": forecaster, "kp": 30.0, "kd": 1.25, "horizon": 5, **changes}


def residual_view(forecaster: OperatorForecaster, **changes: object) -> Any:
    """``view()`` seen by the residual agent, around a forecast PD at Kp 30, Kd 1.25, horizon 5."""
    return pmdc.make_env(
        POINT_MASS,
        delay="teleop-90-130",
        method="forecast-residual",
        seed=0,
        operator="human",
        residual_kwargs=residual_kwargs(forecaster, **changes),
        **TELEOP,
    )


def test_the_zero_action_sends_the_forecast_pds_packet(forecaster: OperatorForecaster) -> None:
    plain = view()
    base = ForecastPD(plain, forecaster, 30.0, 1.25, horizon=5)
    residual = residual_view(forecaster)
    observation, info = plain.reset(seed=3)
    augmented, _ = residual.reset(seed=3)
    in_flight = channel_of(plain).max_total_delay  # the longest round trip's packets
    sent: list[np.ndarray] = []
    for _ in range(30):
        packet = base(observation)
        size = len(observation)
        np.testing.assert_array_equal(augmented[:size], observation)
        np.testing.assert_allclose(augmented[size : size + 5], packet)
        moved = forecaster.predict(observation[6:]) - observation[6:9]
        forecasts = augmented[size + 5 : size + 5 + moved.size]
        np.testing.assert_allclose(forecasts, moved.reshape(-1) / 0.25)
        packets = augmented[size + 5 + moved.size : -1].reshape(in_flight, 5)
        if len(sent) >= in_flight:  # the packets sent, oldest first, then the age
            np.testing.assert_allclose(packets, sent[-in_flight:], rtol=1e-6)
        assert augmented[-1] == info.get("observation_age", 0) / 5
        observation, reward, _, _, info = plain.step(packet)
        sent.append(packet)
        augmented, residual_reward, _, _, residual_info = residual.step(np.zeros(5, np.float32))
        assert residual_reward == reward
        np.testing.assert_array_equal(residual_info["base_action"], packet)
    plain.close()
    residual.close()


def test_the_residual_moves_the_packet_by_its_scale_within_the_bounds(
    forecaster: OperatorForecaster,
) -> None:
    env = view()
    wrapped = ForecastResidual(env, ForecastPD(env, forecaster, 30.0, 1.25, 5), residual_scale=0.5)
    wrapped.reset(seed=0)
    sent = []
    original_step = env.step
    env.step = lambda action: (sent.append(action), original_step(action))[1]  # type: ignore[method-assign]
    _, _, _, _, info = wrapped.step(np.full(5, 0.4, np.float32))
    np.testing.assert_allclose(sent[0], np.clip(info["base_action"] + 0.2, -1, 1), rtol=1e-6)
    _, _, _, _, info = wrapped.step(np.ones(5, np.float32))
    assert np.all(sent[1] <= 1.0) and np.all(sent[1] >= -1.0)
    # Not rebuilt from its spec: a fitted forecast PD is no constructor argument.
    check_env(wrapped, skip_render_check=True, skip_close_check=True)
    env.close()


@pytest.mark.parametrize("scale", [0.0, -1.0, 2.5, True, "0.5"])
def test_a_scale_out_of_range_is_refused(forecaster: OperatorForecaster, scale: object) -> None:
    env = view()
    base = ForecastPD(env, forecaster, 30.0, 1.25, 5)
    with pytest.raises(ValueError, match=r"residual_scale must be a number in \(0, 2\], got"):
        ForecastResidual(env, base, residual_scale=scale)  # type: ignore[arg-type]
    env.close()


def test_a_base_on_another_view_is_refused(forecaster: OperatorForecaster) -> None:
    first, second = view(), view()
    with pytest.raises(ValueError, match="base must be a ForecastPD built on the env it wraps"):
        ForecastResidual(second, ForecastPD(first, forecaster, 30.0, 1.25, 5))
    first.close()
    second.close()


def test_make_env_pairs_the_method_with_its_forecast_pd(forecaster: OperatorForecaster) -> None:
    with pytest.raises(ValueError, match=r"residual_kwargs .* go with method 'forecast-residual'"):
        pmdc.make_env(POINT_MASS, delay="teleop-90-130", method="forecast-residual", **TELEOP)
    with pytest.raises(ValueError, match="got method 'sac' and residual_kwargs given"):
        pmdc.make_env(
            POINT_MASS, delay="teleop-90-130", residual_kwargs=residual_kwargs(forecaster)
        )
    refused = [
        ("needs a teleop delay", {"delay": "paper-90-130"}),
        ("controller='buffer'", {"command": "gains+setpoint", "observation": "scene"}),
    ]
    for message, settings in refused:
        with pytest.raises(ValueError, match=message):
            pmdc.make_env(
                POINT_MASS,
                **{"delay": "teleop-90-130", **settings},  # type: ignore[arg-type]
                method="forecast-residual",
                residual_kwargs=residual_kwargs(forecaster),
            )


def test_the_hindsight_critic_reads_the_true_state_and_the_packet_its_action_moved(
    forecaster: OperatorForecaster,
) -> None:
    env = residual_view(forecaster, critic="hindsight")
    assert env.critic_dim == 15 + 3 + 3 + 5  # BPQL's teleop critic and the base packet
    rng = np.random.default_rng(2)
    observation, _ = env.reset(seed=2)
    system = env.unwrapped
    states, views, actions, bases, transitions = [system.latest_observation.copy()], [], [], [], []
    for _ in range(system.episode_steps):
        action = rng.uniform(-1, 1, 5).astype(np.float32)
        views.append(observation)
        observation, _, _, _, info = env.step(action)
        states.append(system.latest_observation.copy())
        actions.append(action)
        bases.append(info["base_action"])
        transitions += info["hindsight"]
    assert len(transitions) > system.episode_steps // 2
    for x, action, _, _, critic, next_critic in transitions:
        step = next(n for n, seen in enumerate(views) if np.array_equal(seen, x))
        np.testing.assert_array_equal(action, actions[step])  # the residual, not the packet
        time = next(t for t, seen in enumerate(states) if np.array_equal(seen, critic[:15]))
        assert time == step + env.alpha  # the step its packet is applied
        np.testing.assert_allclose(critic[21:], bases[step])
        np.testing.assert_allclose(next_critic[21:], bases[step + 1])
    env.close()


def test_an_unknown_residual_critic_is_refused(forecaster: OperatorForecaster) -> None:
    with pytest.raises(ValueError, match=r"critic must be one of \['view', 'hindsight'\]"):
        residual_view(forecaster, critic="bpql")
