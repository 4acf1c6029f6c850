"""The forecast PD: a directly learnt forecast of the operator as the setpoint, at every preset.

PMDC's ensemble predicts the operator by rolling a one-step model of the system forward; the
local site can instead learn where its operator's hand will be ``h`` steps on from its own
undelayed episodes (:class:`pmdc.correction.forecast.OperatorForecaster`). On FetchPush with the
human-like operator, for seed ``--seed``:

1. ``--episodes`` operator episodes are recorded at the local site (the learned runs' training
   episodes, :func:`~pmdc.experiments.evaluation.episode_seed`; each is 90 agent steps, so 222
   episodes are the 20,000 steps the predictive PD's ensemble learns from) and one forecaster
   is fitted for every horizon up to the longest delay's ``alpha + 1`` plus 8;
2. per delay, behind the playout buffer (so a packet lands ``alpha`` steps after it leaves,
   the forward link's largest delay), the gains are tuned on the baseline grid (Kp 5-60 x Kd 0,
   1.25, 2.5, 3.75, 5) at horizon ``alpha + 1``, then about a dozen horizons from 1 to
   ``alpha + 9`` at those gains, on the classical rows' tuning episodes (reset seeds
   ``5 * seed`` on), as the predictive PD's row is tuned;
3. it is evaluated on the seed's 10 held-out episodes, those every run of the seed in the
   sweep is evaluated on, and set beside each finished seed-``--seed`` run of ``--sweep``.

The forecaster's own error on the held-out episodes (at ``alpha + 1`` steps, over the operator's
episode) is printed beside the lag of holding the position a packet leaves with. Each delay is
written to ``OUT/<delay>.json`` as it finishes (a rerun skips it); the recorded episodes and the
forecaster are kept in ``--cache`` (``operator-episodes-*.npz``, ``forecaster-*.pt``, named by
seed, episodes and horizon), which a rerun reuses.

    python benchmarks/teleop_forecast_pd.py --out results/teleop-forecast --sweep runs/teleop \\
        [--cache runs/teleop-forecast] [--episodes 400] [--delays ...]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

import pmdc
from pmdc.correction.forecast import (
    ForecastPD,
    OperatorForecaster,
    horizons_to_try,
    record_operator,
)
from pmdc.delays import PRESETS, parse_delay
from pmdc.experiments.baseline import KD_GRID, KP_GRID, run_episodes
from pmdc.experiments.evaluation import episode_seed, evaluate, evaluation_seed
from pmdc.experiments.predictive import tune_gains_then
from pmdc.experiments.rundir import SUMMARY, atomic_write_json
from pmdc.learning.nets import fast_cpu_settings

ENV = "pmdc/LocalRemotePush-v0"
DELAYS = tuple(name for name in PRESETS if name.startswith("teleop-"))
SYSTEM = {"operator": "human", "command": "gains+setpoint", "observation": "scene"}
TUNING_EPISODES = 5
EVAL_EPISODES = 10
EXTRA_HORIZON = 8


def alpha_of(delay: str) -> int:
    """The steps a packet takes behind the playout buffer: the forward link's largest delay."""
    action, _ = parse_delay(delay).distributions(40)
    return action.max_steps


def recorded(cache: Path, name: str, seeds: list[int], hidden_state: bool = False) -> np.ndarray:
    """The operator's episodes of ``seeds`` (``record_operator``), recorded once into ``cache``."""
    path = cache / f"{name}.npz"
    if path.is_file():
        return np.load(path)["local"]
    system = gym.make(ENV, layout="teleop", **SYSTEM).unwrapped
    local = record_operator(system, seeds, hidden_state=hidden_state)
    system.close()
    np.savez_compressed(path, local=local)
    return local


def forecast_error(forecaster: OperatorForecaster, held_out: np.ndarray, ahead: int) -> dict:
    """Mean distance (mm) of the forecast ``ahead`` steps on, and of holding, over the episode."""
    now = held_out[:, : 50 + 1 - ahead]
    later = held_out[:, ahead:51, :3]
    forecast = forecaster.predict(now)[:, :, ahead - 1]
    return {
        "forecast_mm": 1000 * float(np.linalg.norm(forecast - later, axis=-1).mean()),
        "held_mm": 1000 * float(np.linalg.norm(now[..., :3] - later, axis=-1).mean()),
    }


def sweep_rows(sweep: Path | None, delay: str, seed: int) -> dict[str, float]:
    found = {}
    for path in sorted((sweep or Path("/nonexistent")).glob(f"*/{delay}/seed-{seed}/{SUMMARY}")):
        summary = json.loads(path.read_text())
        if "eval_tracking_error" in summary:
            found[path.parent.parent.parent.name] = 1000 * summary["eval_tracking_error"]
    return found


