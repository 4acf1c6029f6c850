"""How well the reward a delayed learner trains on tracks the reward it really earned.

PMDC (SBSP) and PMDC-ABSP credit each step with the known reward of their *predicted* state
(the paper's reward assumption); A-SAC and SAC receive the environment's own, delayed, reward.
For each finished run of a sweep directory this reads ``metrics.csv`` and compares, per training
episode over the second half of training (the policy past its early learning), the credited
reward per agent step (``episode_reward`` over the episode's agent steps) with the true one
(``-mean_tracking_error``, measured at the environment). Prints per method and delay the
median over seeds of the credited and the true reward, their ratio, and the per-episode Pearson
correlation between them; and last the range of that correlation per method.

    python benchmarks/reward_credit.py results/paper
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from pmdc.experiments.report import LABELS, Run, collect

METHODS = ("pmdc", "pmdc-absp", "asac", "sac")


def credit(run: Run) -> tuple[float, float, float]:
    """Median credited and true per-step reward over the second half of training, and their
    per-episode correlation."""
    steps = np.diff([0] + [int(row["env_steps"]) for row in run.metrics])
    credited = np.array([float(row["episode_reward"]) for row in run.metrics]) / steps
    true = -np.array([float(row["mean_tracking_error"]) for row in run.metrics])
    half = len(run.metrics) // 2
    credited, true = credited[half:], true[half:]
    return (
        float(np.median(credited)),
        float(np.median(true)),
        float(np.corrcoef(credited, true)[0, 1]),
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sweep", type=Path, help="a sweep directory (pmdc reproduce --out)")
    args = parser.parse_args()
    try:
        grid, _, runs = collect(args.sweep)
    except ValueError as error:
        parser.error(str(error))
    correlations: dict[str, list[float]] = {method: [] for method in METHODS}
    print("method        delay          seeds  credited   true      ratio  correlation")
    for method in (m for m in METHODS if m in grid.methods):
        for delay in grid.delays:
            cell = [
                credit(run)
                for run in runs
                if (run.method, run.delay, run.status) == (method, delay, "finished")
            ]
            if not cell:
                continue
            credited, true, correlation = np.median(np.array(cell), axis=0)
            correlations[method] += [c for _, _, c in cell]
            print(
                f"{LABELS[method]:13s} {delay:14s} {len(cell):5d}  {credited:+.4f}  {true:+.4f}  "
                f"{credited / true:5.2f}  {correlation:+.2f} (runs {min(c for *_, c in cell):+.2f}"
                f" to {max(c for *_, c in cell):+.2f})"
            )
    print(
        "per-episode correlation of credited and true reward, over runs: "
        + "; ".join(
            f"{LABELS[method]} {min(values):+.2f} to {max(values):+.2f}"
            for method, values in correlations.items()
            if values
        )
    )


if __name__ == "__main__":
    main()
