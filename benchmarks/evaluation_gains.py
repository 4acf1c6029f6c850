"""The gains each trained policy applies in its evaluation, re-run from its final checkpoint.

Runs finished before ``evaluation.npz`` recorded the gains (the paper grid's) hold only the
rewards and positions. For each finished learned run of a sweep directory this rebuilds the
run's environment, loads its final checkpoint (taken just before its evaluation: policy and
ensemble), re-runs the deterministic evaluation on the same held-out episodes and checks that
the rewards equal the stored ones exactly; then prints, per method and delay, the mean Kp and
Kd ± their spread over the evaluation steps after each episode's first α steps (before the
first chosen gains arrive the channel applies its initial action), pooled over seeds, and last
how many evaluations were reproduced exactly.

    python benchmarks/evaluation_gains.py results/paper --runs runs/paper [--workers 2]

``--runs`` is the sweep directory that holds the checkpoints (``make results`` leaves them out
of ``results/``).
"""

from __future__ import annotations

import argparse
import json
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import torch

from pmdc.evaluation import Evaluation, evaluate
from pmdc.make import make_env
from pmdc.report import LABELS, collect
from pmdc.rundir import CHECKPOINT, CONFIG, EVALUATION
from pmdc.sac import SAC, SACConfig

METHODS = ("pmdc", "pmdc-absp", "asac", "sac")


def reevaluate(run: Path, checkpoints: Path) -> tuple[bool, np.ndarray]:
    """Whether the re-run evaluation reproduces the stored rewards, and its policy's gains."""
    torch.set_num_threads(1)
    config = json.loads((run / CONFIG).read_text())
    checkpoint = torch.load(checkpoints / CHECKPOINT, weights_only=False)
    env = make_env(
        config["env_id"], delay=config["delay"], method=config["method"], seed=config["seed"]
    )
    try:
        agent = SAC(
            env.observation_space.shape[0], env.action_space.shape[0],
            SACConfig(**config["sac"]), seed=config["seed"],
        )  # fmt: skip
        agent.load_state_dict(checkpoint["agent"])
        if checkpoint["dynamics"] is not None:
            env.model.load_state_dict(checkpoint["dynamics"])
        evaluation = evaluate(
            env, lambda obs: agent.act(obs, deterministic=True), config["eval_episodes"],
            config["seed"],
        )  # fmt: skip
    finally:
        env.close()
    stored = Evaluation.load(run / EVALUATION)
    gains = evaluation.policy_gains(config["delay"])
    assert gains is not None
    return bool(np.array_equal(evaluation.rewards, stored.rewards)), gains


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sweep", type=Path, help="a sweep directory (pmdc reproduce --out)")
    parser.add_argument("--runs", type=Path, help="where the checkpoints are (default: sweep)")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    if args.workers < 1:
        parser.error(f"--workers must be >= 1, got {args.workers}")
    try:
        grid, _, runs = collect(args.sweep)
    except ValueError as error:
        parser.error(str(error))
    checkpoints_root = args.runs or args.sweep
    jobs = [
        run for run in runs
        if run.status == "finished" and run.method in METHODS and run.delay != "none"
    ]  # fmt: skip
    for run in jobs:
        relative = run.directory.relative_to(args.sweep)
        if not (checkpoints_root / relative / CHECKPOINT).is_file():
            parser.error(f"no checkpoint {str(checkpoints_root / relative / CHECKPOINT)!r}")
    with ProcessPoolExecutor(args.workers) as pool:
        results = list(
            pool.map(
                reevaluate,
                [run.directory for run in jobs],
                [checkpoints_root / run.directory.relative_to(args.sweep) for run in jobs],
            )
        )
    print("method        delay          seeds  Kp           Kd")
    for method in (m for m in METHODS if m in grid.methods):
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
    print(f"evaluations reproduced exactly from the final checkpoint: {exact} of {len(results)}")


if __name__ == "__main__":
    main()
