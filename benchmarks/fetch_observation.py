"""FetchPush's step with pmdc's observation reader against gymnasium-robotics' own, side by side.

``pmdc.envs.local_remote`` steps FetchPush-v4 through a subclass that reads the observation's
sites and joints by indices looked up once (the library looks them up by name every step). Both
classes step the same random actions from the same reset, interleaved repeat by repeat in one
process on one core; the observations are checked equal at every step. Prints each class's
median step time and, last, the library's over ours (the speed-up of a FetchPush step; the
local-remote system steps two of them).

    python benchmarks/fetch_observation.py [--steps 500] [--repeats 7]
"""

from __future__ import annotations

import argparse
import statistics
import time
from typing import Any

import numpy as np

from pmdc.envs.local_remote import _fetch_push_class


def timed_rollout(env: Any, steps: int) -> tuple[float, list[dict[str, np.ndarray]]]:
    """Seconds per step of ``steps`` random-action steps from reset seed 0, and the observations."""
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    observations = []
    start = time.perf_counter()
    for _ in range(steps):
        observation, *_ = env.step(rng.uniform(-1.0, 1.0, size=4))
        observations.append(observation)
    return (time.perf_counter() - start) / steps, observations


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=500)
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    ours = _fetch_push_class()(reward_type="dense")
    library = ours.__class__.__mro__[1](reward_type="dense")  # gymnasium-robotics' FetchPush
    times: dict[str, list[float]] = {"library": [], "pmdc": []}
    for _ in range(args.repeats):
        library_time, expected = timed_rollout(library, args.steps)
        ours_time, got = timed_rollout(ours, args.steps)
        for a, b in zip(expected, got, strict=True):
            assert all(np.array_equal(a[key], b[key]) for key in a), "observations differ"
        times["library"].append(library_time)
        times["pmdc"].append(ours_time)
    medians = {name: statistics.median(values) for name, values in times.items()}
    for name, median in medians.items():
        print(f"{name}: {1000 * median:.3f} ms per FetchPush step (median of {args.repeats})")
    print(f"FetchPush step, library / pmdc: {medians['library'] / medians['pmdc']:.2f}x")


if __name__ == "__main__":
    main()
