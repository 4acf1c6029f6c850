"""What the teleop grid's rows make of the link: each against a remote that ignores it.

The foresight floor (``teleop_foresight_floor.py``) bounds the tracking error from below; this
bounds from above what a row has made of the link at all. A remote that hears nothing from the
link, fitted to other episodes of the same operator
(:func:`pmdc.experiments.foresight.no_link_errors`), tracks the same at every delay: ``point``
holds the remote on one point, ``path`` moves it along the operator's typical path in time.
Each seed is scored on a remote fitted to the other seeds' held-out evaluation episodes (every
row of the sweep is evaluated on the same operator, checked here), so either is a controller
any row could have been, and a row that tracks worse has done less than nothing.

Per delay, the table gives each row of the sweep with all its seeds finished: its interquartile
mean (mm) and the share it takes away of the better no-link remote's error. No training; a few
seconds.

    python benchmarks/teleop_no_link.py --sweep results/teleop
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from pmdc.delays import PRESETS
from pmdc.experiments.evaluation import Evaluation
from pmdc.experiments.foresight import no_link_errors
from pmdc.experiments.report.statistics import iqm
from pmdc.experiments.rundir import EVALUATION, SUMMARY

SEEDS = range(5)


def finished_rows(sweep: Path, delay: str) -> dict[str, list[Evaluation]]:
    """Every method at ``delay`` with all of :data:`SEEDS` finished: its seeds' evaluations."""
    rows = {}
    for method in sorted(path.name for path in sweep.iterdir() if (path / delay).is_dir()):
        runs = [sweep / method / delay / f"seed-{seed}" for seed in SEEDS]
        if all((run / SUMMARY).is_file() for run in runs):
            rows[method] = [Evaluation.load(run / EVALUATION) for run in runs]
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sweep", type=Path, default=Path("results/teleop"))
    args = parser.parse_args()
    present = {path.name for path in args.sweep.glob("*/teleop-*") if path.is_dir()}
    delays = [name for name in PRESETS if name in present]
    if not delays:
        raise SystemExit(f"--sweep {str(args.sweep)!r} has no teleop runs")
    reference: tuple[np.ndarray, np.ndarray] | None = None
    tables = []
    for delay in delays:
        rows = finished_rows(args.sweep, delay)
        scores = {}
        for method, evaluations in rows.items():
            positions = np.stack([evaluation.local_positions for evaluation in evaluations])
            operating = np.stack([~evaluation.settling for evaluation in evaluations])
            if reference is None:
                reference = (positions, operating)
            elif positions.shape != reference[0].shape or not np.allclose(positions, reference[0]):
                raise SystemExit(f"{method}/{delay}: its operator differs from the other rows'")
            scores[method] = 1000 * iqm(
                [-evaluation.rewards[~evaluation.settling].mean() for evaluation in evaluations]
            )
        tables.append((delay, scores))
    if reference is None:
        raise SystemExit(f"--sweep {str(args.sweep)!r} has no row with all its seeds finished")
    no_link = {name: 1000 * iqm(errors) for name, errors in no_link_errors(*reference).items()}
    best = min(no_link, key=no_link.__getitem__)
    for delay, scores in tables:
        print(f"{delay}\n\n| row | IQM (mm) | share of the no-link remote's error taken away |")
        print("|---|---|---|")
        for method, score in sorted(scores.items(), key=lambda item: item[1]):
            print(f"| {method} | {score:.1f} | {1 - score / no_link[best]:+.0%} |")
        print()
    print(
        f"no-link remote (IQM over {len(SEEDS)} seeds, mm): point {no_link['point']:.1f}, "
        f"path {no_link['path']:.1f}; the better, {best}, is the table's reference"
    )


if __name__ == "__main__":
    main()
