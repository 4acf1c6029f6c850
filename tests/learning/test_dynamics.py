import numpy as np
import pytest
import torch

import pmdc
from pmdc.envs.base import LocalRemoteEnv
from pmdc.learning.dynamics import DynamicsConfig, EnsembleDynamics, huber_loss


def test_huber_loss_matches_equation_7_by_hand() -> None:
    prediction = torch.tensor([0.5, 2.0, -3.0])
    target = torch.zeros(3)
    # 0.5 * 0.5^2 = 0.125; delta = 1: 1 * (2 - 0.5) = 1.5 and 1 * (3 - 0.5) = 2.5
    expected = (0.125 + 1.5 + 2.5) / 3
    assert huber_loss(prediction, target, delta=1.0).item() == pytest.approx(expected)
    # delta = 2.5: 0.125, 0.5 * 2^2 = 2, 2.5 * (3 - 1.25) = 4.375
    expected = (0.125 + 2 + 4.375) / 3
    assert huber_loss(prediction, target, delta=2.5).item() == pytest.approx(expected)


def point_mass_transitions(episodes: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    env = pmdc.make_env("pmdc/LocalRemotePointMass-v0")
    rng = np.random.default_rng(seed)
    states, actions, next_states = [], [], []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)
        for _ in range(50):
            action = rng.uniform(-1, 1, 2)
            next_obs, *_ = env.step(action)
            states.append(obs)
            actions.append(action)
            next_states.append(next_obs)
            obs = next_obs
    return np.array(states), np.array(actions), np.array(next_states)


def held_out_error(model: EnsembleDynamics, data: tuple) -> float:
    states, actions, next_states = data
    predictions = np.array([model(s, a) for s, a in zip(states, actions, strict=True)])
    return float(np.mean(np.linalg.norm(predictions[:, :3] - next_states[:, :3], axis=1)))


def test_training_reduces_held_out_prediction_error_on_the_point_mass() -> None:
    train, test = point_mass_transitions(40, seed=0), point_mass_transitions(8, seed=1000)
    config = DynamicsConfig(learning_rate=1e-3, learning_starts=256, hidden=(64, 64))
    features = LocalRemoteEnv.model_features
    model = EnsembleDynamics(12, 2, config, seed=0, state_features=features)
    for transition in zip(*train, strict=True):
        model.add(*transition)
    before = held_out_error(model, test)
    for _ in range(600):
        model.train_step()
    after = held_out_error(model, test)
    # The reference: "nothing moves" (s' = s), what a model that learnt nothing would beat.
    standing_still = float(np.mean(np.linalg.norm(test[2][:, :3] - test[0][:, :3], axis=1)))
    # Threshold: the remote arm's next position to within a quarter of how far it moves in the
    # step (measured: about 0.15 after these 600 steps, 0.11 after 3,000).
    assert after < 0.25 * standing_still
    assert after < 0.2 * before
    assert model.gradient_steps == 600
    assert model.last_variance >= 0.0


def test_the_buffer_keeps_the_newest_transitions_and_exact_moments() -> None:
    model = EnsembleDynamics(1, 1, DynamicsConfig(buffer_size=3, learning_starts=1), seed=0)
    for value in range(5):
        model.add(np.array([float(value)]), np.zeros(1), np.array([value + 1.0]))
    assert len(model) == 3
    mean, std = model._input_moments.mean_std()
    np.testing.assert_allclose(mean, [3.0, 0.0], atol=1e-9)  # rows 2, 3, 4
    np.testing.assert_allclose(std[0], np.std([2.0, 3.0, 4.0]), atol=1e-6)


def test_bad_transitions_and_configs_are_rejected() -> None:
    model = EnsembleDynamics(2, 1, seed=0)
    with pytest.raises(ValueError, match="a transition must be finite"):
        model.add(np.array([np.nan, 0.0]), np.zeros(1), np.zeros(2))
    with pytest.raises(ValueError, match="members must be >= 1"):
        DynamicsConfig(members=0)
    with pytest.raises(ValueError, match="learning_rate and huber_delta must be > 0"):
        DynamicsConfig(huber_delta=0.0)


def test_no_training_before_learning_starts() -> None:
    model = EnsembleDynamics(2, 1, DynamicsConfig(learning_starts=10), seed=0)
    model.add(np.zeros(2), np.zeros(1), np.zeros(2))
    assert model.train_step() is None and model.gradient_steps == 0


def test_the_numpy_prediction_path_equals_the_torch_network() -> None:
    config = DynamicsConfig(learning_starts=10)
    model = EnsembleDynamics(12, 2, config, seed=3, state_features=LocalRemoteEnv.model_features)
    states, actions, next_states = point_mass_transitions(2, seed=0)
    for transition in zip(states, actions, next_states, strict=True):
        model.add(*transition)
    assert model.train_step() is not None
    state, action = states[5], actions[5]
    in_mean, in_std, out_mean, out_std = model._normalisers()
    row = torch.as_tensor(
        np.concatenate([model.state_features(state), action]), dtype=torch.float32
    )
    with torch.no_grad():
        output = model.network(((row - in_mean) / in_std).expand(5, 1, -1))[:, 0]
    expected = (output * out_std + out_mean).double().numpy() + state
    np.testing.assert_allclose(model.predict_members(state, action), expected, rtol=1e-5, atol=1e-6)


def test_predictions_follow_the_trained_parameters() -> None:
    model = EnsembleDynamics(2, 1, DynamicsConfig(learning_starts=8, learning_rate=1e-2), seed=0)
    for value in range(16):
        model.add(np.full(2, value / 16), np.ones(1), np.full(2, value / 16 + 0.5))
    before = model(np.zeros(2), np.ones(1))
    for _ in range(5):
        model.train_step()
    assert not np.allclose(model(np.zeros(2), np.ones(1)), before)


def test_an_untrained_ensemble_predicts_no_change() -> None:
    model = EnsembleDynamics(12, 2, seed=3, state_features=LocalRemoteEnv.model_features)
    states, actions, next_states = point_mass_transitions(1, seed=0)
    for transition in zip(states, actions, next_states, strict=True):
        model.add(*transition)
    assert model.train_step() is None  # fewer transitions than learning_starts
    np.testing.assert_array_equal(model(states[5], actions[5]), states[5])
    assert model.last_variance == 0.0
