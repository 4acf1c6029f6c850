"""Does the local arm's velocity help predict the local-remote state? (observation indices 9-11)

Collects transitions of ``pmdc/LocalRemotePush-v0`` under random gains, fits the same bilinear
least-squares dynamics model (inputs: the observation, the gains and their products) with and
without the local velocity in its inputs, and compares the held-out error of predicting the
paper's eq. 4 state (remote position and velocity, local position) one step ahead and, rolling
the model on its own predictions, ``--horizon`` steps ahead. Positions only enter the reported
error, in millimetres.

    python benchmarks/local_velocity_prediction.py [--episodes 300] [--horizon 8]
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import pmdc  # noqa: F401  (registers the environments)

POSITIONS = np.r_[0:3, 6:9]


def collect(episodes: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Observations (episodes, 51, 12) and gain actions (episodes, 50, 2)."""
    env = gym.make("pmdc/LocalRemotePush-v0").unwrapped
    rng = np.random.default_rng(seed)
    observations, actions = [], []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)
        episode_obs, episode_actions = [obs], []
        for _ in range(env.episode_steps):
            action = rng.uniform(-1.0, 1.0, size=2)
            obs, *_ = env.step(action)
            episode_obs.append(obs)
            episode_actions.append(action)
        observations.append(episode_obs)
        actions.append(episode_actions)
    env.close()
    return np.array(observations), np.array(actions)


def features(state: np.ndarray, action: np.ndarray) -> np.ndarray:
    gains = (action + 1.0) / 2.0
    bilinear = (gains[..., :, None] * state[..., None, :]).reshape(*state.shape[:-1], -1)
    return np.concatenate([state, gains, bilinear, np.ones((*state.shape[:-1], 1))], axis=-1)


def fit(states: np.ndarray, actions: np.ndarray) -> np.ndarray:
    inputs = features(states[:, :-1], actions).reshape(
        -1, features(states[0, :1], actions[0, :1]).shape[-1]
    )
    deltas = (states[:, 1:] - states[:, :-1]).reshape(-1, states.shape[-1])
    ridge = 1e-8 * np.eye(inputs.shape[1])
    return np.linalg.solve(inputs.T @ inputs + ridge, inputs.T @ deltas)


def rollout_error(
    weights: np.ndarray, states: np.ndarray, actions: np.ndarray, horizon: int
) -> float:
    """Mean position error (m) ``horizon`` steps ahead, from every start in every episode."""
    steps = actions.shape[1]
    errors = []
    for start in range(steps - horizon + 1):
        state = states[:, start]
        for k in range(horizon):
            state = state + features(state, actions[:, start + k]) @ weights
        error = state[:, POSITIONS] - states[:, start + horizon][:, POSITIONS]
        errors.append(np.linalg.norm(error.reshape(len(state), 2, 3), axis=-1).mean())
    return float(np.mean(errors))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=300)
    parser.add_argument("--horizon", type=int, default=8)
    args = parser.parse_args()

    train_obs, train_actions = collect(args.episodes, seed=0)
    test_obs, test_actions = collect(max(args.episodes // 3, 1), seed=100_000)
    results = {}
    for name, columns in (
        ("eq. 4 only (9-D)", slice(0, 9)),
        ("with local velocity (12-D)", slice(0, 12)),
    ):
        weights = fit(train_obs[..., columns], train_actions)
        results[name] = [
            rollout_error(weights, test_obs[..., columns], test_actions, horizon)
            for horizon in (1, args.horizon)
        ]
        print(
            f"{name}: position error {1000 * results[name][0]:.2f} mm one step ahead, "
            f"{1000 * results[name][1]:.2f} mm {args.horizon} steps ahead"
        )
    (one_without, far_without), (one_with, far_with) = results.values()
    print(
        f"local velocity cuts the held-out prediction error {one_without / one_with:.2f}x one step "
        f"ahead and {far_without / far_with:.2f}x {args.horizon} steps ahead"
    )


if __name__ == "__main__":
    main()
