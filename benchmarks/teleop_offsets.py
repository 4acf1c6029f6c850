"""How far the operator's hand travels over a forward delay: the scale of the setpoint offset.

Runs each operator on ``pmdc/LocalRemotePush-v0`` and prints, for forward delays of 12, 20 and 28
steps (the largest of the teleop presets), the 50th, 95th and 99th percentiles over all steps of
``|x_L(t + d) - x_L(t)|`` per axis (the offset bound of ``gains+setpoint`` is per axis). The last
line is the push expert's 95th percentile at 28 steps, which ``DEFAULT_OFFSET_BOUND`` (0.25 m)
is chosen against.

    python benchmarks/teleop_offsets.py [--episodes 50]
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import pmdc  # noqa: F401  (registers the environments)
from pmdc.envs.operators import OPERATORS

DELAYS = (12, 20, 28)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=50)
    args = parser.parse_args()

    expert = 0.0
    for operator in OPERATORS:
        env = gym.make("pmdc/LocalRemotePush-v0", operator=operator).unwrapped
        paths = []
        for seed in range(args.episodes):
            env.reset(seed=seed)
            path, truncated = [env.local_state()[0]], False
            while not truncated:
                *_, truncated, info = env.step(np.zeros(2))
                path.append(info["local_position"])
            paths.append(np.array(path))
        env.close()
        for delay in DELAYS:
            moves = np.concatenate([np.abs(p[delay:] - p[:-delay]).ravel() for p in paths])
            p50, p95, p99 = np.percentile(moves, [50, 95, 99])
            print(
                f"{operator:8s} over {delay:2d} steps: per-axis travel p50 {p50:.3f} m, "
                f"p95 {p95:.3f} m, p99 {p99:.3f} m"
            )
            if operator == "scripted" and delay == DELAYS[-1]:
                expert = p95
    print(f"push expert, per-axis travel over {DELAYS[-1]} steps, 95th percentile: {expert:.3f} m")


if __name__ == "__main__":
    main()
