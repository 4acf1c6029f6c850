"""Success rate of the shipped scripted push operator on ``pmdc/LocalRemotePush-v0``.

The operator succeeds when the local block ends its episode within 5 cm of the goal (FetchPush's
criterion, read at the final step). Episodes use seeds 0..N-1; the remote gains do not affect the
local arm.

    python benchmarks/operator_success.py [--episodes 200] [--control-period-ms 40]
                                          [--episode-steps 50]
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import pmdc  # noqa: F401  (registers the environments)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--control-period-ms", type=float, default=40.0)
    parser.add_argument("--episode-steps", type=int, default=50)
    args = parser.parse_args()

    env = gym.make(
        "pmdc/LocalRemotePush-v0",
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
    print(f"{len(failures)} failed seeds, first ones: {failures[:20]}")
    print(
        f"scripted operator success: {rate:.1%} of {args.episodes} episodes "
        f"({args.episode_steps} steps of {args.control_period_ms:g} ms)"
    )


if __name__ == "__main__":
    main()
