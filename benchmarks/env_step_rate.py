"""Steps per second of both local-remote systems, median of repeated timed rollouts.

Each repeat runs whole 50-step episodes with random gains (resets included) on one core.

    python benchmarks/env_step_rate.py [--steps 2000] [--repeats 5]
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym
import numpy as np

import pmdc


def steps_per_second(env_id: str, steps: int) -> float:
    env = gym.make(env_id)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    start = time.perf_counter()
    for _ in range(steps):
        *_, truncated, _ = env.step(rng.uniform(-1.0, 1.0, size=2))
        if truncated:
            env.reset()
    elapsed = time.perf_counter() - start
    env.close()
    return steps / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    rates = {
        env_id: statistics.median(steps_per_second(env_id, args.steps) for _ in range(args.repeats))
        for env_id in pmdc.ENV_IDS
    }
    print(", ".join(f"{env_id}: {rate:,.0f} steps/s" for env_id, rate in rates.items()))


if __name__ == "__main__":
    main()
