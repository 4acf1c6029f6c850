"""The operator's direct forecast and the PD that puts it into the setpoint."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import pmdc
from pmdc.correction.forecast import (
    ForecastPD,
    OperatorForecaster,
    forecast_inputs,
    record_operator,
)

POINT_MASS = "pmdc/LocalRemotePointMass-v0"


def point_mass_system(**kwargs):
    return gym.make(POINT_MASS, layout="teleop", observation="scene", **kwargs).unwrapped


@pytest.fixture(scope="module")
def recorded():
    system = point_mass_system()
    return record_operator(system, range(30)), record_operator(system, range(100, 106))


@pytest.fixture(scope="module")
def forecaster(recorded):
    training, _ = recorded
    model = OperatorForecaster(training.shape[2], 10, hidden=(64, 64), seed=0)
    model.fit(training, gradient_steps=600)
    return model


def test_the_inputs_see_the_scene_from_the_hand():
    local = np.array([1.0, 2.0, 3.0, 0.1, 0.2, 0.3, 4.0, 4.0, 4.0, 1.0, 2.0, 5.0])
    np.testing.assert_allclose(
        forecast_inputs(local), [1, 2, 3, 0.1, 0.2, 0.3, 3, 2, 1, 0, 0, 2], atol=1e-12
    )


def test_recording_gives_the_local_sites_view_of_every_time(recorded):
    training, _ = recorded
    system = point_mass_system()
    assert training.shape == (30, system.episode_steps + system.settle_steps + 1, 9)
    observation, _ = system.reset(seed=0)
    np.testing.assert_array_equal(training[0, 0], observation[6:])


def test_extra_inputs_pass_through_as_they_are():
    local = np.array([1.0, 2.0, 3.0, 0.1, 0.2, 0.3, 4.0, 4.0, 4.0, 7.0, 8.0])
    np.testing.assert_allclose(
        forecast_inputs(local, extra=2), [1, 2, 3, 0.1, 0.2, 0.3, 3, 2, 1, 7, 8], atol=1e-12
    )
    model = OperatorForecaster(11, 4, hidden=(8,), extra_inputs=2)
    assert model.predict(local).shape == (4, 3)
    with pytest.raises(ValueError, match=r"plus extra_inputs \(1\), got 11"):
        OperatorForecaster(11, 4, extra_inputs=1)
    with pytest.raises(ValueError, match="extra_inputs must be an integer >= 0, got -1"):
        OperatorForecaster(11, 4, extra_inputs=-1)


def test_recording_can_add_the_human_like_operators_hidden_state():
    system = point_mass_system(operator="human")
    plain = record_operator(system, [3])
    with_state = record_operator(system, [3], hidden_state=True)
    np.testing.assert_array_equal(with_state[..., :-4], plain)
    speed, paused = with_state[0, :, -4], with_state[0, :, -3]
    assert np.all(speed == speed[0]) and 0.6 <= speed[0] <= 1.0  # one speed an episode
    np.testing.assert_array_equal(with_state[0, 0, -3:], 0)  # nothing begun at reset
    counting = paused[1 : system.episode_steps] > 0
    assert counting.any()  # this episode pauses
    np.testing.assert_array_equal(  # a pause counts down a step at a time
        paused[2 : system.episode_steps + 1][counting],
        paused[1 : system.episode_steps][counting] - 1,
    )
    settling = with_state[0, system.episode_steps :, -4:]
    assert np.all(settling == settling[0])  # no command over the settling steps
    with pytest.raises(ValueError, match="hidden_state needs the human-like operator"):
        record_operator(point_mass_system(), [0], hidden_state=True)


def test_recording_needs_the_scene():
    with pytest.raises(ValueError, match="observation='scene'"):
        record_operator(gym.make(POINT_MASS, layout="teleop").unwrapped, [0])


def test_the_forecast_beats_holding_on_held_out_episodes(recorded, forecaster):
    _, held_out = recorded
    ahead = 9
    now, later = held_out[:, : 51 - ahead], held_out[:, ahead:51, :3]
    forecast = forecaster.predict(now)[:, :, ahead - 1]
    forecast_error = np.linalg.norm(forecast - later, axis=-1).mean()
    held_error = np.linalg.norm(now[..., :3] - later, axis=-1).mean()
    assert forecast_error < 0.85 * held_error


def test_a_saved_forecaster_forecasts_the_same(recorded, forecaster):
    _, held_out = recorded
    copy = OperatorForecaster(held_out.shape[2], 10, hidden=(64, 64), seed=1)
    copy.load_state_dict(forecaster.state_dict())
    np.testing.assert_array_equal(copy.predict(held_out[0]), forecaster.predict(held_out[0]))


def test_fitting_refuses_episodes_of_another_width(forecaster):
    with pytest.raises(ValueError, match="episodes must be shaped"):
        forecaster.fit(np.zeros((2, 10, 12)))


def test_the_forecast_pd_sends_its_gains_and_the_offset_to_the_forecast(forecaster):
    env = pmdc.make_env(
        POINT_MASS,
        delay="teleop-90-130",
        method="sac",
        seed=0,
        controller="buffer",
        command="gains+setpoint",
        observation="scene",
    )
    policy = ForecastPD(env, forecaster, kp=30.0, kd=1.25, horizon=9)
    observation, _ = env.reset(seed=3)
    action = policy(observation)
    bound = env.unwrapped.offset_bound
    expected = (forecaster.predict(observation[6:])[8] - observation[6:9]) / bound
    np.testing.assert_allclose(action[2:], np.clip(expected, -1, 1), rtol=1e-6)
    np.testing.assert_allclose(action[:2], env.unwrapped.gain_bounds.action_from_gains(30, 1.25))
    env.step(action)


@pytest.mark.parametrize(
    ("kwargs", "method", "message"),
    [
        ({"command": "gains+setpoint", "observation": "scene"}, "asac", "local site's own"),
        ({"command": "gains", "observation": "scene"}, "sac", "gains\\+setpoint"),
        ({"command": "gains+setpoint"}, "sac", "observation='scene'"),
    ],
)
def test_the_forecast_pd_refuses_other_views(forecaster, kwargs, method, message):
    env = pmdc.make_env(POINT_MASS, delay="teleop-90-130", method=method, seed=0, **kwargs)
    with pytest.raises(ValueError, match=message):
        ForecastPD(env, forecaster, kp=30.0, kd=0.0, horizon=9)


def test_the_forecast_pd_refuses_a_horizon_past_the_forecasters(forecaster):
    env = pmdc.make_env(
        POINT_MASS,
        delay="teleop-90-130",
        command="gains+setpoint",
        observation="scene",
    )
    with pytest.raises(ValueError, match="horizon"):
        ForecastPD(env, forecaster, kp=30.0, kd=0.0, horizon=11)
