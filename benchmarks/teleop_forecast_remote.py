"""The forecast PD with and without the playout buffer, on the same forecaster's weights.

For each finished ``pd-forecast`` row of a teleop sweep (published or not) at the delays given,
this reloads the row's forecaster, checks that behind the buffer it replays to the row's own
figure, and then tunes its gains and horizon behind ``hold`` (no buffer: the remote holds the
newest packet that has arrived) exactly as the row tuned them behind the buffer, on the same
tuning episodes, and evaluates it on the seed's held-out episodes. That is the sweep's
``pd-forecast-hold`` row (``forecast+hold``) without its own recording and fit: the difference
is the remote's rule alone, not a refit. Per row it prints both figures, and last the median
change per delay::

    python benchmarks/teleop_forecast_remote.py --sweep results/teleop --delays teleop-90-130

About 2–3 minutes of one core a row on FetchPush.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path
from typing import Any

from pmdc.correction.forecast import ForecastPD
from pmdc.experiments import forecasting
from pmdc.experiments.evaluation import evaluate
from pmdc.experiments.forecasting import ForecastPDRunConfig, UnbufferedForecastPDRunConfig
from pmdc.experiments.report import collect
from pmdc.experiments.rundir import SUMMARY, read_json
from pmdc.learning.nets import fast_cpu_settings


def compare(config: ForecastPDRunConfig, delay: str, run: Path) -> dict[str, Any]:
    """The buffered row's figure replayed, and the same forecaster's tuned behind ``hold``."""
    summary = read_json(run / SUMMARY)
    env, buffered = forecasting.replay(config, run)
    try:
        replayed = evaluate(env, buffered, config.eval_episodes, config.seed).summary()
    finally:
        env.close()
    fields = {field.name: getattr(config, field.name) for field in dataclasses.fields(config)}
    unbuffered = UnbufferedForecastPDRunConfig(**fields)
    env = forecasting.make_row_env(unbuffered)
    try:
        tuned = forecasting.tune(env, buffered.forecaster, unbuffered)
        held = ForecastPD(env, buffered.forecaster, tuned["kp"], tuned["kd"], tuned["horizon"])
        figures = evaluate(env, held, config.eval_episodes, config.seed).summary()
    finally:
        env.close()
    return {
        "run": str(run),
        "delay": delay,
        "seed": config.seed,
        "buffer_mm": summary["eval_tracking_error"] * 1000,
        "buffer_replayed_mm": replayed["eval_tracking_error"] * 1000,
        "buffer_kp_kd_horizon": [summary["kp"], summary["kd"], summary["horizon"]],
        "hold_mm": figures["eval_tracking_error"] * 1000,
        "hold_kp_kd_horizon": [tuned["kp"], tuned["kd"], tuned["horizon"]],
        "hold_horizon_tuning_mm": [[h, round(e * 1000, 2)] for h, e in tuned["horizon_tuning"]],
        "buffer_remote_success": summary["eval_remote_success"],
        "hold_remote_success": figures["eval_remote_success"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sweep", type=Path, required=True, help="a teleop sweep directory")
    parser.add_argument("--delays", nargs="+", required=True, help="some of the sweep's delays")
    parser.add_argument("--json", type=Path, help="also write the rows to this file")
    args = parser.parse_args()
    if args.json is not None and not args.json.parent.is_dir():
        parser.error(f"--json's folder {str(args.json.parent)!r} does not exist")
    grid, seeds, _ = collect(args.sweep)
    try:
        found = forecasting.finished_rows(grid, seeds, args.sweep, forecasting.ROW, args.delays)
    except ValueError as error:
        parser.error(str(error))
    if not found:
        parser.error(f"no finished {forecasting.ROW} row at {args.delays} in {args.sweep}")
    fast_cpu_settings()
    rows: list[dict[str, Any]] = []
    changes: dict[str, list[float]] = {delay: [] for delay in args.delays}
    for delay, config, run in found:
        row = compare(config, delay, run)
        rows.append(row)
        changes[delay].append(row["hold_mm"] / row["buffer_mm"] - 1)
        print(json.dumps(row), flush=True)
    if args.json is not None:
        args.json.write_text(json.dumps(rows, indent=1) + "\n")
    what = "hold against the buffer, same forecaster"
    for line in forecasting.median_changes(changes, what):
        print(line)


if __name__ == "__main__":
    main()
