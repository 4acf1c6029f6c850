"""Residual SAC on the forecast PD against its own forecast PD, on the same held-out episodes.

A ``forecast-residual`` run (:mod:`pmdc.correction.residual`) trains SAC on a residual to a
forecast PD fitted as the seed's ``pd-forecast`` row, kept in the run's ``forecast-base.pt``.
For each finished run given, this evaluates that forecast PD alone (the agent's zero action) on
the run's held-out episodes and sets it beside the run's own evaluation (``summary.json``), with
the training curve's mean tracking error per sixth of the episodes (stochastic actions; the
first sixths fall in SAC's uniformly random start). Then it looks at what the critic believes
on the states of the run's own held-out episodes: the mean size of the trained policy's
residual per axis, and the twin critics' value (their minimum, as SAC's target takes it) of
the policy's action and of the zero action, the forecast PD's packet (on the critics' own
observations: with ``run.residual_critic=hindsight`` the true states the episodes revealed).
With ``--further N``, the policy and its zero action also on N held-out episodes of another
seed stream and on the run's last N training episodes (their own seeds): whether a residual
level with its forecast PD on the 10 held-out episodes is so on others.

    python benchmarks/teleop_residual_trial.py RUN [RUN ...] [--json OUT] [--further 20]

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

from pmdc.correction import ForecastPD, ForecastResidual
from pmdc.experiments.evaluation import (
    episode_seed,
    evaluate,
    evaluate_episodes,
    evaluation_seed,
)
from pmdc.experiments.runs import TrainedRun, load_run
from pmdc.learning.nets import fast_cpu_settings

#: The seed stream of ``--further``'s held-out episodes: the run's seed plus this.
FURTHER_STREAM = 1000


def compare(directory: Path, further: int = 0) -> dict[str, object]:
    """The run's and its forecast PD's tracking error (mm) and its training curve by sixths."""
    run = load_run(directory)
    if run.summary is None or run.residual is None:
        raise SystemExit(f"{directory} is not a finished forecast-residual run")
    with (directory / "metrics.csv").open() as file:
        errors = [float(row["mean_tracking_error"]) for row in csv.DictReader(file)]
    env = run.make_env()
    seed = run.config.seed
    try:
        view = _residual_view(env)
        base: ForecastPD = view.base
        alone = evaluate(view.env, base, run.config.eval_episodes, seed)
        critic_observations, actions = _visited(env, run)
        further_rows: dict[str, float] = {}
        if further:
            zero = np.zeros(env.action_space.shape, dtype=np.float32)
            streams = {
                "held_out": [evaluation_seed(seed + FURTHER_STREAM, n) for n in range(further)],
                "training": [episode_seed(seed, n) for n in range(len(errors))][-further:],
            }
            for name, seeds in streams.items():
                for label, policy in (("policy", run.policy), ("zero", lambda _: zero)):
                    episodes = evaluate_episodes(env, policy, seeds)
                    error = episodes.summary()["eval_tracking_error"] * 1000
                    further_rows[f"further_{name}_{label}_mm"] = error
    finally:
        env.close()
    values = {
        name: run.agent.q_values(torch.as_tensor(critic_observations), torch.as_tensor(chosen))
        .min(dim=0)
        .values.mean()
        .item()
        for name, chosen in (("policy", actions), ("zero", np.zeros_like(actions)))
    }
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
        "critic": run.config.residual_critic,
        "residual_mm": run.summary["eval_tracking_error"] * 1000,
        "forecast_pd_mm": alone.summary()["eval_tracking_error"] * 1000,
        "training_mm_by_sixth": sixths,
        "mean_abs_residual": [round(float(v), 3) for v in np.abs(actions).mean(axis=0)],
        "q_policy": values["policy"],
        "q_zero": values["zero"],
        "further_episodes": further,
        **further_rows,
    }


def _residual_view(env: Any) -> ForecastResidual:
    """The residual view at or under ``env`` (under BPQL's hindsight critic's wrapper)."""
    while not isinstance(env, ForecastResidual):
        env = env.env
    return env


def _visited(env: Any, run: TrainedRun) -> tuple[np.ndarray, np.ndarray]:
    """The critics' observations on the run's held-out episodes and its deterministic actions.

    The critics read the agent's view, or (``residual_critic="hindsight"``) the true states
    that the episodes revealed in ``info["hindsight"]``, paired with the action taken there.
    """
    hindsight = run.config.residual_critic == "hindsight"
    visited, actions = [], []
    for episode in range(run.config.eval_episodes):
        observation, _ = env.reset(seed=evaluation_seed(run.config.seed, episode))
        done = False
        while not done:
            action = run.policy(observation)
            if not hindsight:
                visited.append(observation)
                actions.append(action)
            observation, _, terminated, truncated, info = env.step(action)
            for _, taken, _, _, critic, _ in info.get("hindsight", []) if hindsight else []:
                visited.append(critic)
                actions.append(taken)
            done = terminated or truncated
    return np.asarray(visited, dtype=np.float32), np.asarray(actions, dtype=np.float32)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--json", type=Path, help="write the figures here")
    parser.add_argument(
        "--further",
        type=int,
        default=0,
        help="also N held-out episodes of another seed stream and the last N training ones",
    )
    args = parser.parse_args()
    if args.further < 0:
        parser.error(f"--further must be 0 or more episodes, got {args.further}")
    fast_cpu_settings()
    rows = [compare(path, args.further) for path in args.runs]
    for row in rows:
        curve = ", ".join(f"{value:.1f}" for value in row["training_mm_by_sixth"])  # type: ignore[attr-defined]
        print(
            f"{row['delay']} seed {row['seed']} scale {row['residual_scale']} entropy "
            f"{row['initial_entropy_coefficient']} gamma {row['gamma']} packets "
            f"{row['packets']} critic {row['critic']} at {row['steps']} steps: residual "
            f"{row['residual_mm']:.1f} mm, its forecast PD {row['forecast_pd_mm']:.1f} mm; "
            f"training by sixths {curve}; mean |residual| {row['mean_abs_residual']}; "
            f"Q(policy) {row['q_policy']:.3f}, Q(zero) {row['q_zero']:.3f}"
        )
        for name in ("held_out", "training") if args.further else ():
            policy, zero = row[f"further_{name}_policy_mm"], row[f"further_{name}_zero_mm"]
            print(
                f"  {args.further} further {name.replace('_', '-')} episodes: policy "
                f"{policy:.1f} mm, zero action {zero:.1f} mm ({100 * (policy / zero - 1):+.1f}%)"  # type: ignore[operator]
            )
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(rows, indent=2) + "\n")
    ratios = [row["residual_mm"] / row["forecast_pd_mm"] for row in rows]  # type: ignore[operator]
    print(f"median residual / forecast PD tracking error: {np.median(ratios):.2f}")


if __name__ == "__main__":
    main()
