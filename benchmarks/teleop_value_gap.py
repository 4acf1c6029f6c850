"""Where a trained run's critic value parts from the return its replay's rewards imply.

For each run directory with a checkpoint (the critics and the replay: a published copy has
neither), :func:`pmdc.experiments.inspection.value_gap`: the twin critics' mean value over the
replay, the implied return ``mean reward / (1 - gamma)``, and the exact split of their
difference into the policy's soft value over the replay's actions' (its entropy bonus's part
given too), the episodes' ends against their starts, and the critics' fitting error; and the
soft value at the episodes' first states and after their last. Seconds a run: no episode is
played (the look inside, ``teleop_look_inside.py``, gives the same columns with its ablations).
Writes every run's figures to ``--json`` and prints, last, a table of them.

    python benchmarks/teleop_value_gap.py runs/teleop/bpql/teleop-90-130/seed-* \\
        --json results/teleop-interim/value-gap-bpql-90-130.json
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import torch

import pmdc
from pmdc.experiments.inspection import VALUE_GAP_COLUMNS, value_gap
from pmdc.experiments.rundir import CHECKPOINT, atomic_write_json

COLUMNS = (
    "steps",
    "alpha",
    "mean Q",
    "implied return",
    *VALUE_GAP_COLUMNS,
    "episodes",
)


def figures(run_directory: Path) -> dict[str, Any]:
    """One run's row: the columns above."""
    run = pmdc.load_run(run_directory)
    agent = run.agent
    gap = value_gap(agent)
    return {
        "steps": run.steps,
        "alpha": agent.log_entropy_coefficient.exp().item(),
        "mean Q": gap.mean_q,
        "implied return": gap.implied_return,
        **gap.columns(),
        "episodes": gap.episodes,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path, help="run directories with a checkpoint")
    parser.add_argument("--json", type=Path, required=True, help="every run's figures (.json)")
    args = parser.parse_args()
    if args.json.suffix != ".json":
        parser.error(f"--json must be a .json file, got {str(args.json)!r}")
    missing = [str(run) for run in args.runs if not (run / CHECKPOINT).is_file()]
    if missing:
        parser.error(f"runs without a checkpoint (critics and replay) to value: {missing}")
    torch.set_num_threads(1)
    rows = {str(run): figures(run) for run in args.runs}
    args.json.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_json(args.json, rows)
    print("| run | " + " | ".join(COLUMNS) + " |")
    print("|---|" + "---|" * len(COLUMNS))
    for name, row in rows.items():
        print(f"| {name} | " + " | ".join(f"{row[column]:.4g}" for column in COLUMNS) + " |")


if __name__ == "__main__":
    main()
