"""What the operator's hidden state is worth to a forecast of its hand, and what its past recovers.

The forecast PD's forecaster (:class:`pmdc.correction.forecast.OperatorForecaster`) reads the
hand now, its velocity and the scene. The foresight floor's forks know more: the operator's
episode speed, the pause or hesitation it is in and its push's phase
(:meth:`pmdc.envs.operators.HumanLikeOperator.hidden_state`). Nine steps ahead the forecaster
errs by 34.5 mm where the floor is 18.9 (README, "How closely could any controller track?").
This script fits the forecast PD's forecaster (2 x 256, 6,000 gradient steps, seed 0) on more
inputs, each on the same recorded episodes, and measures each on held-out episodes. Its
horizons go to the largest jittered preset's landing (29 steps; the forecast PD's go 8 further,
for Wi-Fi too, so its ``now`` is a refit of the same recipe, not the same network):

* ``now``: the forecast PD's inputs;
* ``clock``: and the episode's step, which the local site knows;
* ``past``: and the hand's positions 1 to ``--past`` steps back, less the hand's now (before
  the episode, where it began);
* ``clock+past``: both; what a local site could feed a forecaster;
* ``state``: and the operator's hidden state, which no controller has (an upper mark);
* ``clock+state``.

FetchPush, the human-like operator, seed 0: ``--episodes`` recorded operator episodes to fit on
(the learned runs' training episodes) and ``--held-out`` to measure on (the evaluation
episodes; the grid's seed-0 runs are evaluated on the first 10). A forecast's error is its mean
distance to where the hand went, over the forecasts whose target lies within the operator's
episode (as ``teleop_forecast_pd.py`` measures it). The recorded episodes are kept in
``--cache``; the errors at every horizon go to ``--out``. It prints the error of each input
set at the jittered teleop presets' two horizons (``d_min + 1`` and ``alpha + 1``; Wi-Fi's
are 2 and 4), and last the share of the gap between ``now`` and ``clock+state`` that
``clock+past`` closes at ``d_min + 1``.

    python benchmarks/teleop_forecast_state.py --out results/teleop-forecast-state/state.json \\
        [--cache runs/teleop-forecast-state] [--episodes 400] [--held-out 100] [--past 16] \\
        [--gradient-steps 6000] [--hidden 256 256]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from teleop_forecast_pd import forecast_error, recorded  # the same measure and recording

from pmdc.correction.forecast import OperatorForecaster
from pmdc.delays import PRESETS, parse_delay
from pmdc.envs.operators import HIDDEN_STATE_SIZE
from pmdc.experiments.evaluation import episode_seed, evaluation_seed
from pmdc.experiments.rundir import atomic_write_json
from pmdc.learning.nets import fast_cpu_settings

DELAYS = tuple(name for name in PRESETS if name.startswith("teleop-") and name != "teleop-wifi")
VARIANTS = ("now", "clock", "past", "clock+past", "state", "clock+state")


def horizons(delay: str) -> tuple[int, int]:
    """``d_min + 1`` (the foresight floor's) and ``alpha + 1`` (the buffer's landing)."""
    action, _ = parse_delay(delay).distributions(40)
    return action.min_steps + 1, action.max_steps + 1


def inputs(episodes: np.ndarray, variant: str, past: int) -> np.ndarray:
    """The local part and the variant's extra columns, ``(episodes, times, 12 + extra)``."""
    local = episodes[..., :-HIDDEN_STATE_SIZE]
    hidden = episodes[..., -HIDDEN_STATE_SIZE:]
    count, times, _ = episodes.shape
    extra = []
    if "clock" in variant:
        extra.append(
            np.broadcast_to(np.arange(times, dtype=np.float64)[:, None], (count, times, 1))
        )
    if "past" in variant:
        positions = local[..., :3]
        for back in range(1, past + 1):
            earlier = np.concatenate([np.repeat(positions[:, :1], back, axis=1), positions], axis=1)
            extra.append(earlier[:, :times] - positions)
    if "state" in variant:
        extra.append(hidden)
    return np.concatenate([local, *extra], axis=-1)


