"""What the teleop grid's rows make of the link: each against a remote that ignores it.

The foresight floor (``teleop_foresight_floor.py``) bounds the tracking error from below; this
bounds from above what a row has made of the link at all. A remote that hears nothing from the
link, fitted to other episodes of the same operator
(:func:`pmdc.experiments.foresight.no_link_errors`), tracks the same at every delay: held on one
point, or moved along the operator's typical path in time. Each seed is scored on a remote
fitted to the other seeds' held-out evaluation episodes, so it is a controller any row could
have been, and a row that tracks worse has done less than nothing.

Prints the report's table (``pmdc report``'s ``teleop-no-link`` block: per cell, the share of
that remote's error the row takes away), after checking that every finished run of the sweep
was evaluated on the same operator, which the table takes for granted; last, the no-link
remote's two figures. No training; seconds.

    python benchmarks/teleop_no_link.py --sweep results/teleop
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from pmdc.experiments.evaluation import Evaluation
from pmdc.experiments.foresight import no_link_errors
from pmdc.experiments.report.collect import Cells, collect
from pmdc.experiments.report.statistics import iqm
from pmdc.experiments.report.teleop import table_no_link
from pmdc.experiments.rundir import EVALUATION


def operator_paths(sweep: Path) -> tuple[np.ndarray, np.ndarray]:
    """The operator's hand and operating steps, ``(seeds, episodes, steps, ...)``, of the sweep.

    Raises:
        SystemExit: if two finished runs of a seed saw different operators, or none finished.
    """
    _, _, runs = collect(sweep)
    by_seed: dict[int, Evaluation] = {}
    for run in runs:
        path = run.directory / EVALUATION
        if run.status != "finished" or not path.is_file():
            continue
        evaluation = Evaluation.load(path)
        if evaluation.settling is None:  # not the teleoperation layout
            continue
        first = by_seed.setdefault(run.seed, evaluation)
        if first.local_positions.shape != evaluation.local_positions.shape or not np.allclose(
            first.local_positions, evaluation.local_positions
        ):
            raise SystemExit(
                f"{run.directory}: its operator differs from seed {run.seed}'s other runs'"
            )
    if len(by_seed) < 2:
        raise SystemExit(f"--sweep {str(sweep)!r} has finished teleop runs of fewer than 2 seeds")
    evaluations = [by_seed[seed] for seed in sorted(by_seed)]
    positions = np.stack([evaluation.local_positions for evaluation in evaluations])
    return positions, ~np.stack([evaluation.settling for evaluation in evaluations])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sweep", type=Path, default=Path("results/teleop"))
    args = parser.parse_args()
    positions, operating = operator_paths(args.sweep)
    grid, seeds, runs = collect(args.sweep)
    print("\n".join(table_no_link(grid, Cells(runs, seeds))))
    errors = {
        name: 1000 * iqm(values) for name, values in no_link_errors(positions, operating).items()
    }
    print()
    print(
        f"no-link remote (IQM over {len(positions)} seeds, mm): held on a point "
        f"{errors['point']:.1f}, along a path {errors['path']:.1f}"
    )


if __name__ == "__main__":
    main()
