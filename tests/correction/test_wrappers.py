from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import pmdc
from pmdc.correction.wrappers import PredictiveDelayCorrection
from pmdc.delays import RandomDelay
from pmdc.learning.dynamics import DynamicsConfig, EnsembleDynamics

POINT_MASS = "pmdc/LocalRemotePointMass-v0"


@pytest.mark.parametrize("method", ["pmdc", "pmdc-absp"])
def test_stable_baselines3_sac_trains_on_it_unchanged(method: str, tmp_path: Path) -> None:
    from stable_baselines3 import SAC
    from stable_baselines3.common.logger import configure

    env = pmdc.make_env(
        POINT_MASS,
        delay="paper-90-130",
        method=method,
        seed=0,
        pmdc_kwargs={"dynamics_config": DynamicsConfig(learning_starts=100, hidden=(32, 32))},
    )
    agent = SAC(
        "MlpPolicy",
        env,
        learning_starts=100,
        batch_size=32,
        policy_kwargs={"net_arch": [32, 32]},
        seed=0,
        device="cpu",
    )
    agent.set_logger(configure(str(tmp_path), []))  # its default logger leaves a folder in /tmp
    agent.learn(total_timesteps=300)
    assert agent.num_timesteps == 300
    assert env.model.gradient_steps > 0  # the ensemble trained alongside
    action, _ = agent.predict(env.observation_space.sample(), deterministic=True)
    assert env.action_space.contains(action)


def test_the_reward_is_the_known_reward_of_the_predicted_state() -> None:
    env = pmdc.make_env(POINT_MASS, delay="paper-90-130", method="pmdc", seed=0)
    env.reset()
    for _ in range(5):
        obs, reward, *_ = env.step(env.action_space.sample())
        assert reward == pytest.approx(-np.linalg.norm(obs[0:3] - obs[6:9]))


def test_the_schedule_trains_once_the_buffer_is_full_enough() -> None:
    config = DynamicsConfig(learning_starts=60, hidden=(16,))
    env = pmdc.make_env(
        POINT_MASS,
        delay="paper-90-130",
        method="pmdc",
        seed=0,
        pmdc_kwargs={"dynamics_config": config, "train_every": 2, "gradient_steps": 3},
    )
    env.reset()
    infos = [env.step(env.action_space.sample())[4] for _ in range(50)]
    env.reset()
    infos += [env.step(env.action_space.sample())[4] for _ in range(40)]
    model = env.model
    assert isinstance(model, EnsembleDynamics)
    assert 60 <= len(model) < 90  # only the transitions the channel revealed
    trained_steps = [i for i, info in enumerate(infos) if "model_loss" in info]
    assert trained_steps and model.gradient_steps % 3 == 0
    assert all(info["ensemble_variance"] >= 0 for info in infos)


def test_a_frozen_model_neither_collects_nor_trains() -> None:
    env = pmdc.make_env(
        POINT_MASS, delay="paper-90-130", method="pmdc", seed=0, pmdc_kwargs={"learn": False}
    )
    env.reset()
    for _ in range(60):
        env.step(env.action_space.sample())
    assert len(env.model) == 0 and env.model.gradient_steps == 0


@pytest.mark.parametrize(
    ("channel_kwargs", "error", "message"),
    [
        ({"action_delay": (8, 10)}, ValueError, "PMDC needs a constant action delay"),
        ({"action_delay": 8, "action_loss": 0.1}, ValueError, "with action_loss=0.1"),
    ],
)
def test_pmdc_refuses_channels_it_cannot_correct(
    channel_kwargs: dict, error: type, message: str
) -> None:
    channel = RandomDelay(gym.make(POINT_MASS), **channel_kwargs)
    with pytest.raises(error, match=message):
        PredictiveDelayCorrection(channel)


def test_pmdc_needs_a_channel_and_a_known_predictor() -> None:
    with pytest.raises(TypeError, match="env must be a RandomDelay channel"):
        PredictiveDelayCorrection(gym.make(POINT_MASS))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="predictor must be one of"):
        PredictiveDelayCorrection(RandomDelay(gym.make(POINT_MASS), 8), predictor="magic")
