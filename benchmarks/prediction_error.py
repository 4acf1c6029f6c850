"""How well PMDC's ensemble predicts the state alpha steps ahead, after N transitions.

Runs ``pmdc/LocalRemotePush-v0`` through the delay channel and the PMDC wrapper (its default
ensemble and training schedule: one gradient step per agent step), with random gains as the
agent, and compares every prediction of ``s_{t + alpha}`` with the true state the environment
later reaches. Reports the mean error of the predicted remote and local gripper positions, in
millimetres, over the episodes of each stretch of training, beside the error of holding the
newest observation (what SAC acts on). The last line is the final stretch.

    python benchmarks/prediction_error.py [--delay paper-250-290] [--steps 30000]
                                          [--predictor sbsp] [--learning-rate 5e-5]
"""

from __future__ import annotations

import argparse
from typing import Any

import gymnasium as gym
import numpy as np
import torch

import pmdc
from pmdc.correction.wrappers import PredictiveDelayCorrection
from pmdc.delays import RandomDelay, parse_delay
from pmdc.learning.dynamics import DynamicsConfig


class TrueStates(gym.Wrapper[Any, Any, Any, Any]):
    """Records the environment's own observations, by time, for the comparison."""

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        observation, info = self.env.reset(**kwargs)
        self.states = [observation]
        return observation, info

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        result = self.env.step(action)
        self.states.append(result[0])
        return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="pmdc/LocalRemotePush-v0", choices=pmdc.ENV_IDS)
    parser.add_argument("--delay", default="paper-250-290")
    parser.add_argument("--steps", type=int, default=30_000)
    parser.add_argument("--stretches", type=int, default=6)
    parser.add_argument("--predictor", default="sbsp", choices=["sbsp", "absp"])
    parser.add_argument("--learning-rate", type=float, default=DynamicsConfig().learning_rate)
    args = parser.parse_args()
    torch.set_num_threads(1)

    preset = parse_delay(args.delay)
    truth = TrueStates(gym.make(args.env))
    channel = RandomDelay(truth, **preset.channel_arguments(truth.unwrapped.control_period_ms))
    config = DynamicsConfig(learning_rate=args.learning_rate)
    env = PredictiveDelayCorrection(channel, args.predictor, dynamics_config=config, seed=0)
    alpha = env.alpha
    rng = np.random.default_rng(0)
    stretch = args.steps // args.stretches
    errors: dict[str, list[float]] = {"remote": [], "local": [], "hold": []}
    steps, episode = 0, 0
    while steps < args.steps:
        obs, _ = env.reset(seed=episode)
        predictions, held = [obs[:12]], [channel.env.unwrapped._observation()]
        done = False
        while not done:
            obs, _, terminated, truncated, _ = env.step(rng.uniform(-1.0, 1.0, size=2))
            predictions.append(obs[:12])
            held.append(np.asarray(channel._received.observation))  # what SAC would act on
            done = terminated or truncated
            steps += 1
        episode += 1
        for n, prediction in enumerate(predictions):
            if n + alpha < len(truth.states):
                target = truth.states[n + alpha]
                errors["remote"].append(float(np.linalg.norm(prediction[0:3] - target[0:3])))
                errors["local"].append(float(np.linalg.norm(prediction[6:9] - target[6:9])))
                errors["hold"].append(float(np.linalg.norm(held[n][0:3] - target[0:3])))
        if steps >= stretch * (len(errors.get("_printed", [])) + 1) or steps >= args.steps:
            errors.setdefault("_printed", []).append(steps)
            print(
                f"after {len(env.model):6,d} transitions ({steps:6,d} steps, "
                f"{env.model.gradient_steps:6,d} gradient steps): {args.predictor.upper()} error "
                f"{alpha} steps ahead {1000 * np.mean(errors['remote']):6.1f} mm remote, "
                f"{1000 * np.mean(errors['local']):6.1f} mm local; holding the newest "
                f"observation {1000 * np.mean(errors['hold']):6.1f} mm remote",
                flush=True,
            )
            errors = {"remote": [], "local": [], "hold": [], "_printed": errors["_printed"]}


if __name__ == "__main__":
    main()
