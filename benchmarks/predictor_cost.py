"""Per-step cost of SBSP and ABSP with the paper's ensemble (5 x 128 x 128), at alpha = 8, 16, 24.

Records one real episode of ``pmdc/LocalRemotePointMass-v0`` through the delay channel (constant
action delay alpha, observation delay 1-5 steps), then replays its observations, at their true
times, into both predictors built on the same ensemble, timing every step. The ensemble is
first trained for a few gradient steps on random-gain transitions: an untrained one skips its
networks and predicts no change, which would time nothing. Prints median and 99th percentile
microseconds per step and the model evaluations per episode, and last the ABSP/SBSP ratio of
medians at alpha = 24.

    python benchmarks/predictor_cost.py [--episodes 20]
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
import torch

import pmdc  # noqa: F401  (registers the environments)
from pmdc.correction.predictors import ABSP, SBSP
from pmdc.delays import RandomDelay
from pmdc.envs.base import LocalRemoteEnv
from pmdc.learning.dynamics import EnsembleDynamics

Arrival = tuple[np.ndarray, np.ndarray | None, int | None]


def record_episode(alpha: int, seed: int) -> tuple[np.ndarray, list[Arrival]]:
    """The reset observation and, per step, (action, newest new observation, its time)."""
    channel = RandomDelay(gym.make("pmdc/LocalRemotePointMass-v0"), alpha, (1, 5))
    rng = np.random.default_rng(seed)
    first, _ = channel.reset(seed=seed)
    steps: list[Arrival] = []
    latest, done, step = 0, False, 0
    while not done:
        action = rng.uniform(-1.0, 1.0, size=2)
        observation, _, terminated, truncated, info = channel.step(action)
        step += 1
        observed_time = step - info["observation_age"]
        new = observed_time > latest
        latest = max(latest, observed_time)
        steps.append((action, observation if new else None, observed_time if new else None))
        done = terminated or truncated
    return first, steps


def trained_model(steps: int = 50) -> EnsembleDynamics:
    """The paper's ensemble after ``steps`` gradient steps on 1,000 random-gain transitions."""
    model = EnsembleDynamics(12, 2, seed=0, state_features=LocalRemoteEnv.model_features)
    env = gym.make("pmdc/LocalRemotePointMass-v0")
    rng = np.random.default_rng(0)
    observation, _ = env.reset(seed=0)
    while len(model) < model.config.learning_starts:
        action = rng.uniform(-1.0, 1.0, size=2)
        following, _, terminated, truncated, _ = env.step(action)
        model.add(observation, action, following)
        observation = env.reset()[0] if terminated or truncated else following
    for _ in range(steps):
        model.train_step()
    return model


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=20)
    args = parser.parse_args()
    torch.set_num_threads(1)

    model = trained_model()
    ratio = float("nan")
    for alpha in (8, 16, 24):
        episodes = [record_episode(alpha, seed) for seed in range(args.episodes)]
        results = {}
        for name, kind in (("SBSP", SBSP), ("ABSP", ABSP)):
            predictor = kind(model, alpha, np.zeros(2))
            step_times, counts = [], []
            for first, steps in episodes:
                predictor.reset(first)
                for action, observation, observed_time in steps:
                    start = time.perf_counter()
                    predictor.step(action, observation, observed_time)
                    step_times.append(time.perf_counter() - start)
                counts.append(predictor.evaluations)
            median, p99 = np.percentile(np.array(step_times) * 1e6, [50, 99])
            results[name] = median
            print(
                f"alpha={alpha:2d} {name}: {median:7.1f} us median, {p99:7.1f} us p99 per step; "
                f"{np.mean(counts):6.1f} model evaluations per episode "
                f"({np.mean([len(s) for _, s in episodes]):.1f} steps)"
            )
        ratio = results["ABSP"] / results["SBSP"]
    print(f"ABSP/SBSP per-step cost at alpha=24: {ratio:.1f}x")


if __name__ == "__main__":
    main()
