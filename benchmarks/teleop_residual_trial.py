"""Residual SAC on the forecast PD against its own forecast PD, on the same held-out episodes.

A ``forecast-residual`` run (:mod:`pmdc.correction.residual`) trains SAC on a residual to a
forecast PD fitted as the seed's ``pd-forecast`` row, kept in the run's ``forecast-base.pt``.
For each finished run given, this evaluates that forecast PD alone (the agent's zero action) on
the run's held-out episodes and sets it beside the run's own evaluation (``summary.json``), with
the training curve's mean tracking error per sixth of the episodes (stochastic actions; the
first sixths fall in SAC's uniformly random start). Then it looks at what the critic believes
on the states of the run's own held-out episodes: the mean size of the trained policy's
residual per axis, and the twin critics' value (their minimum, as SAC's target takes it) of
the policy's action and of the zero action, the forecast PD's packet.

    python benchmarks/teleop_residual_trial.py RUN [RUN ...] [--json OUT]

It prints one line per run and, last, the median ratio of the residual's tracking error to its
forecast PD's.
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path
from typing import Any

import numpy as np
import torch

from pmdc.correction import ForecastPD
from pmdc.experiments.evaluation import evaluate, evaluation_seed
from pmdc.experiments.runs import TrainedRun, load_run
from pmdc.learning.nets import fast_cpu_settings


def compare(directory: Path) -> dict[str, object]:
    """The run's and its forecast PD's tracking error (mm) and its training curve by sixths."""
    run = load_run(directory)
    if run.summary is None or run.residual is None:
        raise SystemExit(f"{directory} is not a finished forecast-residual run")
    env = run.make_env()
    try:
        base: ForecastPD = env.base  # type: ignore[attr-defined]
        alone = evaluate(env.env, base, run.config.eval_episodes, run.config.seed)  # type: ignore[attr-defined]
        observations, actions = _visited(env, run)
    finally:
        env.close()
    values = {
        name: run.agent.q_values(torch.as_tensor(observations), torch.as_tensor(chosen))
        .min(dim=0)
        .values.mean()
        .item()
        for name, chosen in (("policy", actions), ("zero", np.zeros_like(actions)))
    }
    with (directory / "metrics.csv").open() as file:
        errors = [float(row["mean_tracking_error"]) for row in csv.DictReader(file)]
    sixths = [float(np.mean(part)) * 1000 for part in np.array_split(errors, 6)]
    return {
        "run": str(directory),
        "delay": run.config.delay,
        "seed": run.config.seed,
        "steps": run.steps,
        "residual_scale": run.config.residual_scale,
        "initial_entropy_coefficient": run.config.sac.initial_entropy_coefficient,
        "gamma": run.config.sac.gamma,
        "packets": run.config.residual_packets,
        "residual_mm": run.summary["eval_tracking_error"] * 1000,
        "forecast_pd_mm": alone.summary()["eval_tracking_error"] * 1000,
        "training_mm_by_sixth": sixths,
        "mean_abs_residual": [round(float(v), 3) for v in np.abs(actions).mean(axis=0)],
        "q_policy": values["policy"],
        "q_zero": values["zero"],
    }


def _visited(env: Any, run: TrainedRun) -> tuple[np.ndarray, np.ndarray]:
    """The observations of the run's held-out episodes and its deterministic actions there."""
    visited, actions = [], []
    for episode in range(run.config.eval_episodes):
        observation, _ = env.reset(seed=evaluation_seed(run.config.seed, episode))
        done = False
        while not done:
            visited.append(observation)
            actions.append(run.policy(observation))
            observation, _, terminated, truncated, _ = env.step(actions[-1])
            done = terminated or truncated
    return np.asarray(visited, dtype=np.float32), np.asarray(actions, dtype=np.float32)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--json", type=Path, help="write the figures here")
    args = parser.parse_args()
    fast_cpu_settings()
    rows = [compare(path) for path in args.runs]
    for row in rows:
        curve = ", ".join(f"{value:.1f}" for value in row["training_mm_by_sixth"])  # type: ignore[attr-defined]
        print(
            f"{row['delay']} seed {row['seed']} scale {row['residual_scale']} entropy "
            f"{row['initial_entropy_coefficient']} gamma {row['gamma']} packets "
            f"{row['packets']} at {row['steps']} steps: residual "
            f"{row['residual_mm']:.1f} mm, its forecast PD {row['forecast_pd_mm']:.1f} mm; "
            f"training by sixths {curve}; mean |residual| {row['mean_abs_residual']}; "
            f"Q(policy) {row['q_policy']:.3f}, Q(zero) {row['q_zero']:.3f}"
        )
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(rows, indent=2) + "\n")
    ratios = [row["residual_mm"] / row["forecast_pd_mm"] for row in rows]  # type: ignore[operator]
    print(f"median residual / forecast PD tracking error: {np.median(ratios):.2f}")


if __name__ == "__main__":
    main()
