"""The predictive PD against the tuned classical controllers, at every teleop preset.

The model-based classical answer to the teleoperation layout's lag, with no reinforcement
learning (:class:`pmdc.correction.PredictivePD`): PMDC's ensemble, behind the playout buffer
that makes the forward delay constant, predicts the operator's position for when each packet
lands, and the packet carries it as the setpoint with fixed gains. Per cell (operator, preset),
on FetchPush:

1. the ensemble learns online for ``--train-steps`` agent steps (episodes seeded from 100,000),
   behind a predictive PD whose gains are drawn per episode from the tuning grid and whose
   setpoint offset carries Gaussian noise (0.1 of the bound), so the remote's data covers the
   gains;
2. frozen, it predicts the operator over 20 held-out episodes (seeds 10,000-10,019): the error of
   the position predicted for each landing time against the operator's true position then,
   beside the lag that holding the sent position leaves;
3. the gains on the classical controllers' grid (Kp 5-60 × Kd 0, 1.25, 2.5, 5, with no lead),
   then the lead (0, 2, 4, 6 or 8 steps) at those gains, are tuned on the training episodes
   (seeds 0-4), as ``benchmarks/teleop_controllers.py`` tunes the classical controllers, and
   evaluated on the held-out episodes.

Each cell is written to ``OUT/<operator>/<delay>.json`` as it finishes (a rerun skips it). The
table printed last sets each cell beside the best classical controller of
``results/teleop-classical`` on the same held-out episodes: tracking error against the operator
now (mm), the remote's task success, and the ratio.

    python benchmarks/teleop_predictive_pd.py --out results/teleop-predictive [--workers 1]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import multiprocessing
import time
from pathlib import Path
from typing import Any

import numpy as np

import pmdc
from pmdc.cli import HELD_OUT_SEED
from pmdc.correction import PredictiveDelayCorrection, PredictivePD
from pmdc.delays import PRESETS
from pmdc.envs.operators import OPERATORS
from pmdc.experiments.baseline import run_episodes
from pmdc.experiments.rundir import atomic_write_json

ENV = "pmdc/LocalRemotePush-v0"
DELAYS = tuple(name for name in PRESETS if name.startswith("teleop-"))
KP_GRID = tuple(float(kp) for kp in range(5, 65, 5))
KD_GRID = (0.0, 1.25, 2.5, 5.0)
LEAD_GRID = (0.0, 2.0, 4.0, 6.0, 8.0)
TUNING_EPISODES = 5
EVAL_EPISODES = 20
TRAINING_SEED = 100_000
OFFSET_NOISE = 0.1
CLASSICAL = Path(__file__).resolve().parent.parent / "results" / "teleop-classical"


def build(operator: str, delay: str) -> PredictiveDelayCorrection:
    env = pmdc.make_env(
        ENV,
        delay=delay,
        method="pmdc",
        seed=0,
        controller="buffer",
        command="gains+setpoint",
        observation="scene",
        operator=operator,
    )
    assert isinstance(env, PredictiveDelayCorrection)
    return env


def learn(env: PredictiveDelayCorrection, steps: int) -> list[tuple[int, float]]:
    """Train the ensemble online behind noisy predictive PDs; the loss every 1,000 steps."""
    rng = np.random.default_rng(0)
    curve, step, episode = [], 0, 0
    while step < steps:
        policy = PredictivePD(env, float(rng.choice(KP_GRID)), float(rng.choice(KD_GRID)))
        observation, _ = env.reset(seed=TRAINING_SEED + episode)
        episode, done = episode + 1, False
        while not done:
            action = policy(observation)
            action[2:] = np.clip(action[2:] + rng.normal(0.0, OFFSET_NOISE, 3), -1.0, 1.0)
            observation, _, terminated, truncated, info = env.step(action)
            step, done = step + 1, terminated or truncated
            if step % 1000 == 0:
                curve.append((step, float(info.get("model_loss", float("nan")))))
    return curve


def operator_prediction(env: PredictiveDelayCorrection, policy: PredictivePD) -> dict[str, float]:
    """Mean error (m) of the operator's predicted position at each landing time, and of holding.

    Over the operator's episode on the held-out seeds: at agent step ``n`` the view holds the
    operator's position predicted for ``n + alpha``; holding sends ``x_L(n)`` instead.
    """
    predicted_errors, held_errors = [], []
    now = slice(env.state_dim, env.state_dim + 3)
    for episode in range(EVAL_EPISODES):
        observation, _ = env.reset(seed=HELD_OUT_SEED + episode)
        predictions, sent, true = {}, {}, {}
        step, done = 0, False
        while not done:
            predictions[step + env.alpha], sent[step + env.alpha] = (
                observation[6:9],
                observation[now],
            )
            observation, _, terminated, truncated, info = env.step(policy(observation))
            step, done = step + 1, terminated or truncated
            if "environment_info" in info:
                true[info["environment_steps"]] = info["environment_info"]["local_position"]
        episode_steps = env.site.system.episode_steps  # type: ignore[union-attr]
        for landing in range(env.alpha, episode_steps + 1):
            predicted_errors.append(np.linalg.norm(predictions[landing] - true[landing]))
            held_errors.append(np.linalg.norm(sent[landing] - true[landing]))
    return {
        "operator_prediction_error": float(np.mean(predicted_errors)),
        "operator_hold_error": float(np.mean(held_errors)),
    }


def tuned(env: PredictiveDelayCorrection, kp: float, kd: float, lead: float) -> float:
    """Mean tracking error (m) on the training episodes."""
    return run_episodes(env, PredictivePD(env, kp, kd, lead), TUNING_EPISODES, seed=0).mean_error


def cell(operator: str, delay: str, train_steps: int) -> dict[str, Any]:
    env = build(operator, delay)
    start = time.perf_counter()
    curve = learn(env, train_steps)
    learning_seconds = time.perf_counter() - start
    env.learn = False
    gains = [(tuned(env, kp, kd, 0.0), kp, kd) for kp in KP_GRID for kd in KD_GRID]
    _, kp, kd = min(gains)
    _, lead = min((tuned(env, kp, kd, lead), lead) for lead in LEAD_GRID)
    best = PredictivePD(env, kp, kd, lead)
    held_out = run_episodes(env, best, EVAL_EPISODES, seed=HELD_OUT_SEED)
    prediction = operator_prediction(env, best)
    env.close()
    return {
        "operator": operator,
        "delay": delay,
        "alpha": env.alpha,
        "train_steps": train_steps,
        "learning_seconds": learning_seconds,
        "model_loss_curve": curve,
        **dataclasses.asdict(held_out),
        "kp": kp,
        "kd": kd,
        "lead_steps": lead,
        **prediction,
    }


def run_cell(job: tuple[Path, str, str, int]) -> str:
    import torch

    torch.set_num_threads(1)
    path, operator, delay, train_steps = job
    atomic_write_json(path, cell(operator, delay, train_steps))
    return str(path)


def best_classical(operator: str, delay: str) -> dict[str, Any] | None:
    """The committed classical controller with the lowest held-out tracking error."""
    folder = CLASSICAL / operator / delay
    rows = [
        json.loads(path.read_text())
        for path in sorted(folder.glob("*.json"))
        if path.stem != "paper-layout-pd"
    ]
    return min(rows, key=lambda row: row["mean_error"]) if rows else None


def table(out: Path) -> str:
    lines = [
        "| operator | delay | alpha | predictive PD (mm) | remote success | Kp, Kd, lead "
        "| operator predicted / held (mm) | best classical (mm) | its remote success "
        "| predictive / classical |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    paths = [out / operator / f"{delay}.json" for operator in OPERATORS for delay in DELAYS]
    for path in [path for path in paths if path.exists()]:
        result = json.loads(path.read_text())
        classical = best_classical(result["operator"], result["delay"])
        reference = (
            f"{1000 * classical['mean_error']:.1f} ({classical['row']}) | "
            f"{classical['remote_success']:.0%} | "
            f"{result['mean_error'] / classical['mean_error']:.2f}"
            if classical
            else "– | – | –"
        )
        lines.append(
            f"| {result['operator']} | `{result['delay']}` | {result['alpha']} | "
            f"{1000 * result['mean_error']:.1f} | {result['remote_success']:.0%} | "
            f"{result['kp']:g}, {result['kd']:g}, {result['lead_steps']:g} | "
            f"{1000 * result['operator_prediction_error']:.1f} / "
            f"{1000 * result['operator_hold_error']:.1f} | {reference} |"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--operator", nargs="+", default=["human"], choices=OPERATORS)
    parser.add_argument("--delay", nargs="+", default=list(DELAYS), choices=DELAYS)
    parser.add_argument("--train-steps", type=int, default=20_000)
    args = parser.parse_args()
    jobs = []
    for operator in args.operator:
        (args.out / operator).mkdir(parents=True, exist_ok=True)
        jobs += [
            (args.out / operator / f"{delay}.json", operator, delay, args.train_steps)
            for delay in args.delay
            if not (args.out / operator / f"{delay}.json").exists()
        ]
    print(f"{len(jobs)} cells to run", flush=True)
    with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
        for done in pool.imap_unordered(run_cell, jobs):
            print(f"done: {done}", flush=True)
    print(table(args.out))


if __name__ == "__main__":
    main()