def cell(delay: str, forecaster: OperatorForecaster, seed: int) -> dict[str, Any]:
    env = pmdc.make_env(ENV, delay=delay, method="sac", seed=seed, controller="buffer", **SYSTEM)
    alpha = alpha_of(delay)

    def tuning(kp: float, kd: float, horizon: float) -> float:
        policy = ForecastPD(env, forecaster, kp, kd, int(horizon))
        return run_episodes(env, policy, TUNING_EPISODES, seed * TUNING_EPISODES).mean_error

    horizons = horizons_to_try(alpha, EXTRA_HORIZON)
    gains, tried = tune_gains_then(tuning, KP_GRID, KD_GRID, alpha + 1, horizons)
    kp, kd, _ = min(gains, key=lambda point: point[2])
    horizon, _ = min(tried, key=lambda point: point[1])
    evaluation = evaluate(
        env, ForecastPD(env, forecaster, kp, kd, int(horizon)), EVAL_EPISODES, seed
    )
    env.close()
    summary = evaluation.summary()
    return {
        "delay": delay,
        "alpha": alpha,
        "kp": kp,
        "kd": kd,
        "horizon": int(horizon),
        "tracking_error_mm": 1000 * summary["eval_tracking_error"],
        "remote_success": summary["eval_remote_success"],
        "operator_success": summary["eval_operator_success"],
        "gains_tuning": gains,
        "horizon_tuning": tried,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--sweep", type=Path, default=None)
    parser.add_argument("--cache", type=Path, default=Path("runs/teleop-forecast"))
    parser.add_argument("--delays", nargs="+", choices=DELAYS, default=list(DELAYS))
    parser.add_argument("--episodes", type=int, default=400)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    fast_cpu_settings()
    for directory in (args.out, args.cache):
        directory.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    seeds = [episode_seed(args.seed, k) for k in range(args.episodes)]
    local = recorded(args.cache, f"operator-episodes-seed{args.seed}-{args.episodes}", seeds)
    recording = time.perf_counter() - start
    max_horizon = max(alpha_of(delay) for delay in DELAYS) + 1 + EXTRA_HORIZON
    forecaster = OperatorForecaster(local.shape[2], max_horizon, seed=args.seed)
    model = args.cache / f"forecaster-seed{args.seed}-{args.episodes}-h{max_horizon}.pt"
    start = time.perf_counter()
    if model.is_file():
        forecaster.load_state_dict(torch.load(model, weights_only=False))
        losses: list[float] = []
    else:
        losses = forecaster.fit(local)
        torch.save(forecaster.state_dict(), model)
    fitting = time.perf_counter() - start
    system = gym.make(ENV, layout="teleop", **SYSTEM).unwrapped
    held_out = record_operator(
        system, [evaluation_seed(args.seed, k) for k in range(EVAL_EPISODES)]
    )
    system.close()
    by_horizon = [
        forecast_error(forecaster, held_out, ahead) for ahead in range(1, max_horizon + 1)
    ]
    atomic_write_json(
        args.out / "forecaster.json",
        {
            "training_episodes": args.episodes,
            "recording_seconds": recording,
            "fitting_seconds": fitting,
            "final_losses": losses[-5:],
            "forecast_mm_by_horizon": [row["forecast_mm"] for row in by_horizon],
            "held_mm_by_horizon": [row["held_mm"] for row in by_horizon],
        },
    )
    rows = []
    for delay in args.delays:
        path = args.out / f"{delay}.json"
        if path.is_file():
            rows.append(json.loads(path.read_text()))
            continue
        start = time.perf_counter()
        row = {
            **cell(delay, forecaster, args.seed),
            **forecast_error(forecaster, held_out, alpha_of(delay) + 1),
            "seed": args.seed,
            "training_episodes": args.episodes,
            "seconds": time.perf_counter() - start,
            "sweep_rows_mm": sweep_rows(args.sweep, delay, args.seed),
        }
        atomic_write_json(path, row)
        print(f"{delay}: {row['tracking_error_mm']:.1f} mm in {row['seconds']:.0f} s", flush=True)
        rows.append(row)
    print()
    print(
        "| delay | forecast PD (mm) | remote success | Kp, Kd, horizon | forecast / held (mm) "
        "| best classical, seed 0 (mm) | change |"
    )
    print("|---|---|---|---|---|---|---|")
    figures = []
    for row in rows:
        classical = {name: mm for name, mm in row["sweep_rows_mm"].items() if name.startswith("pd")}
        best = min(classical.items(), key=lambda item: item[1]) if classical else None
        change = f"{row['tracking_error_mm'] / best[1] - 1:+.0%}" if best else "–"
        print(
            f"| `{row['delay']}` | {row['tracking_error_mm']:.1f} | {row['remote_success']:.0%} | "
            f"{row['kp']:g}, {row['kd']:g}, {row['horizon']} | {row['forecast_mm']:.1f} / "
            f"{row['held_mm']:.1f} | {f'{best[1]:.1f} ({best[0]})' if best else '–'} | {change} |"
        )
        figures.append(f"{row['delay']} {row['tracking_error_mm']:.1f} ({change})")
    print()
    print("forecast PD tracking error (mm, against the best classical row): " + ", ".join(figures))


if __name__ == "__main__":
    main()
