"""Look inside a teleop sweep's learned runs: what the offset and gains do, what the critic holds.

For every learned run of the sweep (finished ones; with ``--unfinished`` also those that have
only a checkpoint), :func:`pmdc.experiments.inspection.look_inside` on the run's own held-out
evaluation episodes: the tracking error of the policy, of the policy without its setpoint
offset, with its gains held at their median, and of its mean action as a constant (and, for a
PMDC run, with its own ensemble's predicted operator as the setpoint, at the policy's gains and
at the median gains held: the predictive PD on the run's ensemble; and the sweep's
``pd-predictive`` row's tuned gains and lead for the same delay and seed on the run's ensemble,
where the row has run, and the policy's offsets at those gains); the median
gains it chose; how much of the operator's coming motion its offset anticipates (the best lead,
the slope, the share explained); its entropy coefficient, its critics' mean value against the
return its rewards imply, their one-step residual on their replay (whether they fit their own
targets), where the gap between the two comes from (``value_gap``: the policy's soft value over
the replay's actions', the episodes' ends against their starts, the critics' fitting error,
which sum to it exactly; and the soft value at the episodes' first states and after their
last), and the share of saturated action components. Writes every run's
figures to ``--out`` (JSON) and prints, last, a table of each cell's medians over its seeds.

    python benchmarks/teleop_look_inside.py --sweep runs/teleop --out results/teleop/inside.json \\
        [--delays teleop-90-130] [--methods pmdc bpql] [--episodes 10] [--unfinished] \\
        [--tuned-pd 40 0 2]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np
import torch

import pmdc
from pmdc.envs.pd import GainBounds
from pmdc.experiments.grids import is_pd_row
from pmdc.experiments.inspection import VALUE_GAP_COLUMNS, look_inside
from pmdc.experiments.predictive import ROW as PREDICTIVE_ROW
from pmdc.experiments.rundir import CHECKPOINT, SUMMARY, atomic_write_json, read_json
from pmdc.experiments.sweep import load_sweep

COLUMNS = (
    "steps",
    "policy",
    "no offset",
    "constant gains",
    "constant action",
    "predicted setpoint",
    "predictive PD",
    "tuned gains",
    "tuned predictive PD",
    "Kp",
    "Kd",
    "offset (mm)",
    "lead",
    "slope",
    "explained",
    "alpha",
    "mean Q",
    "implied return",
    "residual",
    *VALUE_GAP_COLUMNS,
    "saturated",
)


def tuned_pd(row_directory: Path) -> tuple[float, float, float] | None:
    """A finished ``pd-predictive`` row's tuned ``(kp, kd, lead_steps)``; ``None`` before."""
    if not (row_directory / SUMMARY).is_file():
        return None
    summary = read_json(row_directory / SUMMARY)
    return summary["kp"], summary["kd"], summary["lead_steps"]


def figures(
    run_directory: Path, episodes: int | None, tuned: tuple[float, float, float] | None
) -> dict[str, Any]:
    """One run's row: the columns above, and the steps it had trained."""
    run = pmdc.load_run(run_directory)
    setpoint = run.config.env.command == "gains+setpoint"  # the paper's action has no offset
    inside = look_inside(run, episodes, tuned if setpoint else None)
    row: dict[str, Any] = {name: a.tracking_error for name, a in inside.ablations.items()}
    row["remote success"] = inside.ablations["policy"].remote_success
    row["Kp"], row["Kd"] = inside.gains[:2]
    if inside.offset is not None:
        row["offset (mm)"] = inside.offset.mean_offset
        row["lead"], row["slope"] = inside.offset.lead, inside.offset.slope
        row["explained"] = inside.offset.explained
    critic = inside.critic
    row["alpha"], row["mean Q"] = critic.entropy_coefficient, critic.mean_q
    row["implied return"], row["saturated"] = critic.implied_return, critic.saturated
    row["residual"] = critic.residual
    row.update(critic.gap.columns())
    row["steps"] = run.steps
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sweep", type=Path, required=True, help="a teleop sweep directory")
    parser.add_argument("--out", type=Path, required=True, help="every run's figures (.json)")
    parser.add_argument("--delays", nargs="+", help="the sweep's delays to look at (default all)")
    parser.add_argument("--methods", nargs="+", help="its learned methods (default all)")
    parser.add_argument("--episodes", type=int, help="per variant (default: the run's own)")
    parser.add_argument(
        "--unfinished", action="store_true", help="also runs with a checkpoint and no summary"
    )
    parser.add_argument(
        "--tuned-pd",
        nargs=3,
        type=float,
        metavar=("KP", "KD", "LEAD"),
        help="the tuned predictive PD's gains and lead for every PMDC run (default: the "
        "sweep's pd-predictive row of the run's delay and seed, where it has run)",
    )
    args = parser.parse_args()
    if args.out.suffix != ".json":
        parser.error(f"--out must be a .json file, got {str(args.out)!r}")
    grid, seeds = load_sweep(args.sweep)
    learned = [m for m in grid.methods if not is_pd_row(m)]
    for name, chosen, allowed in (
        ("--delays", args.delays, grid.columns),
        ("--methods", args.methods, learned),
    ):
        unknown = sorted(set(chosen or ()) - set(allowed))
        if unknown:
            parser.error(f"{name} must be among {list(allowed)}, got {unknown}")
    if args.tuned_pd:
        kp, kd, lead = args.tuned_pd
        try:
            GainBounds().action_from_gains(kp, kd)  # both systems' bounds
        except ValueError as error:
            parser.error(f"--tuned-pd's gains must be within the bounds: {error}")
        if not 0 <= lead < float("inf"):
            parser.error(f"--tuned-pd's lead must be a number >= 0, got {lead}")
    if args.episodes is not None and args.episodes < 1:
        parser.error(f"--episodes must be >= 1, got {args.episodes}")
    torch.set_num_threads(1)
    rows: dict[str, dict[str, Any]] = {}
    for delay in args.delays or grid.columns:
        for method in args.methods or learned:
            for seed in range(seeds):
                name = f"{method}/{delay}/seed-{seed}"
                directory = args.sweep / name
                ready = (directory / SUMMARY).is_file() or (
                    args.unfinished and (directory / CHECKPOINT).is_file()
                )
                if ready:
                    row = args.sweep / PREDICTIVE_ROW / delay / f"seed-{seed}"
                    tuned = None
                    if method in ("pmdc", "pmdc-absp"):
                        tuned = tuple(args.tuned_pd) if args.tuned_pd else tuned_pd(row)
                    rows[name] = figures(directory, args.episodes, tuned)
                    print(name, json.dumps(rows[name]), flush=True)
                    if not (directory / CHECKPOINT).is_file():
                        print(
                            f"  {name} has no checkpoint (restored from published files?): "
                            "its critic's figures are NaN",
                            flush=True,
                        )
    if not rows:
        parser.error(f"no learned run of {str(args.sweep)!r} to look at")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_json(args.out, rows)
    print("| cell | seeds | " + " | ".join(COLUMNS) + " |")
    print("|---|---|" + "---|" * len(COLUMNS))
    cells = sorted({name.rsplit("/", 1)[0] for name in rows})
    for cell in cells:
        members = [row for name, row in rows.items() if name.rsplit("/", 1)[0] == cell]
        values = [
            np.median([row[column] for row in members])
            if all(column in row for row in members)  # no median over a part of the seeds
            else np.nan
            for column in COLUMNS
        ]
        print(f"| {cell} | {len(members)} | " + " | ".join(f"{v:.3g}" for v in values) + " |")


if __name__ == "__main__":
    main()
