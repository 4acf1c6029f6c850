"""The foresight floor at every teleop preset, beside the grid's runs on the same episodes.

How closely could any controller at the local site track the human-like operator, given that
the remote's position at a step's end is settled by packets at least the forward link's
shortest delay old? :func:`pmdc.experiments.foresight.foresight_floor` samples the operator's
futures from its state at every time (``--samples`` forks that know its push phase, speed and
current pause and draw the rest afresh) and scores the best forecast, their geometric median,
against where the operator really went. On FetchPush, on the held-out evaluation episodes of
``--seed``: the episodes every run of that seed in ``runs/teleop`` is evaluated on, so each
run's tracking error is set beside the floor episode by episode (``--sweep``; the operator's
path is checked to be the same).

Each delay's figures are written to ``OUT/<delay>.json`` as it finishes (a rerun skips it). The
table printed last gives per delay: the horizon (``d_min + 1`` steps), the floor and the same
from half the samples (their gap is about the finite-sample bias), the lag a remote sitting on
the newest usable position would have, and each finished seed-``--seed`` run of the sweep.

    python benchmarks/teleop_foresight_floor.py --out results/teleop-foresight \\
        --sweep runs/teleop [--delays teleop-90-130 ...] [--episodes 10] [--samples 32]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from pmdc.delays import PRESETS
from pmdc.experiments.evaluation import Evaluation
from pmdc.experiments.foresight import foresight_floor
from pmdc.experiments.rundir import EVALUATION, atomic_write_json

DELAYS = tuple(name for name in PRESETS if name.startswith("teleop-"))


def sweep_runs(sweep: Path, delay: str, seed: int, positions: np.ndarray) -> dict[str, float]:
    """Each finished run of ``seed`` at ``delay``: its tracking error (mm) on the episodes.

    Raises:
        ValueError: if a run's operator went elsewhere than the floor's (other episodes).
    """
    found = {}
    for path in sorted(sweep.glob(f"*/{delay}/seed-{seed}/{EVALUATION}")):
        evaluation = Evaluation.load(path)
        episodes, steps = positions.shape[:2]
        if evaluation.rewards.shape[0] < episodes:
            continue
        if not np.allclose(evaluation.local_positions[:episodes, :steps], positions):
            raise ValueError(f"{path}: the operator's path differs from the floor's episodes")
        found[path.parent.parent.parent.name] = -1000 * float(
            evaluation.rewards[:episodes, :steps].mean()
        )
    return found


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--sweep", type=Path, default=None)
    parser.add_argument("--delays", nargs="+", choices=DELAYS, default=list(DELAYS))
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--samples", type=int, default=32)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, Any]] = []
    for delay in args.delays:
        path = args.out / f"{delay}.json"
        if path.is_file():
            rows.append(json.loads(path.read_text()))
            continue
        start = time.perf_counter()
        floor = foresight_floor(
            delay=delay, seed=args.seed, episodes=args.episodes, samples=args.samples
        )
        row = {**floor.as_dict(), "seed": args.seed, "seconds": time.perf_counter() - start}
        if args.sweep is not None:
            row["runs_mm"] = sweep_runs(args.sweep, delay, args.seed, floor.local_positions)
        atomic_write_json(path, row)
        print(f"{delay}: floor {row['floor_mm']:.1f} mm in {row['seconds']:.0f} s", flush=True)
        rows.append(row)
    print()
    print("| delay | horizon (steps) | floor (mm) | half the samples | held (mm) | runs (mm) |")
    print("|---|---|---|---|---|---|")
    for row in rows:
        runs = ", ".join(f"{name} {mm:.1f}" for name, mm in sorted(row.get("runs_mm", {}).items()))
        print(
            f"| `{row['delay']}` | {row['horizon']} | {row['floor_mm']:.1f} | "
            f"{row['floor_half_samples_mm']:.1f} | {row['held_mm']:.1f} | {runs or '–'} |"
        )
    print()
    print(
        "foresight floor (mm): "
        + ", ".join(f"{row['delay']} {row['floor_mm']:.1f}" for row in rows)
    )


if __name__ == "__main__":
    main()
