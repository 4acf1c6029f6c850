"""The forecast PD on the learners' data budget: its rows refitted on more recorded episodes.

The grid's forecast PD rows record 222 operator episodes (20,000 agent steps, the predictive
PD's budget) to fit their forecaster; a learned run trains on 80,000 steps. For each finished
row of ``--row`` (``pd-forecast-hold`` by default, or ``pd-forecast``) of a teleop sweep at the
delays given, this runs the row again with everything the same but ``--episodes`` recorded
episodes (889 by default: 80,010 steps, the learners' budget), through the row's own
:func:`pmdc.experiments.forecasting.run_forecast_pd`: recording, fit, tuning of the gains and the
horizon, and evaluation on the seed's held-out episodes. Its run directories go under
``--out/<row>/<delay>/seed-<s>``; a finished one is read, not run again. Per row it prints both
figures, and last the median change per delay::

    python benchmarks/teleop_forecast_data.py --sweep results/teleop --delays teleop-90-130 \\
        --out runs/teleop-forecast-data --json results/teleop-forecast-data/teleop-90-130.json

About 5 minutes of one core a row on FetchPush at 889 episodes (the recording is most of it).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path
from typing import Any

from pmdc.experiments import forecasting
from pmdc.experiments.forecasting import ForecastPDRunConfig, run_forecast_pd
from pmdc.experiments.report import collect
from pmdc.experiments.rundir import CONFIG, SUMMARY, is_finished, read_json

ROWS = (forecasting.ROW, forecasting.UNBUFFERED_ROW)


def refit(config: ForecastPDRunConfig, run: Path, episodes: int, out: Path) -> dict[str, Any]:
    """The row's figure, and the same row's with ``episodes`` recorded (run into ``out``)."""
    summary = read_json(run / SUMMARY)
    more = dataclasses.replace(config, record_episodes=episodes)
    if is_finished(out):
        if read_json(out / CONFIG) != json.loads(json.dumps(more.as_dict())):
            raise ValueError(f"{str(out)!r} holds another run than {config.seed}'s refit")
        refitted = read_json(out / SUMMARY)
    else:
        refitted = run_forecast_pd(more, out)
    return {
        "run": str(run),
        "refitted_run": str(out),
        "seed": config.seed,
        "episodes": [config.record_episodes, episodes],
        "tracking_mm": [1000 * s["eval_tracking_error"] for s in (summary, refitted)],
        "kp_kd_horizon": [[s["kp"], s["kd"], s["horizon"]] for s in (summary, refitted)],
        "remote_success": [s["eval_remote_success"] for s in (summary, refitted)],
        "forecaster_loss_mm": [1000 * s["forecaster_loss"] for s in (summary, refitted)],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sweep", type=Path, required=True, help="a teleop sweep directory")
    parser.add_argument("--delays", nargs="+", required=True, help="some of the sweep's delays")
    parser.add_argument("--out", type=Path, required=True, help="where the refitted rows go")
    parser.add_argument("--row", choices=ROWS, default=forecasting.UNBUFFERED_ROW)
    parser.add_argument("--episodes", type=int, default=889, help="episodes to record (>= 1)")
    parser.add_argument("--json", type=Path, help="also write the rows to this file")
    args = parser.parse_args()
    if args.episodes < 1:
        parser.error(f"--episodes must be at least 1, got {args.episodes}")
    if args.json is not None and not args.json.parent.is_dir():
        parser.error(f"--json's folder {str(args.json.parent)!r} does not exist")
    grid, seeds, _ = collect(args.sweep)
    try:
        found = forecasting.finished_rows(grid, seeds, args.sweep, args.row, args.delays)
    except ValueError as error:
        parser.error(str(error))
    if not found:
        parser.error(f"no finished {args.row} row at {args.delays} in {args.sweep}")
    rows: list[dict[str, Any]] = []
    changes: dict[str, list[float]] = {delay: [] for delay in args.delays}
    for delay, config, run in found:
        out = args.out / run.relative_to(args.sweep)
        row = {"delay": delay, **refit(config, run, args.episodes, out)}
        rows.append(row)
        before, after = row["tracking_mm"]
        changes[delay].append(after / before - 1)
        print(json.dumps(row), flush=True)
    if args.json is not None:
        args.json.write_text(json.dumps(rows, indent=1) + "\n")
    what = f"{args.row} on {args.episodes} recorded episodes against its row's"
    for line in forecasting.median_changes(changes, what):
        print(line)


if __name__ == "__main__":
    main()
