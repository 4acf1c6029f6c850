"""Per-step cost of the delay channel and its views, against the bare environment.

Runs the same seeded random-gain rollouts on the bare environment (``gymnasium.make``) and
through ``pmdc.make_env`` under each paper preset with the ``sac`` (unseen) and ``asac``
(augmented) views, interleaved in rounds so that machine noise hits all alike, and prints the
median per-step time of each and the channel's overhead in microseconds per step, last for the
heaviest case.

    python benchmarks/channel_overhead.py [--env pmdc/LocalRemotePointMass-v0] [--steps 5000]
"""

from __future__ import annotations

import argparse
import statistics
import time
from typing import Any

import gymnasium as gym
import numpy as np

import pmdc
from pmdc.delays import PRESETS


def microseconds_per_step(env: gym.Env[Any, Any], steps: int) -> float:
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1.0, 1.0, size=(steps, 2)).astype(np.float32)
    env.reset(seed=0)
    start = time.perf_counter()
    for action in actions:
        *_, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return (time.perf_counter() - start) / steps * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="pmdc/LocalRemotePointMass-v0", choices=pmdc.ENV_IDS)
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()

    envs: dict[str, gym.Env[Any, Any]] = {"bare": gym.make(args.env)}
    for delay in PRESETS:
        for method in ("sac", "asac"):
            envs[f"{delay}/{method}"] = pmdc.make_env(args.env, delay=delay, method=method)
    times: dict[str, list[float]] = {name: [] for name in envs}
    for _ in range(args.rounds):
        for name, env in envs.items():
            times[name].append(microseconds_per_step(env, args.steps))
    bare = statistics.median(times["bare"])
    for name in envs:
        median = statistics.median(times[name])
        print(f"{name:22s} {median:8.1f} us/step  overhead {median - bare:+7.1f} us")
    worst = max(
        (name for name in envs if name != "bare"), key=lambda n: statistics.median(times[n])
    )
    overhead = statistics.median(times[worst]) - bare
    print(
        f"{args.env}: channel overhead at most {overhead:.1f} us per step ({worst}), "
        f"{overhead / bare:.0%} of the bare {bare:.1f} us step"
    )


if __name__ == "__main__":
    main()
