"""How well SBSP and ABSP predict along a trained PMDC run's own trajectories.

Loads the final checkpoint of a finished ``pmdc`` or ``pmdc-absp`` run (its policy and its
ensemble) and replays episodes with the policy as it trained (stochastic), the ensemble frozen.
The run's own predictor drives the agent; the other one is fed the same actions and
observations, on the same ensemble, alongside. Every prediction of ``s_{t + alpha}`` is compared
with the true state the environment later reaches (predictions for times past the episode's
end are left out), beside holding the newest observation (what SAC acts on). Episodes use seeds
from 10,000, away from training's. Prints the gains the policy chose, the median and 99th
percentile error of the predicted remote gripper in millimetres for each predictor, the
tracking error ``||x_R - x_L||`` each one's predicted state implies (the reward PMDC credits,
Eq. 5) against the true one, with the error of its predicted local position, and last the ratio
of each one's median remote error to holding's.

    python benchmarks/prediction_in_run.py runs/paper/pmdc/paper-170-210/seed-0 [--episodes 60]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

import pmdc  # noqa: F401  (registers the environments)
from pmdc.correction.predictors import ABSP, SBSP
from pmdc.correction.wrappers import PredictiveDelayCorrection
from pmdc.delays import RandomDelay, parse_delay
from pmdc.experiments.rundir import CONFIG, is_finished
from pmdc.experiments.runs import load_run


class TrueStates(gym.Wrapper[Any, Any, Any, Any]):
    """Records the environment's own observations, by time, for the comparison."""

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        observation, info = self.env.reset(**kwargs)
        self.states = [np.array(observation, dtype=np.float64)]
        return observation, info

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        result = self.env.step(action)
        self.states.append(np.array(result[0], dtype=np.float64))
        return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, help="a finished pmdc or pmdc-absp run directory")
    parser.add_argument("--episodes", type=int, default=60)
    args = parser.parse_args()
    config = json.loads((args.run / CONFIG).read_text()) if (args.run / CONFIG).is_file() else {}
    if config.get("method") not in ("pmdc", "pmdc-absp") or not is_finished(args.run):
        parser.error(f"run {str(args.run)!r} is not a finished pmdc or pmdc-absp run")
    if args.episodes < 1:
        parser.error(f"--episodes must be >= 1, got {args.episodes}")
    torch.set_num_threads(1)

    run = load_run(args.run)
    preset = parse_delay(config["delay"])
    truth = TrueStates(gym.make(config["env_id"]))
    channel = RandomDelay(truth, **preset.channel_arguments(truth.unwrapped.control_period_ms))
    driving = "sbsp" if config["method"] == "pmdc" else "absp"
    env = PredictiveDelayCorrection(channel, driving, learn=False, seed=0)
    env.model.load_state_dict(run.dynamics)
    state_dim, alpha = channel.observation_space.shape[0], env.alpha
    agent = run.agent
    shadow_kind = ABSP if driving == "sbsp" else SBSP
    names = {driving: driving.upper(), "shadow": shadow_kind.__name__, "hold": "holding"}

    bounds = channel.unwrapped.gain_bounds
    reward_of = channel.unwrapped.reward_from_observation  # Eq. 5: -||x_R - x_L||
    errors: dict[str, list[float]] = {name: [] for name in names}
    credited: dict[str, list[float]] = {name: [] for name in names}
    local_errors: dict[str, list[float]] = {name: [] for name in names}
    true_tracking: list[float] = []
    gains = []
    for episode in range(args.episodes):
        obs, _ = env.reset(seed=10_000 + episode)
        shadow = shadow_kind(env.model, alpha, channel.initial_action)
        predictions = {driving: [obs[:state_dim]], "shadow": [shadow.reset(truth.states[0])]}
        predictions["hold"] = [truth.states[0]]
        latest, done, step = 0, False, 0
        while not done:
            action = agent.act(obs)
            gains.append(bounds.gains_from_action(action))
            obs, _, terminated, truncated, info = env.step(action)
            step += 1
            time = step - info["observation_age"]
            new = truth.states[time] if time > latest else None
            latest = max(latest, time)
            predictions[driving].append(obs[:state_dim])
            predictions["shadow"].append(
                shadow.step(action, new, time if new is not None else None)
            )
            predictions["hold"].append(truth.states[latest])
            done = terminated or truncated
        reached = len(truth.states) - alpha
        true_tracking += [-reward_of(truth.states[n + alpha]) for n in range(reached)]
        for name, made in predictions.items():
            for predicted, state in zip(made[:reached], truth.states[alpha:], strict=True):
                errors[name].append(float(np.linalg.norm(predicted[0:3] - state[0:3])))
                local_errors[name].append(float(np.linalg.norm(predicted[6:9] - state[6:9])))
                credited[name].append(-reward_of(predicted))
    print(f"{args.run}: {config['method']} under {config['delay']}, alpha = {alpha}, "
          f"{args.episodes} episodes; remote gripper error {alpha} steps ahead:")  # fmt: skip
    kp, kd = np.array(gains).T
    print(
        f"  gains chosen: Kp {kp.mean():.1f} ± {kp.std():.1f}, Kd {kd.mean():.2f} ± {kd.std():.2f}"
    )
    true_median = np.median(true_tracking) * 1000
    medians = {}
    for name, label in names.items():
        median, p99 = np.percentile(np.array(errors[name]) * 1000, [50, 99])
        medians[label] = median
        print(f"  {label:8s} median {median:6.1f} mm, 99th percentile {p99:7.1f} mm")
    for name, label in names.items():
        implied = np.median(credited[name]) * 1000
        print(
            f"  {label:8s} implied tracking error median {implied:5.1f} mm against the true "
            f"{true_median:5.1f} mm ({implied / true_median:.2f}x); its local position off by "
            f"{np.median(local_errors[name]) * 1000:.1f} mm"
        )
    print(
        "median error / holding's: "
        + ", ".join(f"{label} {medians[label] / medians['holding']:.2f}" for label in medians)
    )


if __name__ == "__main__":
    main()
