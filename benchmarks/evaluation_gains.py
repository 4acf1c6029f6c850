"""The gains each policy applies in its evaluation, re-run from its final checkpoint.

Runs finished before ``evaluation.npz`` recorded the gains (the paper grid's) hold only the
rewards and positions. For each finished run of a sweep directory this re-runs the
deterministic evaluation on the same held-out episodes and checks that the rewards equal the
stored ones exactly: a learned run from its final checkpoint (taken just before its evaluation:
policy and ensemble), where one is at hand, and a fixed-gain PD run from the gains in its
``summary.json``. It then prints, per method and delay, the mean Kp and Kd ± their spread over
the evaluation steps after each episode's first α steps (before the first chosen gains arrive
the channel applies its initial action), pooled over seeds, and last how many evaluations were
reproduced exactly. ``--record`` writes the gains into each reproduced ``evaluation.npz`` that
lacks them (the stored rewards and positions are kept: they were just reproduced).

    python benchmarks/evaluation_gains.py results/paper --runs runs/paper [--workers 2] [--record]

``--runs`` is the sweep directory that holds the checkpoints (``make results`` leaves them out
of ``results/``); learned runs without one are skipped and counted.
"""

from __future__ import annotations

import argparse
import json
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import torch

from pmdc.delays import parse_delay
from pmdc.envs.base import DEFAULT_CONTROL_PERIOD_MS
from pmdc.experiments.evaluation import Evaluation, evaluate
from pmdc.experiments.report import LABELS, collect
from pmdc.experiments.rundir import CHECKPOINT, CONFIG, EVALUATION
from pmdc.experiments.runs import load_run
from pmdc.make import make_env

METHODS = ("pmdc", "pmdc-absp", "asac", "asac-no-age", "sac", "pd")


def reevaluate(run: Path, checkpoints: Path, record: bool) -> tuple[bool, np.ndarray]:
    """Whether the re-run evaluation reproduces the stored rewards, and its policy's gains."""
    torch.set_num_threads(1)
    config = json.loads((run / CONFIG).read_text())
    if config["method"] == "pd":
        evaluation = _pd_evaluation(run, config)
    else:
        evaluation = _learned_evaluation(config, checkpoints)
    stored = Evaluation.load(run / EVALUATION)
    period = config.get("env", {}).get("control_period_ms", DEFAULT_CONTROL_PERIOD_MS)
    gains = evaluation.policy_gains(parse_delay(config["delay"]).action_steps(period))
    assert gains is not None
    same = bool(np.array_equal(evaluation.rewards, stored.rewards))
    if same and record and stored.gains is None:
        Evaluation(
            stored.rewards, stored.local_positions, stored.remote_positions, evaluation.gains
        ).save(run / EVALUATION)
    return same, gains


def _pd_evaluation(run: Path, config: dict) -> Evaluation:
    """The PD's evaluation with the tuned gains its summary records."""
    summary = json.loads((run / "summary.json").read_text())
    env = make_env(config["env_id"], delay=config["delay"], method="sac")
    action = env.unwrapped.gain_bounds.action_from_gains(summary["kp"], summary["kd"])
    try:
        return evaluate(env, lambda _: action, config["eval_episodes"], config["seed"])
    finally:
        env.close()


def _learned_evaluation(config: dict, checkpoints: Path) -> Evaluation:
    """The deterministic evaluation of a learned run's final checkpoint."""
    run = load_run(checkpoints)
    env = run.make_env()
    try:
        return evaluate(env, run.policy, config["eval_episodes"], config["seed"])
    finally:
        env.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sweep", type=Path, help="a sweep directory (pmdc reproduce --out)")
    parser.add_argument("--runs", type=Path, help="where the checkpoints are (default: sweep)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--record", action="store_true", help="store the gains where missing")
    args = parser.parse_args()
    if args.workers < 1:
        parser.error(f"--workers must be >= 1, got {args.workers}")
    try:
        grid, _, runs = collect(args.sweep)
    except ValueError as error:
        parser.error(str(error))
    checkpoints_root = args.runs or args.sweep

    def checkpoints(run: Any) -> Path:
        return checkpoints_root / run.directory.relative_to(args.sweep)

    finished = [
        run for run in runs
        if run.status == "finished" and run.method in METHODS and run.delay != "none"
    ]  # fmt: skip
    jobs = [
        run for run in finished
        if run.method == "pd" or (checkpoints(run) / CHECKPOINT).is_file()
    ]  # fmt: skip
    with ProcessPoolExecutor(args.workers) as pool:
        results = list(
            pool.map(
                reevaluate,
                [run.directory for run in jobs],
                [checkpoints(run) for run in jobs],
                [args.record] * len(jobs),
            )
        )
    print("method        delay          seeds  Kp           Kd")
    for method in (m for m in METHODS if m in (*grid.methods, "pd")):
        for delay in grid.delays:
            cell = [g for run, (_, g) in zip(jobs, results, strict=True)
                    if (run.method, run.delay) == (method, delay)]  # fmt: skip
            if not cell:
                continue
            kp, kd = np.concatenate(cell).T
            print(
                f"{LABELS[method]:13s} {delay:14s} {len(cell):5d}  "
                f"{kp.mean():4.1f} ± {kp.std():4.1f}  {kd.mean():4.2f} ± {kd.std():4.2f}"
            )
    exact = sum(same for same, _ in results)
    print(f"learned runs skipped, their checkpoint not at hand: {len(finished) - len(jobs)}")
    print(f"evaluations reproduced exactly: {exact} of {len(results)}")


if __name__ == "__main__":
    main()
