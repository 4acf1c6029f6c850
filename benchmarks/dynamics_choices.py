"""Which modelling choices the ensemble needs: state difference, normalisation, error features.

Collects transitions of a local-remote system under random gains (no delay), trains the same
5-member ensemble with each variant for the same number of gradient steps, and prints the
held-out error of the predicted next remote position relative to how far the arm moves in a step
(1.0 = no better than predicting that nothing moves). The default variant comes first; the last
line names the best.

    python benchmarks/dynamics_choices.py [--env pmdc/LocalRemotePointMass-v0] [--steps 1500]
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np
import torch

import pmdc
from pmdc.envs.base import LocalRemoteEnv
from pmdc.learning.dynamics import DynamicsConfig, EnsembleDynamics


def transitions(env_id: str, episodes: int, seed: int) -> tuple[np.ndarray, ...]:
    env = pmdc.make_env(env_id)
    rng = np.random.default_rng(seed)
    rows: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)
        for _ in range(50):
            action = rng.uniform(-1.0, 1.0, size=2)
            next_obs, *_ = env.step(action)
            rows.append((obs, action, next_obs))
            obs = next_obs
    env.close()
    return tuple(np.array(column) for column in zip(*rows, strict=True))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="pmdc/LocalRemotePointMass-v0", choices=pmdc.ENV_IDS)
    parser.add_argument("--episodes", type=int, default=60)
    parser.add_argument("--steps", type=int, default=1500)
    parser.add_argument("--learning-rate", type=float, default=1e-3)
    args = parser.parse_args()
    torch.set_num_threads(1)

    train = transitions(args.env, args.episodes, seed=0)
    test = transitions(args.env, max(args.episodes // 5, 1), seed=100_000)
    moved = np.mean(np.linalg.norm(test[2][:, :3] - test[0][:, :3], axis=1))
    base = DynamicsConfig(learning_rate=args.learning_rate, learning_starts=256)
    variants = {
        "default (difference, normalised, error features)": (base, True),
        "without the error features": (base, False),
        "predicting the next state itself": (
            dataclasses.replace(base, predict_difference=False),
            True,
        ),
        "without normalisation": (dataclasses.replace(base, normalize=False), True),
    }
    scores = {}
    for name, (config, features) in variants.items():
        model = EnsembleDynamics(
            12,
            2,
            config,
            seed=0,
            state_features=LocalRemoteEnv.model_features if features else None,
        )
        for row in zip(*train, strict=True):
            model.add(*row)
        for _ in range(args.steps):
            model.train_step()
        predictions = np.array([model(s, a) for s, a in zip(test[0], test[1], strict=True)])
        error = np.mean(np.linalg.norm(predictions[:, :3] - test[2][:, :3], axis=1))
        scores[name] = error / moved
        print(f"{name:50s} {scores[name]:.3f} of the step ({1000 * error:.2f} mm)", flush=True)
    best = min(scores, key=scores.__getitem__)
    print(f"{args.env}: best variant: {best} ({scores[best]:.3f})")


if __name__ == "__main__":
    main()