def errors_by_horizon(
    forecaster: OperatorForecaster, held_out: np.ndarray, max_horizon: int
) -> list[float]:
    """Mean distance (mm) of the forecast at each horizon, targets within the episode."""
    return [
        forecast_error(forecaster, held_out, ahead)["forecast_mm"]
        for ahead in range(1, max_horizon + 1)
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--cache", type=Path, default=Path("runs/teleop-forecast-state"))
    parser.add_argument("--episodes", type=int, default=400)
    parser.add_argument("--held-out", type=int, default=100)
    parser.add_argument("--past", type=int, default=16)
    parser.add_argument("--gradient-steps", type=int, default=6000)
    parser.add_argument("--hidden", type=int, nargs="+", default=[256, 256], help="layer widths")
    parser.add_argument("--variants", nargs="+", choices=VARIANTS, default=list(VARIANTS))
    args = parser.parse_args()
    for name in ("episodes", "held_out", "past", "gradient_steps", "hidden"):
        if min(np.atleast_1d(getattr(args, name))) < 1:
            parser.error(
                f"--{name.replace('_', '-')} must be at least 1, got {getattr(args, name)}"
            )
    fast_cpu_settings()
    args.cache.mkdir(parents=True, exist_ok=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    training = recorded(
        args.cache,
        f"operator-state-training-{args.episodes}",
        [episode_seed(0, k) for k in range(args.episodes)],
        hidden_state=True,
    )
    held_out = recorded(
        args.cache,
        f"operator-state-held-out-{args.held_out}",
        [evaluation_seed(0, k) for k in range(args.held_out)],
        hidden_state=True,
    )
    recording = time.perf_counter() - start
    max_horizon = max(horizons(delay)[1] for delay in DELAYS)
    results: dict[str, dict] = {}
    for variant in args.variants:
        start = time.perf_counter()
        train_inputs = inputs(training, variant, args.past)
        extra = train_inputs.shape[2] - (training.shape[2] - HIDDEN_STATE_SIZE)
        forecaster = OperatorForecaster(
            train_inputs.shape[2], max_horizon, hidden=args.hidden, seed=0, extra_inputs=extra
        )
        losses = forecaster.fit(train_inputs, gradient_steps=args.gradient_steps)
        results[variant] = {
            "extra_inputs": extra,
            "fitting_seconds": time.perf_counter() - start,
            "final_loss_mm": 1000 * float(np.mean(losses[-5:])),
            "forecast_mm_by_horizon": errors_by_horizon(
                forecaster, inputs(held_out, variant, args.past), max_horizon
            ),
            "held_out_10_mm_by_horizon": errors_by_horizon(
                forecaster, inputs(held_out[:10], variant, args.past), max_horizon
            ),
        }
        print(f"{variant}: fitted in {results[variant]['fitting_seconds']:.0f} s", flush=True)
    atomic_write_json(
        args.out,
        {
            "training_episodes": args.episodes,
            "held_out_episodes": args.held_out,
            "hidden": args.hidden,
            "gradient_steps": args.gradient_steps,
            "past": args.past,
            "recording_seconds": recording,
            "variants": results,
        },
    )
    print(f"\nforecast error on {args.held_out} held-out episodes (mm), by horizon (steps)")
    print(f"{'inputs':12s}" + "".join(f"{f'{d} {h}':>22s}" for d in DELAYS for h in horizons(d)))
    for variant, result in results.items():
        row = result["forecast_mm_by_horizon"]
        print(
            f"{variant:12s}" + "".join(f"{row[h - 1]:22.1f}" for d in DELAYS for h in horizons(d))
        )
    if {"now", "clock+past", "clock+state"} <= set(results):
        for delay in DELAYS:
            ahead = horizons(delay)[0]
            now, past, state = (
                results[v]["forecast_mm_by_horizon"][ahead - 1]
                for v in ("now", "clock+past", "clock+state")
            )
            if now - state <= 0:
                print(f"{delay}, {ahead} steps ahead: the clock and the state gain nothing")
                continue
            print(
                f"{delay}, {ahead} steps ahead: the clock and the past close "
                f"{(now - past) / (now - state):.0%} of the {now - state:.1f} mm that the clock "
                "and the hidden state gain"
            )


if __name__ == "__main__":
    main()
