"""Push success rate of the shipped operators on ``pmdc/LocalRemotePush-v0``.

An operator succeeds when the local block ends its episode within 5 cm of the goal (FetchPush's
criterion, read at the final step). Episodes use seeds 0..N-1; the remote gains do not affect the
local arm. The operators are the deterministic push expert (``scripted``), the same with
human-like variation (``human``) and the random-reach operator (``reach``); the last line is the
expert's rate.

    python benchmarks/operator_success.py [--episodes 200] [--control-period-ms 40]
                                          [--episode-steps 50] [--operator scripted human reach]
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import pmdc  # noqa: F401  (registers the environments)
from pmdc.envs.operators import OPERATORS


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--control-period-ms", type=float, default=40.0)
    parser.add_argument("--episode-steps", type=int, default=50)
    parser.add_argument(
        "--operator", nargs="+", default=["reach", "human", "scripted"], choices=OPERATORS
    )
    args = parser.parse_args()

    for operator in args.operator:
        env = gym.make(
            "pmdc/LocalRemotePush-v0",
            operator=operator,
            control_period_ms=args.control_period_ms,
            episode_steps=args.episode_steps,
        ).unwrapped
        failures = []
        for seed in range(args.episodes):
            env.reset(seed=seed)
            truncated, info = False, {}
            while not truncated:
                _, _, _, truncated, info = env.step(np.zeros(2))
            if not info["operator_success"]:
                failures.append(seed)
        env.close()
        rate = 1.0 - len(failures) / args.episodes
        print(f"{operator}: {len(failures)} failed seeds, first ones: {failures[:20]}")
        print(
            f"{operator} operator success: {rate:.1%} of {args.episodes} episodes "
            f"({args.episode_steps} steps of {args.control_period_ms:g} ms)"
        )


if __name__ == "__main__":
    main()
