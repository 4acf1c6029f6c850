"""Per-step cost of the teleoperation layout against the paper's, on both systems.

The same seeded random-gain rollouts run through ``pmdc.make_env`` with the same delays on both
links (``action=8-12 observation=1-5``) and the same episodes (50 steps and 40 settling steps, so
that resets and the steps after an episode, which run no system step, weigh alike), once in the
paper's layout and once in the teleop layout (command packets, the local site, the setpoint
rule), with the unseen (``sac``) and augmented
(``asac``) views, interleaved in rounds so that machine noise hits all alike. It prints the median
time per agent step of each pair and their ratio, and last the largest ratio (the issue asks for
under 1.10).

    python benchmarks/teleop_step_cost.py [--steps 5000] [--rounds 7]
"""

from __future__ import annotations

import argparse
import statistics
from typing import Any

import gymnasium as gym
from channel_overhead import microseconds_per_step  # the same seeded rollouts, timed alike

import pmdc

DELAY = "action=8-12 observation=1-5"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--rounds", type=int, default=7)
    args = parser.parse_args()

    pairs: dict[str, tuple[gym.Env[Any, Any], gym.Env[Any, Any]]] = {}
    for env_id in pmdc.ENV_IDS:
        for method in ("sac", "asac"):
            pairs[f"{env_id.split('/')[1]}/{method}"] = (
                pmdc.make_env(env_id, delay=DELAY, method=method, seed=0, settle_steps=40),
                pmdc.make_env(
                    env_id, delay=f"{DELAY} layout=teleop", method=method, seed=0, settle_steps=40
                ),
            )
    ratios: dict[str, list[float]] = {name: [] for name in pairs}
    times: dict[str, list[tuple[float, float]]] = {name: [] for name in pairs}
    for _ in range(args.rounds):
        for name, (paper, teleop) in pairs.items():
            paper_time = microseconds_per_step(paper, args.steps)
            teleop_time = microseconds_per_step(teleop, args.steps)
            times[name].append((paper_time, teleop_time))
            ratios[name].append(teleop_time / paper_time)
    for name in pairs:
        paper_median = statistics.median(t for t, _ in times[name])
        teleop_median = statistics.median(t for _, t in times[name])
        print(
            f"{name:32s} paper {paper_median:8.1f} us/step  teleop {teleop_median:8.1f} us/step  "
            f"median ratio {statistics.median(ratios[name]):.3f}"
        )
    worst = max(pairs, key=lambda name: statistics.median(ratios[name]))
    print(
        f"largest median ratio, teleop layout / paper layout per step: "
        f"{statistics.median(ratios[worst]):.3f} ({worst})"
    )


if __name__ == "__main__":
    main()
